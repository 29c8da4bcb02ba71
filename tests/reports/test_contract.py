"""Contract: a report (figures, HTML, metrics, rerun recording) for every group × primitive (issue 12)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from report_data import group_skill, train_group

from lieskill.reports.evaluate import EvalSettings
from lieskill.reports.report import report_skill
from lieskill.stages.reported import SkillReportDir

CASES = [
    ("se3", "linear"),
    ("se3", "tanh"),
    ("se3", "limit_cycle"),
    ("se3xr1", "linear"),
    ("se3xr1", "tanh"),
    ("se3xr1", "limit_cycle"),
    ("so3", "linear"),
    ("so3", "tanh"),
    ("r2", "linear"),
    ("r2", "tanh"),
    ("r2", "limit_cycle"),
    ("r3", "tanh"),
    ("r3", "limit_cycle"),
]
POINT = ["dtw", "dtw_worst", "frechet", "end", "duration"]
PNGS = [
    "fidelity.png",
    "detj_slices.png",
    "loss.png",
    "rollouts_3d.png",
    "rollouts_time.png",
    "perturbed_push.png",
    "streamplot.png",
    "convergence.png",
]


@pytest.mark.parametrize(("group", "kind"), CASES, ids=[f"{g}-{k}" for g, k in CASES])
def test_every_group_and_primitive_gets_a_whole_report(tmp_path: Path, group: str, kind: str) -> None:
    cycle = kind == "limit_cycle"
    data = group_skill(group, cycle)
    train_dir = train_group(data, kind, tmp_path / "train")
    s = EvalSettings(
        n_random=16, grid_points=300, slice_res=9, n_perturbed=1, n_demos_perturbed=2, cycle_periods=5.0
    )
    rep = report_skill(train_dir, data, tmp_path / "rep", settings=s)
    out = tmp_path / "rep"
    for name in ["index.html", "metrics.json", "rollouts.rrd", *PNGS]:
        assert (out / name).stat().st_size > 0, name
    doc = json.loads((out / "metrics.json").read_text())
    assert doc == rep.document and doc["primitive"] == kind and doc["group"] == group
    assert (rep.primitive, rep.group, rep.skill) == (kind, group, data.name)
    assert SkillReportDir(out).read().document == doc
    v = doc["verdict"]
    assert {"ok", "status", "stable", "faithful", "text", "failures", "warnings"} <= set(v)
    assert not any("internal error" in f for f in v["failures"])
    names = [f["name"] for f in doc["fidelity"]["figures"]]
    if cycle:
        assert names[:4] == ["dtw", "dtw_worst", "frechet", "period"] and names[-1] == "centre"
        assert ("tilt" in names) == (group != "r2")
    else:
        assert names[:5] == POINT
        assert ("end_rot" in names) == group.startswith("se3")
    assert doc["fidelity"]["feature"].startswith("rotation" if group == "so3" else "positions")
    html = (out / "index.html").read_text()
    assert "id='faithful'" in html and "id='stable'" in html and f"Verdict: {v['status']}" in html
    assert len(re.findall(r"<img src='data:image/png;base64,", html)) == len(PNGS)
    cli = Path(sys.executable).parent / "rerun"
    if cli.exists():
        res = subprocess.run(
            [str(cli), "rrd", "verify", str(out / "rollouts.rrd")], capture_output=True, text=True, timeout=60
        )
        assert res.returncode == 0, res.stderr
