"""The swipe example (thesis §5.3): oval swabbing on a table, approached from anywhere.

Each demonstration starts at rest 10–30 cm from the cycle, above the table,
with the tool up to ~38° off its nominal down-pointing orientation, converges
smoothly (minimum-jerk blends) onto an oval in the horizontal plane
``z = center[2]`` and goes round it for ``laps`` laps at a nearly constant
tangential speed (period 2–3 s), always in the same direction. The recording
stops while the tool is still moving (the cycle has no natural end). Recorded
poses carry Gaussian sensor noise and the header stamps a small jitter.

Files: one rosbag2 directory per demo (storage mcap, ``geometry_msgs/msg/PoseStamped``
on ``/ee_pose``, ``frame_id`` ``base_link``), plus ``ground_truth.json``.
"""

from __future__ import annotations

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
    receive_times,
    stamps_ns,
)
from .base import GROUND_TRUTH_FILE, DemoTrajectory, ExampleSet, prepare_target, write_json
from .writers import write_pose_bag_ros2

__all__ = ["SwipeDemoTruth", "SwipeParams", "SwipeTruth", "generate_swipe", "swipe_trajectories"]

_EPOCH_NS = 1_717_000_000 * 1_000_000_000  # 2024-05-29T16:26:40Z, first demo's start
_DEMO_SPACING_NS = 120 * 1_000_000_000  # demos recorded two minutes apart
_CONVENTIONS = (
    "positions in m in frame_id; quaternions xyzw; demo times in s from the demo's first "
    "sample (start_stamp_ns); cycle(θ) = center + a·cos θ·major_axis + b·sin θ·minor_axis, "
    "θ advancing with direction_sign (+1 = counter-clockwise seen from +z)"
)


@dataclass(frozen=True)
class SwipeParams:
    """Geometry, variability and sensor model of the swipe demonstrations.

    Attributes:
        center: Oval centre in ``base_link`` (its z is the table plane height), m.
        semi_axes: Semi-axes ``(a, b)`` of the oval, m; ``a`` lies along ``major_axis``.
        yaw_rad: Angle of the major axis from ``base_link`` x, about +z.
        direction: Lap direction seen from above (+z): ``"ccw"`` or ``"cw"``.
        period_s: Range of the lap period; one period per demo.
        start_distance_m: Range of the start's distance from the oval point it starts at.
        start_elevation_deg: Range of the start direction's elevation above the table plane.
        start_angle_deg: Range of the start orientation's angle from the nominal one.
        shape_bound_m: Bound of the human deviation from the oval in the plane, m.
        height_bound_m: Bound of the human deviation from the plane height, m.
        wobble_bound_deg: Bound of the human orientation wobble on the cycle, deg.
        sigma_pos_m: Sensor noise, position, per axis (standard deviation).
        sigma_rot_deg: Sensor noise, rotation, per axis (standard deviation).
        stamp_jitter_s: Header stamp jitter (standard deviation).
        frame_id: Frame of the poses.
        topic: Topic of the poses.
    """

    center: tuple[float, float, float] = (0.6, 0.0, 0.75)
    semi_axes: tuple[float, float] = (0.12, 0.06)
    yaw_rad: float = 0.0
    direction: Literal["ccw", "cw"] = "ccw"
    period_s: tuple[float, float] = (2.0, 3.0)
    start_distance_m: tuple[float, float] = (0.10, 0.30)
    start_elevation_deg: tuple[float, float] = (20.0, 80.0)
    start_angle_deg: tuple[float, float] = (5.0, 38.0)
    shape_bound_m: float = 0.0015
    height_bound_m: float = 0.001
    wobble_bound_deg: float = 3.0
    sigma_pos_m: float = 0.0005
    sigma_rot_deg: float = 0.3
    stamp_jitter_s: float = 0.0002
    frame_id: str = "base_link"
    topic: str = "/ee_pose"


