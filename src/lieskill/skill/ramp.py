"""The start ramp: a skill starts from rest, as its demonstrations did, along the same path.

Demonstrations start at rest and accelerate; an autonomous field ``ẋ = ξ(x)`` moves at
full speed from its first instant, so its rollouts run ahead of the demos and arrive
early (by about the demos' acceleration time), and a robot would see a velocity step at
the start. The ramp scales the commanded velocity by the time since the skill started,

    ẋ(t) = s(t) · ξ(x(t)),    s(t) = 1 − exp(−(t/τ)²),    t ≥ 0,

so velocity and acceleration start at zero and s → 1 within about 2τ (s(2.15 τ) = 0.99).

A positive scalar gain changes the time along the path, not the path: the solution is the
autonomous one at the warped time ``w(t) = ∫₀ᵗ s = t − τ (√π / 2) erf(t/τ)``,
``x(t) = X(w(t))``. Because ``w`` is increasing and ``w(t) → ∞``, every guarantee of the
field carries over unchanged: the target stays the only fixed point, convergence from every
start, the limit cycle's orbit, det J (the flow is not touched). A push after the ramp meets
the autonomous field (s = 1). τ = 0 is no ramp (s ≡ 1).

Discrete control steps integrate ``[t, t + Δt]`` with the warped step ``w(t + Δt) − w(t)``
(:meth:`StartRamp.step_dt`): Euler steps of variable size along the same integral curves, so
a ramped rollout follows the field's own rollout to O(Δt). τ is fitted per point-attractor
skill from its training demos
(:func:`lieskill.stages.train.ramp.fit_start_ramp`) and recorded in the field spec
(``start_ramp``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lieskill.errors import ModelError

__all__ = ["MAX_START_RAMP_S", "StartRamp"]

MAX_START_RAMP_S = 3600.0
"""The longest ramp τ (s) a field spec may hold."""

_HALF_SQRT_PI = 0.5 * math.sqrt(math.pi)
_SERIES_BELOW = 1e-3
"""Below this t/τ, :meth:`StartRamp.warped` uses its series (the closed form cancels to rounding)."""


@dataclass(frozen=True)
class StartRamp:
    """``s(t) = 1 − exp(−(t/τ)²)`` on the time since a skill started (τ = 0: none).

    Attributes:
        tau: the ramp's time constant τ (s), 0 ≤ τ ≤ :data:`MAX_START_RAMP_S`.
    """

    tau: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tau) and 0.0 <= self.tau <= MAX_START_RAMP_S):
            raise ModelError(f"start ramp tau must be in [0, {MAX_START_RAMP_S:g}] s, got {self.tau}")

    @property
    def active(self) -> bool:
        """Whether the ramp changes anything (τ > 0)."""
        return self.tau > 0.0

    def gain(self, t: float) -> float:
        """s(t) ∈ [0, 1) for t ≥ 0 (1 without a ramp; times before the start count as the start)."""
        if not self.active:
            return 1.0
        u = max(float(t), 0.0) / self.tau
        return -math.expm1(-u * u)

    def warped(self, t: float) -> float:
        """``w(t) = ∫₀ᵗ s = t − τ (√π/2) erf(t/τ)``: the autonomous time reached at time t."""
        t = max(float(t), 0.0)
        if not self.active:
            return t
        u = t / self.tau
        if u < _SERIES_BELOW:  # t − τ(√π/2)erf(u) cancels: its series t·u²/3·(1 − 3u²/10)
            return t * u * u / 3.0 * (1.0 - 0.3 * u * u)
        return max(t - self.tau * _HALF_SQRT_PI * math.erf(u), 0.0)

    def warped_array(self, t: NDArray[np.floating]) -> NDArray[np.float64]:
        """:meth:`warped` of every entry of ``t``."""
        ts = np.maximum(np.asarray(t, dtype=np.float64), 0.0)
        if not self.active:
            return ts
        erf = np.vectorize(math.erf, otypes=[np.float64])
        u = ts / self.tau
        closed = np.maximum(ts - self.tau * _HALF_SQRT_PI * erf(u), 0.0)
        out: NDArray[np.float64] = np.where(u < _SERIES_BELOW, ts * u * u / 3.0 * (1.0 - 0.3 * u * u), closed)
        return out

    def step_dt(self, t: float, dt: float) -> float:
        """The autonomous step integrating ``[t, t + dt]``: ``w(t + dt) − w(t)`` (≤ dt, > 0 for dt > 0)."""
        if not self.active:
            return float(dt)
        return max(self.warped(t + dt) - self.warped(t), 0.0)
