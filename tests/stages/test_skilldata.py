"""SkillData: building from per-demo arrays and the safetensors + JSON round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lieskill.stages.skilldata import SkillData


def test_from_demos_indexes_and_round_trips(tmp_path: Path) -> None:
    a, b = np.random.default_rng(0).normal(size=(4, 2)), np.random.default_rng(1).normal(size=(3, 2))
    data = SkillData.from_demos("s", "r2", np.zeros(2), [a, b], [-a, -b], 0.1)
    assert data.demo_index.tolist() == [0, 0, 0, 0, 1, 1, 1]
    assert data.frame_index.tolist() == [0, 1, 2, 3, 0, 1, 2]
    assert data.poses.shape == (7, 7) and data.gripper.shape == (7, 0)
    assert [s.tolist() for s in data.demo_slices()] == [[0, 1, 2, 3], [4, 5, 6]]
    data.save(tmp_path / "s")
    back = SkillData.load(tmp_path / "s")
    assert np.array_equal(back.states, data.states) and back.demo_names == ["demo_0", "demo_1"]