@dataclass(frozen=True)
class SwipeDemoTruth:
    """What one swipe demonstration did (times from its first sample, s)."""

    name: str
    file: str
    n_samples: int
    start_stamp_ns: int
    duration_s: float
    t_motion_start_s: float
    t_converged_s: float
    period_s: float
    laps_total: float
    laps_on_cycle: float
    start_position: tuple[float, float, float]
    start_quat_xyzw: tuple[float, float, float, float]
    start_distance_to_cycle_m: float
    start_angle_deg: float


@dataclass(frozen=True)
class SwipeTruth:
    """Ground truth of a swipe set: the cycle every demo converges to.

    The cycle is ``center + a·cos θ·major_axis + b·sin θ·minor_axis`` with
    ``θ`` advancing by ``direction_sign`` (``+1`` = counter-clockwise seen from
    +z), at height ``plane_height_m`` with normal ``plane_normal``; the tool
    points down at ``tool_quat_xyzw`` up to ``wobble_bound_deg``. After
    ``t_converged_s`` every clean sample lies within ``shape_bound_m`` (in the
    plane) and ``height_bound_m`` (out of it) of the oval.
    """

    example: str
    conventions: str
    seed: int
    rate_hz: int
    noise: bool
    frame_id: str
    topic: str
    center: tuple[float, float, float]
    semi_axes: tuple[float, float]
    yaw_rad: float
    major_axis: tuple[float, float, float]
    minor_axis: tuple[float, float, float]
    plane_height_m: float
    plane_normal: tuple[float, float, float]
    direction: str
    direction_sign: int
    perimeter_m: float
    tool_quat_xyzw: tuple[float, float, float, float]
    shape_bound_m: float
    height_bound_m: float
    wobble_bound_deg: float
    sigma_pos_m: float
    sigma_rot_deg: float
    demos: list[SwipeDemoTruth] = field(default_factory=list)


class _Oval:
    """Arc-length parametrised oval of a :class:`SwipeParams`."""

    def __init__(self, params: SwipeParams) -> None:
        self.a, self.b = params.semi_axes
        c, s = np.cos(params.yaw_rad), np.sin(params.yaw_rad)
        self.u = np.array([c, s, 0.0])
        self.v = np.array([-s, c, 0.0])
        self.center = np.asarray(params.center, dtype=np.float64)
        self.sign = 1.0 if params.direction == "ccw" else -1.0
        theta = np.linspace(0.0, 2.0 * np.pi, 8193)
        dl = np.hypot(self.a * np.sin(theta), self.b * np.cos(theta))
        arc = np.concatenate([[0.0], np.cumsum(0.5 * (dl[1:] + dl[:-1]) * np.diff(theta))])
        self.theta_grid, self.arc_grid = theta, arc
        self.perimeter = float(arc[-1])

    def theta(self, s: FloatArray) -> FloatArray:
        """Oval angle after arc length ``s`` (signed by the direction)."""
        laps = np.floor(s / self.perimeter)
        frac = np.interp(s - laps * self.perimeter, self.arc_grid, self.theta_grid)
        return np.asarray(self.sign * (2.0 * np.pi * laps + frac), dtype=np.float64)

    def point(self, theta: FloatArray, radial: FloatArray | None = None) -> FloatArray:
        """Oval points at ``theta``, pushed out along the normal by ``radial`` (m)."""
        ct, st = np.cos(theta), np.sin(theta)
        p = self.center + (self.a * ct)[:, None] * self.u + (self.b * st)[:, None] * self.v
        if radial is not None:
            n = (self.b * ct)[:, None] * self.u + (self.a * st)[:, None] * self.v
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            p = p + radial[:, None] * n
        return np.asarray(p, dtype=np.float64)

    def distance(self, p: FloatArray) -> float:
        """Distance of one point from the (ideal) oval."""
        dense = self.point(self.theta_grid[:-1:4])
        return float(np.min(np.linalg.norm(dense - p, axis=1)))


@dataclass(frozen=True)
class _SwipePlan:
    t_rest: float
    t_conv: float
    t_ramp: float
    t_rot: float
    v0: float
    speed_mod: tuple[float, float, float]
    s0: float
    offset: FloatArray
    omega0: FloatArray
    shape: SmoothSignal
    wobble: SmoothSignal
    tilt_phase: float
    duration: float


