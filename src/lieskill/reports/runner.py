"""The report runs the skill through the runtime's own code (issue 12: measure what the artifact runs).

:class:`Runner` wraps a :class:`lieskill.runtime.Skill` built in memory from the
trained model (the very class ``load_skill`` returns for a packaged artifact), with the
velocity limits the artifact will record: every step of the report is ``Skill.step``
(the step ``Skill.rollout`` takes). Nothing is patched on the way: where the field is not
finite the runtime refuses to command, and the report records the state as NaN (its
former loop replaced NaN velocities by 0, so a NaN in the runtime passed the report).
Chart conversions, det J and the chart velocity on slices use the group of the skill
and its compiled field.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from lieskill.errors import ModelError
from lieskill.runtime.skill import Skill, VelocityLimits
from lieskill.skill import StableVectorField
from lieskill.skill.rollout import closed_loop

__all__ = ["Runner"]

F64 = NDArray[np.float64]
Done = Callable[[F64], NDArray[np.bool_]]


class Runner:
    """Rollouts, steps, charts and Jacobians of one trained field at its target.

    Args:
        name: skill name.
        group: group spec (``se3``, ``se3xr1``, ``so3``, ``r2``, ...).
        chart: SE(3) chart (``decoupled`` or ``se3``).
        target: x_H in the group's storage.
        model: the trained chart-level field (eval mode).
        chunk: batch size of field evaluations on grids.
        limits: the command limits the artifact will record (``None``: the runtime's
            default for a manifest without limits).
        max_step: the longest step (s): a longer ``dt`` is taken as equal sub-steps of
            ``Skill.step`` (``None``: one step of ``dt``).
    """

    def __init__(
        self,
        name: str,
        group: str,
        chart: str,
        target: F64,
        model: StableVectorField,
        chunk: int = 4096,
        limits: VelocityLimits | None = None,
        max_step: float | None = None,
    ) -> None:
        self.model = model
        self.max_step = max_step
        self.dtype = next(model.parameters()).dtype
        manifest = {"kind": "skill", "name": name, "group": group, "chart": chart}
        tgt = np.asarray(target, dtype=np.float64)
        self.skill = Skill(name, manifest, model, tgt, dtype=self.dtype, velocity_limits=limits)
        self.group = self.skill.group
        self.cf = self.skill.compiled
        self.scale = model.scale.detach().to(self.dtype)
        self.chunk = chunk
        self.gname = group.lower()
        self._target = torch.from_numpy(self.skill.target)
        self.refused = 0
        """States at which the runtime refused to command (a non-finite field)."""

    def _t(self, a: F64) -> Tensor:
        return torch.as_tensor(np.asarray(a), dtype=self.dtype)

    def _chunked(self, fn: Callable[[Tensor], Tensor], y: F64) -> F64:
        t = self._t(y)
        with torch.no_grad():
            parts = [fn(t[i : i + self.chunk]) for i in range(0, max(t.shape[0], 1), self.chunk)]
        out: F64 = torch.cat(parts).double().numpy() if parts else np.zeros((0,))
        return out

    # -------------------------------------------------------------- charts
    def chart(self, x: F64) -> F64:
        """ŷ = Log_{x_H}(x) of states (…, rep) in float64 (non-finite states stay non-finite)."""
        a = np.asarray(x, dtype=np.float64)
        flat = torch.from_numpy(np.ascontiguousarray(a.reshape(-1, a.shape[-1])))
        with torch.no_grad():
            y = self.group.log_at(flat, self._target)
        out: F64 = y.numpy().reshape(*a.shape[:-1], -1)
        return out

    def from_chart(self, y: F64) -> F64:
        """States x = Exp_{x_H}(ŷ) of chart points (…, m) in float64."""
        a = np.asarray(y, dtype=np.float64)
        flat = torch.from_numpy(np.ascontiguousarray(a.reshape(-1, a.shape[-1])))
        with torch.no_grad():
            x = self.group.exp_at(flat, self._target)
        out: F64 = x.numpy().reshape(*a.shape[:-1], -1)
        return out

    # -------------------------------------------------------------- field
    def velocity(self, y: F64) -> F64:
        """Chart velocities ẏ̂ at chart points (N, m)."""
        return self._chunked(self.cf, y)

    def det(self, y: F64) -> F64:
        """The determinant of the normalised flow's Jacobian J_f at chart points (N, m), in double."""

        def one(c: Tensor) -> Tensor:
            _, J = self.cf.latent_and_jacobian(c * (1.0 / self.scale))
            out: Tensor = torch.linalg.det(J.double())
            return out

        return self._chunked(one, y)

    def latent(self, y: F64) -> F64:
        """Latent points z = f(ŷ) (N, m)."""
        return self._chunked(lambda c: self.cf.latent_and_jacobian(c * (1.0 / self.scale))[0].clone(), y)

    # -------------------------------------------------------------- rollouts
    def step(self, x: F64, dt: float, t: float | None = None) -> F64:
        """One control step of ``Skill.step`` for a batch (B, rep), at ``t`` s since the start (ramp).

        Non-finite states stay non-finite; a state where the runtime refuses to command
        (``ModelError``: the field is not finite there) becomes NaN and is counted in
        :attr:`refused` (the rest of the batch is stepped as usual).
        """
        out = np.full_like(x, np.nan)
        ok = np.flatnonzero(np.isfinite(x).all(axis=1))
        if not len(ok):
            return out
        n = 1 if self.max_step is None else max(1, math.ceil(dt / self.max_step - 1e-9))
        try:
            out[ok] = self._steps(x[ok], dt, n, t)
        except ModelError:
            for i in ok:
                try:
                    out[i] = self._steps(x[i : i + 1], dt, n, t)[0]
                except ModelError:
                    self.refused += 1
        return out

    def _steps(self, x: F64, dt: float, n: int, t: float | None) -> F64:
        for j in range(n):
            x = self.skill.step(x, dt / n, t=None if t is None else t + j * dt / n)
        return x

    def rollout(
        self, x0: F64, dt: float, steps: int, disturbance: Callable[[int, F64], F64] | None = None
    ) -> F64:
        """(steps+1, B, rep) states from x0 (B, rep), stepped by :meth:`step` (``Skill.step``).

        The loop is the runtime's own (:func:`~lieskill.skill.rollout.closed_loop`).

        The skill starts at x0: step t runs at ``t·dt`` seconds, with the start ramp, as
        ``Skill.rollout`` does.

        Without a disturbance the open-loop law (eq. 3.20, what ``Skill.rollout`` runs);
        with one the reactive law (eq. 3.21): the measured states
        ``disturbance(t, x_des(t))`` are stepped from and returned.
        """
        x = np.asarray(x0, dtype=np.float64)

        def step(y: F64, t: int) -> F64:
            return self.step(y, dt, t * dt)

        if disturbance is None:
            return closed_loop(x, steps, "open_loop", step, lambda t, y: y, np.stack)[0]
        push = disturbance

        def measure(t: int, y: F64) -> F64:
            return np.asarray(push(t, y), dtype=np.float64)

        return closed_loop(x, steps, "reactive", step, measure, np.stack)[1]

    def converge(self, x0: F64, dt: float, steps: int, done: Done | None = None, every: int = 25) -> F64:
        """The states after ``steps`` steps of ``Skill.step`` from x0 (no history kept; with the start ramp).

        Every ``every`` steps the states ``done`` reports converged are frozen ("converged
        within the horizon"), and so are states that became non-finite (they keep their
        non-finite value: they did not converge).
        """
        out = np.array(x0, dtype=np.float64, copy=True)
        active = np.arange(len(out))
        cur = out.copy()
        for k in range(steps):
            cur = self.step(cur, dt, k * dt)
            bad = ~np.isfinite(cur).all(axis=1)
            check = done is not None and (k + 1) % every == 0 and k + 1 < steps
            fin = (done(cur) if check and done is not None else np.zeros(len(cur), bool)) | bad
            if fin.any():
                out[active[fin]] = cur[fin]
                active, cur = active[~fin], cur[~fin]
                if not len(active):
                    return out
        out[active] = cur
        return out

    def pos_quat(self, x: F64) -> tuple[F64 | None, F64 | None]:
        """Positions (…, 3 or n) and quaternions (…, 4) of states (``None`` where the group has none)."""
        if self.gname.startswith("se3"):
            return x[..., :3], x[..., 3:7]
        if self.gname == "so3":
            return None, x
        return x, None
