"""A run's closed loop (:class:`ControlLoop`): measure, ask the skill, command the joints, step the physics.

Every control step (``rate_hz``) the loop records the arm, asks the task for its
active skill and that skill's body twist at the measured pose, turns the twist into
joint velocities (:func:`lieskill.sim.control.dls_step`), starts a planned push, keeps
the door's latch, then runs ``substeps`` physics steps of the inverse-dynamics joint
loop (the module doc of :mod:`lieskill.sim.run` has the equations).
"""

from __future__ import annotations

import math
import time
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lieskill.errors import ModelError
from lieskill.runtime import Velocity
from lieskill.sim.control import ControlCommand, dls_step
from lieskill.sim.options import Push, PushSpec
from lieskill.sim.panda import Panda
from lieskill.sim.record import ContactEvent, RunPlan, StepRecord
from lieskill.sim.scene import BasePlacement
from lieskill.sim.world import World

__all__ = [
    "FEED_FORWARD",
    "ControlLoop",
    "PlannedPush",
    "plan_pushes",
    "point_mass",
    "push_acceleration",
]

Array = NDArray[np.float64]
Joints = tuple[Array, Array, Array, Array]  # q, q̇, finger positions, finger velocities

LATCH_TORQUE = 300.0
HINGE_FRICTION = 0.5
HANDLE_SPRING = 0.8
FEED_FORWARD = 1.0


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


class PlannedPush(NamedTuple):
    """A push as planned: when, which way the force goes, about which axis the torque turns."""

    onset: float
    direction: Array
    axis: Array


def plan_pushes(spec: PushSpec, first_default: float, rng: np.random.Generator) -> list[PlannedPush]:
    """Onsets, force directions (never downward unless given) and torque axes of the pushes."""
    out = []
    first = first_default
    for k in range(spec.count):
        d = rng.normal(size=3)
        d[2] = abs(d[2])
        a = rng.normal(size=3)
        if spec.direction is not None:
            d = np.asarray(spec.direction, dtype=np.float64)
        out.append(PlannedPush(first + k * spec.every_s, _unit(d), _unit(a)))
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