def _plan(params: SwipeParams, oval: _Oval, rng: np.random.Generator, laps: float) -> _SwipePlan:
    period = rng.uniform(*params.period_s)
    v0 = oval.perimeter / period
    s0 = rng.uniform(0.0, oval.perimeter)
    theta0 = oval.theta(np.array([s0]))
    base = oval.point(theta0)[0]
    outward = oval.point(theta0, np.array([1.0]))[0] - base
    tangent = np.cross([0.0, 0.0, 1.0], outward) * oval.sign
    lo, hi = params.start_distance_m
    for _ in range(50):  # the start must be lo..hi from the whole oval, not just its base point
        dist = rng.uniform(lo, hi)
        elev = np.deg2rad(rng.uniform(*params.start_elevation_deg))
        azim = np.deg2rad(rng.uniform(-110.0, 110.0))  # mostly from outside, some from inside
        horiz = np.cos(azim) * outward + np.sin(azim) * tangent
        offset = dist * (np.cos(elev) * horiz + np.sin(elev) * np.array([0.0, 0.0, 1.0]))
        if lo <= oval.distance(base + offset) <= hi:
            break
    axis = rng.normal(size=3)
    omega0 = np.deg2rad(rng.uniform(*params.start_angle_deg)) * axis / np.linalg.norm(axis)
    t_rest = rng.uniform(0.15, 0.4)
    t_conv = 0.9 + 3.0 * dist + rng.uniform(-0.1, 0.3)
    t_ramp = rng.uniform(0.5, 0.9) * t_conv
    t_rot = rng.uniform(0.75, 1.0) * t_conv
    mod = (rng.uniform(0.02, 0.05), rng.uniform(0.1, 0.3), rng.uniform(0.0, 2.0 * np.pi))
    shape = SmoothSignal(rng, 2, 1.0, 0.15, 0.8)
    wobble = SmoothSignal(rng, 3, 1.0, 0.2, 1.5)
    tilt_phase = rng.uniform(0.0, 2.0 * np.pi)
    duration = t_rest + 0.5 * t_ramp + laps * period
    return _SwipePlan(
        t_rest,
        t_conv,
        t_ramp,
        t_rot,
        v0,
        mod,
        s0,
        offset,
        omega0,
        shape,
        wobble,
        tilt_phase,
        duration,
    )


def _arc_length(plan: _SwipePlan, t: FloatArray) -> FloatArray:
    """Arc length travelled along the oval at times ``t``, integrated on a 1 ms grid."""
    grid = np.arange(0.0, float(t.max()) + 2e-3, 1e-3)
    amp, freq, phase = plan.speed_mod
    ramp = min_jerk(grid, plan.t_rest, plan.t_rest + plan.t_ramp)
    v = plan.v0 * ramp * (1.0 + amp * np.sin(2.0 * np.pi * freq * grid + phase))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 1e-3)])
    return np.asarray(plan.s0 + np.interp(t, grid, s), dtype=np.float64)


