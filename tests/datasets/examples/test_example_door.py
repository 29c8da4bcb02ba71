"""The door example as ROS1 bags: resolve the TF tree, read the gripper, check the phases."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation

from lieskill.datasets.examples import ExampleSet, door_trajectories, generate_door

SEED = 3
N_DEMOS = 3


@pytest.fixture(scope="module")
def door(tmp_path_factory: pytest.TempPathFactory) -> ExampleSet:
    return generate_door(tmp_path_factory.mktemp("door"), n_demos=N_DEMOS, seed=SEED)


def read_bag(bag: Path) -> dict[str, Any]:
    """Static transforms, dynamic transforms per stamp, joint states."""
    static: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
    dynamic: dict[tuple[str, str], list[tuple[int, np.ndarray, np.ndarray]]] = {}
    joints: list[tuple[int, list[str], np.ndarray]] = []
    counts: dict[str, int] = {}
    with AnyReader([bag]) as reader:  # ROS1 bags carry their message definitions
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {
            "/tf": "tf2_msgs/msg/TFMessage",
            "/tf_static": "tf2_msgs/msg/TFMessage",
            "/joint_states": "sensor_msgs/msg/JointState",
        }
        last_log = -1
        for conn, log, raw in reader.messages():
            assert log >= last_log
            last_log = log
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/joint_states":
                ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                joints.append((ns, list(msg.name), np.array(msg.position)))
                continue
            for tf in msg.transforms:
                ns = tf.header.stamp.sec * 1_000_000_000 + tf.header.stamp.nanosec
                tr, ro = tf.transform.translation, tf.transform.rotation
                t = np.array([tr.x, tr.y, tr.z])
                q = np.array([ro.x, ro.y, ro.z, ro.w])
                key = (tf.header.frame_id, tf.child_frame_id)
                if conn.topic == "/tf_static":
                    static[key] = (t, q)
                else:
                    dynamic.setdefault(key, []).append((ns, t, q))
    return {"static": static, "dynamic": dynamic, "joints": joints, "counts": counts}


def compose(ta: np.ndarray, qa: np.ndarray, tb: np.ndarray, qb: np.ndarray) -> tuple[Any, Any]:
    ra = Rotation.from_quat(qa)
    return ta + ra.apply(tb), (ra * Rotation.from_quat(qb)).as_quat()


@pytest.fixture(scope="module")
def bags(door: ExampleSet) -> list[dict[str, Any]]:
    return [read_bag(f) for f in door.files]


def test_files_and_ground_truth(door: ExampleSet) -> None:
    assert [f.name for f in door.files] == [f"door_{i:03d}.bag" for i in range(N_DEMOS)]
    gt = json.loads(door.ground_truth_path.read_text())
    assert gt["example"] == "door" and gt["fmt"] == "bag"
    assert gt["door_radius_m"] == pytest.approx(0.75)
    assert gt["grasp_position"] == [0.9, -0.14, 1.0]
    assert 30.0 <= gt["twist_deg"] <= 45.0 and 30.0 <= gt["door_angle_deg"] <= 45.0
    for d in gt["demos"]:
        order = [
            "t_motion_start_s", "t_open_start_s", "t_open_end_s", "t_reach_s",
            "t_close_start_s", "t_close_end_s", "t_twist_start_s", "t_pull_start_s",
            "t_twist_end_s", "t_pull_end_s", "duration_s",
        ]  # fmt: skip
        values = [d[k] for k in order]
        assert values == sorted(values)
        assert d["t_segment_s"] == d["t_reach_s"]


def test_counts_rates_and_static_frames(door: ExampleSet, bags: list[dict[str, Any]]) -> None:
    gt = door.ground_truth
    for bag, traj in zip(bags, door.trajectories, strict=True):
        n = len(traj.stamps_ns)
        assert bag["counts"] == {"/tf_static": 1, "/tf": n, "/joint_states": n}
        assert set(bag["static"]) == {("world", "base_link"), ("base_link", "camera_link")}
        t, q = bag["static"][("world", "base_link")]
        np.testing.assert_allclose(t, gt.world_from_base["translation"])
        np.testing.assert_allclose(q, gt.world_from_base["quat_xyzw"])
        assert set(bag["dynamic"]) == {("base_link", "arm_link"), ("arm_link", "gripper_link")}
        stamps = np.array([s for s, _, _ in bag["dynamic"][("arm_link", "gripper_link")]])
        np.testing.assert_array_equal(stamps, traj.stamps_ns)
        assert stamps[0] == gt.demos[door.trajectories.index(traj)].start_stamp_ns
        dt = np.diff(stamps) * 1e-9
        assert dt.min() > 0 and np.median(dt) == pytest.approx(0.01, rel=0.02)
        for _, _, q in bag["dynamic"][("arm_link", "gripper_link")]:
            assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)


def test_tf_chain_composes_to_the_gripper_pose(
    door: ExampleSet, bags: list[dict[str, Any]]
) -> None:
    gt = door.ground_truth
    for bag, traj in zip(bags, door.trajectories, strict=True):
        arm = bag["dynamic"][("base_link", "arm_link")]
        grip = bag["dynamic"][("arm_link", "gripper_link")]
        p = np.array([compose(a[1], a[2], g[1], g[2])[0] for a, g in zip(arm, grip, strict=True)])
        q = np.array([compose(a[1], a[2], g[1], g[2])[1] for a, g in zip(arm, grip, strict=True)])
        np.testing.assert_allclose(p, traj.position, atol=1e-12)
        dots = np.abs(np.einsum("ij,ij->i", q, traj.quat))
        np.testing.assert_allclose(dots, 1.0, atol=1e-12)
        # the chain matters: the last hop alone is not the pose in base_link
        last = np.array([g[1] for g in grip])
        assert np.linalg.norm(last - traj.position, axis=1).min() > 0.3
        # and within sensor noise of the clean motion
        err = np.linalg.norm(p - traj.true_position, axis=1)
        assert err.max() < 6 * gt.sigma_pos_m
        # in world: through the static hop
        wt, wq = gt.world_from_base["translation"], gt.world_from_base["quat_xyzw"]
        pw, _ = compose(np.asarray(wt), np.asarray(wq), p[0], q[0])
        assert np.linalg.norm(pw - p[0]) > 0.5


def test_joint_states_and_gripper_profile(door: ExampleSet, bags: list[dict[str, Any]]) -> None:
    gt = door.ground_truth
    for bag, traj, demo in zip(bags, door.trajectories, gt.demos, strict=True):
        names = bag["joints"][0][1]
        assert gt.gripper_joint in names and len(names) >= 7
        assert "torso_joint" in names
        k = names.index(gt.gripper_joint)
        width = np.array([pos[k] for _, _, pos in bag["joints"]])
        np.testing.assert_array_equal(width, traj.gripper)
        t = traj.t
        assert width[t < demo.t_open_start_s].max() < 0.015  # closed at the start
        hover = (t > demo.t_open_end_s + 0.05) & (t < demo.t_close_start_s)
        assert width[hover].min() > gt.gripper_open_m - 0.002  # open while approaching
        assert width.max() < gt.gripper_open_m + 0.002
        held = t > demo.t_close_end_s
        np.testing.assert_allclose(width[held], gt.gripper_grasp_m, atol=0.001)  # on the lever
        # torso joint = yaw of base_link -> arm_link
        torso = np.array([pos[names.index("torso_joint")] for _, _, pos in bag["joints"]])
        yaw = np.array(
            [
                Rotation.from_quat(q).as_rotvec()[2]
                for _, _, q in bag["dynamic"][("base_link", "arm_link")]
            ]
        )
        np.testing.assert_allclose(torso, yaw, atol=1e-9)
        assert np.ptp(torso) > 1e-3


def test_phases_match_the_door_geometry(door: ExampleSet) -> None:
    gt = door.ground_truth
    hinge, axis = np.asarray(gt.hinge_point), np.asarray(gt.hinge_axis)
    for traj, demo in zip(door.trajectories, gt.demos, strict=True):
        t, p, q = traj.t, traj.true_position, traj.true_quat
        reach = np.searchsorted(t, demo.t_reach_s)
        np.testing.assert_allclose(p[reach], gt.grasp_position, atol=1e-3)
        rot_err = Rotation.from_quat(gt.grasp_quat_xyzw).inv() * Rotation.from_quat(q[reach])
        assert np.rad2deg(rot_err.magnitude()) < 0.5
        # closing: position nearly still
        closing = (t >= demo.t_reach_s) & (t <= demo.t_close_end_s)
        assert np.ptp(p[closing], axis=0).max() < 0.002
        # end: the second skill's target
        np.testing.assert_allclose(p[-1], gt.final_position, atol=0.002)
        # pull: the gripper rides the arc around the hinge
        pull = t > demo.t_twist_end_s
        rel = p[pull] - hinge
        radial = rel - np.outer(rel @ axis, axis)
        np.testing.assert_allclose(np.linalg.norm(radial, axis=1), gt.grasp_radius_m, atol=0.002)
        start = p[np.searchsorted(t, demo.t_pull_start_s)] - hinge
        end = p[-1] - hinge
        swept = np.arctan2(np.cross(start, end) @ axis, start @ end - (start @ axis) * (end @ axis))
        assert np.rad2deg(swept) == pytest.approx(gt.door_angle_deg, abs=2.0)
        # twist: rotation about the handle axis
        r0 = Rotation.from_quat(q[np.searchsorted(t, demo.t_twist_start_s)])
        r1 = Rotation.from_quat(q[np.searchsorted(t, demo.t_pull_start_s)])
        tw = (r1 * r0.inv()).as_rotvec()
        assert np.dot(tw, gt.handle_axis) / np.linalg.norm(tw) > 0.999
        assert 10.0 < np.rad2deg(np.linalg.norm(tw)) <= gt.twist_deg
        final = Rotation.from_quat(gt.final_quat_xyzw).inv() * Rotation.from_quat(q[-1])
        assert np.rad2deg(final.magnitude()) < 0.5
        # no teleports, starts at rest
        v = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
        assert v[0] < 1e-3 and v.max() < 1.0
        assert np.linalg.norm(np.diff(traj.position, axis=0), axis=1).max() < 0.012


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_deterministic(door: ExampleSet, tmp_path: Path) -> None:
    again = generate_door(tmp_path, n_demos=N_DEMOS, seed=SEED)
    assert [_sha(f) for f in again.files] == [_sha(f) for f in door.files]
    assert _sha(again.ground_truth_path) == _sha(door.ground_truth_path)
    clean, truth = door_trajectories(n_demos=1, seed=SEED + 1, noise=False)
    np.testing.assert_array_equal(clean[0].position, clean[0].true_position)
    assert truth.sigma_pos_m == 0.0


def test_bad_format(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="'bag' or 'motive'"):
        generate_door(tmp_path, n_demos=1, fmt="csv")  # type: ignore[arg-type]
