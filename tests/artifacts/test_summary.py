"""lieskill.artifacts.summary: the rows ``lieskill info`` prints."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from lieskill.artifacts.summary import evaluator, fmt, summarize
from lieskill.runtime import read_artifact
from lieskill.stages.package import package_task

sys.path.insert(0, str(Path(__file__).parents[1] / "runtime"))
from artifact_factory import packaged, se3_skill_data


@pytest.fixture(scope="module")
def artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny packaged SE(3)×R skill."""
    return packaged(tmp_path_factory.mktemp("sum"), se3_skill_data("reach", gripper=0.04))


def test_fmt_rounds_floats_and_lists() -> None:
    assert (
        fmt(0.123456) == "0.1235" and fmt([1.0, 2.5e-7, "a"], 3) == "[1, 2.5e-07, a]" and fmt(None) == "None"
    )


def test_a_skill_summary_lists_the_manifest_in_order(artifact: Path) -> None:
    s = summarize(read_artifact(artifact), artifact, trusted=False)
    assert s.title == "lieskill skill 'reach'"
    labels = [label for label, _ in s.rows]
    head = ["artifact", "integrity", "signature", "group / chart", "primitive", "constraint", "network"]
    assert labels[:7] == head
    assert labels[7:14] == [
        "start ramp", "target x_H", "target gripper", "normalisation", "velocity limits", "evaluator here",
        "training",
    ]  # fmt: skip
    assert labels[14] == "dataset" and labels[-1] == "files"
    assert labels[15:-1] and all(k.startswith("metric ") for k in labels[15:-1])
    rows = dict(s.rows)
    assert rows["artifact"].startswith(f"{artifact}  (schema v1, lieskill ")
    assert rows["signature"].startswith("unsigned") and rows["group / chart"] == "se3xr1 / decoupled"
    assert rows["evaluator here"] == evaluator()
    tau = read_artifact(artifact).manifest["network"]["field_spec"].get("start_ramp", 0.0)
    assert rows["start ramp"].startswith(f"τ = {tau:.3g} s" if tau > 0 else "none")
    assert rows["files"].endswith(" bytes") and "model.safetensors" in rows["files"]


def test_a_task_summary_lists_its_skills(artifact: Path, tmp_path: Path) -> None:
    task = package_task("pair", [artifact], tmp_path, tolerances=0.03)
    s = summarize(read_artifact(task), task, trusted=False)
    assert s.title == "lieskill task 'pair'"
    assert ("skill 1", "reach  (switch at ‖Log‖ ≤ 0.03)") in s.rows
    assert "primitive" not in dict(s.rows)