def _evaluate(
    params: SwipeParams, oval: _Oval, plan: _SwipePlan, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Clean positions, quaternions and oval angles at times ``t``."""
    theta = oval.theta(_arc_length(plan, t))
    # Human imprecision sets in with the motion (the hand rests still before it).
    settle = min_jerk(t, plan.t_rest, plan.t_rest + 0.5)
    dev = plan.shape(t) * settle[:, None]
    p = oval.point(theta, params.shape_bound_m * dev[:, 0])
    p[:, 2] += params.height_bound_m * dev[:, 1]
    m = min_jerk(t, plan.t_rest, plan.t_rest + plan.t_conv)
    p += (1.0 - m)[:, None] * plan.offset
    m_rot = min_jerk(t, plan.t_rest, plan.t_rest + plan.t_rot)
    # Wobble: half random, half a tilt that follows the lap (a wrist leaning into the motion).
    half = 0.5 * np.deg2rad(params.wobble_bound_deg)
    lean = np.stack([np.cos(theta + plan.tilt_phase), np.sin(theta + plan.tilt_phase)], axis=1)
    w = (1.0 - m_rot)[:, None] * plan.omega0
    w += half * settle[:, None] * plan.wobble(t) / np.sqrt(3.0)
    w[:, :2] += half * m_rot[:, None] * lean / np.sqrt(2.0)
    nominal = Rotation.from_euler("z", params.yaw_rad) * Rotation.from_euler("x", np.pi)
    q = quat_continuous(np.asarray((nominal * Rotation.from_rotvec(w)).as_quat(), np.float64))
    return p, q, theta


def _tool_quat(params: SwipeParams) -> FloatArray:
    nominal = Rotation.from_euler("z", params.yaw_rad) * Rotation.from_euler("x", np.pi)
    return np.asarray(nominal.as_quat(), dtype=np.float64)


def swipe_trajectories(
    n_demos: int = 50,
    seed: int = 0,
    laps: float = 3.5,
    rate_hz: int = 100,
    noise: bool = True,
    params: SwipeParams | None = None,
) -> tuple[list[DemoTrajectory], SwipeTruth]:
    """Synthesise swipe demonstrations in memory (what :func:`generate_swipe` writes).

    Args:
        n_demos: Number of demonstrations.
        seed: Seed; demo ``i`` depends only on ``(seed, i)``.
        laps: Arc length travelled on the oval, in laps (including the run-up).
        rate_hz: Sample rate.
        noise: Add sensor noise and stamp jitter (the human variability stays).
        params: Geometry and variability; defaults to :class:`SwipeParams()`.

    Returns:
        The trajectories and the ground truth (without file names).
    """
    params = params or SwipeParams()
    oval = _Oval(params)
    truth = _swipe_truth(params, oval, seed, rate_hz, noise)
    trajectories: list[DemoTrajectory] = []
    for i in range(n_demos):
        traj, demo_truth = _swipe_demo(params, oval, seed, i, laps, rate_hz, noise)
        trajectories.append(traj)
        truth.demos.append(demo_truth)
    return trajectories, truth


def _swipe_truth(params: SwipeParams, oval: _Oval, seed: int, rate_hz: int, noise: bool) -> SwipeTruth:
    """The ground truth of a swipe set, without its demos."""
    major, minor = oval.u, oval.v
    return SwipeTruth(
        example="swipe",
        conventions=_CONVENTIONS,
        seed=seed,
        rate_hz=rate_hz,
        noise=noise,
        frame_id=params.frame_id,
        topic=params.topic,
        center=params.center,
        semi_axes=params.semi_axes,
        yaw_rad=params.yaw_rad,
        major_axis=(float(major[0]), float(major[1]), 0.0),
        minor_axis=(float(minor[0]), float(minor[1]), 0.0),
        plane_height_m=params.center[2],
        plane_normal=(0.0, 0.0, 1.0),
        direction=params.direction,
        direction_sign=int(oval.sign),
        perimeter_m=oval.perimeter,
        tool_quat_xyzw=_quad(_tool_quat(params)),
        shape_bound_m=params.shape_bound_m,
        height_bound_m=params.height_bound_m,
        wobble_bound_deg=params.wobble_bound_deg,
        sigma_pos_m=params.sigma_pos_m if noise else 0.0,
        sigma_rot_deg=params.sigma_rot_deg if noise else 0.0,
    )


def _swipe_demo(
    params: SwipeParams, oval: _Oval, seed: int, i: int, laps: float, rate_hz: int, noise: bool
) -> tuple[DemoTrajectory, SwipeDemoTruth]:
    """Demo ``i`` of a set: its recorded (and clean) samples and what it did."""
    name = f"swipe_{i:03d}"
    plan_rng, sensor_rng = demo_rngs(seed, i)
    plan = _plan(params, oval, plan_rng, laps)
    n = int(np.floor(plan.duration * rate_hz)) + 1
    start_ns = _EPOCH_NS + i * _DEMO_SPACING_NS
    jitter = params.stamp_jitter_s if noise else 0.0
    stamps = stamps_ns(sensor_rng, n, rate_hz, start_ns, jitter)
    t = np.asarray((stamps - start_ns) * 1e-9, dtype=np.float64)
    p, q, _ = _evaluate(params, oval, plan, t)
    if noise:
        sigma_rot = np.deg2rad(params.sigma_rot_deg)
        p_rec, q_rec = add_pose_noise(sensor_rng, p, q, params.sigma_pos_m, sigma_rot)
    else:
        p_rec, q_rec = p.copy(), q.copy()
    log_ns = receive_times(sensor_rng if noise else None, stamps, 1.5e-3, 0.3e-3)
    traj = DemoTrajectory(name, stamps, p_rec, q_rec, p, q, log_ns=log_ns)
    return traj, _demo_truth(params, oval, plan, traj)


def _demo_truth(params: SwipeParams, oval: _Oval, plan: _SwipePlan, traj: DemoTrajectory) -> SwipeDemoTruth:
    """What demo ``traj`` (planned by ``plan``) did, from its clean samples."""
    t, p, q = traj.t, traj.true_position, traj.true_quat
    s = _arc_length(plan, np.array([plan.t_rest + plan.t_conv, float(t[-1])]))
    nominal = Rotation.from_quat(_tool_quat(params))
    return SwipeDemoTruth(
        name=traj.name,
        file=traj.name,
        n_samples=len(t),
        start_stamp_ns=int(traj.stamps_ns[0]),
        duration_s=float(t[-1]),
        t_motion_start_s=plan.t_rest,
        t_converged_s=plan.t_rest + plan.t_conv,
        period_s=oval.perimeter / plan.v0,
        laps_total=float((s[1] - plan.s0) / oval.perimeter),
        laps_on_cycle=float((s[1] - s[0]) / oval.perimeter),
        start_position=_triple(p[0]),
        start_quat_xyzw=_quad(q[0]),
        start_distance_to_cycle_m=oval.distance(p[0]),
        start_angle_deg=float(np.rad2deg((nominal.inv() * Rotation.from_quat(q[0])).magnitude())),
    )


def _triple(v: FloatArray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def _quad(v: FloatArray) -> tuple[float, float, float, float]:
    return float(v[0]), float(v[1]), float(v[2]), float(v[3])


def generate_swipe(
    out_dir: Path,
    n_demos: int = 50,
    seed: int = 0,
    laps: float = 3.5,
    rate_hz: int = 100,
    noise: bool = True,
    params: SwipeParams | None = None,
    overwrite: bool = False,
) -> ExampleSet:
    """Write the swipe demonstrations as rosbag2 (mcap) bags plus ``ground_truth.json``.

    Same arguments, same bytes: no wall-clock time is written (see
    :mod:`lieskill.datasets.examples.writers` for the rosbags version caveat).

    Args:
        out_dir: Directory to write into (created if missing).
        n_demos: Number of demonstrations (the thesis used 50).
        seed: Seed; demo ``i`` depends only on ``(seed, i)``.
        laps: Arc length travelled on the oval, in laps (including the run-up).
        rate_hz: Sample rate.
        noise: Add sensor noise (≈0.5 mm, ≈0.3°) and stamp jitter.
        params: Geometry and variability; defaults to :class:`SwipeParams()`.
        overwrite: Replace existing demo bags and ground truth of the same names.

    Returns:
        The bag directories, the ground truth and the trajectories.

    Raises:
        FileExistsError: A target exists and ``overwrite`` is false.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    trajectories, truth = swipe_trajectories(n_demos, seed, laps, rate_hz, noise, params)
    files: list[Path] = []
    for traj in trajectories:
        path = out_dir / traj.name
        prepare_target(path, overwrite)
        log_ns = traj.log_ns if traj.log_ns is not None else traj.stamps_ns
        write_pose_bag_ros2(
            path,
            traj.stamps_ns,
            log_ns,
            traj.position,
            traj.quat,
            topic=truth.topic,
            frame_id=truth.frame_id,
        )
        files.append(path)
    gt_path = out_dir / GROUND_TRUTH_FILE
    prepare_target(gt_path, overwrite)
    write_json(gt_path, truth)
    return ExampleSet("swipe", files, truth, gt_path, trajectories)
