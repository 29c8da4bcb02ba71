"""lieskill.artifacts.export: rollouts of loaded skills and tasks as CSV and MCAP."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

from lieskill.artifacts.export import roll_out, write_trajectory
from lieskill.errors import ConfigError
from lieskill.runtime import Skill, load_skill, load_task
from lieskill.stages.package import package_task

sys.path.insert(0, str(Path(__file__).parents[1] / "runtime"))
from artifact_factory import packaged, r2_skill_data, se3_skill_data


@pytest.fixture(scope="module")
def grip_artifact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny trained SE(3)×R skill (one gripper value), packaged."""
    return packaged(tmp_path_factory.mktemp("grip"), se3_skill_data("grip", gripper=0.04))


@pytest.fixture(scope="module")
def grip_skill(grip_artifact: Path) -> Skill:
    """The loaded :func:`grip_artifact`."""
    return load_skill(grip_artifact)


@pytest.fixture(scope="module")
def plane_skill(tmp_path_factory: pytest.TempPathFactory) -> Skill:
    """A tiny trained R² skill."""
    return load_skill(packaged(tmp_path_factory.mktemp("plane"), r2_skill_data()))


START = [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0]


def test_roll_out_describes_the_states_it_holds(grip_skill: Skill) -> None:
    traj = roll_out(grip_skill, START, [0.01], 0.02, 10)
    assert traj.states.shape == (11, 8) and traj.finite and traj.has_poses
    assert traj.columns == ["x", "y", "z", "qx", "qy", "qz", "qw", "gripper_0"]
    np.testing.assert_allclose(traj.t, np.arange(11) * 0.02)
    np.testing.assert_allclose(traj.states[0], [*START, 0.01])
    assert (traj.n_gripper, traj.frame_id, traj.topic) == (1, "world", "/lieskill/grip/pose")
    assert traj.active is None
    assert traj.final_distance == pytest.approx(float(grip_skill.distance(traj.states[-1])))


def test_roll_out_measures_the_distance_to_the_target_it_ran_to(grip_skill: Skill) -> None:
    moved = grip_skill.retarget([0.9, -0.4, 0.6, 0.0, 0.0, 0.0, 1.0])
    traj = roll_out(moved, START, None, 0.05, 40)
    assert traj.final_distance == pytest.approx(float(moved.distance(traj.states[-1])))
    assert traj.final_distance != pytest.approx(float(grip_skill.distance(traj.states[-1])))


def test_csv_and_mcap_hold_the_same_states(grip_skill: Skill, tmp_path: Path) -> None:
    traj = roll_out(grip_skill, START, [0.02], 0.01, 5)
    write_trajectory(tmp_path / "a.csv", traj)
    rows = list(csv.DictReader((tmp_path / "a.csv").open()))
    assert len(rows) == 6 and list(rows[0]) == ["t", *traj.columns]
    np.testing.assert_allclose([[float(r[c]) for c in traj.columns] for r in rows], traj.states, rtol=1e-8)
    write_trajectory(tmp_path / "a.mcap", traj)
    ts = get_typestore(Stores.ROS2_HUMBLE)
    with (tmp_path / "a.mcap").open("rb") as fh:
        msgs = list(make_reader(fh).iter_messages())
    poses = [m for m in msgs if m[1].topic == "/lieskill/grip/pose"]
    grips = [m for m in msgs if m[1].topic == "/lieskill/grip/gripper_0"]
    assert len(poses) == len(grips) == 6
    last = ts.deserialize_cdr(poses[-1][2].data, "geometry_msgs/msg/PoseStamped")
    assert last.pose.position.x == traj.states[-1, 0] and last.pose.orientation.w == traj.states[-1, 6]
    assert ts.deserialize_cdr(grips[-1][2].data, "std_msgs/msg/Float64").data == traj.states[-1, 7]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "a.mcap"]  # no temporary left


def test_a_plane_skill_rolls_out_to_csv_only(plane_skill: Skill, tmp_path: Path) -> None:
    traj = roll_out(plane_skill, [2.3, -0.8], None, 0.05, 4)
    assert traj.columns == ["s0", "s1"] and not traj.has_poses and traj.group == "r2"
    with pytest.raises(ConfigError, match="MCAP poses need an SE\\(3\\) skill; r2 rolls out to CSV only"):
        write_trajectory(tmp_path / "p.mcap", traj)
    assert not list(tmp_path.iterdir())
    write_trajectory(tmp_path / "p.csv", traj)
    assert (tmp_path / "p.csv").read_text().splitlines()[0] == "t,s0,s1"


def test_a_task_names_the_active_skill_of_each_state(grip_artifact: Path, tmp_path: Path) -> None:
    task = load_task(package_task("hold", [grip_artifact], tmp_path, tolerances=0.05))
    traj = roll_out(task, START, [0.02], 0.05, 6)
    assert traj.active == ["grip"] * 7 and traj.final_distance is None
    write_trajectory(tmp_path / "t.csv", traj)
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0].endswith(",gripper_0,skill") and all(line.endswith(",grip") for line in lines[1:])
