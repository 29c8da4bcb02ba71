"""The root typer application and the error boundary of the command line."""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import typer

from lieskill.errors import LieskillError

app = typer.Typer(
    name="lieskill",
    help="Turn robot demonstrations into stable, verifiable manipulation skills (LieFlows).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


_COMMAND_LINE = "lieskill"


def command_line() -> str:
    """The running command (``lieskill run ws``), as the workspace lock records its holder."""
    return _COMMAND_LINE[:300]


def main(argv: Sequence[str] | None = None) -> None:
    """Run the CLI; a :class:`LieskillError` becomes one line on stderr and its exit code.

    Args:
        argv: Arguments without the program name; ``None`` reads ``sys.argv``.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    global _COMMAND_LINE
    _COMMAND_LINE = " ".join(["lieskill", *args])
    try:
        # standalone mode: typer reports usage errors and --help itself and exits;
        # our own errors propagate to here.
        app(args=args, prog_name="lieskill")
    except LieskillError as exc:
        print(f"lieskill: error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        print("lieskill: interrupted", file=sys.stderr)
        sys.exit(130)
    except OSError as exc:
        # the file system's refusal (read-only, full, no permission, a symlink loop) is not a bug
        from lieskill.pipeline.storage import storage_error

        err = storage_error(exc, Path.cwd())
        if err is None:
            _internal_error(exc)
        else:
            print(f"lieskill: error: {err}", file=sys.stderr)
            sys.exit(err.exit_code)
    except Exception as exc:  # a bug, not bad input: one line, traceback on request
        _internal_error(exc)


def _internal_error(exc: Exception) -> NoReturn:
    if os.environ.get("LIESKILL_DEBUG"):
        raise exc
    print(
        f"lieskill: internal error: {type(exc).__name__}: {exc} "
        "(this is a bug; set LIESKILL_DEBUG=1 for the traceback and report it)",
        file=sys.stderr,
    )
    sys.exit(70)


def _print_version(value: bool) -> None:
    if value:
        from lieskill import __version__

        print(f"lieskill {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_print_version, is_eager=True, help="Print the version."
    ),
) -> None:
    """Turn robot demonstrations into stable, verifiable manipulation skills (LieFlows)."""
