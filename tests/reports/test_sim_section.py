"""``report.sim: true``: the skill's report gains an "On a simulated arm" section and ``sim/``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lieskill.reports.evaluate import EvalSettings
from lieskill.reports.report import report_skill
from lieskill.stages.skilldata import SkillData

pytest.importorskip("pybullet", reason="report.sim needs lieskill[sim] (pybullet)")

pytestmark = pytest.mark.slow


def test_the_report_runs_the_skill_on_the_simulated_arm(
    tmp_path: Path, train_dir: Path, skill_data: SkillData, small: EvalSettings
) -> None:
    out = tmp_path / "reach"
    rep = report_skill(train_dir, skill_data, out, settings=small, sim=True)
    assert rep.files.sim == "sim/sim.json" and rep.document["files"]["sim"] == "sim/sim.json"
    doc = json.loads((out / "sim" / "sim.json").read_text())
    assert set(doc) == {"pushed", "perturbed"}
    pushed, perturbed = doc["pushed"], doc["perturbed"]
    assert "timing" not in pushed  # no wall-clock figure: the report stays reproducible
    assert len(pushed["pushes"]) == 1 and not pushed["run"]["perturbed_start"]
    assert perturbed["run"]["perturbed_start"] and not perturbed["pushes"]
    # the report's push: its time and size
    push_s = rep.document["checks"]["push_step"] * skill_data.dt
    assert pushed["pushes"][0]["start_s"] == pytest.approx(push_s, abs=0.011)
    html = (out / "index.html").read_text()
    assert "On a simulated arm" in html and "pushed run" in html and "perturbed run" in html
    assert (out / "sim" / "still.png").is_file() and (out / "sim" / "animation.gif").is_file()


def test_without_report_sim_there_is_no_section(
    tmp_path: Path, train_dir: Path, skill_data: SkillData, small: EvalSettings
) -> None:
    out = tmp_path / "reach"
    rep = report_skill(train_dir, skill_data, out, settings=small)
    assert rep.files.sim is None and "sim" not in rep.document["files"] and not (out / "sim").exists()
    assert "On a simulated arm" not in (out / "index.html").read_text()
