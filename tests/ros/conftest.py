"""Session fixtures: the tests' small trained artifacts (a point skill, a limit cycle, a task)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import ros_skills


@pytest.fixture(scope="session")
def point_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return ros_skills.point_skill(tmp_path_factory.mktemp("ros_point"))


@pytest.fixture(scope="session")
def cycle_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return ros_skills.cycle_skill(tmp_path_factory.mktemp("ros_cycle"))


@pytest.fixture(scope="session")
def task_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return ros_skills.door_task(tmp_path_factory.mktemp("ros_task"))
