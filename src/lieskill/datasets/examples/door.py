"""The door example (thesis §5.2): open the gripper on the way, grasp, twist, pull.

A lever handle sits on a door whose vertical hinge is ``radius`` (0.75 m) from
the handle's pivot. Each demonstration starts at rest 25–45 cm in front of the
handle with the gripper closed and a tilted orientation, then

1. opens the gripper while moving (minimum-jerk) to the grasp pose on the
   lever, arriving along the tool axis (arrival = ``t_reach_s``, the cut
   between the two skills);
2. hovers briefly and closes the gripper onto the lever (the hand nudges the
   lever by at most ~1.5 mm);
3. twists the lever about the handle axis by ``twist_deg``;
4. pulls the door open by ``door_angle_deg`` about the hinge, the gripper
   following the handle's arc; then holds.

Two file formats share the same motions for a given seed:

* ``fmt="bag"``: ROS1 bags. ``/tf_static`` holds ``world → base_link`` and
  ``base_link → camera_link``; ``/tf`` holds ``base_link → arm_link`` (a torso
  yaw joint) and ``arm_link → gripper_link``, so the end-effector pose in
  ``base_link`` is ``T_base_arm · T_arm_gripper``. ``/joint_states`` holds
  ``torso_joint``, ``arm_joint_1..6`` and ``gripper_finger_joint`` (opening in
  m). The arm joint values are smooth stand-ins, not a real arm's inverse
  kinematics; the torso and gripper values match the TF and ground truth.
* ``fmt="motive"``: OptiTrack Motive 1.23 CSVs of the rigid body ``gripper``
  (pivot and axes = ``gripper_link``) in Motive's Y-up global frame, with
  short occlusions. ``ground_truth.motive_from_base`` maps ``base_link`` into
  it; the gripper opening is not in these files.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from ._motion import (
    FloatArray,
    SmoothSignal,
    add_pose_noise,
    demo_rngs,
    min_jerk,
    quat_continuous,
    stamps_ns,
)
from .base import GROUND_TRUTH_FILE, DemoTrajectory, ExampleSet, prepare_target, write_json
from .motive import MotiveTake, write_motive_csv
from .writers import JointStates, StaticTransform, TfTrack, write_tf_bag_ros1

__all__ = ["DoorDemoTruth", "DoorParams", "DoorTruth", "door_trajectories", "generate_door"]

_EPOCH_NS = 1_718_000_000 * 1_000_000_000  # 2024-06-10T06:13:20Z, first demo's start
_DEMO_SPACING_NS = 90 * 1_000_000_000
_MOTIVE_EPOCH = dt.datetime(2024, 6, 10, 10, 15, 0)
# Rigid-body marker layout on the gripper (body frame, m).
_MARKERS = np.array(
    [[0.04, 0.0, -0.06], [-0.03, 0.03, -0.08], [-0.02, -0.04, -0.07], [0.0, 0.0, -0.12]]
)
# Stand-in arm joints: a fixed smooth map of the gripper pose in arm_link (not real IK).
_ARM_MAP = np.random.default_rng(20240610).normal(0.0, 0.8, size=(6, 6))
_ARM_BIAS = np.array([0.0, -0.6, 1.2, 0.0, 0.9, 0.0])


@dataclass(frozen=True)
class DoorParams:
    """Geometry, variability and sensor model of the door demonstrations (``base_link``).

    Attributes:
        hinge_point: A point on the hinge axis (at handle height), m.
        hinge_axis: Unit axis; the door opens by a positive rotation about it.
        handle_pivot: The lever's pivot with the door closed, m.
        handle_axis: Unit axis of the lever (door normal, towards the robot);
            the twist is a positive rotation about it (the lever end goes down).
        lever_offset_m: Grasp point's distance from the pivot along +y (towards the hinge).
        twist_deg: Handle twist needed to unlatch.
        door_angle_deg: Door opening angle at the end of the pull.
        gripper_open_m: Opening reached during the approach.
        gripper_grasp_m: Opening when closed on the lever (its thickness).
        start_distance_m: Range of the start's distance from the grasp pose.
        start_angle_deg: Range of the start orientation's angle from the grasp orientation.
        sigma_pos_m: Sensor noise, position (standard deviation per axis).
        sigma_rot_deg: Sensor noise, rotation (standard deviation per axis).
        sigma_gripper_m: Gripper encoder noise (then quantised to 0.1 mm).
        stamp_jitter_s: Header stamp jitter (standard deviation).
        motive_from_base_translation: ``base_link`` origin in Motive's frame, m.
    """

    hinge_point: tuple[float, float, float] = (0.90, 0.55, 1.00)
    hinge_axis: tuple[float, float, float] = (0.0, 0.0, -1.0)
    handle_pivot: tuple[float, float, float] = (0.90, -0.20, 1.00)
    handle_axis: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    lever_offset_m: float = 0.06
    twist_deg: float = 40.0
    door_angle_deg: float = 40.0
    gripper_open_m: float = 0.08
    gripper_grasp_m: float = 0.02
    start_distance_m: tuple[float, float] = (0.25, 0.45)
    start_angle_deg: tuple[float, float] = (10.0, 40.0)
    sigma_pos_m: float = 0.0005
    sigma_rot_deg: float = 0.3
    sigma_gripper_m: float = 0.0002
    stamp_jitter_s: float = 0.0002
    motive_from_base_translation: tuple[float, float, float] = (-0.50, 0.0, 0.30)


@dataclass(frozen=True)
class DoorDemoTruth:
    """What one door demonstration did (times from its first sample, s).

    ``t_segment_s`` (= ``t_reach_s``) is where skill 1 (approach, gripper
    opening) ends and skill 2 (grasp, twist, pull) begins.
    """

    name: str
    file: str
    n_samples: int
    duration_s: float
    t_motion_start_s: float
    t_open_start_s: float
    t_open_end_s: float
    t_reach_s: float
    t_segment_s: float
    t_close_start_s: float
    t_close_end_s: float
    t_twist_start_s: float
    t_twist_end_s: float
    t_pull_start_s: float
    t_pull_end_s: float
    start_position: tuple[float, float, float]
    start_quat_xyzw: tuple[float, float, float, float]
    start_gripper_m: float
    grasp_nudge_m: tuple[float, float, float]
    occlusions: list[tuple[int, int]] = field(default_factory=list)


@dataclass(frozen=True)
class DoorTruth:
    """Ground truth of a door set (positions in ``base_link``, m; quaternions xyzw).

    ``grasp_*`` is skill 1's target (the gripper on the untwisted lever of the
    closed door); ``final_*`` skill 2's target (twisted lever, door open).
    ``door_radius_m`` is the handle pivot's distance from the hinge axis,
    ``grasp_radius_m`` the grasp point's at the end of the pull.
    """

    example: str
    seed: int
    rate_hz: int
    noise: bool
    fmt: str
    frames: dict[str, str]
    topics: dict[str, str]
    gripper_joint: str
    hinge_point: tuple[float, float, float]
    hinge_axis: tuple[float, float, float]
    handle_pivot: tuple[float, float, float]
    handle_axis: tuple[float, float, float]
    lever_offset_m: float
    door_radius_m: float
    grasp_radius_m: float
    twist_deg: float
    door_angle_deg: float
    grasp_position: tuple[float, float, float]
    grasp_quat_xyzw: tuple[float, float, float, float]
    final_position: tuple[float, float, float]
    final_quat_xyzw: tuple[float, float, float, float]
    gripper_open_m: float
    gripper_grasp_m: float
    world_from_base: dict[str, list[float]]
    motive_from_base: dict[str, list[float]]
    motive_rigid_body: str
    sigma_pos_m: float
    sigma_rot_deg: float
    demos: list[DoorDemoTruth] = field(default_factory=list)


_GRASP_R = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # cols: tool x, y, z
_WORLD_FROM_BASE = StaticTransform(
    "world",
    "base_link",
    (1.20, -0.40, 0.0),
    (0.0, 0.0, float(np.sin(np.pi / 12)), float(np.cos(np.pi / 12))),
)
_CAMERA = StaticTransform(
    "base_link",
    "camera_link",
    (0.10, 0.0, 1.25),
    (0.0, float(np.sin(0.2)), 0.0, float(np.cos(0.2))),
)
_ARM_MOUNT = np.array([0.05, 0.0, 0.45])
_MOTIVE_R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # base → Motive Y-up


class _Door:
    """Door kinematics: the grasp frame for a door angle φ and a twist β."""

    def __init__(self, p: DoorParams) -> None:
        self.hinge = np.asarray(p.hinge_point)
        self.hinge_axis = np.asarray(p.hinge_axis) / np.linalg.norm(p.hinge_axis)
        self.pivot = np.asarray(p.handle_pivot)
        self.handle_axis = np.asarray(p.handle_axis) / np.linalg.norm(p.handle_axis)
        self.grasp = self.pivot + np.array([0.0, p.lever_offset_m, 0.0])
        self.grasp_rot = Rotation.from_matrix(_GRASP_R)

    def pose(
        self, phi: FloatArray, beta: FloatArray, nudge: FloatArray
    ) -> tuple[FloatArray, object]:
        """Gripper positions and rotations for door angles, twists and grasp nudges."""
        r_twist = Rotation.from_rotvec(beta[:, None] * self.handle_axis)
        r_door = Rotation.from_rotvec(phi[:, None] * self.hinge_axis)
        grasped = self.pivot + r_twist.apply(self.grasp + nudge - self.pivot)
        p = self.hinge + r_door.apply(grasped - self.hinge)
        return np.asarray(p, dtype=np.float64), r_door * r_twist * self.grasp_rot


@dataclass(frozen=True)
class _DoorPlan:
    times: dict[str, float]
    p0: FloatArray
    omega0: FloatArray
    g0: float
    nudge: FloatArray
    wobble_p: SmoothSignal
    wobble_r: SmoothSignal
    torso: tuple[float, float]
    t_rot: float


def _plan(p: DoorParams, door: _Door, rng: np.random.Generator) -> _DoorPlan:
    d = rng.uniform(*p.start_distance_m)
    direction = np.array([-1.0, rng.uniform(-0.9, 0.9), rng.uniform(-0.7, 0.7)])
    p0 = door.grasp + d * direction / np.linalg.norm(direction)
    axis = rng.normal(size=3)
    omega0 = np.deg2rad(rng.uniform(*p.start_angle_deg)) * axis / np.linalg.norm(axis)
    t: dict[str, float] = {"motion_start": rng.uniform(0.2, 0.5)}
    t["reach"] = t["motion_start"] + 1.4 + 2.5 * d + rng.uniform(0.0, 0.4)
    t["open_start"] = t["motion_start"] + rng.uniform(0.0, 0.4)
    t["open_end"] = t["open_start"] + rng.uniform(0.5, 0.9)
    t["close_start"] = t["reach"] + rng.uniform(0.2, 0.5)
    t["close_end"] = t["close_start"] + rng.uniform(0.4, 0.7)
    t["twist_start"] = t["close_end"] + rng.uniform(0.1, 0.3)
    t["twist_end"] = t["twist_start"] + rng.uniform(0.7, 1.1)
    t["pull_start"] = t["twist_start"] + rng.uniform(0.7, 0.9) * (t["twist_end"] - t["twist_start"])
    t["pull_end"] = t["pull_start"] + rng.uniform(1.6, 2.4)
    t["end"] = t["pull_end"] + rng.uniform(0.3, 0.6)
    nudge = rng.normal(size=3)
    nudge *= rng.uniform(0.3, 1.5) * 1e-3 / np.linalg.norm(nudge)
    torso = (np.deg2rad(rng.uniform(-8.0, 8.0)), np.deg2rad(rng.uniform(-5.0, 5.0)))
    return _DoorPlan(
        times=t,
        p0=p0,
        omega0=omega0,
        g0=rng.uniform(0.0, 0.01),
        nudge=nudge,
        wobble_p=SmoothSignal(rng, 3, 0.004, 0.2, 1.0),
        wobble_r=SmoothSignal(rng, 3, np.deg2rad(2.0), 0.2, 1.0),
        torso=torso,
        t_rot=rng.uniform(0.8, 0.9),
    )


def _evaluate(
    p: DoorParams, door: _Door, plan: _DoorPlan, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Clean positions, quaternions, gripper openings and torso angles at times ``t``."""
    tm = plan.times
    t0, t1 = tm["motion_start"], tm["reach"]
    s = min_jerk(t, t0, t1)
    envelope = 4.0 * s * (1.0 - s)
    # Approach: a quadratic Bezier whose last leg runs along the tool axis into the grasp.
    ctrl = door.grasp - 0.12 * _GRASP_R[:, 2]
    bez = (
        ((1 - s) ** 2)[:, None] * plan.p0
        + (2 * (1 - s) * s)[:, None] * ctrl
        + (s**2)[:, None] * door.grasp
    )
    p_app = bez + envelope[:, None] * plan.wobble_p(t)
    s_rot = min_jerk(t, t0, t0 + plan.t_rot * (t1 - t0))
    w = (1.0 - s_rot)[:, None] * plan.omega0 + envelope[:, None] * plan.wobble_r(t)
    r_app = door.grasp_rot * Rotation.from_rotvec(w)
    # Grasp, twist, pull: the gripper rides the handle.
    beta = np.deg2rad(p.twist_deg) * min_jerk(t, tm["twist_start"], tm["twist_end"])
    phi = np.deg2rad(p.door_angle_deg) * min_jerk(t, tm["pull_start"], tm["pull_end"])
    nudge = min_jerk(t, tm["close_start"], tm["close_end"])[:, None] * plan.nudge
    p_kin, r_kin = door.pose(phi, beta, nudge)
    approach = t < t1
    pos = np.where(approach[:, None], p_app, p_kin)
    q_app = np.asarray(r_app.as_quat(), dtype=np.float64)
    q_kin = np.asarray(r_kin.as_quat(), dtype=np.float64)  # type: ignore[attr-defined]
    quat = quat_continuous(np.where(approach[:, None], q_app, q_kin))
    g = (
        plan.g0
        + (p.gripper_open_m - plan.g0) * min_jerk(t, tm["open_start"], tm["open_end"])
        + (p.gripper_grasp_m - p.gripper_open_m) * min_jerk(t, tm["close_start"], tm["close_end"])
    )
    torso = plan.torso[0] + (plan.torso[1] - plan.torso[0]) * min_jerk(t, t0, tm["pull_end"])
    return pos, quat, g, torso


