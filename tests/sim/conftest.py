"""Fixtures of the simulator tests: PyBullet (skip without it) and short-trained example artifacts."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

pybullet = pytest.importorskip("pybullet", reason="the simulator tests need lieskill[sim] (pybullet)")

from lieskill.cli import main  # noqa: E402
from lieskill.pipeline.examples import example_config, init_workspace  # noqa: E402

#: (demos, epochs) of the short-trained embedded examples
SWIPE = (6, 150)
DOOR = (6, 80)


def _packaged(root: Path, example: str, n_demos: int, epochs: int) -> Path:
    """Init the example, train it briefly (no report), package it; the workspace's artifacts folder."""
    # an epoch count, never the examples' time budget: on a loaded machine it stopped the door's
    # training early and the under-trained grasp missed the lever (the full suite's failure)
    cfg = example_config(example, budget_s=100_000.0, epochs=epochs, random_starts=5)
    init_workspace(root, example, n_demos=n_demos, config=cfg)
    path = root / "lieskill.yaml"
    data = yaml.safe_load(path.read_text())
    data["report"]["enabled"] = False
    for skill in data["skills"]:  # one model per skill, one pass over the demos per epoch
        skill["train"].update(candidates=[], epoch_samples=None)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    try:
        main(["run", str(root)])
    except SystemExit as exc:
        assert exc.code in (0, None), f"lieskill run {root}: exit {exc.code}"
    return root / "artifacts"


@pytest.fixture(scope="session")
def swipe_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The swipe example's skill, short-trained and packaged (``swipe.lieskill``)."""
    return _packaged(tmp_path_factory.mktemp("sim_swipe"), "swipe", *SWIPE) / "swipe.lieskill"


@pytest.fixture(scope="session")
def door_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The door example's task (approach, grasp-twist-pull), short-trained and packaged."""
    return _packaged(tmp_path_factory.mktemp("sim_door"), "door", *DOOR) / "open_door.lieskill"
