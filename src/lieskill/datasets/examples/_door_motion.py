"""Door kinematics, demo plans and their evaluation (internal to :mod:`.door`)."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass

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
from .base import DemoTrajectory
from .door_spec import DoorDemoTruth, DoorParams

EPOCH_NS = 1_718_000_000 * 1_000_000_000  # 2024-06-10T06:13:20Z, first demo's start
DEMO_SPACING_NS = 90 * 1_000_000_000
MOTIVE_EPOCH = dt.datetime(2024, 6, 10, 10, 15, 0)
# Rigid-body marker layout on the gripper (body frame, m).
MARKERS = np.array(
    [[0.04, 0.0, -0.06], [-0.03, 0.03, -0.08], [-0.02, -0.04, -0.07], [0.0, 0.0, -0.12]]
)
# Stand-in arm joints: a fixed smooth map of the gripper pose in arm_link (not real IK).
ARM_MAP = np.random.default_rng(20240610).normal(0.0, 0.8, size=(6, 6))
ARM_BIAS = np.array([0.0, -0.6, 1.2, 0.0, 0.9, 0.0])
GRASP_R = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # cols: tool x, y, z
ARM_MOUNT = np.array([0.05, 0.0, 0.45])
MOTIVE_R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # base → Motive Y-up


class DoorKinematics:
    """Door kinematics: the grasp frame for a door angle φ and a twist β."""

    def __init__(self, p: DoorParams) -> None:
        self.hinge = np.asarray(p.hinge_point)
        self.hinge_axis = np.asarray(p.hinge_axis) / np.linalg.norm(p.hinge_axis)
        self.pivot = np.asarray(p.handle_pivot)
        self.handle_axis = np.asarray(p.handle_axis) / np.linalg.norm(p.handle_axis)
        self.grasp = self.pivot + np.array([0.0, p.lever_offset_m, 0.0])
        self.grasp_rot = Rotation.from_matrix(GRASP_R)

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
class DoorPlan:
    times: dict[str, float]
    p0: FloatArray
    omega0: FloatArray
    g0: float
    nudge: FloatArray
    wobble_p: SmoothSignal
    wobble_r: SmoothSignal
    torso: tuple[float, float]
    t_rot: float


def plan_demo(p: DoorParams, door: DoorKinematics, rng: np.random.Generator) -> DoorPlan:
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
    return DoorPlan(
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


def evaluate(
    p: DoorParams, door: DoorKinematics, plan: DoorPlan, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Clean positions, quaternions, gripper openings and torso angles at times ``t``."""
    tm = plan.times
    t0, t1 = tm["motion_start"], tm["reach"]
    s = min_jerk(t, t0, t1)
    envelope = 4.0 * s * (1.0 - s)
    # Approach: a quadratic Bezier whose last leg runs along the tool axis into the grasp.
    ctrl = door.grasp - 0.12 * GRASP_R[:, 2]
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


def as_vec3(v: FloatArray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def as_quat4(v: FloatArray) -> tuple[float, float, float, float]:
    return float(v[0]), float(v[1]), float(v[2]), float(v[3])


@dataclass(frozen=True, eq=False)
class SynthDemo:
    traj: DemoTrajectory
    truth: DoorDemoTruth
    torso: FloatArray
    arm_joints: FloatArray
    arm_velocity: FloatArray
    gripper_velocity: FloatArray
    torso_velocity: FloatArray
    body_lost: np.ndarray
    marker_lost: np.ndarray


def occlusions_mask(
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
    markers = np.zeros((n, MARKERS.shape[0]), dtype=bool)
    for _ in range(int(rng.integers(1, 3))):
        length = int(rng.integers(2, 11))
        first = int(rng.integers(0, n - length))
        markers[first : first + length, int(rng.integers(0, MARKERS.shape[0]))] = True
    merged: list[tuple[int, int]] = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], body.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        merged.append((int(a), int(b) - 1))
    return body, markers, merged


def synthesise(
    p: DoorParams, door: DoorKinematics, seed: int, i: int, rate_hz: int, noise: bool, fmt: str
) -> SynthDemo:
    name = f"door_{i:03d}"
    plan_rng, sensor_rng = demo_rngs(seed, i)
    plan = plan_demo(p, door, plan_rng)
    n = int(np.floor(plan.times["end"] * rate_hz)) + 1
    start_ns = EPOCH_NS + i * DEMO_SPACING_NS
    jitter = p.stamp_jitter_s if (noise and fmt == "bag") else 0.0
    stamps = stamps_ns(sensor_rng, n, rate_hz, start_ns, jitter)
    t = np.asarray((stamps - start_ns) * 1e-9, dtype=np.float64)
    pos, quat, grip, torso = evaluate(p, door, plan, t)
    if noise:
        sigma_rot = np.deg2rad(p.sigma_rot_deg)
        pos_rec, quat_rec = add_pose_noise(sensor_rng, pos, quat, p.sigma_pos_m, sigma_rot)
        grip_rec = grip + sensor_rng.normal(0.0, p.sigma_gripper_m, size=n)
        grip_rec = np.clip(np.round(grip_rec * 1e4) / 1e4, 0.0, None)
    else:
        pos_rec, quat_rec, grip_rec = pos.copy(), quat.copy(), grip.copy()
    # Stand-in arm joints from the clean pose in arm_link (smooth, deterministic).
    r_arm = Rotation.from_rotvec(torso[:, None] * np.array([0.0, 0.0, 1.0]))
    p_arm = r_arm.inv().apply(pos - ARM_MOUNT)
    w_arm = (r_arm.inv() * Rotation.from_quat(quat) * door.grasp_rot.inv()).as_rotvec()
    arm = np.concatenate([p_arm - door.grasp, w_arm], axis=1) @ ARM_MAP.T + ARM_BIAS
    if noise:
        arm = arm + sensor_rng.normal(0.0, 1e-4, size=arm.shape)
    if fmt == "motive" and n > 40:
        body_lost, marker_lost, spans = occlusions_mask(sensor_rng, n)
    else:
        body_lost, marker_lost, spans = np.zeros(n, bool), np.zeros((n, 4), bool), []
    tm = plan.times
    truth = DoorDemoTruth(
        name=name,
        file=f"{name}.bag" if fmt == "bag" else f"{name}.csv",
        n_samples=n,
        start_stamp_ns=int(stamps[0]),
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
        start_position=as_vec3(pos[0]),
        start_quat_xyzw=as_quat4(quat[0]),
        start_gripper_m=float(grip[0]),
        grasp_nudge_m=as_vec3(plan.nudge),
        occlusions=spans,
    )
    traj = DemoTrajectory(
        name, stamps, pos_rec, quat_rec, pos, quat, gripper=grip_rec, true_gripper=grip
    )
    return SynthDemo(
        traj,
        truth,
        torso,
        arm,
        np.gradient(arm - ARM_BIAS, t, axis=0) if n > 1 else np.zeros_like(arm),
        np.gradient(grip, t) if n > 1 else np.zeros_like(grip),
        np.gradient(torso, t) if n > 1 else np.zeros_like(torso),
        body_lost,
        marker_lost,
    )
