"""The skill node's control core, free of ROS: safety checks, limits, switching and commands.

One :meth:`Controller.update` per control period turns the measured end-effector
pose into a command, the way the thesis deployed its skills (§5.4): the runtime's
body twist at the *measured* pose (reactive execution, eq. 3.21, so a push is
corrected), integrated over the horizon Δt into the next waypoint
``x·exp(Δt·ξ)``. Around it the checks that make it safe to leave running:

* **stops** (the command becomes zero at once, and the reason is kept for
  ``~status``): no pose, a pose older than ``tf_timeout``, a non-finite pose or a
  zero quaternion, a pose that jumps between two samples by more than the speed
  limit allows plus ``jump_linear``/``jump_angular``, a field the runtime refuses
  (:class:`lieskill.errors.ModelError`), ``~abort``;
* **velocity limits**: the runtime's (:meth:`lieskill.runtime.Skill.with_velocity_limits`:
  the whole command scaled by one factor, so the motion's path is kept), lowered by
  the node's parameters, never raised;
* **acceleration limits**: the change between two successive commands is scaled
  down (one factor for the whole change) to at most ``a·Δt`` per part; a stop is not
  ramped (zero at once: the robot's controller brakes);
* **a task** runs its skills in order with the runtime's switching rule
  (:meth:`lieskill.runtime.Task.advance` on the measured state);
* **retargeting** (:meth:`set_target`): the runtime's :meth:`~lieskill.runtime.Skill.retarget`;
  a task's skills all move by the one rigid motion that takes the chosen skill's
  trained target onto the new one, so the task keeps its shape.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from numpy.typing import ArrayLike

from lieskill.errors import ConfigError, ModelError
from lieskill.ros import geometry as G
from lieskill.runtime import Skill, Task, Velocity, VelocityLimits, operator_frame
from lieskill.runtime.fastchart import DecoupledChart

__all__ = ["ACTIVE", "STATES", "Command", "ControlSettings", "Controller", "Decision", "Measurement"]

Array = G.Array

STATES = ("idle", "running", "converged", "aborted", "error")
#: the states in which commands may be sent (``converged`` only with ``hold``)
ACTIVE = ("running", "converged")


@dataclass(frozen=True)
class ControlSettings:
    """How the controller runs (the node's parameters of the same names).

    Attributes:
        rate: control rate (Hz).
        tolerance: converged within this ‖Log_{x_H}(x)‖ (m and rad); ``None``: a
            task's last switch tolerance, else 0.01.
        hold: keep commanding at the target after converging.
        tf_timeout: the oldest pose (s) that is still used.
        jump_linear: the largest position change (m) between two samples beyond
            twice what the linear speed limit allows in their time apart.
        jump_angular: the same for the rotation (rad).
        acc_linear: ‖Δv‖/Δt limit (m/s²), ``None``: none.
        acc_angular: ‖Δω‖/Δt limit (rad/s²).
        acc_gripper: gripper rate change limit (units/s²).
        horizon: waypoint look-ahead Δt (s); ``None``: one control period.
        target_skill: a task's skill whose target the target frame gives.
        target_orientation: ``frame`` (the frame's pose) or ``operator`` (its position,
            z up, x away from the robot: :func:`lieskill.runtime.operator_frame`).
    """

    rate: float = 100.0
    tolerance: float | None = None
    hold: bool = True
    tf_timeout: float = 0.1
    jump_linear: float = 0.05
    jump_angular: float = 0.35
    acc_linear: float | None = 2.0
    acc_angular: float | None = 6.0
    acc_gripper: float | None = None
    horizon: float | None = None
    target_skill: int = 0
    target_orientation: str = "frame"


class Measurement(NamedTuple):
    """The end effector as measured.

    Attributes:
        pose: ``[x, y, z, qx, qy, qz, qw]`` in the base frame.
        stamp: when it was measured (s, the ROS clock).
        gripper: the measured gripper values, or ``None`` (the controller integrates
            its own commands then).
    """

    pose: Array
    stamp: float
    gripper: Array | None = None


class Command(NamedTuple):
    """One control period's command.

    Attributes:
        twist: body twist ``[v, ω]`` after the limits.
        gripper_rate: gripper rates after the limits (``k`` values).
        pose: the measured pose it was computed at.
        waypoint: the pose at time ``due``: ``pose·exp((due − stamp)·twist)`` (the thesis's
            Telemax scheme: the next waypoint, the measurement's age included).
        gripper: the gripper values at ``due``.
        stamp: the measurement's stamp.
        due: when the waypoint is to be reached: now + horizon.
    """

    twist: Array
    gripper_rate: Array
    pose: Array
    waypoint: Array
    gripper: Array
    stamp: float
    due: float


class Decision(NamedTuple):
    """What to publish after an update.

    Attributes:
        command: the command to send, or ``None``.
        stop: a stop happened now: send a zero twist (and a waypoint at the pose) once.
    """

    command: Command | None
    stop: bool


def _lower(a: float | None, b: float | None) -> float | None:
    if a is None:
        return b
    if b is None:
        return a
    return min(a, b)


class Controller:
    """A skill or a task, executed on measured poses.

    Args:
        program: a loaded :class:`~lieskill.runtime.Skill` or :class:`~lieskill.runtime.Task`
            of an SE(3) or SE(3) × Rᵏ group.
        settings: the control settings.
        velocity_limits: limits that lower the artifact's own (``None`` parts: keep it).
        gripper_start: the gripper values before a measurement (default: the first
            skill's target).

    Raises:
        ConfigError: a group the node cannot drive, a bad ``target_skill`` or ``gripper_start``.
    """

    def __init__(
        self,
        program: Skill | Task,
        settings: ControlSettings,
        velocity_limits: VelocityLimits | None = None,
        gripper_start: Sequence[float] | None = None,
    ) -> None:
        self.kind = "task" if isinstance(program, Task) else "skill"
        skills = list(program.skills) if isinstance(program, Task) else [program]
        for s in skills:
            if not s.group.name.startswith("se3"):
                raise ConfigError(
                    f"skill {s.name!r} is an {s.group.name} skill; the ROS node drives end-effector poses "
                    "(SE(3) and SE(3) × R skills)"
                )
        over = velocity_limits or VelocityLimits()
        self._trained = [
            s.with_velocity_limits(
                VelocityLimits(
                    _lower(s.velocity_limits.linear, over.linear),
                    _lower(s.velocity_limits.angular, over.angular),
                    _lower(s.velocity_limits.gripper, over.gripper),
                )
            )
            for s in skills
        ]
        self.name = program.name
        self.settings = settings
        if isinstance(program, Task):
            self._tolerances = list(program.tolerances)
            self.tolerance = settings.tolerance if settings.tolerance is not None else self._tolerances[-1]
        else:
            self.tolerance = settings.tolerance if settings.tolerance is not None else 0.01
            self._tolerances = [self.tolerance]
        if not 0 <= settings.target_skill < len(skills):
            raise ConfigError(
                f"parameter ~target_skill: {settings.target_skill} is not a skill of {self.name!r} "
                f"(allowed: 0 to {len(skills) - 1}: {[s.name for s in skills]})"
            )
        self.gripper_dims = skills[0].gripper_dims
        start = skills[0].target[7:] if gripper_start is None else np.asarray(gripper_start, dtype=np.float64)
        if start.shape != (self.gripper_dims,) or not np.isfinite(start).all():
            raise ConfigError(
                f"parameter ~gripper_start: {list(start)} does not fit {self.name!r}'s "
                f"{self.gripper_dims} gripper value(s)"
            )
        self._gripper_start = start
        self.period = 1.0 / settings.rate
        self.horizon = settings.horizon if settings.horizon is not None else self.period
        self._set_skills(list(self._trained))
        self.target_source = "trained"
        self._target_key: Array | None = None
        self.state = "idle"
        self.moving = False
        self.reason = ""
        self.since = 0.0
        self.step = 0
        self.active = 0
        self.switches = 0
        self._skill_t0, self._restart = 0.0, False
        self.changed = True
        self.distance: float | None = None
        self._zero = np.zeros(6 + self.gripper_dims)
        self._prev = self._zero.copy()
        self._prev_t: float | None = None
        self._last: Measurement | None = None
        self._grip = start.copy()
        self._x: Array | None = None

    # ------------------------------------------------------------------ program
    def _set_skills(self, skills: list[Skill]) -> None:
        self._task = Task(self.name, skills, self._tolerances)
        # the runtime's NumPy chart (what Skill.velocity uses) for the distances of decoupled-chart
        # skills: 0.02 ms instead of Skill.distance's 0.8 ms through torch, the same number
        self._charts = [
            DecoupledChart(sk.target) if str(sk.manifest.get("chart", "decoupled")) == "decoupled" else None
            for sk in skills
        ]

    def skill_distance(self, index: int, x: ArrayLike) -> float:
        """‖Log_{x_H}(x)‖ of skill ``index`` (:meth:`lieskill.runtime.Skill.distance`, in float64)."""
        xs = np.asarray(x, dtype=np.float64).reshape(-1)
        ch = self._charts[index]
        if ch is None:
            return float(self._task.skills[index].distance(xs))
        y, _ = ch.chart1(xs.tolist())
        return math.sqrt(sum(v * v for v in y))

    @property
    def skills(self) -> list[Skill]:
        """The skills as executed now (retargeted)."""
        return list(self._task.skills)

    @property
    def last_state(self) -> Array | None:
        """The last state a command was computed at (pose, then gripper values), or None."""
        return None if self._x is None else self._x.copy()

    @property
    def skill(self) -> Skill:
        """The active skill."""
        return self._task.skills[self.active]

    def set_target(self, pose: ArrayLike | None) -> bool:
        """Execute at a new target (``None``: the trained one); True when it changed.

        A task moves rigidly: every skill's target by the motion that takes skill
        ``target_skill``'s trained target onto ``pose``.

        Raises:
            ModelError: the pose is not 7 finite numbers with a unit quaternion.
        """
        if pose is not None:
            p = np.asarray(pose, dtype=np.float64).reshape(-1)
            if p.shape != (7,) or not G.is_valid_pose(p):
                raise ModelError(f"the target frame's pose {p.tolist()} is not a pose (7 finite numbers)")
            if self.settings.target_orientation == "operator":
                p = operator_frame(p[:3])
            p = np.concatenate([p[:3], p[3:] / np.linalg.norm(p[3:])])
            if self._target_key is not None:
                dp, da = G.pose_distance(p, self._target_key)
                if dp < 1e-6 and da < 1e-6:
                    return False
            anchor = self._trained[self.settings.target_skill].target[:7]
            T = G.compose(p, G.inverse(anchor))
            skills = [s.retarget(G.compose(T, s.target[:7])) for s in self._trained]
            self.target_source = "tf"
        else:
            if self._target_key is None:
                return False
            skills = list(self._trained)
            self.target_source = "trained"
            p = None
        self._set_skills(skills)
        self._target_key = p
        self.changed = True
        self._restart = self._restart or self.state == "converged"  # held at rest: start it again
        return True

    def warm_up(self) -> None:
        """Evaluate every skill once: the first query loads its kernel (hundreds of ms), not in a period."""
        for sk in self._trained:
            x = sk.target
            sk.velocity(x)
            sk.distance(x)
            if sk.is_cycle:
                self._x = x
                self.active = self._trained.index(sk)
                self.cycle_distance()
        self._x, self.active = None, 0

    # ------------------------------------------------------------------ transitions
    def start(self, now: float) -> tuple[bool, str]:
        """Start from the first skill (a no-op while running); returns (started, message)."""
        if self.moving:
            return False, f"already {self.state} ({self.skill.name})"
        self._set("running", "", now)
        self.moving = True
        self.step = 0
        self.active = 0
        self.switches = 0
        self._skill_t0, self._restart = now, False  # when the active skill started (its start ramp)
        self._prev = self._zero.copy()
        self._prev_t = None
        self._last = None
        self._x = None
        self._grip = self._gripper_start.copy()
        return True, f"running {self.kind} {self.name!r} from skill {self.skill.name!r}"

    def abort(self, now: float, reason: str = "~abort called") -> bool:
        """Stop (state ``aborted``); True when it was running."""
        if not self.moving:
            return False
        self._stop("aborted", reason, now)
        return True

    def fail(self, now: float, reason: str) -> bool:
        """Stop with an error (state ``error``); True when it was running."""
        if not self.moving:
            return False
        self._stop("error", reason, now)
        return True

    def _set(self, state: str, reason: str, now: float) -> None:
        self.state, self.reason, self.since, self.changed = state, reason, now, True

    def _stop(self, state: str, reason: str, now: float) -> Decision:
        self._set(state, reason, now)
        self.moving = False
        self._prev = self._zero.copy()
        self._prev_t = None
        return Decision(None, True)

    # ------------------------------------------------------------------ control
    def update(self, meas: Measurement | None, now: float, missing: str = "") -> Decision:
        """One control period.

        Args:
            meas: the latest measurement, or ``None`` when there is none.
            now: the current time (s, the clock of ``meas.stamp``).
            missing: why there is no measurement (for the stop's reason).

        Returns:
            The :class:`Decision`: a command, or a stop to send, or nothing (not running).
        """
        if not self.moving:
            return Decision(None, False)
        if meas is None:
            return self._stop("error", missing or "no end-effector pose", now)
        checked = self._checked(meas, now)
        if isinstance(checked, str):
            return self._stop("error", checked, now)
        pose, g = checked
        x = np.concatenate([pose, g])
        try:
            active, vel, dist = self._query(x, now)
        except ModelError as exc:
            return self._stop("error", f"the skill refused the pose: {exc}", now)
        # Skill.converged's rule (‖Log‖ ≤ tolerance, never for a limit cycle) on the distance at hand
        last = active == len(self._task.skills) - 1
        conv = last and not self._task.skills[active].is_cycle and dist <= self.tolerance
        if not math.isfinite(dist):
            return self._stop("error", "the distance to the target is not finite", now)
        if active != self.active:
            self.active = active
            self.switches += 1
            self.changed = True
        xi = self._limit_acceleration(np.concatenate([vel.twist, vel.gripper]), now)
        self.distance = dist
        self._last = Measurement(pose, meas.stamp, meas.gripper)
        self._x = x
        stop = self._transition(conv, dist, now)
        if stop is not None:
            return stop
        return Decision(self._command(meas, pose, g, xi, now), False)

    def _checked(self, meas: Measurement, now: float) -> tuple[Array, Array] | str:
        """The measured pose (unit quaternion) and gripper values, or why they cannot be used."""
        s = self.settings
        if not G.is_valid_pose(meas.pose):
            vals = np.round(np.asarray(meas.pose, dtype=np.float64), 4).tolist()
            return f"the end-effector pose is not finite or has a zero quaternion: {vals}"
        age = now - meas.stamp
        if age > s.tf_timeout:
            return f"stale end-effector pose: {age:.3f} s old (tf_timeout {s.tf_timeout:g} s)"
        pose = np.concatenate([meas.pose[:3], meas.pose[3:] / np.linalg.norm(meas.pose[3:])])
        jump = self._jump(pose, meas.stamp)
        if jump:
            return jump
        g = self._grip if meas.gripper is None else np.asarray(meas.gripper, dtype=np.float64).reshape(-1)
        if g.shape != (self.gripper_dims,) or not np.isfinite(g).all():
            return f"gripper values {np.asarray(g).tolist()} are not {self.gripper_dims} finite numbers"
        return pose, g

    def _query(self, x: Array, now: float) -> tuple[int, Velocity, float]:
        """The skill to run at state ``x`` (the runtime's switching rule), its velocity and distance.

        The velocity carries the skill's start ramp, averaged over the control period: the
        time since it became active (0 for a skill that becomes active now, for a held skill
        given a new target, and when the clock went back). A push does not restart it: the
        commands are continuous through it.

        Raises:
            ModelError: the runtime refuses the state.
        """
        active, n = self.active, len(self._task.skills)
        # the runtime's switching rule (Task.advance: on when ‖Log‖ ≤ the switch tolerance),
        # asked when the active skill may have arrived (it switches on nothing else)
        if active < n - 1 and self.skill_distance(active, x) <= 1.001 * self._tolerances[active] + 1e-9:
            active = int(self._task.advance(x, active))
        if active != self.active or self._restart or now < self._skill_t0:
            self._skill_t0, self._restart = now, False  # a new skill, a new target, the clock went back
        vel = self._task.skills[active].velocity(x, t=now - self._skill_t0, period=self.period)
        return active, vel, self.skill_distance(active, x)

    def _transition(self, conv: bool, dist: float, now: float) -> Decision | None:
        """``running`` ↔ ``converged``; the stop when converged without ``hold``, else None."""
        if self.state == "running" and conv:
            self._set("converged", "", now)
            if not self.settings.hold:
                return self._stop("converged", "", now)
        elif self.state == "converged" and dist > 2.0 * self.tolerance:
            self._set("running", f"moved away from the target ({dist:.4f} > 2 × {self.tolerance:g})", now)
        return None

    def _command(self, meas: Measurement, pose: Array, g: Array, xi: Array, now: float) -> Command:
        """The command of the limited twist ``xi``; integrates an unmeasured gripper, keeps ``xi``."""
        due = now + self.horizon
        h = max(due - meas.stamp, self.horizon)
        cmd = Command(
            twist=xi[:6],
            gripper_rate=xi[6:],
            pose=pose,
            waypoint=G.step_body(pose, xi[:6], h),
            gripper=g + h * xi[6:],
            stamp=meas.stamp,
            due=due,
        )
        if meas.gripper is None and self.gripper_dims:
            dt = self.period if self._prev_t is None else min(max(now - self._prev_t, 0.0), 2 * self.period)
            self._grip = g + dt * xi[6:]
        self._prev, self._prev_t = xi, now
        self.step += 1
        return cmd

    def _jump(self, pose: Array, stamp: float) -> str:
        """Why the pose jumped since the last sample ('' when it did not)."""
        last = self._last
        if last is None or stamp == last.stamp:
            return ""
        s = self.settings
        dt = max(stamp - last.stamp, 0.0)
        lim = self.skill.velocity_limits
        dp, da = G.pose_distance(pose, last.pose)
        allow_p = s.jump_linear + 2.0 * (lim.linear or 0.0) * dt
        allow_a = s.jump_angular + 2.0 * (lim.angular or 0.0) * dt
        if dp > allow_p or da > allow_a:
            return (
                f"pose jump: {dp:.3f} m and {da:.3f} rad between two samples {1000 * dt:.0f} ms apart "
                f"(allowed {allow_p:.3f} m, {allow_a:.3f} rad: jump_linear/jump_angular plus twice "
                "the speed limit)"
            )
        return ""

    def _limit_acceleration(self, xi: Array, now: float) -> Array:
        """Scale the change from the previous command to at most ``a·Δt`` per part (one factor)."""
        s = self.settings
        dt = (
            self.period
            if self._prev_t is None
            else min(max(now - self._prev_t, 0.5 * self.period), 2 * self.period)
        )
        d = xi - self._prev
        scale = 1.0
        for part, a, euclid in ((slice(0, 3), s.acc_linear, True), (slice(3, 6), s.acc_angular, True),
                                (slice(6, None), s.acc_gripper, False)):  # fmt: skip
            block = d[part]
            if a is None or block.size == 0:
                continue
            n = float(np.linalg.norm(block)) if euclid else float(np.abs(block).max())
            if n > a * dt:
                scale = min(scale, a * dt / n)
        out: Array = self._prev + scale * d
        return out

    # ------------------------------------------------------------------ status
    def cycle_distance(self) -> float | None:
        """A limit cycle's latent orbital distance at the last state (cycle radius 1; None for points).

        The report counts a state as on the cycle within 0.05 (``EvalSettings.tol_cycle``).
        """
        sk = self.skill
        if not sk.is_cycle or self._x is None:
            return None
        y = torch.as_tensor(sk.chart(self._x), dtype=sk.dtype)[None]
        with torch.no_grad():
            d = sk.model.lyapunov(y)
        return float(d.reshape(-1)[0])

    def status(self, now: float, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """The ``~status`` record (JSON-ready)."""
        sk = self.skill
        tgt = sk.target
        out: dict[str, Any] = {
            "state": self.state,
            "reason": self.reason,
            "since": self.since,
            "stamp": now,
            "artifact": self.name,
            "kind": self.kind,
            "skills": [s.name for s in self._task.skills],
            "skill": sk.name,
            "skill_index": self.active,
            "switches": self.switches,
            "step": self.step,
            "limit_cycle": sk.is_cycle,
            "distance": self.distance,
            "tolerance": self.tolerance,
            "target": [round(float(v), 6) for v in tgt],
            "target_source": self.target_source,
        }
        if self._last is not None:
            dp, da = G.pose_distance(self._last.pose, tgt[:7])
            out["position_error_m"], out["angle_error_rad"] = dp, da
        if self.gripper_dims and self._x is not None:
            out["gripper"] = [float(v) for v in self._x[7:]]
        cd = self.cycle_distance()
        if cd is not None and math.isfinite(cd):
            out["cycle_distance"] = cd
        if extra:
            out.update(extra)
        return out
