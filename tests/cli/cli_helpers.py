"""Running the ``lieskill`` CLI in-process for the CLI tests."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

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


def small_examples(monkeypatch: pytest.MonkeyPatch, **train: Any) -> None:
    """Make ``lieskill demo`` / ``init --example`` train with these ``train`` keys overridden.

    The examples train with the product's defaults (an epoch is 16384 field evaluations,
    two models per skill); CLI tests that check the plumbing, not the fit, shrink that.
    """
    from lieskill.pipeline import examples
    from lieskill.schemas.config import parse_config

    real = examples.example_config

    def small(*a: Any, **kw: Any) -> Any:
        cfg = real(*a, **kw).model_dump(mode="json")
        for skill in cfg["skills"]:
            skill["train"].update(train)
        return parse_config(cfg, "small example")

    monkeypatch.setattr(examples, "example_config", small)
