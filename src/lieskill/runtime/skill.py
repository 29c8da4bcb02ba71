"""A loaded skill: body twists, steps, rollouts (thesis eq. 3.20, 3.21) and retargeting (§5.4).

Poses are ``[x, y, z, qx, qy, qz, qw]`` (quaternions xyzw) in the target's
``frame_id``; for SE(3) × Rᵏ skills the state is the pose followed by the k
gripper values. Every method takes one state or a batch (any leading shape)
as anything :func:`numpy.asarray` accepts, and returns float64 NumPy arrays.
The hot path is :class:`lieskill.skill.fast.CompiledField` (no autograd); the
chart and twist conversions are those of :mod:`lieskill.lie`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Literal, NamedTuple

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import Tensor

from lieskill.errors import ArtifactError, ModelError
from lieskill.lie import LieGroup, group_from_spec, matrix_to_quat
from lieskill.runtime.fastchart import DecoupledChart
from lieskill.skill import FieldSpec, StableVectorField
from lieskill.skill.fast import CompiledField
from lieskill.skill.ramp import StartRamp
from lieskill.skill.rollout import closed_loop

__all__ = [
    "DEFAULT_VELOCITY_LIMITS",
    "Disturbance",
    "Rollout",
    "Skill",
    "Velocity",
    "VelocityLimits",
    "check_dt",
    "operator_frame",
]

Array = NDArray[np.float64]
Disturbance = Callable[[int, Array], ArrayLike]
"""``disturbance(t, x) -> x'``: the measured state at step t given the desired one (a push)."""


class Velocity(NamedTuple):
    """What a skill commands at a state.

    Attributes:
        twist: body twist ``[v, ω]`` (``ẋ = x·ξ^``, 6 numbers for SE(3) skills; the
            group's tangent for SO3/Rⁿ skills), ``(..., 6)``.
        gripper: gripper rates ``(..., k)`` (``k = 0`` without a gripper).
    """

    twist: Array
    gripper: Array


class Rollout(NamedTuple):
    """States of a rollout, ``(steps + 1, ..., state_dim)`` each.

    Attributes:
        desired: the states the policy commanded (x_des).
        measured: the robot's states (x_des after the disturbance).
    """

    desired: Array
    measured: Array


class VelocityLimits(NamedTuple):
    """The largest command a skill sends (``None``: no limit on that part).

    Attributes:
        linear: ‖v‖ in m/s (an Rⁿ skill: ‖ẋ‖ in its units per second).
        angular: ‖ω‖ in rad/s.
        gripper: the largest |ṙ_j| of the gripper rates, in gripper units per second.
    """

    linear: float | None = None
    angular: float | None = None
    gripper: float | None = None


#: Limits for manifests written before limits were recorded: a Franka Panda's
#: Cartesian limits (1.7 m/s, 2.5 rad/s) for SE(3)/SO(3) skills; no limit where the
#: units are unknown (gripper values, Rⁿ coordinates).
DEFAULT_VELOCITY_LIMITS = VelocityLimits(linear=1.7, angular=2.5, gripper=None)


