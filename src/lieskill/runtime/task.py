"""A task: its skills executed in order, switching when the active skill has converged.

Switching rule: at every step the active skill of a state moves on to the next
one when ``‖Log_{x_H}(x)‖ ≤ switch_tolerance`` of the active skill, checked on
the state the controller uses (the desired state open loop, the measured one
reactive); the last skill stays active. A limit-cycle skill never converges,
so it keeps running (put it last).
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lieskill.errors import ArtifactError, ModelError
from lieskill.runtime.skill import Array, Disturbance, Skill, _check_steps, check_dt
from lieskill.skill.rollout import closed_loop

__all__ = ["Task", "TaskRollout"]


class TaskRollout(NamedTuple):
    """States of a task rollout.

    Attributes:
        desired: ``(steps + 1, ..., state_dim)`` commanded states.
        measured: ``(steps + 1, ..., state_dim)`` robot states.
        active: ``(steps + 1, ...)`` index of the skill that produced each step
            (for the last entry: the skill that would run next).
    """

    desired: Array
    measured: Array
    active: NDArray[np.int64]


class Task:
    """Skills in order, each with its switching tolerance.

    Args:
        name: task name.
        skills: the skills in execution order (same group).
        tolerances: each skill's switching tolerance (> 0).
    """

    def __init__(self, name: str, skills: list[Skill], tolerances: list[float]) -> None:
        if not skills or len(skills) != len(tolerances):
            raise ArtifactError(f"task {name!r}: needs one switching tolerance per skill, and skills")
        dims = {s.state_dim for s in skills}
        if len(dims) != 1:
            raise ArtifactError(f"task {name!r}: its skills have different state sizes {sorted(dims)}")
        self.name = name
        self.skills = skills
        self.tolerances = [float(t) for t in tolerances]

    @property
    def state_dim(self) -> int:
        """Numbers per state."""
        return self.skills[0].state_dim

    def __repr__(self) -> str:
        return f"Task({self.name!r}, skills={[s.name for s in self.skills]})"

    def advance(self, x: ArrayLike, active: ArrayLike) -> NDArray[np.int64]:
        """The active skill indices after checking convergence of states ``x`` ``(..., state_dim)``."""
        xs = self.skills[0].state(x)
        act = np.array(np.broadcast_to(np.asarray(active, dtype=np.int64), xs.shape[:-1]))
        for i, (sk, tol) in enumerate(zip(self.skills[:-1], self.tolerances[:-1], strict=True)):
            sel = act == i
            if sel.any():
                done = sk.converged(xs[sel], tol)
                idx = np.flatnonzero(sel.reshape(-1))[done.reshape(-1)]
                act.reshape(-1)[idx] = i + 1
        return act

    def step(
        self, x: ArrayLike, dt: float, active: ArrayLike, since: ArrayLike | None = None
    ) -> Array:
        """One step of each state ``(..., state_dim)`` under its active skill index.

        Args:
            x: the states.
            dt: the step (s).
            active: each state's active skill index.
            since: seconds since each state's active skill started, for its start ramp
                (:meth:`Skill.step`'s ``t``); ``None``: the fields themselves.
        """
        dt = check_dt(dt)
        xs = self.skills[0].state(x)
        act = np.broadcast_to(np.asarray(active, dtype=np.int64), xs.shape[:-1])
        ts = None if since is None else np.broadcast_to(np.asarray(since, dtype=np.float64), act.shape)
        out = np.empty_like(xs)
        for i, sk in enumerate(self.skills):
            sel = act == i
            if not sel.any():
                continue
            if ts is None or not sk.ramp.active:
                out[sel] = sk.step(xs[sel], dt)
                continue
            for t in np.unique(ts[sel]):  # states that started this skill together step together
                same = sel & (ts == t)
                out[same] = sk.step(xs[same], dt, t=float(t))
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
    ) -> TaskRollout:
        """Run the task from one start or a batch (see :meth:`Skill.rollout` for the modes).

        Each skill starts with its start ramp when it becomes active: at the first step for
        the first skill (which has been running ``t0`` seconds then, 0: it starts now), at
        the switch for the next ones.

        Returns:
            :class:`TaskRollout` with the states and the active skill per step.
        """
        if mode not in ("open_loop", "reactive"):
            raise ModelError(f"rollout mode must be 'open_loop' or 'reactive', got {mode!r}")
        dt, steps = check_dt(dt), _check_steps(steps)
        x0 = self.skills[0].state(start, gripper)
        batch = x0.shape[:-1]

        def measure(t: int, x: Array) -> Array:
            if disturbance is None:
                return x
            return self.skills[0].state(np.asarray(disturbance(t, x), dtype=np.float64)).reshape(x.shape)

        acts = [np.zeros(batch, dtype=np.int64)]
        since = np.full(batch, float(t0))  # time since each state's active skill started (its ramp)

        def step(src: Array, _t: int) -> Array:
            nonlocal since
            before = acts[-1]
            acts[-1] = self.advance(src, before)  # the skill active at this step
            since = np.where(acts[-1] != before, 0.0, since)
            acts.append(acts[-1].copy())
            out = self.step(src, dt, acts[-2], since)
            since = since + dt
            return out

        des, meas = closed_loop(x0, steps, mode, step, measure, np.stack)
        acts[-1] = self.advance(des[-1] if mode == "open_loop" else meas[-1], acts[-1])
        return TaskRollout(des, meas, np.stack(acts))
