"""The start ramp's τ, fitted to a trained field and its training demos (``model.start_ramp: auto``).

The ramp (:class:`~lieskill.skill.ramp.StartRamp`) re-times the field's motion, never its path:
the ramped rollout from a start is the field's own rollout at the warped time
``w(t) = t − τ (√π/2) erf(t/τ)``. So one rollout per training demo, from the demo's first
state at a fine step, gives every candidate τ's rollout by interpolation at ``w(t)`` of the
demo's time stamps. τ is the candidate with the lowest median over the training demos of the
index-aligned RMS distance between rollout and demo, in the field's normalised chart
coordinates (ŷ / scale: positions, rotations and gripper on one footing):

    τ* = argmin_τ median_i sqrt(mean_t ‖(y_i^τ(t) − y_i(t)) / scale‖²),

over τ = c · T, T the demos' median duration and c in :data:`RAMP_GRID` (0 included, so a
skill whose demos do not start from rest gets no ramp; ties keep the shorter ramp). The
validation demos are not used: the report and model selection judge the result on them.
Training fits it for point attractors only: a limit cycle's index-aligned error over its
cycles is mostly phase, which a start ramp would absorb as a lag.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lieskill.skill import StableVectorField, StartRamp
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train.objective import demo_time_scale
from lieskill.stages.train.select import rollouts_from_starts

__all__ = ["RAMP_GRID", "RampFit", "fit_start_ramp"]

F64 = NDArray[np.float64]

RAMP_GRID = (0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3)
"""Candidate τ as shares of the demos' median duration (s(t) reaches 0.99 at 2.15 τ)."""
SUBSTEPS = 4
"""Rollout sub-steps per demo sample for the interpolation."""


@dataclass(frozen=True)
class RampFit:
    """The fitted ramp and the figure it minimised.

    Attributes:
        tau: τ (s); 0 when no ramp fits the demos better.
        error: the median index-aligned RMS distance (normalised chart units) at τ.
        error_without: the same without a ramp (τ = 0).
        grid: every candidate (τ in s, its error), in :data:`RAMP_GRID` order.
    """

    tau: float
    error: float
    error_without: float
    grid: tuple[tuple[float, float], ...]

    def to_dict(self) -> dict[str, object]:
        """Plain data for the train summary."""
        return {
            "tau_s": self.tau,
            "error": self.error,
            "error_without": self.error_without,
            "grid": [list(g) for g in self.grid],
        }


def _sample(path: F64, step: float, times: F64) -> F64:
    """``path`` (n, m), sampled every ``step`` s from 0, linearly interpolated at ``times``."""
    grid = np.arange(len(path), dtype=np.float64) * step
    return np.stack([np.interp(times, grid, path[:, j]) for j in range(path.shape[1])], axis=1)


def fit_start_ramp(net: StableVectorField, data: SkillData, demos: list[int]) -> RampFit:
    """τ of the start ramp that best re-times ``net``'s rollouts onto the demos ``demos`` (module docstring).

    Args:
        net: the trained field (its weights loaded).
        data: the skill's data.
        demos: the demos to fit on (the training demos).

    Returns:
        The :class:`RampFit`; ``tau`` is 0 without demos or when no ramp helps.
    """
    if not demos:
        return RampFit(0.0, float("nan"), float("nan"), ())
    slices = [data.demo_slices()[i] for i in demos]
    dt = float(data.dt)
    T = demo_time_scale([len(sl) for sl in slices], dt)
    rolls = rollouts_from_starts(net, data, demos, SUBSTEPS, ramp=StartRamp())
    scale = net.scale.detach().to(dtype=net.scale.dtype).cpu().numpy().astype(np.float64)
    ys = [np.asarray(data.states[sl], dtype=np.float64) / scale for sl in slices]
    rs = [r / scale for r in rolls]
    grid: list[tuple[float, float]] = []
    for c in RAMP_GRID:
        ramp = StartRamp(c * T)
        errs = []
        for y, r in zip(ys, rs, strict=True):
            w = ramp.warped_array(np.arange(len(y), dtype=np.float64) * dt)
            q = _sample(r, dt / SUBSTEPS, w)
            errs.append(float(np.sqrt(np.mean(np.sum((q - y) ** 2, axis=1)))))
        err = float(np.median(errs))
        grid.append((ramp.tau, err if np.isfinite(err) else float("inf")))
    best = min(range(len(grid)), key=lambda k: (grid[k][1], k))
    return RampFit(grid[best][0], grid[best][1], grid[0][1], tuple(grid))