def _vec(v: FloatArray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def _quat(v: FloatArray) -> tuple[float, float, float, float]:
    return float(v[0]), float(v[1]), float(v[2]), float(v[3])


def _truth(p: DoorParams, door: _Door, seed: int, rate_hz: int, noise: bool, fmt: str) -> DoorTruth:
    phi = np.array([np.deg2rad(p.door_angle_deg)])
    beta = np.array([np.deg2rad(p.twist_deg)])
    final_p, final_r = door.pose(phi, beta, np.zeros(3))
    final_q = np.asarray(final_r.as_quat(), dtype=np.float64)[0]  # type: ignore[attr-defined]
    grasp_q = np.asarray(door.grasp_rot.as_quat(), dtype=np.float64)
    if np.dot(final_q, grasp_q) < 0.0:
        final_q = -final_q
    radial = door.pivot - door.hinge
    radial -= np.dot(radial, door.hinge_axis) * door.hinge_axis
    g_rad = final_p[0] - door.hinge
    g_rad -= np.dot(g_rad, door.hinge_axis) * door.hinge_axis
    motive_q = Rotation.from_matrix(_MOTIVE_R).as_quat(canonical=True)
    return DoorTruth(
        example="door",
        seed=seed,
        rate_hz=rate_hz,
        noise=noise,
        fmt=fmt,
        frames={"world": "world", "base": "base_link", "arm": "arm_link", "ee": "gripper_link"},
        topics={"tf": "/tf", "tf_static": "/tf_static", "joint_states": "/joint_states"},
        gripper_joint="gripper_finger_joint",
        hinge_point=p.hinge_point,
        hinge_axis=_vec(door.hinge_axis),
        handle_pivot=p.handle_pivot,
        handle_axis=_vec(door.handle_axis),
        lever_offset_m=p.lever_offset_m,
        door_radius_m=float(np.linalg.norm(radial)),
        grasp_radius_m=float(np.linalg.norm(g_rad)),
        twist_deg=p.twist_deg,
        door_angle_deg=p.door_angle_deg,
        grasp_position=_vec(door.grasp),
        grasp_quat_xyzw=_quat(grasp_q),
        final_position=_vec(final_p[0]),
        final_quat_xyzw=_quat(final_q),
        gripper_open_m=p.gripper_open_m,
        gripper_grasp_m=p.gripper_grasp_m,
        world_from_base={
            "translation": list(_WORLD_FROM_BASE.translation),
            "quat_xyzw": list(_WORLD_FROM_BASE.quat),
        },
        motive_from_base={
            "translation": list(p.motive_from_base_translation),
            "quat_xyzw": [float(x) for x in motive_q],
        },
        motive_rigid_body="gripper",
        sigma_pos_m=p.sigma_pos_m if noise else 0.0,
        sigma_rot_deg=p.sigma_rot_deg if noise else 0.0,
    )


@dataclass(frozen=True, eq=False)
class _DoorDemo:
    traj: DemoTrajectory
    truth: DoorDemoTruth
    torso: FloatArray
    arm_joints: FloatArray
    arm_velocity: FloatArray
    gripper_velocity: FloatArray
    torso_velocity: FloatArray
    body_lost: np.ndarray
    marker_lost: np.ndarray


def _occlusions(
    rng: np.random.Generator, n: int
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """1–3 rigid-body losses of 3–8 frames and 1–2 single-marker dropouts of 2–10 frames."""
    body = np.zeros(n, dtype=bool)
    spans: list[tuple[int, int]] = []
    for _ in range(int(rng.integers(1, 4))):
        length = int(rng.integers(3, 9))
        first = int(rng.integers(5, n - length - 5))
        body[first : first + length] = True
        spans.append((first, first + length - 1))
    markers = np.zeros((n, _MARKERS.shape[0]), dtype=bool)
    for _ in range(int(rng.integers(1, 3))):
        length = int(rng.integers(2, 11))
        first = int(rng.integers(0, n - length))
        markers[first : first + length, int(rng.integers(0, _MARKERS.shape[0]))] = True
    merged: list[tuple[int, int]] = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], body.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        merged.append((int(a), int(b) - 1))
    return body, markers, merged


def _synthesise(
    p: DoorParams, door: _Door, seed: int, i: int, rate_hz: int, noise: bool, fmt: str
) -> _DoorDemo:
    name = f"door_{i:03d}"
    plan_rng, sensor_rng = demo_rngs(seed, i)
    plan = _plan(p, door, plan_rng)
    n = int(np.floor(plan.times["end"] * rate_hz)) + 1
    start_ns = _EPOCH_NS + i * _DEMO_SPACING_NS
    jitter = p.stamp_jitter_s if (noise and fmt == "bag") else 0.0
    stamps = stamps_ns(sensor_rng, n, rate_hz, start_ns, jitter)
    t = np.asarray((stamps - start_ns) * 1e-9, dtype=np.float64)
    pos, quat, grip, torso = _evaluate(p, door, plan, t)
    if noise:
        sigma_rot = np.deg2rad(p.sigma_rot_deg)
        pos_rec, quat_rec = add_pose_noise(sensor_rng, pos, quat, p.sigma_pos_m, sigma_rot)
        grip_rec = grip + sensor_rng.normal(0.0, p.sigma_gripper_m, size=n)
        grip_rec = np.clip(np.round(grip_rec * 1e4) / 1e4, 0.0, None)
    else:
        pos_rec, quat_rec, grip_rec = pos.copy(), quat.copy(), grip.copy()
    # Stand-in arm joints from the clean pose in arm_link (smooth, deterministic).
    r_arm = Rotation.from_rotvec(torso[:, None] * np.array([0.0, 0.0, 1.0]))
    p_arm = r_arm.inv().apply(pos - _ARM_MOUNT)
    w_arm = (r_arm.inv() * Rotation.from_quat(quat) * door.grasp_rot.inv()).as_rotvec()
    arm = np.concatenate([p_arm - door.grasp, w_arm], axis=1) @ _ARM_MAP.T + _ARM_BIAS
    if noise:
        arm = arm + sensor_rng.normal(0.0, 1e-4, size=arm.shape)
    if fmt == "motive" and n > 40:
        body_lost, marker_lost, spans = _occlusions(sensor_rng, n)
    else:
        body_lost, marker_lost, spans = np.zeros(n, bool), np.zeros((n, 4), bool), []
    tm = plan.times
    truth = DoorDemoTruth(
        name=name,
        file=f"{name}.bag" if fmt == "bag" else f"{name}.csv",
        n_samples=n,
        duration_s=float(t[-1]),
        t_motion_start_s=tm["motion_start"],
        t_open_start_s=tm["open_start"],
        t_open_end_s=tm["open_end"],
        t_reach_s=tm["reach"],
        t_segment_s=tm["reach"],
        t_close_start_s=tm["close_start"],
        t_close_end_s=tm["close_end"],
        t_twist_start_s=tm["twist_start"],
        t_twist_end_s=tm["twist_end"],
        t_pull_start_s=tm["pull_start"],
        t_pull_end_s=tm["pull_end"],
        start_position=_vec(pos[0]),
        start_quat_xyzw=_quat(quat[0]),
        start_gripper_m=float(grip[0]),
        grasp_nudge_m=_vec(plan.nudge),
        occlusions=spans,
    )
    traj = DemoTrajectory(
        name, stamps, pos_rec, quat_rec, pos, quat, gripper=grip_rec, true_gripper=grip
    )
    return _DoorDemo(
        traj,
        truth,
        torso,
        arm,
        np.gradient(arm - _ARM_BIAS, t, axis=0) if n > 1 else np.zeros_like(arm),
        np.gradient(grip, t) if n > 1 else np.zeros_like(grip),
        np.gradient(torso, t) if n > 1 else np.zeros_like(torso),
        body_lost,
        marker_lost,
    )


def door_trajectories(
    n_demos: int = 15,
    seed: int = 0,
    rate_hz: int = 100,
    noise: bool = True,
    fmt: Literal["bag", "motive"] = "bag",
    params: DoorParams | None = None,
) -> tuple[list[DemoTrajectory], DoorTruth]:
    """Synthesise door demonstrations in memory (what :func:`generate_door` writes).

    Poses are the gripper's in ``base_link`` whatever ``fmt``; ``fmt`` selects the
    sampling (jittered stamps for bags, exact frame times for Motive) and the
    occlusions (Motive only; listed per demo in the ground truth).

    Args:
        n_demos: Number of demonstrations.
        seed: Seed; demo ``i``'s motion depends only on ``(seed, i)``, whatever ``fmt``.
        rate_hz: Sample rate.
        noise: Add sensor noise and stamp jitter (the human variability stays).
        fmt: ``"bag"`` or ``"motive"``.
        params: Geometry and variability; defaults to :class:`DoorParams()`.

    Returns:
        The trajectories and the ground truth.
    """
    p = params or DoorParams()
    door = _Door(p)
    truth = _truth(p, door, seed, rate_hz, noise, fmt)
    demos = [_synthesise(p, door, seed, i, rate_hz, noise, fmt) for i in range(n_demos)]
    truth.demos.extend(d.truth for d in demos)
    return [d.traj for d in demos], truth


def _write_bag(path: Path, demo: _DoorDemo) -> None:
    traj = demo.traj
    assert traj.gripper is not None  # door demos always carry the gripper
    r_arm = Rotation.from_rotvec(demo.torso[:, None] * np.array([0.0, 0.0, 1.0]))
    arm_q = quat_continuous(np.asarray(r_arm.as_quat(), dtype=np.float64))
    arm_t = np.broadcast_to(_ARM_MOUNT, traj.position.shape)
    # gripper in arm_link: T_base_arm⁻¹ · T_base_gripper (the recorded, noisy pose)
    rel_t = r_arm.inv().apply(traj.position - _ARM_MOUNT)
    rel_q = quat_continuous(
        np.asarray((r_arm.inv() * Rotation.from_quat(traj.quat)).as_quat(), dtype=np.float64)
    )
    joints = JointStates(
        stamps_ns=traj.stamps_ns,
        names=["torso_joint", *(f"arm_joint_{k}" for k in range(1, 7)), "gripper_finger_joint"],
        position=np.column_stack([demo.torso, demo.arm_joints, traj.gripper]),
        velocity=np.column_stack([demo.torso_velocity, demo.arm_velocity, demo.gripper_velocity]),
    )
    write_tf_bag_ros1(
        path,
        traj.stamps_ns,
        [_WORLD_FROM_BASE, _CAMERA],
        [
            TfTrack("base_link", "arm_link", np.ascontiguousarray(arm_t), arm_q),
            TfTrack("arm_link", "gripper_link", np.asarray(rel_t, dtype=np.float64), rel_q),
        ],
        joints,
    )


def _write_motive(path: Path, demo: _DoorDemo, p: DoorParams, rate_hz: int, index: int) -> None:
    traj = demo.traj
    r_mb = Rotation.from_matrix(_MOTIVE_R)
    t_mb = np.asarray(p.motive_from_base_translation)
    body_r = r_mb * Rotation.from_quat(traj.quat)
    body_q = quat_continuous(np.asarray(body_r.as_quat(), dtype=np.float64))
    body_q *= 1.0 if body_q[0, 3] >= 0.0 else -1.0  # start in the w ≥ 0 hemisphere
    body_p = r_mb.apply(traj.position) + t_mb
    rng = np.random.default_rng([index, 7])
    markers = body_p[:, None, :] + np.stack([body_r.apply(m) for m in _MARKERS], axis=1)
    markers = markers + rng.normal(0.0, 0.0002, size=markers.shape)
    take = MotiveTake(
        take_name=traj.name,
        start_time=_MOTIVE_EPOCH + dt.timedelta(seconds=90 * index),
        rate_hz=rate_hz,
        body_name="gripper",
        body_id=1,
        position=body_p,
        quat=body_q,
        mean_error=np.abs(rng.normal(0.00035, 0.0001, size=body_p.shape[0])),
        markers=markers,
        body_lost=demo.body_lost,
        marker_lost=demo.marker_lost,
    )
    write_motive_csv(path, take)


def generate_door(
    out_dir: Path,
    n_demos: int = 15,
    seed: int = 0,
    fmt: Literal["bag", "motive"] = "bag",
    rate_hz: int = 100,
    noise: bool = True,
    params: DoorParams | None = None,
    overwrite: bool = False,
) -> ExampleSet:
    """Write the door demonstrations (ROS1 bags or Motive CSVs) plus ``ground_truth.json``.

    Same arguments, same bytes (no wall-clock time is written).

    Args:
        out_dir: Directory to write into (created if missing).
        n_demos: Number of demonstrations.
        seed: Seed; demo ``i``'s motion depends only on ``(seed, i)``, whatever ``fmt``.
        fmt: ``"bag"`` (ROS1, TF tree + joint states) or ``"motive"`` (OptiTrack CSV).
        rate_hz: Sample rate (TF, joint states, Motive frames).
        noise: Add sensor noise, stamp jitter and (Motive) occlusions.
        params: Geometry and variability; defaults to :class:`DoorParams()`.
        overwrite: Replace existing demo files and ground truth of the same names.

    Returns:
        The files, the ground truth and the trajectories.

    Raises:
        FileExistsError: A target exists and ``overwrite`` is false.
        ValueError: ``fmt`` is not ``"bag"`` or ``"motive"``.
    """
    if fmt not in ("bag", "motive"):
        msg = f"fmt={fmt!r} is not a door example format; use 'bag' or 'motive'"
        raise ValueError(msg)
    p = params or DoorParams()
    door = _Door(p)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    truth = _truth(p, door, seed, rate_hz, noise, fmt)
    files: list[Path] = []
    trajectories: list[DemoTrajectory] = []
    for i in range(n_demos):
        demo = _synthesise(p, door, seed, i, rate_hz, noise, fmt)
        path = out_dir / demo.truth.file
        prepare_target(path, overwrite)
        if fmt == "bag":
            _write_bag(path, demo)
        else:
            _write_motive(path, demo, p, rate_hz, i)
        files.append(path)
        trajectories.append(demo.traj)
        truth.demos.append(demo.truth)
    gt_path = out_dir / GROUND_TRUTH_FILE
    prepare_target(gt_path, overwrite)
    write_json(gt_path, truth)
    return ExampleSet("door", files, truth, gt_path, trajectories)
