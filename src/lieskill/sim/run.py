"""Execute a skill or a task on the simulated arm in closed loop (:func:`simulate`).

Every control step (``rate_hz``, 100 Hz by default):

1. measure the joints and the tool centre point's pose x (forward kinematics);
2. a task moves on to its next skill when x is within the active skill's switching
   tolerance (:meth:`lieskill.runtime.Task.advance`, as its rollouts do);
3. ask the active skill for its body twist ξ and gripper rate at x — the gripper value
   fed back is the commanded opening (a hand closed on a handle does not reach it);
4. turn ξ into the spatial twist ``V = [R v; R ω]`` and into joint velocities by damped
   least squares with the nullspace posture term (:func:`lieskill.sim.control.dls_step`);
5. between control steps the physics runs at ``physics_hz`` with the joint torques of an
   inverse-dynamics joint loop, ``τ = M(q) (K_v (q̇_cmd − q̇) + K_p (q_ref − q)) + C(q, q̇) q̇ + g(q)``
   (q_ref integrates q̇_cmd, at most ``windup`` ahead of q), clipped to the torque limits;
   the fingers are position-controlled (≤ 70 N each, the Franka hand's continuous force).

Pushes are external forces (and torques) on the tool centre point for a while. The
commanded motion — the runtime's own reactive rollout from the same start at the
control rate — is computed first: it gives the default duration, the path the base
placement must reach, and the reference every tracking figure compares with.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lieskill.errors import ModelError, SimError
from lieskill.runtime import Skill, Task
from lieskill.sim.bullet import bullet
from lieskill.sim.control import dls_step
from lieskill.sim.door import DoorGeometry, fit_door
from lieskill.sim.options import Push, PushSpec, SimOptions
from lieskill.sim.panda import Panda
from lieskill.sim.scene import (
    TABLE_CLEARANCE,
    BasePlacement,
    Table,
    add_door,
    add_floor,
    add_pedestal,
    add_table,
    place_base,
)

__all__ = [
    "ContactEvent",
    "CyclePlane",
    "SimRun",
    "as_task",
    "commanded_motion",
    "point_mass",
    "push_acceleration",
    "simulate",
    "table_clearance",
]

Array = NDArray[np.float64]
Progress = Callable[[str], None]

CYCLE_SECONDS = 20.0
MAX_SECONDS = 60.0
PERTURB_MARGIN = 0.25  # the perturbed posture ends this close to a joint limit (rad)
LATCH_TORQUE = 300.0
HINGE_FRICTION = 0.5
HANDLE_SPRING = 0.8
FLOOR_BELOW = 0.4  # the floor is at z = 0, or this far below the lowest commanded pose
FEED_FORWARD = 1.0


@dataclass
class ContactEvent:
    """A contact between the arm and something, from its first to its last control step.

    Attributes:
        kind: ``grasp`` (a finger on the door's lever), ``self`` (two links of the arm) or
            ``collision`` (anything else: the table, the door's leaf, the floor).
        robot_link: the arm's link.
        other: the other body (``table``, ``door``, ``floor``, ``pedestal``, ``panda``).
        other_link: the other body's link (name).
        start_s: first step in contact.
        end_s: last step in contact.
        peak_force_n: the largest normal force.
    """

    kind: str
    robot_link: str
    other: str
    other_link: str
    start_s: float
    end_s: float
    peak_force_n: float

    def to_dict(self) -> dict[str, Any]:
        """For ``sim.json``."""
        return {
            "kind": self.kind,
            "robot_link": self.robot_link,
            "other": self.other,
            "other_link": self.other_link,
            "start_s": round(self.start_s, 4),
            "end_s": round(self.end_s, 4),
            "peak_force_n": round(self.peak_force_n, 3),
        }


@dataclass(frozen=True)
class CyclePlane:
    """A limit cycle's plane in the world.

    Attributes:
        centre: a point of the plane (the cycle's centre).
        normal: unit normal (up).
        axes: the in-plane unit axes (2 × 3).
        radii: the cycle's semi-axes (m).
        source: ``demos`` (the plane fitted to the demos' cycles, recorded in the artifact)
            or ``commanded`` (fitted to the commanded motion's last cycle).
    """

    centre: Array
    normal: Array
    axes: Array
    radii: tuple[float, float]
    source: str


@dataclass
class SimRun:
    """What a run recorded, one row per control step (``t = k · dt``)."""

    name: str
    kind: str
    skills: list[str]
    targets: list[Array]
    is_cycle: bool
    gripper_dims: int
    options: SimOptions
    dt: float
    physics_dt: float
    t: Array
    q: Array
    qd: Array
    tau: Array
    qd_cmd: Array
    state: Array
    commanded: Array
    commanded_active: NDArray[np.int64]
    active: NDArray[np.int64]
    gripper_cmd: Array
    opening: Array
    sigma_min: Array
    limited: NDArray[np.bool_]
    vscale: Array
    torque_saturated: NDArray[np.bool_]
    push_on: NDArray[np.bool_]
    door_angle: Array
    handle_angle: Array
    latched: NDArray[np.bool_]
    links: Array
    contacts: list[ContactEvent]
    pushes: list[Push]
    base: BasePlacement
    start_posture: Array
    start_pose: Array
    comfort: Array
    lower: Array
    upper: Array
    velocity_max: Array
    torque_max: Array
    joint_names: list[str]
    scene: str
    door: DoorGeometry | None
    door_urdf: str | None
    table: Table | None
    plane: CyclePlane | None
    frames: list[NDArray[np.uint8]] = field(default_factory=list)
    frame_times: list[float] = field(default_factory=list)
    wall_s: float = 0.0
    refused: str | None = None
    warnings: list[str] = field(default_factory=list)
    switches: list[tuple[str, float]] = field(default_factory=list)
    after_push: list[Array] = field(default_factory=list)


def as_task(policy: Skill | Task) -> Task:
    """A task of the policy (a skill becomes a one-skill task; its last skill never switches)."""
    if isinstance(policy, Task):
        return policy
    return Task(policy.name, [policy], [1e-9])


def _default_start(target: Array) -> Array:
    """The first target moved back 20 cm along its approach axis (−z), 5 cm along x, turned 0.2 rad (x)."""
    R = Rotation.from_quat(target[3:7])
    p = target[:3] + R.apply([0.05, 0.0, -0.20])
    q = (R * Rotation.from_rotvec([0.2, 0.0, 0.0])).as_quat()
    return np.concatenate([p, q])


def _perturb_pose(pose: Array, rng: np.random.Generator, metres: float, radians: float) -> Array:
    d = rng.normal(size=3)
    a = rng.normal(size=3)
    p = pose[:3] + metres * d / np.linalg.norm(d)
    q = (Rotation.from_rotvec(radians * a / np.linalg.norm(a)) * Rotation.from_quat(pose[3:7])).as_quat()
    return np.concatenate([p, q])


def _cycle_plane(skill: Skill, commanded: Array) -> CyclePlane:
    """The demos' cycle plane from the artifact (decoupled SE(3) chart), else fitted to the commanded one."""
    spec_plane = skill.spec.plane
    tgt = skill.target
    if (
        spec_plane is not None
        and skill.manifest.get("chart") == "decoupled"
        and skill.group.name.startswith("se3")
    ):
        scale = np.asarray(skill.spec.scale, dtype=np.float64)[:3]
        R = Rotation.from_quat(tgt[3:7]).as_matrix()
        axes = np.asarray(spec_plane["axes"], dtype=np.float64)
        centre = tgt[:3] + R @ (scale * np.asarray(spec_plane["center"], dtype=np.float64))
        e = (R @ (scale[:, None] * axes.T)).T
        radii = tuple(float(r) * float(np.linalg.norm(e[i])) for i, r in enumerate(spec_plane["radii"]))
        e1 = e[0] / np.linalg.norm(e[0])
        n = np.cross(e[0], e[1])
        n /= np.linalg.norm(n)
        if n[2] < 0:
            n = -n
        e2 = np.cross(n, e1)
        return CyclePlane(centre, n, np.stack([e1, e2]), (radii[0], radii[1]), "demos")
    pts = commanded[len(commanded) // 2 :, :3]
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c)
    n = vt[2] if vt[2][2] >= 0 else -vt[2]
    spread = (pts - c) @ vt[:2].T
    r = np.abs(spread).max(axis=0)
    return CyclePlane(c, n, vt[:2], (float(r[0]), float(r[1])), "commanded")


def table_clearance(plane: CyclePlane, commanded: Array) -> float:
    """How far below the demos' cycle plane the table's top is.

    ``TABLE_CLEARANCE`` (the fingertips reach 7.4 mm past the tool centre point), and as
    much again as the commanded motion dips below the plane: a skill that strays from
    its demos' plane is measured by its plane deviation (``sim.json``'s ``cycle``), the
    table is hit only by an arm that does not follow the skill.
    """
    below = float(np.max((plane.centre - commanded[:, :3]) @ plane.normal, initial=0.0))
    return TABLE_CLEARANCE + max(0.0, below)


def push_acceleration(metres: float, duration: float, kv: float) -> float:
    """The constant acceleration that moves a free hand ``metres`` in ``duration`` against the velocity loop.

    With the inner loop ``q̈ = K_v (q̇_cmd − q̇) + M⁻¹ Jᵀ F`` the hand's velocity answers an
    external acceleration a with a first-order lag: it moves ``a/K_v · (T − (1 − e^{−K_v T})/K_v)``
    in T; solved for a.
    """
    T = duration
    return metres * kv / (T - (1.0 - math.exp(-kv * T)) / kv)


def point_mass(J: Array, M: Array) -> Array:
    """The 3 × 3 effective mass of the hand for a point force: ``(J_v M⁻¹ J_vᵀ)⁻¹``.

    A force F at the tool centre point (no torque) accelerates it by ``J_v M⁻¹ J_vᵀ F``
    (its rotation free), so ``F = (J_v M⁻¹ J_vᵀ)⁻¹ a`` gives it the acceleration a.
    """
    Jv = J[:3]
    out: Array = np.linalg.inv(Jv @ np.linalg.solve(M, Jv.T))
    return out


def _unit(v: Array) -> Array:
    out: Array = v / max(float(np.linalg.norm(v)), 1e-12)
    return out


def _plan_pushes(
    spec: PushSpec, first_default: float, rng: np.random.Generator
) -> list[tuple[float, Array, Array]]:
    """Onsets, force directions (never downward unless given) and torque axes of the pushes."""
    out = []
    first = first_default
    for k in range(spec.count):
        d = rng.normal(size=3)
        d[2] = abs(d[2])
        a = rng.normal(size=3)
        if spec.direction is not None:
            d = np.asarray(spec.direction, dtype=np.float64)
        out.append((first + k * spec.every_s, _unit(d), _unit(a)))
    return out


class _Contacts:
    """Contact events of the arm, opened and closed at control steps."""

    def __init__(
        self, pb: ModuleType, client: int, robot: Panda, names: dict[int, str], grasp: tuple[int, int]
    ):
        self.pb, self.client, self.robot, self.names, self.grasp = pb, client, robot, names, grasp
        self.open: dict[tuple[int, int, int], ContactEvent] = {}
        self.events: list[ContactEvent] = []
        self._link_names: dict[tuple[int, int], str] = {}

    def _link(self, body: int, link: int) -> str:
        key = (body, link)
        if key not in self._link_names:
            if body == self.robot.id:
                name = self.robot.link_names.get(link, str(link))
            elif link < 0:
                name = "base"
            else:
                name = self.pb.getJointInfo(body, link, physicsClientId=self.client)[12].decode()
            self._link_names[key] = name
        return self._link_names[key]

    def update(self, t: float) -> None:
        pb, rid = self.pb, self.robot.id
        seen: dict[tuple[int, int, int], float] = {}
        for pt in pb.getContactPoints(bodyA=rid, physicsClientId=self.client):
            a, b, la, lb, force = pt[1], pt[2], pt[3], pt[4], float(pt[9])
            if a != rid:
                a, b, la, lb = b, a, lb, la
            if b == rid and la > lb:
                la, lb = lb, la
            other = self.names.get(b, str(b))
            if la == -1 and other in ("floor", "pedestal"):
                continue  # the base stands on them
            key = (la, b, lb)
            seen[key] = max(seen.get(key, 0.0), force)
        for key, force in seen.items():
            ev = self.open.get(key)
            if ev is None:
                la, b, lb = key
                if b == rid:
                    kind = "self"
                elif (b, lb) == self.grasp and la in self.robot.FINGERS:
                    kind = "grasp"
                else:
                    kind = "collision"
                ev = ContactEvent(
                    kind, self._link(rid, la), self.names.get(b, str(b)), self._link(b, lb), t, t, force
                )
                self.open[key] = ev
                self.events.append(ev)
            ev.end_s = t
            ev.peak_force_n = max(ev.peak_force_n, force)
        for key in [k for k in self.open if k not in seen]:
            del self.open[key]


def _camera(
    pb: ModuleType, client: int, base: BasePlacement, focus: Array, size: tuple[int, int]
) -> tuple[Any, Any]:
    centre = 0.5 * (base.position + focus)
    centre[2] = 0.5 * (base.position[2] + focus[2]) + 0.1
    span = float(np.linalg.norm(focus - base.position))
    view = pb.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=centre.tolist(),
        distance=0.7 + 1.0 * span,
        yaw=math.degrees(base.yaw) + 60.0,
        pitch=-25.0,
        roll=0.0,
        upAxisIndex=2,
        physicsClientId=client,
    )
    proj = pb.computeProjectionMatrixFOV(60.0, size[0] / size[1], 0.05, 12.0, physicsClientId=client)
    return view, proj


def _frame(pb: ModuleType, client: int, cam: tuple[Any, Any], size: tuple[int, int]) -> NDArray[np.uint8]:
    w, h = size
    img = pb.getCameraImage(
        w, h, cam[0], cam[1], renderer=pb.ER_TINY_RENDERER, shadow=0, physicsClientId=client
    )
    rgba = np.asarray(img[2], dtype=np.uint8).reshape(h, w, 4)
    out: NDArray[np.uint8] = np.ascontiguousarray(rgba[:, :, :3])
    return out


def _touches(robot: Panda, bodies: list[int], within: float = 0.01) -> bool:
    """Whether a link of the arm (not its base) is within ``within`` of one of ``bodies``."""
    pb, c = robot.pb, robot.client
    for body in bodies:
        for pt in pb.getClosestPoints(robot.id, body, within, physicsClientId=c):
            if pt[3] >= 0:
                return True
    return False


def _perturb_posture(robot: Panda, q: Array, pose: Array, obstacles: list[int]) -> Array:
    """Move the arm along its self-motion (the same hand pose) until a joint is PERTURB_MARGIN from its limit.

    Both ways along the self-motion are tried, stopping before a link would come within
    1 cm of the scene (``obstacles``: the table, the door, the floor); the one that gets
    closer to a limit is kept.
    """
    best, best_margin = q, float(robot.margin(q).min())
    for sign in (1.0, -1.0):
        cur = q.copy()
        prev = sign * robot.self_motion(cur, np.zeros(2))
        for _ in range(200):
            if float(robot.margin(cur).min()) <= PERTURB_MARGIN:
                break
            n = robot.self_motion(cur, np.zeros(2))
            n = n if float(n @ prev) >= 0 else -n  # keep going the same way
            nxt, ep, er = robot.solve_ik(pose, cur + 0.05 * n, rest=cur + 0.05 * n, iterations=60)
            if ep > 1e-3 or er > 1e-2 or float(np.linalg.norm(nxt - cur)) < 1e-4:
                break
            if _touches(robot, obstacles):  # solve_ik left the arm at nxt
                break
            prev, cur = n, nxt
        m = float(robot.margin(cur).min())
        if m < best_margin:
            best, best_margin = cur, m
    robot.reset(best, 0.0)
    return best


def simulate(policy: Skill | Task, options: SimOptions, progress: Progress | None = None) -> SimRun:
    """Run the policy on the simulated arm (module doc); deterministic for ``options.seed``.

    Args:
        policy: a loaded skill or task (:func:`lieskill.runtime.load`).
        options: the run's options.
        progress: called with a short line before each phase.

    Returns:
        The :class:`SimRun` (measure it with :func:`lieskill.sim.metrics.summarize`).

    Raises:
        SimError: no PyBullet, the start or the motion out of the arm's reach, a scene that
            does not fit the policy.
    """
    say = progress or (lambda _m: None)
    pb = bullet()
    task = as_task(policy)
    kind = "task" if isinstance(policy, Task) else "skill"
    skills = task.skills
    last = skills[-1]
    if last.group.name not in ("se3",) and not last.group.name.startswith("se3xr"):
        raise SimError(
            f"{task.name}: only SE(3) and SE(3) × R skills move an arm's hand; this one is {last.group.name}"
        )
    k_grip = last.gripper_dims
    rng = np.random.default_rng(options.seed)
    warnings: list[str] = []
    dt = 1.0 / options.rate_hz
    sub = max(1, round(options.physics_hz / options.rate_hz))
    h = dt / sub

    # ---- the start and the commanded motion
    first_target = skills[0].target
    start_pose = (
        np.asarray(options.start, dtype=np.float64)
        if options.start is not None
        else _default_start(first_target)
    )
    start_pose[3:7] /= np.linalg.norm(start_pose[3:7])
    if options.perturb:
        start_pose = _perturb_pose(start_pose, rng, options.perturb_m, options.perturb_rad)
    grip0 = (
        np.array([options.start_gripper] * k_grip)
        if options.start_gripper is not None
        else last.target[7:].copy()
    )
    for sk in skills:
        g = sk.target[7:]
        if len(g) and (g.min() < -0.01 or g.max() > Panda.MAX_OPENING + 0.01):
            warnings.append(
                f"skill {sk.name!r}: its target gripper value {np.round(g, 4).tolist()} is not an opening "
                "within "
                "the Panda's 0–0.08 m; the fingers are driven by the value clipped to it"
            )
    x0 = np.concatenate([start_pose, grip0])
    is_cycle = last.is_cycle
    say("commanded motion (the runtime's rollout from the start)")
    horizon = options.duration_s or (CYCLE_SECONDS if is_cycle else MAX_SECONDS)
    n_steps = round(horizon / dt)
    try:
        if options.duration_s is not None or is_cycle:
            commanded, commanded_active = commanded_motion(task, x0, dt, n_steps)
        else:
            # until the commanded motion arrives; the arm gets half as long again, plus 4 s
            commanded, commanded_active = commanded_motion(task, x0, dt, n_steps, after_arrival=0)
            n_steps = min(n_steps, round((1.5 * (len(commanded) - 1) * dt + 4.0) / dt))
            more = n_steps - (len(commanded) - 1)
            if more > 0:
                tail, tail_act = commanded_motion(
                    task, commanded[-1], dt, more, active0=int(commanded_active[-1])
                )
                commanded = np.concatenate([commanded, tail[1:]])
                commanded_active = np.concatenate([commanded_active[:-1], tail_act])
    except ModelError as exc:
        raise SimError(
            f"{task.name}: the runtime refuses the start {np.round(x0, 4).tolist()}: {exc}"
        ) from None
    n_steps = len(commanded) - 1
    plane = _cycle_plane(last, commanded) if is_cycle else None

    # ---- the world
    client = pb.connect(pb.DIRECT)
    try:
        pb.resetSimulation(physicsClientId=client)
        pb.setGravity(0.0, 0.0, -9.81, physicsClientId=client)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=h, numSolverIterations=50, deterministicOverlappingPairs=1, physicsClientId=client
        )
        scene = options.scene
        door: DoorGeometry | None = None
        if scene in ("auto", "door") and kind == "task" and len(skills) >= 2:
            try:
                grip_w = float(last.target[7]) if k_grip else None
                door = fit_door(skills[0].target[:7], last.target[:7], grip_w)
                scene = "door"
            except SimError:
                if scene == "door":
                    raise
                scene = "none"
        elif scene == "door":
            raise SimError(f"{task.name}: --scene door needs a task of two or more skills (grasp … open)")
        if scene == "auto":
            scene = "table" if is_cycle else "none"
        if scene == "table" and plane is None:
            raise SimError(f"{task.name}: --scene table needs a limit-cycle skill (a table under its cycle)")
        names: dict[int, str] = {}
        floor_z = min(0.0, float(np.min(commanded[:, 2])) - FLOOR_BELOW)
        names[add_floor(pb, client, floor_z)] = "floor"
        say("placing the arm's base")
        idx = np.linspace(0, len(commanded) - 1, 36).round().astype(int)
        path = np.concatenate([commanded[idx, :7], np.stack([s.target[:7] for s in skills])])
        base = place_base(pb, client, first_target[:7], path, options.base, floor_z)
        if not base.reachable:
            warnings.append(
                "the given base does not reach every pose of the commanded motion within 2 mm / 0.02 rad"
            )
        robot = Panda(pb, client, base.position, base.yaw)
        names[robot.id] = "panda"
        ped = add_pedestal(pb, client, base.position, floor_z)
        if ped is not None:
            names[ped] = "pedestal"
        table = None
        door_id, door_text = -1, None
        if scene == "table" and plane is not None:
            size = (max(0.5, 4.0 * plane.radii[0] + 0.2), max(0.4, 4.0 * plane.radii[1] + 0.2))
            table = Table(plane.centre, plane.normal, plane.axes, size, table_clearance(plane, commanded))
            names[add_table(pb, client, table)] = "table"
        if door is not None:
            door_id, door_text = add_door(pb, client, door, floor_z)
            names[door_id] = "door"
            for j in (0, 1):
                pb.setJointMotorControl2(door_id, j, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=client)
            pb.changeDynamics(door_id, 1, lateralFriction=1.5, physicsClientId=client)

        # ---- the start posture
        q0, ep, er = robot.solve_ik(start_pose, robot.comfort, iterations=400)
        if ep > 2e-3 or er > 2e-2:
            raise SimError(
                f"{task.name}: the Panda cannot reach the start {np.round(start_pose, 3).tolist()} "
                "from its base "
                f"at {np.round(base.position, 3).tolist()} (off by {1000 * ep:.0f} mm, {er:.2f} rad); "
                "give another --start or --base"
            )
        if options.perturb:
            scenery = [b for b, what in names.items() if what in ("table", "door", "floor")]
            q0 = _perturb_posture(robot, q0, start_pose, scenery)
        opening0 = float(np.clip(grip0[0], 0.0, Panda.MAX_OPENING)) if k_grip else Panda.MAX_OPENING / 2
        robot.reset(q0, opening0)

        contacts = _Contacts(pb, client, robot, names, (door_id, 1))
        onset = _default_push_time(options, commanded, commanded_active, dt, kind == "task")
        plan = _plan_pushes(options.pushes, onset, rng)
        pushes: list[Push] = []
        gains = options.gains
        frames: list[NDArray[np.uint8]] = []
        frame_times: list[float] = []
        frame_every = max(1, n_steps // options.frames) if options.frames else 0
        cam = _camera(pb, client, base, first_target[:3], options.frame_size) if options.frames else None

        K = n_steps + 1
        rec: dict[str, Array] = {
            "q": np.zeros((K, 7)),
            "qd": np.zeros((K, 7)),
            "tau": np.zeros((K, 7)),
            "qd_cmd": np.zeros((K, 7)),
            "state": np.zeros((K, 7 + k_grip)),
            "gripper_cmd": np.zeros(K),
            "opening": np.zeros(K),
            "sigma_min": np.zeros(K),
            "vscale": np.ones(K),
            "door_angle": np.full(K, np.nan),
            "handle_angle": np.full(K, np.nan),
            "links": np.zeros((K, 11, 3)),
        }
        flags = {k: np.zeros(K, dtype=bool) for k in ("limited", "torque_saturated", "push_on", "latched")}
        active_rec = np.zeros(K, dtype=np.int64)
        act = np.zeros((), dtype=np.int64)
        g_cmd = grip0.copy()
        tau = np.zeros(7)
        qd_prev = np.zeros(7)
        q_ref = q0.copy()
        wrench: tuple[Array, Array] | None = None
        push_end = -1.0
        switches: list[tuple[str, float]] = [(skills[0].name, 0.0)]
        refused: str | None = None
        latched = door is not None
        say(f"running {n_steps * dt:.1f} s at {options.rate_hz:g} Hz (physics {1 / h:g} Hz)")
        wall0 = time.perf_counter()
        last_k = K - 1
        for k in range(K):
            t = k * dt
            q, qd, fq, fqd = robot.joints()
            pose = robot.tcp_pose()
            x = np.concatenate([pose, g_cmd])
            rec["q"][k], rec["qd"][k], rec["state"][k] = q, qd, x
            rec["gripper_cmd"][k] = g_cmd[0] if k_grip else np.nan
            rec["opening"][k] = float(fq.sum())
            rec["links"][k] = robot.link_positions()
            rec["tau"][k] = tau
            flags["latched"][k] = latched
            if door is not None:
                rec["door_angle"][k] = pb.getJointState(door_id, 0, physicsClientId=client)[0]
                rec["handle_angle"][k] = pb.getJointState(door_id, 1, physicsClientId=client)[0]
            contacts.update(t)
            if cam is not None and frame_every and k % frame_every == 0 and len(frames) < options.frames:
                frames.append(_frame(pb, client, cam, options.frame_size))
                frame_times.append(t)
            if k == K - 1:
                break
            try:
                new = int(task.advance(x, act))
                if new != int(act):
                    switches.append((skills[new].name, t))
                act = np.asarray(new, dtype=np.int64)
                vel = skills[int(act)].velocity(x)
            except ModelError as exc:
                refused = f"at t = {t:.2f} s the runtime refused to command: {exc}"
                last_k = k
                break
            active_rec[k] = int(act)
            R = Rotation.from_quat(pose[3:7]).as_matrix()
            V = np.concatenate([R @ vel.twist[:3], R @ vel.twist[3:6]])
            J = robot.jacobian(q, fq)
            cmdk = dls_step(
                J, V, q, robot.lower, robot.upper, robot.velocity_max, robot.comfort, gains, options.nullspace
            )
            rec["qd_cmd"][k], rec["sigma_min"][k], rec["vscale"][k] = cmdk.qd, cmdk.sigma_min, cmdk.scale
            flags["limited"][k] = cmdk.limited
            if k_grip:
                g_cmd = np.clip(g_cmd + dt * vel.gripper, 0.0, Panda.MAX_OPENING)
            # pushes: start, and end
            for onset, direction, axis in plan:
                if abs(t - onset) < dt / 2 and wrench is None:
                    spec = options.pushes
                    if spec.force_n is not None:
                        force = direction * spec.force_n
                    else:
                        M = robot.mass_matrix(q, fq)
                        a_lin = push_acceleration(spec.push_m, spec.duration_s, gains.velocity_gain)
                        force = point_mass(J, M) @ (a_lin * direction)
                    torque = axis * spec.torque_nm if spec.torque_nm is not None else np.zeros(3)
                    wrench = (force, torque)
                    push_end = t + spec.duration_s
                    pushes.append(Push(t, spec.duration_s, force, torque))
            if door is not None:
                opened = rec["door_angle"][k] > math.radians(0.5)
                latched = not opened and rec["handle_angle"][k] < 0.5 * door.twist_angle
                pb.setJointMotorControl2(
                    door_id,
                    0,
                    pb.VELOCITY_CONTROL,
                    targetVelocity=0.0,
                    force=LATCH_TORQUE if latched else HINGE_FRICTION,
                    physicsClientId=client,
                )
                pb.setJointMotorControl2(
                    door_id,
                    1,
                    pb.POSITION_CONTROL,
                    targetPosition=0.0,
                    force=HANDLE_SPRING,
                    physicsClientId=client,
                )
            opening = float(g_cmd[0]) if k_grip else Panda.MAX_OPENING / 2
            sat = False
            ff = (cmdk.qd - qd_prev) / dt if k else np.zeros(7)  # the command's own acceleration
            qd_prev = cmdk.qd
            for s in range(sub):
                ts = t + s * h
                if s:
                    q, qd, fq, fqd = robot.joints()
                ref = cmdk.qd + FEED_FORWARD * ff * (s * h)
                # the joint reference integrates the commanded velocities; its lead on the
                # measured joints is bounded (anti-windup), so a blocked hand pushes with a
                # bounded force and a pushed one is not dragged back by the controller's memory
                q_ref = q + np.clip(q_ref + h * ref - q, -gains.windup, gains.windup)
                qdd = FEED_FORWARD * ff + gains.velocity_gain * (ref - qd) + gains.stiffness * (q_ref - q)
                tau = robot.inverse_dynamics(q, qd, qdd, fq, fqd)
                sat = sat or bool(np.any(np.abs(tau) > robot.torque_max))
                tau = np.clip(tau, -robot.torque_max, robot.torque_max)
                robot.command(tau, opening)
                if wrench is not None and ts < push_end - 1e-9:
                    tcp = robot.tcp_pose()[:3].tolist()
                    pb.applyExternalForce(
                        robot.id, robot.TCP, wrench[0].tolist(), tcp, pb.WORLD_FRAME, physicsClientId=client
                    )
                    pb.applyExternalTorque(
                        robot.id, robot.TCP, wrench[1].tolist(), pb.WORLD_FRAME, physicsClientId=client
                    )
                    flags["push_on"][k] = True
                pb.stepSimulation(physicsClientId=client)
            if wrench is not None and t + dt >= push_end - 1e-9:
                wrench = None
            flags["torque_saturated"][k] = sat
        wall = time.perf_counter() - wall0
        # the skill's own answer to each push: the runtime's rollout from where the push left the hand
        after_push: list[Array] = []
        for i, pu in enumerate(pushes):
            k_end = min(last_k, round(pu.end_s / dt))
            k_next = round(pushes[i + 1].start_s / dt) if i + 1 < len(pushes) else last_k
            steps = max(0, k_next - k_end)
            try:
                ref, _ = commanded_motion(
                    task, rec["state"][k_end], dt, steps, active0=int(active_rec[k_end])
                )
            except ModelError:
                ref = rec["state"][k_end : k_end + 1]
            after_push.append(ref)
        active_rec[last_k:] = active_rec[last_k - 1] if last_k > 0 else 0
        n = last_k + 1
        run = SimRun(
            name=task.name,
            kind=kind,
            skills=[s.name for s in skills],
            targets=[s.target for s in skills],
            is_cycle=is_cycle,
            gripper_dims=k_grip,
            options=options,
            dt=dt,
            physics_dt=h,
            t=np.arange(n, dtype=np.float64) * dt,
            q=rec["q"][:n],
            qd=rec["qd"][:n],
            tau=rec["tau"][:n],
            qd_cmd=rec["qd_cmd"][:n],
            state=rec["state"][:n],
            commanded=commanded[:n],
            commanded_active=commanded_active[:n],
            active=active_rec[:n],
            gripper_cmd=rec["gripper_cmd"][:n],
            opening=rec["opening"][:n],
            sigma_min=rec["sigma_min"][:n],
            limited=flags["limited"][:n],
            vscale=rec["vscale"][:n],
            torque_saturated=flags["torque_saturated"][:n],
            push_on=flags["push_on"][:n],
            door_angle=rec["door_angle"][:n],
            handle_angle=rec["handle_angle"][:n],
            latched=flags["latched"][:n],
            links=rec["links"][:n],
            contacts=contacts.events,
            pushes=pushes,
            base=base,
            start_posture=q0,
            start_pose=start_pose,
            comfort=robot.comfort.copy(),
            lower=robot.lower.copy(),
            upper=robot.upper.copy(),
            velocity_max=robot.velocity_max.copy(),
            torque_max=robot.torque_max.copy(),
            joint_names=list(robot.joint_names),
            scene=scene,
            door=door,
            door_urdf=door_text,
            table=table,
            plane=plane,
            frames=frames,
            frame_times=frame_times,
            wall_s=wall,
            refused=refused,
            warnings=warnings,
            switches=switches,
            after_push=after_push,
        )
    finally:
        pb.disconnect(physicsClientId=client)
    return run


def commanded_motion(
    task: Task, x0: Array, dt: float, steps: int, after_arrival: int | None = None, active0: int = 0
) -> tuple[Array, NDArray[np.int64]]:
    """The runtime's reactive rollout from ``x0`` (what :meth:`Task.rollout` computes, step for step).

    The loop is :meth:`Task.rollout`'s without a disturbance — ``advance`` then ``step``
    on the previous state — so that it can stop ``after_arrival`` steps after the last
    skill arrived within 1 cm of its target (``None``: run all ``steps``), or continue
    a motion from its skill ``active0``; ``tests/sim/test_run.py`` checks it equals
    ``Task.rollout``.

    Returns:
        ``(states (n + 1, state_dim), active skill per state (n + 1,))``.
    """
    last = len(task.skills) - 1
    x = task.skills[0].state(x0)
    act = np.asarray(active0, dtype=np.int64)
    xs, acts = [x], []
    stop = steps
    for k in range(steps):
        act = task.advance(x, act)
        acts.append(int(act))
        x = task.step(x, dt, act)
        xs.append(x)
        if (
            after_arrival is not None
            and stop == steps
            and int(act) == last
            and float(task.skills[last].distance(x)) <= 0.01
        ):
            stop = min(steps, k + 1 + after_arrival)
        if k + 1 >= stop:
            break
    acts.append(int(task.advance(x, act)))
    return np.stack(xs), np.asarray(acts, dtype=np.int64)


def _default_push_time(
    options: SimOptions, commanded: Array, commanded_active: NDArray[np.int64], dt: float, task: bool
) -> float:
    """The first push's onset: as given, else the report's push time, else a third of the run.

    A default onset in a task falls in the first skill's free motion (at most half its
    commanded time): a hand that already holds a handle is held by the door.
    """
    if options.pushes.first_s is not None:
        return options.pushes.first_s
    first = options.pushes.default_s
    if first is None:
        first = round(len(commanded) * dt / 3.0 / dt) * dt
    if task:
        n_first = int(np.count_nonzero(commanded_active == 0))
        first = min(first, round(0.5 * n_first) * dt)
    return first
