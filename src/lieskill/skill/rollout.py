"""Skills on the group: chart, body twist, and fixed-Δt rollouts (thesis eq. 3.20, 3.21).

A :class:`GroupField` couples a group G, a target x_H and a
:class:`~lieskill.skill.field.StableVectorField`. Rollouts integrate on the group,
``x_{t+1} = x_t · exp(Δt · ξ(x_t))`` with ξ the body twist, so states never leave
it (no renormalisation drift).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, TypeVar

import torch
from torch import Tensor

from lieskill.errors import ModelError
from lieskill.skill.field import StableVectorField
from lieskill.skill.ramp import StartRamp

__all__ = ["Disturbance", "GroupField", "Integrator", "RolloutResult", "closed_loop"]

Integrator = Literal["euler", "rk4"]
Disturbance = Callable[[int, Tensor], Tensor]
"""``disturbance(t, x) -> x'``: pushes the (measured) state at step t."""


@dataclass
class RolloutResult:
    """States of a rollout, (T+1, …, rep_dim) each, on the group.

    Attributes:
        desired: the desired states x_des the policy produced.
        measured: the states the robot was measured at (x_des after disturbances).
    """

    desired: Tensor
    measured: Tensor


_S = TypeVar("_S")


def closed_loop(
    x0: _S,
    steps: int,
    mode: Literal["open_loop", "reactive"],
    step: Callable[[_S, int], _S],
    measure: Callable[[int, _S], _S],
    stack: Callable[[list[_S]], _S],
) -> tuple[_S, _S]:
    """The execution loop of every rollout (thesis eq. 3.20 / 3.21): desired and measured states.

    ``open_loop`` (eq. 3.20) steps the plan from itself, ``x_des(t+1) = step(x_des(t))``;
    ``reactive`` (eq. 3.21) from the measured state ``x(t) = measure(t, x_des(t))``, so a
    push is corrected. The same loop runs the maths' rollouts (torch tensors,
    :meth:`GroupField.rollout`) and the runtime's (NumPy states, skills and tasks).

    Args:
        x0: the start state(s).
        steps: number of steps.
        mode: ``open_loop`` or ``reactive``.
        step: ``step(x, t)``: step t of the policy (from time ``t·Δt`` since the start) from state x.
        measure: the measured state at step t of a desired one (a push, or the identity).
        stack: stacks the list of states along a new first axis (``torch.stack``, ``np.stack``).

    Returns:
        ``(desired, measured)``, each of ``steps + 1`` states along the first axis.
    """
    des, meas = [x0], [measure(0, x0)]
    for t in range(steps):
        nxt = step(des[-1] if mode == "open_loop" else meas[-1], t)
        des.append(nxt)
        meas.append(measure(t + 1, nxt))
    return stack(des), stack(meas)


class GroupField:
    """A stable vector field at a target on a Lie group.

    Args:
        group: a :mod:`lieskill.lie` group (SE3, SE3×Rᵏ, SO3, Rⁿ).
        target: x_H in the group's storage layout.
        field: the chart-level field.
        evaluate: what computes ẏ̂ = svf(ŷ) in the rollouts (default: ``field`` itself);
            e.g. a :class:`~lieskill.skill.fast.CompiledField` of it, or a guarded one.
    """

    def __init__(
        self,
        group: object,
        target: Tensor,
        field: StableVectorField,
        evaluate: Callable[[Tensor], Tensor] | None = None,
    ) -> None:
        self.group = group
        self.target = target
        self.field = field
        self._evaluate: Callable[[Tensor], Tensor] = field if evaluate is None else evaluate
        if int(group.dim) != field.dim:  # type: ignore[attr-defined]
            raise ModelError(f"group dim {group.dim} != field dim {field.dim}")  # type: ignore[attr-defined]

    def chart(self, x: Tensor) -> Tensor:
        """ŷ = Log_{x_H}(x)."""
        return self.group.log_at(x, self.target.to(x.dtype))  # type: ignore[attr-defined, no-any-return]

    def from_chart(self, y: Tensor) -> Tensor:
        """The states x = Exp_{x_H}(ŷ) of chart points."""
        return self.group.exp_at(y, self.target.to(y.dtype))  # type: ignore[attr-defined, no-any-return]

    def chart_velocity(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """(ŷ, ẏ̂) at states x."""
        y = self.chart(x)
        return y, self._evaluate(y)

    def twist(self, x: Tensor) -> Tensor:
        """The body twist ξ (ẋ = x·ξ^) of the field at states x."""
        y, yd = self.chart_velocity(x)
        return self.group.chart_to_body(y, yd)  # type: ignore[attr-defined, no-any-return]

    def step(self, x: Tensor, dt: float, integrator: Integrator = "euler") -> Tensor:
        """One step of Δt.

        ``euler`` is the control law of eq. 3.20/3.21 on the group, ``x·exp(Δt·ξ(x))``.
        ``rk4`` integrates the chart ODE ``ẏ̂ = svf(ŷ)`` with classical Runge–Kutta
        and maps back with Exp_{x_H}: an accurate solution of the continuous field
        (for analysis: Euler's O(Δt) bias shifts a limit cycle's radius by about
        ω²Δt/2β in latent units).
        """
        if integrator == "euler":
            return self.group.compose(x, self.group.exp(dt * self.twist(x)))  # type: ignore[attr-defined, no-any-return]
        if integrator != "rk4":
            raise ModelError(f"integrator must be 'euler' or 'rk4', got {integrator!r}")
        f = self._evaluate
        y = self.chart(x)
        k1 = f(y)
        k2 = f(y + 0.5 * dt * k1)
        k3 = f(y + 0.5 * dt * k2)
        k4 = f(y + dt * k3)
        return self.from_chart(y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))

    def rollout(
        self,
        start: Tensor,
        dt: float,
        steps: int,
        mode: Literal["open_loop", "reactive"] = "open_loop",
        disturbance: Disturbance | None = None,
        integrator: Integrator = "euler",
        ramp: StartRamp | None = None,
    ) -> RolloutResult:
        """Roll the policy out for ``steps`` steps of ``dt``.

        Step t integrates ``[t·Δt, (t+1)·Δt]`` of the ramped motion ``ẋ = s(t)·ξ(x)``
        (``ramp``, default the field's :attr:`~lieskill.skill.field.StableVectorField.ramp`):
        the autonomous step of :meth:`~lieskill.skill.ramp.StartRamp.step_dt`.

        ``open_loop`` (eq. 3.20): the desired state is integrated from itself,
        ``x_des(t+1) = x_des(t)·exp(Δt·svf(x_des(t)))``; a disturbance moves the
        measured robot state but not the plan. ``reactive`` (eq. 3.21): it is
        integrated from the measured state, ``x_des(t+1) = x(t)·exp(Δt·svf(x(t)))``
        with ``x(t) = disturbance(t, x_des(t))``, so a push is corrected.
        """
        if mode not in ("open_loop", "reactive"):
            raise ModelError(f"rollout mode must be 'open_loop' or 'reactive', got {mode!r}")
        if dt <= 0 or steps < 0:
            raise ModelError(f"rollout needs dt > 0 and steps >= 0, got dt={dt}, steps={steps}")
        def measure(t: int, x: Tensor) -> Tensor:
            return x if disturbance is None else disturbance(t, x)

        r = self.field.ramp if ramp is None else ramp

        def step(x: Tensor, t: int) -> Tensor:
            return self.step(x, r.step_dt(t * dt, dt), integrator)

        with torch.no_grad():
            des, meas = closed_loop(start, steps, mode, step, measure, torch.stack)
        return RolloutResult(des, meas)
