"""Running the ``lieskill`` CLI in-process for the CLI tests."""

from __future__ import annotations

from collections.abc import Sequence

import pytest

from lieskill.cli import main


def run_cli(args: Sequence[object], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run ``lieskill ARGS``; return (exit code, stdout, stderr)."""
    code = 0
    try:
        main([str(a) for a in args])
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    out = capsys.readouterr()
    return code, out.out, out.err


def run_ok(args: Sequence[object], capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``lieskill ARGS``, assert exit 0 and return stdout."""
    code, out, err = run_cli(args, capsys)
    assert code == 0, f"exit {code}: {out}\n{err}"
    return out