class ControlLoop:
    """One run's closed loop on the arm (module doc), and the state it carries from step to step.

    Args:
        world: the run's world, the arm at its start posture.
        plan: the run's plan.
        start: the start posture (the joint reference starts at it).
        pushes: the planned pushes (:func:`plan_pushes`).
    """

    def __init__(self, world: World, plan: RunPlan, start: Array, pushes: list[PlannedPush]) -> None:
        self.world, self.plan, self.planned = world, plan, pushes
        opts = plan.options
        self.rec = StepRecord.empty(plan.steps + 1, plan.gripper_dims)
        self.contacts = _Contacts(world.pb, world.client, world.robot, world.names, (world.door_id, 1))
        self.frames: list[NDArray[np.uint8]] = []
        self.frame_times: list[float] = []
        self._frame_every = max(1, plan.steps // opts.frames) if opts.frames else 0
        first_target = plan.task.skills[0].target[:3]
        self._cam = (
            _camera(world.pb, world.client, world.base, first_target, opts.frame_size)
            if opts.frames
            else None
        )
        self.pushes: list[Push] = []
        self.switches: list[tuple[str, float]] = [(plan.task.skills[0].name, 0.0)]
        self.refused: str | None = None
        self.last_k = plan.steps
        self.wall_s = 0.0
        self._act = np.zeros((), dtype=np.int64)
        self._g_cmd = plan.gripper0.copy()
        self._tau = np.zeros(7)
        self._qd_prev = np.zeros(7)
        self._q_ref = start.copy()
        self._wrench: tuple[Array, Array] | None = None
        self._push_end = -1.0
        self._latched = world.door is not None

    def run(self) -> None:
        """Run every control step, or up to the step at which the runtime refused to command."""
        wall0 = time.perf_counter()
        last = self.plan.steps
        for k in range(last + 1):
            t = k * self.plan.dt
            joints, pose, x = self._record(k, t)
            if k == last:
                break
            vel = self._query(k, t, x)
            if vel is None:
                break
            self._control(k, t, joints, pose, vel)
        self.wall_s = time.perf_counter() - wall0

    def _record(self, k: int, t: float) -> tuple[Joints, Array, Array]:
        """Measure the arm (and the door) at step ``k``: its joints, the hand's pose and the state x."""
        w, rec, k_grip = self.world, self.rec, self.plan.gripper_dims
        joints = w.robot.joints()
        q, qd, fq, _ = joints
        pose = w.robot.tcp_pose()
        x = np.concatenate([pose, self._g_cmd])
        rec.q[k], rec.qd[k], rec.state[k] = q, qd, x
        rec.gripper_cmd[k] = self._g_cmd[0] if k_grip else np.nan
        rec.opening[k] = float(fq.sum())
        rec.links[k] = w.robot.link_positions()
        rec.tau[k] = self._tau
        rec.latched[k] = self._latched
        if w.door is not None:
            rec.door_angle[k] = w.pb.getJointState(w.door_id, 0, physicsClientId=w.client)[0]
            rec.handle_angle[k] = w.pb.getJointState(w.door_id, 1, physicsClientId=w.client)[0]
        self.contacts.update(t)
        frames = self.plan.options.frames
        if (
            self._cam is not None
            and self._frame_every
            and k % self._frame_every == 0
            and len(self.frames) < frames
        ):
            self.frames.append(_frame(w.pb, w.client, self._cam, self.plan.options.frame_size))
            self.frame_times.append(t)
        return joints, pose, x

    def _query(self, k: int, t: float, x: Array) -> Velocity | None:
        """The active skill's velocity at x (switching skills by the task's rule); None: refused."""
        task, skills = self.plan.task, self.plan.task.skills
        try:
            new = int(task.advance(x, self._act))
            if new != int(self._act):
                self.switches.append((skills[new].name, t))
            self._act = np.asarray(new, dtype=np.int64)
            since = t - self.switches[-1][1]  # its start ramp, averaged over the control period
            vel = skills[int(self._act)].velocity(x, t=since, period=self.plan.dt)
        except ModelError as exc:
            self.refused = f"at t = {t:.2f} s the runtime refused to command: {exc}"
            self.last_k = k
            return None
        self.rec.active[k] = int(self._act)
        return vel

    def _control(self, k: int, t: float, joints: Joints, pose: Array, vel: Velocity) -> None:
        """Command step ``k``: joint velocities for the skill's twist, pushes, the door, the physics."""
        plan, robot, rec = self.plan, self.world.robot, self.rec
        dt, opts = plan.dt, plan.options
        q, _, fq, _ = joints
        R = Rotation.from_quat(pose[3:7]).as_matrix()
        V = np.concatenate([R @ vel.twist[:3], R @ vel.twist[3:6]])
        J = robot.jacobian(q, fq)
        cmdk = dls_step(
            J, V, q, robot.lower, robot.upper, robot.velocity_max, robot.comfort, opts.gains, opts.nullspace
        )
        rec.qd_cmd[k], rec.sigma_min[k], rec.vscale[k] = cmdk.qd, cmdk.sigma_min, cmdk.scale
        rec.limited[k] = cmdk.limited
        if plan.gripper_dims:
            self._g_cmd = np.clip(self._g_cmd + dt * vel.gripper, 0.0, Panda.MAX_OPENING)
        self._start_push(t, joints, J)
        if self.world.door is not None:
            self._hold_door(k)
        rec.torque_saturated[k] = self._physics(k, t, joints, cmdk)
        if self._wrench is not None and t + dt >= self._push_end - 1e-9:
            self._wrench = None

    def _start_push(self, t: float, joints: Joints, J: Array) -> None:
        """Start the push planned for ``t`` (none while one is on): its wrench and its record."""
        spec, robot = self.plan.options.pushes, self.world.robot
        for onset, direction, axis in self.planned:
            if abs(t - onset) < self.plan.dt / 2 and self._wrench is None:
                if spec.force_n is not None:
                    force = direction * spec.force_n
                else:
                    M = robot.mass_matrix(joints[0], joints[2])
                    kv = self.plan.options.gains.velocity_gain
                    a_lin = push_acceleration(spec.push_m, spec.duration_s, kv)
                    force = point_mass(J, M) @ (a_lin * direction)
                torque = axis * spec.torque_nm if spec.torque_nm is not None else np.zeros(3)
                self._wrench = (force, torque)
                self._push_end = t + spec.duration_s
                self.pushes.append(Push(t, spec.duration_s, force, torque))

    def _hold_door(self, k: int) -> None:
        """The latch holds the leaf until it opened or the lever turned half way; the lever springs back."""
        w, door = self.world, self.world.door
        assert door is not None
        pb = w.pb
        opened = self.rec.door_angle[k] > math.radians(0.5)
        self._latched = bool(not opened and self.rec.handle_angle[k] < 0.5 * door.twist_angle)
        pb.setJointMotorControl2(
            w.door_id,
            0,
            pb.VELOCITY_CONTROL,
            targetVelocity=0.0,
            force=LATCH_TORQUE if self._latched else HINGE_FRICTION,
            physicsClientId=w.client,
        )
        pb.setJointMotorControl2(
            w.door_id,
            1,
            pb.POSITION_CONTROL,
            targetPosition=0.0,
            force=HANDLE_SPRING,
            physicsClientId=w.client,
        )

    def _physics(self, k: int, t: float, joints: Joints, cmdk: ControlCommand) -> bool:
        """The physics steps of control step ``k`` under the joint torque loop; whether a torque saturated."""
        plan, robot, gains = self.plan, self.world.robot, self.plan.options.gains
        dt, h = plan.dt, plan.physics_dt
        opening = float(self._g_cmd[0]) if plan.gripper_dims else Panda.MAX_OPENING / 2
        ff = (cmdk.qd - self._qd_prev) / dt if k else np.zeros(7)  # the command's own acceleration
        self._qd_prev = cmdk.qd
        q, qd, fq, fqd = joints
        sat = False
        for s in range(plan.substeps):
            ts = t + s * h
            if s:
                q, qd, fq, fqd = robot.joints()
            ref = cmdk.qd + FEED_FORWARD * ff * (s * h)
            # the joint reference integrates the commanded velocities; its lead on the
            # measured joints is bounded (anti-windup), so a blocked hand pushes with a
            # bounded force and a pushed one is not dragged back by the controller's memory
            self._q_ref = q + np.clip(self._q_ref + h * ref - q, -gains.windup, gains.windup)
            qdd = FEED_FORWARD * ff + gains.velocity_gain * (ref - qd) + gains.stiffness * (self._q_ref - q)
            tau = robot.inverse_dynamics(q, qd, qdd, fq, fqd)
            sat = sat or bool(np.any(np.abs(tau) > robot.torque_max))
            self._tau = np.clip(tau, -robot.torque_max, robot.torque_max)
            robot.command(self._tau, opening)
            if self._wrench is not None and ts < self._push_end - 1e-9:
                self._apply_push(self._wrench)
                self.rec.push_on[k] = True
            self.world.pb.stepSimulation(physicsClientId=self.world.client)
        return sat

    def _apply_push(self, wrench: tuple[Array, Array]) -> None:
        """The push's force and torque on the tool centre point for the next physics step."""
        pb, robot, c = self.world.pb, self.world.robot, self.world.client
        tcp = robot.tcp_pose()[:3].tolist()
        pb.applyExternalForce(robot.id, robot.TCP, wrench[0].tolist(), tcp, pb.WORLD_FRAME, physicsClientId=c)
        pb.applyExternalTorque(robot.id, robot.TCP, wrench[1].tolist(), pb.WORLD_FRAME, physicsClientId=c)
