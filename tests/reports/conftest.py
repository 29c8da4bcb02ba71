"""Fixtures of the report tests: one tiny trained SE3 skill shared by the module's tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from report_data import se3_skill, train_tiny

from lieskill.reports.evaluate import EvalSettings
from lieskill.stages.skilldata import SkillData


@pytest.fixture(scope="session")
def skill_data() -> SkillData:
    return se3_skill()


@pytest.fixture(scope="session")
def train_dir(tmp_path_factory: pytest.TempPathFactory, skill_data: SkillData) -> Path:
    return train_tiny(skill_data, tmp_path_factory.mktemp("train") / "reach")


@pytest.fixture
def small() -> EvalSettings:
    """Few random starts, a coarse grid and small slices: keeps each report at a few seconds."""
    return EvalSettings(n_random=48, grid_points=800, slice_res=17, n_perturbed=2, n_demos_perturbed=2)
