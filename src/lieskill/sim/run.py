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

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lieskill.errors import ModelError, SimError
from lieskill.runtime import Skill, Task
from lieskill.sim.bullet import bullet
from lieskill.sim.loop import ControlLoop, plan_pushes, point_mass, push_acceleration
from lieskill.sim.options import SimOptions
from lieskill.sim.panda import Panda
from lieskill.sim.record import ContactEvent, CyclePlane, RunPlan, SimRun
from lieskill.sim.world import World, build_world, start_posture, table_clearance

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
    rng = np.random.default_rng(options.seed)
    plan = _plan(policy, options, rng, say)
    client = pb.connect(pb.DIRECT)
    try:
        world = build_world(pb, client, plan, say)
        q0 = start_posture(world, plan.task.name, plan.start_pose, options.perturb)
        world.robot.reset(q0, _start_opening(plan))
        onset = _default_push_time(
            options, plan.commanded, plan.commanded_active, plan.dt, plan.kind == "task"
        )
        loop = ControlLoop(world, plan, q0, plan_pushes(options.pushes, onset, rng))
        physics_hz = 1 / plan.physics_dt
        say(f"running {plan.steps * plan.dt:.1f} s at {options.rate_hz:g} Hz (physics {physics_hz:g} Hz)")
        loop.run()
        # the skill's own answer to each push: the runtime's rollout from where the push left the hand
        after_push = _after_push(plan, loop)
        run = _sim_run(plan, world, loop, q0, after_push)
    finally:
        pb.disconnect(physicsClientId=client)
    return run


def _plan(policy: Skill | Task, options: SimOptions, rng: np.random.Generator, say: Progress) -> RunPlan:
    """The run's start and commanded motion (before any world exists).

    Raises:
        SimError: a group that moves no hand, a start the runtime refuses.
    """
    task = as_task(policy)
    last = task.skills[-1]
    if last.group.name not in ("se3",) and not last.group.name.startswith("se3xr"):
        raise SimError(
            f"{task.name}: only SE(3) and SE(3) × R skills move an arm's hand; this one is {last.group.name}"
        )
    warnings: list[str] = []
    dt = 1.0 / options.rate_hz
    sub = max(1, round(options.physics_hz / options.rate_hz))
    start_pose, grip0 = _start(task, options, rng, warnings)
    say("commanded motion (the runtime's rollout from the start)")
    commanded, commanded_active = _commanded(task, np.concatenate([start_pose, grip0]), options, dt)
    return RunPlan(
        task=task,
        kind="task" if isinstance(policy, Task) else "skill",
        options=options,
        dt=dt,
        substeps=sub,
        start_pose=start_pose,
        gripper0=grip0,
        commanded=commanded,
        commanded_active=commanded_active,
        plane=_cycle_plane(last, commanded) if last.is_cycle else None,
        warnings=warnings,
    )


