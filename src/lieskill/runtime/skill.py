"""A loaded skill: body twists, steps, rollouts (thesis eq. 3.20, 3.21) and retargeting (§5.4).

Poses are ``[x, y, z, qx, qy, qz, qw]`` (quaternions xyzw) in the target's
``frame_id``; for SE(3) × Rᵏ skills the state is the pose followed by the k
gripper values. Every method takes one state or a batch (any leading shape)
as anything :func:`numpy.asarray` accepts, and returns float64 NumPy arrays.
The hot path is :class:`lieskill.skill.fast.CompiledField` (no autograd); the
chart and twist conversions are those of :mod:`lieskill.lie`.
"""

from __future__ import annotations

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

__all__ = ["Disturbance", "Rollout", "Skill", "Velocity", "operator_frame"]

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
    """

    def __init__(
        self,
        name: str,
        manifest: dict[str, Any],
        model: StableVectorField,
        target: ArrayLike,
        dtype: torch.dtype = torch.float32,
        compiled: CompiledField | None = None,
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
        tgt = np.asarray(target, dtype=np.float64).reshape(-1)
        if tgt.shape[0] != self.group.rep_dim:
            raise ModelError(
                f"skill {name!r}: a target needs {self.group.rep_dim} numbers, got {tgt.shape[0]}"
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

    def __repr__(self) -> str:
        return f"Skill({self.name!r}, group={self.group.name!r}, target={np.round(self.target, 4).tolist()})"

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
        x = np.asarray(pose, dtype=np.float64)
        k = self.gripper_dims
        if x.ndim == 0 or not np.isfinite(x).all():
            raise ModelError(f"skill {self.name!r}: poses must be finite arrays, got {x!r}")
        if gripper is not None and k == 0:
            raise ModelError(f"skill {self.name!r} ({self.group.name}) has no gripper; drop gripper=")
        if x.shape[-1] == self.state_dim and gripper is None:
            return x
        if k and x.shape[-1] == 7:
            g = self.target[7:] if gripper is None else np.asarray(gripper, dtype=np.float64)
            try:
                g = np.broadcast_to(g, (*x.shape[:-1], k))
            except ValueError:
                raise ModelError(
                    f"skill {self.name!r}: gripper values of shape {g.shape} do not fit "
                    f"{k} gripper dims for poses of shape {x.shape}"
                ) from None
            return np.concatenate([x, g], axis=-1)
        raise ModelError(
            f"skill {self.name!r} ({self.group.name}): a state has {self.state_dim} numbers "
            f"({'[x, y, z, qx, qy, qz, qw]' if self.state_dim >= 7 else 'group storage'}"
            f"{f' + {k} gripper' if k else ''}), got shape {x.shape}"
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
        return self._fast.to_body(y, yd, r_rel)

    def _twist(self, x: Tensor) -> Tensor:
        """Body twists (N, m) at states (N, rep_dim) in ``self.dtype``."""
        if self._fast is not None:
            return torch.from_numpy(self._twist_fast(x.to(torch.float64).numpy())).to(self.dtype)
        with torch.no_grad():
            y = self.group.log_at(x, self._target)
            yd = self.compiled(y)
            return self.group.chart_to_body(y, yd)

    def _step(self, x: Tensor, dt: float) -> Tensor:
        with torch.no_grad():
            return self.group.compose(x, self.group.exp(dt * self._twist(x)))

    # ------------------------------------------------------------------ API
    def velocity(self, pose: ArrayLike, gripper: ArrayLike | None = None) -> Velocity:
        """The commanded body twist and gripper rate at one pose or a batch (thesis eq. 3.9).

        Args:
            pose: ``(..., 7)`` poses (or full states ``(..., state_dim)``).
            gripper: ``(..., k)`` gripper values (default: the target's).

        Returns:
            :class:`Velocity` ``(twist (..., 6), gripper (..., k))``.
        """
        xs = self.state(pose, gripper)
        if self._fast is not None and xs.ndim == 1:
            y1, rot = self._fast.chart1(xs.tolist())
            yd1 = self.compiled.velocity1(y1).tolist()
            xi1 = np.array(self._fast.to_body1(y1, yd1, rot))
            n = xi1.shape[0] - self.gripper_dims
            return Velocity(xi1[:n], xi1[n:])
        if self._fast is not None:
            batch = xs.shape[:-1]
            xi = self._twist_fast(xs.reshape(-1, self.state_dim)).reshape(*batch, -1)
        else:
            x, batch = self._tensor(xs)
            xi = self._twist(x).to(torch.float64).numpy().reshape(*batch, -1)
        n = xi.shape[-1] - self.gripper_dims
        return Velocity(xi[..., :n], xi[..., n:])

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

    def step(self, pose: ArrayLike, dt: float, gripper: ArrayLike | None = None) -> Array:
        """One control step ``x·exp(Δt·ξ(x))`` (thesis eq. 3.20/3.21 on the group).

        Returns:
            The next state(s) ``(..., state_dim)``.
        """
        x, batch = self._tensor(self.state(pose, gripper))
        out: Array = self._step(x, float(dt)).to(torch.float64).numpy().reshape(*batch, -1)
        return out

    def rollout(
        self,
        start: ArrayLike,
        dt: float,
        steps: int,
        mode: Literal["open_loop", "reactive"] = "open_loop",
        disturbance: Disturbance | None = None,
        gripper: ArrayLike | None = None,
    ) -> Rollout:
        """Execute the skill for ``steps`` steps of ``dt`` from one start or a batch.

        ``open_loop`` (eq. 3.20): ``x_des(t+1) = x_des(t)·exp(Δt·ξ(x_des(t)))``; a
        disturbance moves the measured state, not the plan. ``reactive`` (eq. 3.21):
        ``x_des(t+1) = x(t)·exp(Δt·ξ(x(t)))`` with ``x(t) = disturbance(t, x_des(t))``,
        so a push is corrected.

        Args:
            start: start pose(s) ``(..., 7)`` or state(s).
            dt: step (s), > 0.
            steps: number of steps, ≥ 0.
            mode: ``open_loop`` or ``reactive``.
            disturbance: ``fn(t, x) -> x'`` on NumPy states (``None``: x' = x).
            gripper: start gripper values (default: the target's).

        Returns:
            :class:`Rollout` with ``(steps + 1, ..., state_dim)`` arrays.
        """
        if mode not in ("open_loop", "reactive"):
            raise ModelError(f"rollout mode must be 'open_loop' or 'reactive', got {mode!r}")
        if not dt > 0 or steps < 0:
            raise ModelError(f"rollout needs dt > 0 and steps >= 0, got dt={dt}, steps={steps}")
        x0 = self.state(start, gripper)
        batch = x0.shape[:-1]

        def measure(t: int, x: Array) -> Array:
            if disturbance is None:
                return x
            m = np.asarray(disturbance(t, x.reshape(*batch, -1)), dtype=np.float64)
            return m.reshape(-1, self.state_dim)

        des = [x0.reshape(-1, self.state_dim)]
        meas = [measure(0, des[0])]
        for t in range(steps):
            src = des[-1] if mode == "open_loop" else meas[-1]
            xt, _ = self._tensor(src)
            nxt = self._step(xt, float(dt)).to(torch.float64).numpy()
            des.append(nxt)
            meas.append(measure(t + 1, nxt))
        shape = (steps + 1, *batch, self.state_dim)
        return Rollout(np.stack(des).reshape(shape), np.stack(meas).reshape(shape))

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
        return Skill(self.name, self.manifest, self.model, p, self.dtype, self.compiled)
