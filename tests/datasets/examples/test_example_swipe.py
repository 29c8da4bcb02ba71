"""The swipe example: read the written rosbag2 (mcap) bags back and check the motion."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from lieskill.datasets.examples import (
    EXAMPLES,
    GROUND_TRUTH_FILE,
    ExampleSet,
    SwipeParams,
    generate_swipe,
    swipe_trajectories,
)

SEED = 7
N_DEMOS = 3
LAPS = 2.5


@pytest.fixture(scope="module")
def swipe(tmp_path_factory: pytest.TempPathFactory) -> ExampleSet:
    return generate_swipe(tmp_path_factory.mktemp("swipe"), n_demos=N_DEMOS, seed=SEED, laps=LAPS)


def read_poses(bag: Path) -> dict[str, np.ndarray | list[str]]:
    stamps, logs, pos, quat, frames = [], [], [], [], []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == "/ee_pose"]
        assert [c.msgtype for c in conns] == ["geometry_msgs/msg/PoseStamped"]
        assert {c.topic for c in reader.connections} == {"/ee_pose"}
        for conn, log, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            logs.append(log)
            frames.append(msg.header.frame_id)
            p, q = msg.pose.position, msg.pose.orientation
            pos.append([p.x, p.y, p.z])
            quat.append([q.x, q.y, q.z, q.w])
    return {
        "stamps": np.array(stamps, dtype=np.int64),
        "log": np.array(logs, dtype=np.int64),
        "position": np.array(pos),
        "quat": np.array(quat),
        "frames": frames,
    }


def oval_coords(p: np.ndarray, swipe: ExampleSet) -> tuple[np.ndarray, np.ndarray]:
    """(in-plane distance to the oval, oval angle) of points p."""
    gt = swipe.ground_truth
    a, b = gt.semi_axes
    d = p - np.asarray(gt.center)
    u, v = d @ np.asarray(gt.major_axis), d @ np.asarray(gt.minor_axis)
    theta = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    dense = np.stack([a * np.cos(theta), b * np.sin(theta)], axis=1)
    dist = np.min(np.hypot(u[:, None] - dense[None, :, 0], v[:, None] - dense[None, :, 1]), axis=1)
    return dist, np.arctan2(v / b, u / a)


def test_files_and_ground_truth(swipe: ExampleSet) -> None:
    assert [f.name for f in swipe.files] == [f"swipe_{i:03d}" for i in range(N_DEMOS)]
    for f in swipe.files:
        assert (f / "metadata.yaml").is_file()
        assert (f / f"{f.name}.mcap").is_file()
    assert swipe.ground_truth_path == swipe.files[0].parent / GROUND_TRUTH_FILE
    gt = json.loads(swipe.ground_truth_path.read_text())
    assert gt["example"] == "swipe"
    assert gt["center"] == [0.6, 0.0, 0.75]
    assert gt["semi_axes"] == [0.12, 0.06]
    assert gt["plane_height_m"] == 0.75
    assert gt["direction"] == "ccw"
    assert gt["direction_sign"] == 1
    assert len(gt["demos"]) == N_DEMOS
    assert [d["file"] for d in gt["demos"]] == [f.name for f in swipe.files]
    assert gt["demos"][1]["t_converged_s"] == pytest.approx(
        swipe.ground_truth.demos[1].t_converged_s
    )
    assert "swipe" in EXAMPLES and "door" in EXAMPLES


def test_messages_round_trip(swipe: ExampleSet) -> None:
    for bag, traj, demo in zip(
        swipe.files, swipe.trajectories, swipe.ground_truth.demos, strict=True
    ):
        got = read_poses(bag)
        assert len(got["stamps"]) == demo.n_samples == len(traj.stamps_ns)
        assert set(got["frames"]) == {"base_link"}
        np.testing.assert_array_equal(got["stamps"], traj.stamps_ns)
        assert got["stamps"][0] == demo.start_stamp_ns
        np.testing.assert_array_equal(got["position"], traj.position)
        np.testing.assert_array_equal(got["quat"], traj.quat)
        dt = np.diff(got["stamps"]) * 1e-9
        assert dt.min() > 0.0
        assert np.median(dt) == pytest.approx(0.01, rel=0.02)
        assert np.all(np.diff(got["log"]) >= 0)
        assert np.all(got["log"] > got["stamps"])  # received after being stamped
        norms = np.linalg.norm(got["quat"], axis=1)
        np.testing.assert_allclose(norms, 1.0, atol=1e-12)
        assert np.all(np.einsum("ij,ij->i", got["quat"][1:], got["quat"][:-1]) > 0.9)


def test_steady_state_on_the_oval(swipe: ExampleSet) -> None:
    gt = swipe.ground_truth
    for traj, demo in zip(swipe.trajectories, gt.demos, strict=True):
        on = traj.t > demo.t_converged_s
        assert on.sum() > 150
        dist_clean, _ = oval_coords(traj.true_position[on], swipe)
        assert dist_clean.max() <= gt.shape_bound_m + 1e-4
        np.testing.assert_allclose(
            traj.true_position[on, 2], gt.plane_height_m, atol=gt.height_bound_m + 1e-9
        )
        dist, _ = oval_coords(traj.position[on], swipe)
        assert dist.max() < gt.shape_bound_m + 5 * gt.sigma_pos_m
        assert np.abs(traj.position[on, 2] - gt.plane_height_m).max() < (
            gt.height_bound_m + 5 * gt.sigma_pos_m
        )
        # noise is there and about the advertised size
        resid = traj.position - traj.true_position
        assert np.std(resid) == pytest.approx(gt.sigma_pos_m, rel=0.2)


def test_laps_direction_and_period(swipe: ExampleSet) -> None:
    gt = swipe.ground_truth
    for traj, demo in zip(swipe.trajectories, gt.demos, strict=True):
        on = traj.t > demo.t_converged_s
        _, theta = oval_coords(traj.true_position[on], swipe)
        unwrapped = np.unwrap(theta)
        assert np.all(np.diff(unwrapped) > 0)  # counter-clockwise, never backwards
        laps = (unwrapped[-1] - unwrapped[0]) / (2 * np.pi)
        assert laps == pytest.approx(demo.laps_on_cycle, abs=0.06)  # angle is not arc length
        path = np.linalg.norm(np.diff(traj.true_position[on], axis=0), axis=1).sum()
        assert path / gt.perimeter_m == pytest.approx(demo.laps_on_cycle, abs=0.01)
        assert 2.0 <= demo.period_s <= 3.0
        duration = traj.t[on][-1] - traj.t[on][0]
        assert duration / laps == pytest.approx(demo.period_s, rel=0.06)
        # roughly constant tangential speed on the cycle
        speed = np.linalg.norm(np.gradient(traj.true_position[on], traj.t[on], axis=0), axis=1)
        assert speed.std() / speed.mean() < 0.06


def test_approach_is_smooth_and_plausible(swipe: ExampleSet) -> None:
    gt = swipe.ground_truth
    nominal = Rotation.from_quat(gt.tool_quat_xyzw)
    for traj, demo in zip(swipe.trajectories, gt.demos, strict=True):
        assert 0.10 - 1e-9 <= demo.start_distance_to_cycle_m <= 0.30 + 1e-9
        assert traj.true_position[0, 2] > gt.plane_height_m + 0.02  # above the table
        assert demo.start_angle_deg <= 40.0
        assert np.all(traj.true_position[:, 2] > gt.plane_height_m - gt.height_bound_m - 1e-9)
        t, p = traj.t, traj.true_position
        v = np.gradient(p, t, axis=0)
        a = np.gradient(v, t, axis=0)
        assert np.linalg.norm(v[0]) < 1e-3  # starts at rest
        assert np.linalg.norm(v, axis=1).max() < 1.0
        assert np.linalg.norm(a, axis=1).max() < 6.0
        assert np.linalg.norm(np.diff(traj.position, axis=0), axis=1).max() < 0.015
        # orientation: tool down within the wobble after convergence
        on = t > demo.t_converged_s
        err = (nominal.inv() * Rotation.from_quat(traj.true_quat[on])).magnitude()
        assert np.rad2deg(err.max()) <= gt.wobble_bound_deg + 1e-6
        start = (nominal.inv() * Rotation.from_quat(traj.true_quat[0])).magnitude()
        assert np.rad2deg(start) == pytest.approx(demo.start_angle_deg)
        step = (
            Rotation.from_quat(traj.true_quat[1:]).inv() * Rotation.from_quat(traj.true_quat[:-1])
        ).magnitude()
        assert np.rad2deg(step.max()) < 2.0  # < 200 °/s at 100 Hz


def _hashes(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_deterministic(swipe: ExampleSet, tmp_path: Path) -> None:
    again = generate_swipe(tmp_path / "a", n_demos=N_DEMOS, seed=SEED, laps=LAPS)
    assert _hashes(again.files[0].parent) == _hashes(swipe.files[0].parent)
    other = generate_swipe(tmp_path / "b", n_demos=1, seed=SEED + 1, laps=LAPS)
    assert (
        _hashes(other.files[0].parent)["swipe_000/swipe_000.mcap"]
        != _hashes(swipe.files[0].parent)["swipe_000/swipe_000.mcap"]
    )
    # demo i depends on (seed, i) only
    first, _ = swipe_trajectories(n_demos=1, seed=SEED, laps=LAPS)
    np.testing.assert_array_equal(first[0].position, swipe.trajectories[0].position)


def test_overwrite_guard(swipe: ExampleSet) -> None:
    out = swipe.files[0].parent
    with pytest.raises(FileExistsError, match="overwrite=True"):
        generate_swipe(out, n_demos=1, seed=SEED, laps=LAPS)


def test_clockwise_and_noise_free(tmp_path: Path) -> None:
    params = SwipeParams(direction="cw", yaw_rad=0.4)
    res = generate_swipe(tmp_path, n_demos=1, seed=1, laps=1.5, noise=False, params=params)
    traj, demo = res.trajectories[0], res.ground_truth.demos[0]
    np.testing.assert_array_equal(traj.position, traj.true_position)
    dt = np.diff(traj.stamps_ns)
    assert set(dt.tolist()) == {10_000_000}
    assert res.ground_truth.direction_sign == -1
    on = traj.t > demo.t_converged_s
    _, theta = oval_coords(traj.position[on], res)
    assert np.all(np.diff(np.unwrap(theta)) < 0)
