"""A bad ``lieskill.yaml`` is one line and a config exit code (2), never exit 70 (issue 11, items 8–10)."""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_helpers import run_cli


def _workspace(tmp_path: Path, config: bytes) -> Path:
    ws = tmp_path / "ws"
    (ws / "sources").mkdir(parents=True)
    (ws / "lieskill.yaml").write_bytes(config)
    return ws


BILLION_LAUGHS = b"skills: [{name: a}]\na0: &a0 lol\n" + b"".join(
    f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]\n".encode() for k in range(1, 10)
)


@pytest.mark.parametrize(
    ("config", "message"),
    [
        (b"\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01\x00", "is not UTF-8 text"),
        (BILLION_LAUGHS, "YAML aliases expand the document"),
        (b"skills:\n  - name: a\n    train: {epochs: true}\n", "train.epochs: a boolean is not"),
        (b"skills:\n  - name: a\n    train: {lr: .inf}\n", "train.lr: Input should be a finite"),
        (b"skills:\n  - name: a\n    train: {threads: 100000}\n", "allowed: >= 1 and <= 256"),
        (b"sources: {ingest: {fps: 100000000}}\nskills: [{name: a}]\n", "sources.ingest.fps"),
    ],
    ids=["binary", "billion-laughs", "epochs-true", "lr-inf", "threads", "fps"],
)
def test_bad_config_is_one_line_and_exit_2(tmp_path, capsys, config, message):
    ws = _workspace(tmp_path, config)
    code, _, err = run_cli(["run", ws], capsys)
    assert code == 2, err
    assert message in err and "lieskill.yaml" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
