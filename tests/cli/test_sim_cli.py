"""``lieskill sim`` without PyBullet: one line saying how to install it (the rest of lieskill needs none)."""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_helpers import run_cli

import lieskill.sim.bullet as B


def test_without_pybullet_sim_says_how_to_install_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def missing() -> None:
        raise ImportError("No module named 'pybullet'")

    monkeypatch.delitem(__import__("sys").modules, "pybullet", raising=False)
    monkeypatch.setattr(B, "_import", missing)
    code, _, err = run_cli(["sim", tmp_path / "any.lieskill", "--out", tmp_path / "o"], capsys)
    assert code == 9
    assert err.strip() == f"lieskill: error: {B.INSTALL_HINT}"
    assert "pip install 'lieskill[sim]'" in err
    assert not (tmp_path / "o").exists()


def test_the_package_imports_without_pybullet() -> None:
    """Importing lieskill.sim (and its CLI) never imports PyBullet: it is imported on first use."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "sys.modules['pybullet'] = sys.modules['pybullet_data'] = None  # not installed\n"
        "import lieskill.cli, lieskill.sim, lieskill.sim.metrics, lieskill.sim.outputs\n"
        "import lieskill.reports.sim_section\n"
        "from lieskill.sim import available\n"
        "assert not available()\n"
        "print('ok')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


def test_demo_sim_without_pybullet_fails_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def missing() -> None:
        raise ImportError("No module named 'pybullet'")

    monkeypatch.setattr(B, "_import", missing)
    ws = tmp_path / "ws"
    code, _, err = run_cli(["demo", "--example", "swipe", "--sim", "--out", ws], capsys)
    assert code == 9 and err.strip() == f"lieskill: error: {B.INSTALL_HINT}"
    assert not ws.exists()