def _start(
    task: Task, options: SimOptions, rng: np.random.Generator, warnings: list[str]
) -> tuple[Array, Array]:
    """The start pose (as given, else :func:`_default_start`; perturbed when asked) and gripper values.

    A warning for each skill whose target gripper value is no opening of the Panda's hand.
    """
    skills, last = task.skills, task.skills[-1]
    start_pose = (
        np.asarray(options.start, dtype=np.float64)
        if options.start is not None
        else _default_start(skills[0].target)
    )
    start_pose[3:7] /= np.linalg.norm(start_pose[3:7])
    if options.perturb:
        start_pose = _perturb_pose(start_pose, rng, options.perturb_m, options.perturb_rad)
    grip0 = (
        np.array([options.start_gripper] * last.gripper_dims)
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
    return start_pose, grip0


def _commanded(task: Task, x0: Array, options: SimOptions, dt: float) -> tuple[Array, NDArray[np.int64]]:
    """The commanded motion from ``x0``: for the duration asked, a cycle's 20 s, else until arrival.

    A point skill or task runs until its commanded motion arrives; the arm gets half as
    long again plus 4 s (at most 60 s), the motion continued over that time.

    Raises:
        SimError: the runtime refuses the start.
    """
    is_cycle = task.skills[-1].is_cycle
    horizon = options.duration_s or (CYCLE_SECONDS if is_cycle else MAX_SECONDS)
    n_steps = round(horizon / dt)
    try:
        if options.duration_s is not None or is_cycle:
            return commanded_motion(task, x0, dt, n_steps)
        commanded, commanded_active = commanded_motion(task, x0, dt, n_steps, after_arrival=0)
        n_steps = min(n_steps, round((1.5 * (len(commanded) - 1) * dt + 4.0) / dt))
        more = n_steps - (len(commanded) - 1)
        if more > 0:
            tail, tail_act = commanded_motion(
                task, commanded[-1], dt, more, active0=int(commanded_active[-1]),
                since0=since_switch(commanded_active, dt),
            )
            commanded = np.concatenate([commanded, tail[1:]])
            commanded_active = np.concatenate([commanded_active[:-1], tail_act])
    except ModelError as exc:
        raise SimError(
            f"{task.name}: the runtime refuses the start {np.round(x0, 4).tolist()}: {exc}"
        ) from None
    return commanded, commanded_active


def _start_opening(plan: RunPlan) -> float:
    """The fingers' start opening: the start gripper value within the hand's range, else half open."""
    if plan.gripper_dims:
        return float(np.clip(plan.gripper0[0], 0.0, Panda.MAX_OPENING))
    return Panda.MAX_OPENING / 2


def _after_push(plan: RunPlan, loop: ControlLoop) -> list[Array]:
    """For each push, the runtime's rollout from the state at the push's end until the next push."""
    dt, last_k, rec = plan.dt, loop.last_k, loop.rec
    out: list[Array] = []
    for i, pu in enumerate(loop.pushes):
        k_end = min(last_k, round(pu.end_s / dt))
        k_next = round(loop.pushes[i + 1].start_s / dt) if i + 1 < len(loop.pushes) else last_k
        steps = max(0, k_next - k_end)
        try:
            since = since_switch(rec.active[: k_end + 1], dt)
            ref, _ = commanded_motion(
                plan.task, rec.state[k_end], dt, steps, active0=int(rec.active[k_end]), since0=since
            )
        except ModelError:
            ref = rec.state[k_end : k_end + 1]
        out.append(ref)
    return out


def _sim_run(plan: RunPlan, world: World, loop: ControlLoop, q0: Array, after_push: list[Array]) -> SimRun:
    """The :class:`SimRun` of a finished loop (its records cut after the last step run)."""
    rec, robot, last_k = loop.rec, world.robot, loop.last_k
    rec.active[last_k:] = rec.active[last_k - 1] if last_k > 0 else 0
    n = last_k + 1
    return SimRun(
        **rec.head(n),
        name=plan.task.name,
        kind=plan.kind,
        skills=[s.name for s in plan.task.skills],
        targets=[s.target for s in plan.task.skills],
        is_cycle=plan.task.skills[-1].is_cycle,
        gripper_dims=plan.gripper_dims,
        options=plan.options,
        dt=plan.dt,
        physics_dt=plan.physics_dt,
        t=np.arange(n, dtype=np.float64) * plan.dt,
        commanded=plan.commanded[:n],
        commanded_active=plan.commanded_active[:n],
        contacts=loop.contacts.events,
        pushes=loop.pushes,
        base=world.base,
        start_posture=q0,
        start_pose=plan.start_pose,
        comfort=robot.comfort.copy(),
        lower=robot.lower.copy(),
        upper=robot.upper.copy(),
        velocity_max=robot.velocity_max.copy(),
        torque_max=robot.torque_max.copy(),
        joint_names=list(robot.joint_names),
        scene=world.scene,
        door=world.door,
        door_urdf=world.door_urdf,
        table=world.table,
        plane=plan.plane,
        frames=loop.frames,
        frame_times=loop.frame_times,
        wall_s=loop.wall_s,
        refused=loop.refused,
        warnings=plan.warnings,
        switches=loop.switches,
        after_push=after_push,
    )


def since_switch(active: NDArray[np.int64], dt: float) -> float:
    """Seconds the last entry's skill has been active in a per-step record ``active`` of step ``dt``."""
    a = np.asarray(active).reshape(-1)
    if not len(a):
        return 0.0
    changed = np.flatnonzero(a != a[-1])
    first = int(changed[-1]) + 1 if len(changed) else 0
    return (len(a) - 1 - first) * dt


def commanded_motion(
    task: Task,
    x0: Array,
    dt: float,
    steps: int,
    after_arrival: int | None = None,
    active0: int = 0,
    since0: float = 0.0,
) -> tuple[Array, NDArray[np.int64]]:
    """The runtime's reactive rollout from ``x0`` (what :meth:`Task.rollout` computes, step for step).

    The loop is :meth:`Task.rollout`'s without a disturbance — ``advance`` then ``step``
    on the previous state, each skill with its start ramp from when it became active —
    so that it can stop ``after_arrival`` steps after the last skill arrived within 1 cm
    of its target (``None``: run all ``steps``), or continue a motion from its skill
    ``active0``, started ``since0`` seconds before; ``tests/sim/test_run.py`` checks it
    equals ``Task.rollout``.

    Returns:
        ``(states (n + 1, state_dim), active skill per state (n + 1,))``.
    """
    last = len(task.skills) - 1
    x = task.skills[0].state(x0)
    act = np.asarray(active0, dtype=np.int64)
    xs, acts = [x], []
    stop, since = steps, float(since0)
    for k in range(steps):
        before = int(act)
        act = task.advance(x, act)
        since = 0.0 if int(act) != before else since
        acts.append(int(act))
        x = task.step(x, dt, act, since)
        since += dt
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
