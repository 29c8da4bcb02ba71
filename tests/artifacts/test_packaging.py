"""lieskill.artifacts.packaging: what packaging a train folder resolves from its workspace."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from lieskill.artifacts.packaging import plan_package, workspace_of
from lieskill.errors import InputError

sys.path.insert(0, str(Path(__file__).parents[1] / "runtime"))
from artifact_factory import se3_skill_data, trained


@pytest.fixture(scope="module")
def train_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained skill in ``skills/reach/`` of a folder that is no workspace."""
    return trained(tmp_path_factory.mktemp("pkg"), se3_skill_data("reach"))


def test_outside_a_workspace_every_default_must_be_given(train_dir: Path, tmp_path: Path) -> None:
    assert workspace_of(train_dir) is None
    with pytest.raises(InputError, match="not inside a workspace; pass --data SKILLDATA_DIR"):
        plan_package(train_dir)
    with pytest.raises(InputError, match="not inside a workspace; pass --out DIR"):
        plan_package(train_dir, data=tmp_path / "data")
    job = plan_package(train_dir, data=tmp_path / "data", out=tmp_path / "arts")
    assert job.workspace is None and job.report is None and job.options == {"sign_key": None}
    assert not (tmp_path / "arts").exists()  # planning writes nothing


def test_a_folder_without_field_spec_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"neither a workspace .* nor a train output folder"):
        plan_package(tmp_path)


def test_a_skills_folder_in_a_workspace_is_found(tmp_path: Path) -> None:
    (tmp_path / "skills" / "reach").mkdir(parents=True)
    (tmp_path / "other" / "reach").mkdir(parents=True)
    assert workspace_of(tmp_path / "skills" / "reach") is None
    (tmp_path / "lieskill.yaml").write_text("{}\n")
    assert workspace_of(tmp_path / "skills" / "reach") == tmp_path.resolve()
    assert workspace_of(tmp_path / "other" / "reach") is None