def check_dt(dt: object) -> float:
    """``dt`` as a float, refused unless it is a finite positive number of seconds.

    Raises:
        ModelError: ``dt`` is not a number, not finite, zero or negative.
    """
    try:
        v = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ModelError(f"dt must be a number of seconds, got {dt!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ModelError(f"dt must be a finite positive number of seconds, got {dt!r}")
    return v


def _time(t: object) -> float:
    """A time since the skill started (s), refused unless finite (negative counts as the start)."""
    try:
        v = float(t)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ModelError(f"t (seconds since the skill started) must be a number, got {t!r}") from None
    if not math.isfinite(v):
        raise ModelError(f"t (seconds since the skill started) must be finite, got {t!r}")
    return v


def _check_steps(steps: object) -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise ModelError(f"steps must be a non-negative integer, got {steps!r}")
    return int(steps)


def operator_frame(position: ArrayLike, robot: ArrayLike = (0.0, 0.0, 0.0)) -> Array:
    """The target frame an operator picks in a 3-D view (thesis §5.4): z up, x away from the robot.

    Args:
        position: the picked point ``[x, y, z]`` (robot base frame).
        robot: the robot base position; x points horizontally from it to the point
            (world x when the point is straight above it).

    Returns:
        The pose ``[x, y, z, qx, qy, qz, qw]``.
    """
    p = np.asarray(position, dtype=np.float64).reshape(3)
    d = p - np.asarray(robot, dtype=np.float64).reshape(3)
    d[2] = 0.0
    n = float(np.linalg.norm(d))
    x = d / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    z = np.array([0.0, 0.0, 1.0])
    y = np.cross(z, x)
    R = torch.from_numpy(np.stack([x, y, z], axis=1))
    q = matrix_to_quat(R).numpy()
    return np.concatenate([p, q])


def _group(name: str, chart: str) -> LieGroup:
    try:
        if name.lower().startswith("se3"):
            return group_from_spec(name, chart=chart)
        return group_from_spec(name)
    except ValueError as exc:
        raise ArtifactError(f"the artifact's group {name!r} is unknown to this runtime ({exc})") from None


class Skill:
    """A stable vector field at a target on its group, ready to execute.

    Build it with :func:`lieskill.runtime.load_skill`.

    Args:
        name: skill name.
        manifest: the verified manifest.
        model: the field (weights loaded, eval mode).
        target: x_H in the group's storage (rep_dim,).
        dtype: evaluation dtype (float32 for control loops, float64 for analysis).
        compiled: a compiled field to share (retargeted copies reuse it).
        velocity_limits: the command limits (default: the manifest's ``limits``, or
            :data:`DEFAULT_VELOCITY_LIMITS` for a manifest without them).
    """

    def __init__(
        self,
        name: str,
        manifest: dict[str, Any],
        model: StableVectorField,
        target: ArrayLike,
        dtype: torch.dtype = torch.float32,
        compiled: CompiledField | None = None,
        velocity_limits: VelocityLimits | None = None,
    ) -> None:
        self.name = name
        self.manifest = manifest
        self.model = model
        self.dtype = dtype
        self.group = _group(str(manifest["group"]), str(manifest.get("chart", "decoupled")))
        if self.group.dim != model.dim:
            raise ArtifactError(
                f"skill {name!r}: group {self.group.name} has {self.group.dim} dims, the network {model.dim}"
            )
        gname = self.group.name
        self._quat = slice(3, 7) if gname.startswith("se3") else slice(0, 4) if gname == "so3" else None
        self._lin = slice(0, 3) if gname.startswith("se3") else slice(0, 0) if gname == "so3" else slice(None)
        self._ang = slice(3, 6) if gname.startswith("se3") else slice(0, 3) if gname == "so3" else slice(0, 0)
        self._grip = slice(6, None) if gname.startswith("se3") else slice(0, 0)
        tgt = np.asarray(target, dtype=np.float64).reshape(-1)
        if tgt.shape[0] != self.group.rep_dim:
            raise ModelError(
                f"skill {name!r}: a target needs {self.group.rep_dim} numbers, got {tgt.shape[0]}"
            )
        self._check_quaternions(tgt, "target")
        self.velocity_limits = (
            velocity_limits if velocity_limits is not None else _manifest_limits(manifest, name)
        )
        self._target64 = self.group.normalize(torch.from_numpy(tgt))
        self._target = self._target64.to(dtype)
        self.compiled = compiled if compiled is not None else CompiledField(model, dtype=dtype)
        self.gripper_dims = self.group.rep_dim - 7 if self.group.name.startswith("se3xr") else 0
        self.is_cycle = model.spec.primitive == "limit_cycle"
        decoupled = self.group.name.startswith("se3") and str(manifest.get("chart")) == "decoupled"
        self._fast = DecoupledChart(tgt) if decoupled else None

    # ------------------------------------------------------------------ properties
    @property
    def target(self) -> Array:
        """x_H in the group's storage (pose, then gripper values)."""
        out: Array = self._target64.numpy().copy()
        return out

    @property
    def state_dim(self) -> int:
        """Numbers per state (7 for SE(3), 7 + k with a gripper)."""
        return int(self.group.rep_dim)

    @property
    def spec(self) -> FieldSpec:
        """The network's field spec."""
        return self.model.spec

    @property
    def ramp(self) -> StartRamp:
        """The start ramp every execution applies (``field_spec.start_ramp``; τ = 0: none)."""
        return self.model.ramp

    def __repr__(self) -> str:
        return f"Skill({self.name!r}, group={self.group.name!r}, target={np.round(self.target, 4).tolist()})"

    @property
    def state_description(self) -> str:
        """What one state holds, in words (for messages): e.g. ``7 numbers x,y,z,qx,qy,qz,qw``."""
        if self.group.name.startswith("se3"):
            extra = f" + {self.gripper_dims} gripper" if self.gripper_dims else ""
            return f"7 numbers x,y,z,qx,qy,qz,qw{extra}"
        if self.group.name == "so3":
            return "4 numbers qx,qy,qz,qw (a unit quaternion)"
        return f"{self.state_dim} numbers (an {self.group.name} point)"

    def with_velocity_limits(self, limits: VelocityLimits) -> Skill:
        """The same skill commanding at most ``limits`` (``VelocityLimits()``: no limit)."""
        return Skill(self.name, self.manifest, self.model, self.target, self.dtype, self.compiled, limits)

    def _check_quaternions(self, x: Array, what: str) -> None:
        """Refuse zero (or vanishing, ‖q‖ < 1e-6) quaternions, naming the first bad state."""
        if self._quat is None:
            return
        n = np.linalg.norm(x[..., self._quat], axis=-1)
        bad = ~(n >= 1e-6)
        if bad.any():
            idx = np.argwhere(bad)[0].tolist() if x.ndim > 1 else []
            at = f" (state {tuple(idx) if len(idx) > 1 else idx[0]})" if idx else ""
            raise ModelError(
                f"skill {self.name!r}: {what}{at} has a zero quaternion (‖q‖ = {float(n[bad].flat[0]):.3g}); "
                "an orientation needs a unit quaternion qx,qy,qz,qw, e.g. 0,0,0,1"
            )

    def _saturate(self, xi: Array) -> Array:
        """Scale each command vector down (never up) until it is within :attr:`velocity_limits`.

        The whole vector (v, ω, gripper) is multiplied by one factor s ∈ (0, 1], the
        smallest that meets every limit, so the direction of the command is kept:
        the limited field s(x)·ξ(x) has the same integral curves as ξ (a positive
        rescaling only changes the speed along them), hence the same attractor,
        the same basin and the same Lyapunov function V (V̇ is multiplied by s > 0).
        Only the timing changes, and only where the field is faster than the limits.

        Raises:
            ModelError: the field is not finite at a state (far outside its domain).
        """
        if not np.isfinite(xi).all():
            row = int(np.argwhere(~np.isfinite(xi).all(axis=-1))[0][0]) if xi.ndim > 1 else 0
            raise ModelError(
                f"skill {self.name!r}: the field is not finite at state {row} (a state far outside "
                "the skill's range, or numbers too large for its dtype); give states near the task"
            )
        lim = self.velocity_limits
        if xi.ndim == 1:
            return np.array(self._saturate1([float(v) for v in xi]))
        scale = np.ones(xi.shape[:-1])
        for part, bound, norm in (
            (self._lin, lim.linear, True),
            (self._ang, lim.angular, True),
            (self._grip, lim.gripper, False),
        ):
            block = xi[..., part]
            if bound is None or block.shape[-1] == 0:
                continue
            size = np.linalg.norm(block, axis=-1) if norm else np.abs(block).max(axis=-1)
            scale = np.minimum(scale, np.where(size > bound, bound / np.maximum(size, 1e-300), 1.0))
        if (scale < 1.0).any():
            xi = xi * scale[..., None]
        return xi

    def _saturate1(self, xi: list[float]) -> list[float]:
        """:meth:`_saturate` of one command in plain floats (the single-query hot path)."""
        if not all(math.isfinite(v) for v in xi):
            raise ModelError(
                f"skill {self.name!r}: the field is not finite at this state (a state far outside the "
                "skill's range, or numbers too large for its dtype); give states near the task"
            )
        lim = self.velocity_limits
        scale = 1.0
        for part, bound, norm in (
            (self._lin, lim.linear, True),
            (self._ang, lim.angular, True),
            (self._grip, lim.gripper, False),
        ):
            block = xi[part]
            if bound is None or not block:
                continue
            size = math.sqrt(sum(v * v for v in block)) if norm else max(abs(v) for v in block)
            if size > bound:
                scale = min(scale, bound / size)
        return xi if scale == 1.0 else [v * scale for v in xi]

    # ------------------------------------------------------------------ states
    def state(self, pose: ArrayLike, gripper: ArrayLike | None = None) -> Array:
        """Return the full states ``(..., state_dim)`` of poses and gripper values.

        Args:
            pose: ``(..., 7)`` poses, or already full states ``(..., state_dim)``.
            gripper: ``(..., k)`` gripper values; default: the target's (a
                skill with a gripper then commands no gripper motion).

        Raises:
            ModelError: wrong sizes or non-finite numbers.
        """
        try:
            x = np.asarray(pose, dtype=np.float64)
        except (TypeError, ValueError):
            raise ModelError(f"skill {self.name!r}: poses must be arrays of numbers, got {pose!r}") from None
        k = self.gripper_dims
        if x.ndim == 0 or not np.isfinite(x).all():
            raise ModelError(f"skill {self.name!r}: poses must be finite arrays, got {x!r}")
        if gripper is not None and k == 0:
            raise ModelError(f"skill {self.name!r} ({self.group.name}) has no gripper; drop gripper=")
        if x.shape[-1] == self.state_dim and gripper is None:
            self._check_quaternions(x, "pose")
            return x
        if k and x.shape[-1] == 7:
            self._check_quaternions(x, "pose")
            g = self.target[7:] if gripper is None else np.asarray(gripper, dtype=np.float64)
            if not np.isfinite(g).all():
                raise ModelError(f"skill {self.name!r}: gripper values must be finite, got {g!r}")
            try:
                g = np.broadcast_to(g, (*x.shape[:-1], k))
            except ValueError:
                raise ModelError(
                    f"skill {self.name!r}: gripper values of shape {g.shape} do not fit "
                    f"{k} gripper dims for poses of shape {x.shape}"
                ) from None
            return np.concatenate([x, g], axis=-1)
        raise ModelError(
            f"skill {self.name!r} ({self.group.name}): a state has {self.state_description}, "
            f"got shape {x.shape}"
        )

    def _tensor(self, x: Array) -> tuple[Tensor, tuple[int, ...]]:
        t = torch.from_numpy(np.ascontiguousarray(x)).to(self.dtype)
        batch = tuple(t.shape[:-1])
        return self.group.normalize(t.reshape(-1, self.state_dim)), batch

    def _twist_fast(self, xs: Array) -> Array:
        """Body twists (N, m) float64 at states (N, rep_dim) through the NumPy decoupled chart."""
        assert self._fast is not None
        y, r_rel = self._fast.chart(xs)
        yd = self.compiled(torch.from_numpy(y).to(self.dtype)).to(torch.float64).numpy()
        return self._saturate(self._fast.to_body(y, yd, r_rel))

    def _twist(self, x: Tensor) -> Tensor:
        """Body twists (N, m) at states (N, rep_dim) in ``self.dtype``."""
        if self._fast is not None:
            return torch.from_numpy(self._twist_fast(x.to(torch.float64).numpy())).to(self.dtype)
        with torch.no_grad():
            y = self.group.log_at(x, self._target)
            yd = self.compiled(y)
            xi = self.group.chart_to_body(y, yd).to(torch.float64).numpy()
            return torch.from_numpy(self._saturate(xi)).to(self.dtype)

    def _step(self, x: Tensor, dt: float) -> Tensor:
        with torch.no_grad():
            return self.group.compose(x, self.group.exp(dt * self._twist(x)))

    # ------------------------------------------------------------------ API
    def velocity(
        self,
        pose: ArrayLike,
        gripper: ArrayLike | None = None,
        t: float | None = None,
        period: float | None = None,
    ) -> Velocity:
        """The commanded body twist and gripper rate at one pose or a batch (thesis eq. 3.9).

        The field's twist, scaled down where it exceeds :attr:`velocity_limits`
        (direction kept, see :meth:`_saturate`), times the start ramp s(t) at ``t``
        seconds since the skill started (:attr:`ramp`; ``None``: the field itself). A
        controller that holds each command for a ``period`` passes it: the gain is then
        the ramp's mean over ``[t, t + period]``, ``(w(t + period) − w(t)) / period``, so
        the commands integrate to what :meth:`rollout` computes at that step.

        Args:
            pose: ``(..., 7)`` poses (or full states ``(..., state_dim)``).
            gripper: ``(..., k)`` gripper values (default: the target's).
            t: time since the skill started (s), for the start ramp; ``None``: no ramp.
            period: how long the command is held (s), > 0; ``None``: the gain at ``t``.

        Returns:
            :class:`Velocity` ``(twist (..., 6), gripper (..., k))``.
        """
        xs = self.state(pose, gripper)
        gain = 1.0 if t is None else self._gain(_time(t), period)
        if self._fast is not None and xs.ndim == 1:
            y1, rot = self._fast.chart1(xs.tolist())
            yd1 = self.compiled.velocity1(y1).tolist()
            xi1 = np.array(self._saturate1(self._fast.to_body1(y1, yd1, rot)))
            if gain != 1.0:
                xi1 = xi1 * gain
            n = xi1.shape[0] - self.gripper_dims
            return Velocity(xi1[:n], xi1[n:])
        if self._fast is not None:
            batch = xs.shape[:-1]
            xi = self._twist_fast(xs.reshape(-1, self.state_dim)).reshape(*batch, -1)
        else:
            x, batch = self._tensor(xs)
            xi = self._twist(x).to(torch.float64).numpy().reshape(*batch, -1)
        if gain != 1.0:
            xi = xi * gain
        n = xi.shape[-1] - self.gripper_dims
        return Velocity(xi[..., :n], xi[..., n:])

    def _gain(self, t: float, period: float | None) -> float:
        if period is None:
            return self.ramp.gain(t)
        h = check_dt(period)
        return self.ramp.step_dt(t, h) / h

    def chart(self, pose: ArrayLike, gripper: ArrayLike | None = None) -> Array:
        """Chart coordinates ŷ = Log_{x_H}(x) (DESIGN "The method" 1)."""
        x, batch = self._tensor(self.state(pose, gripper))
        with torch.no_grad():
            y = self.group.log_at(x, self._target)
        out: Array = y.to(torch.float64).numpy().reshape(*batch, -1)
        return out

    def distance(self, pose: ArrayLike, gripper: ArrayLike | None = None) -> Array:
        """‖Log_{x_H}(x)‖₂ (metres and radians, gripper units): the distance to the target."""
        out: Array = np.linalg.norm(self.chart(pose, gripper), axis=-1)
        return out

    def converged(
        self, pose: ArrayLike, tolerance: float, gripper: ArrayLike | None = None
    ) -> NDArray[np.bool_]:
        """Whether states are within ``tolerance`` of the target (never, for a limit cycle)."""
        d = self.distance(pose, gripper)
        if self.is_cycle:
            return np.zeros(d.shape, dtype=bool)
        out: NDArray[np.bool_] = d <= tolerance
        return out

    def step(
        self, pose: ArrayLike, dt: float, gripper: ArrayLike | None = None, t: float | None = None
    ) -> Array:
        """One control step ``x·exp(Δt·ξ(x))`` (thesis eq. 3.20/3.21 on the group).

        With ``t`` (seconds since the skill started) the step integrates ``[t, t + Δt]``
        of the ramped motion: Δt becomes the start ramp's warped step
        (:meth:`~lieskill.skill.ramp.StartRamp.step_dt`); ``None``: the field itself.

        Returns:
            The next state(s) ``(..., state_dim)``.

        Raises:
            ModelError: ``dt`` is not a finite positive number, ``t`` not a finite time, or
                a bad state.
        """
        h = check_dt(dt)
        if t is not None:
            h = self.ramp.step_dt(_time(t), h)
        x, batch = self._tensor(self.state(pose, gripper))
        out: Array = self._step(x, h).to(torch.float64).numpy().reshape(*batch, -1)
        return out

    def rollout(
        self,
        start: ArrayLike,
        dt: float,
        steps: int,
        mode: Literal["open_loop", "reactive"] = "open_loop",
        disturbance: Disturbance | None = None,
        gripper: ArrayLike | None = None,
        t0: float = 0.0,
    ) -> Rollout:
        """Execute the skill for ``steps`` steps of ``dt`` from one start or a batch.

        The skill started ``t0`` seconds before the first step (0: it starts now, at rest);
        step t integrates ``[t0 + tΔt, t0 + (t+1)Δt]`` of the ramped motion, the warped
        step ``h_t = w(t0 + (t+1)Δt) − w(t0 + tΔt)`` of the start ramp (:attr:`ramp`,
        :meth:`~lieskill.skill.ramp.StartRamp.step_dt`; ``h_t = Δt`` without one), so a
        rollout leaves its start at rest along the field's own path (to O(Δt)).

        ``open_loop`` (eq. 3.20): ``x_des(t+1) = x_des(t)·exp(h_t·ξ(x_des(t)))``; a
        disturbance moves the measured state, not the plan. ``reactive`` (eq. 3.21):
        ``x_des(t+1) = x(t)·exp(h_t·ξ(x(t)))`` with ``x(t) = disturbance(t, x_des(t))``,
        so a push is corrected.

        Args:
            start: start pose(s) ``(..., 7)`` or state(s).
            dt: step (s), finite and > 0.
            steps: number of steps, ≥ 0.
            mode: ``open_loop`` or ``reactive``.
            disturbance: ``fn(t, x) -> x'`` on NumPy states (``None``: x' = x).
            gripper: start gripper values (default: the target's).
            t0: seconds the skill has been running at the first step (re-planning a motion
                under way passes its elapsed time; the ramp is not restarted then).

        Returns:
            :class:`Rollout` with ``(steps + 1, ..., state_dim)`` arrays.
        """
        if mode not in ("open_loop", "reactive"):
            raise ModelError(f"rollout mode must be 'open_loop' or 'reactive', got {mode!r}")
        h, steps, start_t = check_dt(dt), _check_steps(steps), _time(t0)
        x0 = self.state(start, gripper)
        batch = x0.shape[:-1]

        def measure(t: int, x: Array) -> Array:
            if disturbance is None:
                return x
            m = np.asarray(disturbance(t, x.reshape(*batch, -1)), dtype=np.float64)
            return self.state(m).reshape(-1, self.state_dim)

        def step(src: Array, t: int) -> Array:
            xt, _ = self._tensor(src)
            out: Array = self._step(xt, self.ramp.step_dt(start_t + t * h, h)).to(torch.float64).numpy()
            return out

        des, meas = closed_loop(x0.reshape(-1, self.state_dim), steps, mode, step, measure, np.stack)
        shape = (steps + 1, *batch, self.state_dim)
        return Rollout(des.reshape(shape), meas.reshape(shape))

    def retarget(
        self, pose: ArrayLike, gripper: ArrayLike | None = None, robot: ArrayLike = (0.0, 0.0, 0.0)
    ) -> Skill:
        """The same skill executed at a new target frame (thesis §5.4).

        The chart at the target is left-invariant (``Log_{x_H}(x)`` depends on
        ``x_H⁻¹x`` only, for both SE(3) charts), so the skill is expressed in the
        target's frame and retargeting replaces x_H: every motion is carried along
        rigidly and the new target is the attractor.

        Args:
            pose: the new target ``[x, y, z, qx, qy, qz, qw]``, or a point ``[x, y, z]``
                (then :func:`operator_frame`: z up, x pointing away from the robot at
                the origin), or a full state.
            gripper: the target's gripper values (default: unchanged).
            robot: the robot base position a picked point's x axis points away from.

        Returns:
            A new :class:`Skill` sharing the network.
        """
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        if p.shape[0] == 3 and self.state_dim >= 7:
            p = operator_frame(p, robot)
        if self.gripper_dims and p.shape[0] == 7:
            g = self.target[7:] if gripper is None else np.asarray(gripper, dtype=np.float64).reshape(-1)
            p = np.concatenate([p, g])
        if p.shape[0] != self.state_dim or not np.isfinite(p).all():
            raise ModelError(
                f"skill {self.name!r}: a new target needs {self.state_dim} finite numbers "
                f"(or a point [x, y, z]), got {pose!r}"
            )
        self._check_quaternions(p, "the new target")
        return Skill(
            self.name, self.manifest, self.model, p, self.dtype, self.compiled, self.velocity_limits
        )


def _manifest_limits(manifest: dict[str, Any], name: str) -> VelocityLimits:
    """The manifest's ``limits`` (positive numbers, or null for none), else the defaults."""
    rec = manifest.get("limits")
    if rec is None:
        return DEFAULT_VELOCITY_LIMITS
    if not isinstance(rec, dict):
        raise ArtifactError(f"skill {name!r}: manifest.json 'limits' is not an object")
    out: dict[str, float | None] = {}
    for key in VelocityLimits._fields:
        v = rec.get(key)
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        ok = v is None or (number and math.isfinite(v) and v > 0)
        if not ok:
            raise ArtifactError(
                f"skill {name!r}: manifest.json limits.{key} = {v!r} is not a positive number (or null)"
            )
        out[key] = None if v is None else float(v)
    return VelocityLimits(**out)
