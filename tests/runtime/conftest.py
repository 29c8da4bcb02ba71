"""Session fixtures: one packaged SE3 skill and two SE3×R skills packaged as a task."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from artifact_factory import packaged, quat_z, se3_skill_data

from lieskill.stages.package import package_task


@pytest.fixture(scope="session")
def skill_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("skill")
    return packaged(tmp, se3_skill_data())


@pytest.fixture(scope="session")
def task_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("task")
    a = se3_skill_data("approach", np.array([0.5, 0.0, 0.3, *quat_z(0.0)]), gripper=0.08, seed=1)
    b = se3_skill_data("pull", np.array([0.3, 0.2, 0.3, *quat_z(0.6)]), gripper=0.0, seed=2)
    fa = packaged(tmp, a, "linear")
    fb = packaged(tmp, b, "linear")
    return package_task("open", [fa, fb], tmp / "artifacts", tolerances=[0.02, 0.01])
