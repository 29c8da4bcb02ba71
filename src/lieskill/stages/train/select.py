"""Model selection: train a few candidate configurations and keep the most faithful one.

With ``train.candidates`` (overrides of the training configuration: the objective's
weights, its mode, a seed, a learning rate) the train stage trains the base
configuration and every candidate, judges each on the validation demos as the report
judges a skill — DESIGN "Fidelity": the rollout from each validation demo's start,
sampled at the demo's own time steps, against the demos' own spread, per block of the
chart (positions, rotations, gripper) and per figure (DTW per sample, the worst start's
DTW, Fréchet and, for point attractors, the end at the demo's end time and the arrival
time) — and keeps the one whose verdict is nearest to a pass. The score counts the figures the report would
fail, in the report's own bands (:class:`~lieskill.fidelity.judge.Thresholds`: good up to
1× the spread, warn up to 2×, fail beyond):

    score = Σ_blocks Σ_figures min(1, log⁺(ratio / faithful) / log(fail / faithful)),

0 for a good figure, 1 for a failed one, and a warned one by how far into the warning band
it is (log scale). A figure counts for no more than one failure however far out it is, so a
reference the demos make unrealistically tight (LASA's resampled demos all arrive within
0.02 s of each other, the door's end within 0.3 mm) cannot outweigh the path. A candidate
that reproduces the path but not the timing, or the positions but not the orientations,
does not win. A candidate that does not bring every start of the workspace home in time
scores one failed figure more (:func:`box_convergence`: 256 random starts in the report's
workspace box, converged within twice the longest demo to 1 % of the demos' extent), so a
faithful field that leaves part of the workspace crawling does not win over a converging one
unless it is at least a whole figure more faithful. Ties (the same figures failed) go to
the lower sum of the blocks' DTW ratios (``dtw_score``: the path, the first figure the report
judges), then to the earlier candidate. The ratios are the report's own
(:mod:`lieskill.fidelity.judge`, its references and fallbacks included).
``selection.json`` in the skill's folder records every candidate's configuration, score,
figures, share of converged workspace starts and training time; the summary names the selected one.

Rollouts integrate the control law on the group, ``x ← x·exp(Δt·ξ(x))`` (thesis
eq. 3.20), batched through :class:`~lieskill.skill.fast.CompiledField`.
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from lieskill import atomic
from lieskill.fidelity import workspace as ST
from lieskill.fidelity.judge import Thresholds, judge_paths
from lieskill.lie import group_from_spec
from lieskill.skill import GroupField, StableVectorField, StartRamp
from lieskill.skill.fast import CompiledField
from lieskill.skill.primitives import LimitCyclePrimitive
from lieskill.stages.skilldata import SkillData
from lieskill.stages.trained import TrainedSkillDir

__all__ = [
    "BOX_HORIZON",
    "BOX_STARTS",
    "BOX_TOL_FRACTION",
    "SELECTION_FILE",
    "CandidateScore",
    "ValidationFidelity",
    "box_convergence",
    "converged_starts",
    "rollouts_from_starts",
    "validation_fidelity",
    "verdict_score",
]

SELECTION_FILE = TrainedSkillDir.SELECTION
BOX_STARTS = 256
"""Random workspace starts of model selection's stability check (the report draws 1000)."""
BOX_HORIZON = 2.0
"""Selection's convergence horizon in multiples of the longest demo: the time the report gives
a demo start's rollout to arrive (``rollout_factor``), stricter than its stability check's 3×,
so that a start the kept field takes more than twice a demo's time to bring home counts as a
failed figure (LASA Worm: 3 of the 100 grid starts took 2–3 demo durations, looping out of the
demos' box first)."""
BOX_TOL_FRACTION = 0.01
"""Selection's position tolerance at the target as a share of the demos' position extent: scale-free,
where the report's 1 cm is absolute (a LASA shape of ≈ 80 mm: 0.8 mm, next to the benchmark's 1 mm;
the report's 1 cm, read in the shapes' millimetres, asked for 0.01 mm, and model selection then
dropped LASA Sshape's faithful trajectory model for a velocity regression whose worst start was 9.5×
the demos' spread; a 0.5 m door motion: 5 mm). Rotations (0.05 rad) and grippers are the report's."""
CYCLE_STEP_S = 0.01
"""Limit cycles are stepped at most this long (s), as the report steps them (``cycle_step_s``)."""
F64 = NDArray[np.float64]


@dataclass
class CandidateScore:
    """One candidate's validation fidelity.

    Attributes:
        index: 0 for the base configuration, k for ``train.candidates[k − 1]``.
        overrides: the candidate's overrides of the training configuration.
        score: :func:`verdict_score` of ``figures``, plus 1 when ``converged`` < 1: the
            figures failed (lower is better).
        ratios: per block, the median ratio of the rollouts' DTW to the demos' spread.
        train_seconds: the candidate's training time.
        best_val_loss: its best validation loss (of its own objective).
        figures: per block, every fidelity figure's ratio (``dtw``, ``frechet``, ``end``,
            ``duration``): what ``score`` sums.
        dtw_score: the sum of ``ratios``, the tie-break.
        converged: the share of random workspace starts that converged (:func:`box_convergence`).
    """

    index: int
    overrides: dict[str, Any]
    score: float
    ratios: dict[str, float] = field(default_factory=dict)
    train_seconds: float = 0.0
    best_val_loss: float = math.nan
    figures: dict[str, dict[str, float]] = field(default_factory=dict)
    dtw_score: float = math.nan
    converged: float = 1.0

    @classmethod
    def of(
        cls, index: int, overrides: dict[str, Any], fit: ValidationFidelity, seconds: float, loss: float
    ) -> CandidateScore:
        """A candidate's record from its :class:`ValidationFidelity`, training time and best loss."""
        return cls(
            index, overrides, fit.score, fit.ratios, seconds, loss, fit.figures, fit.dtw_score, fit.converged
        )

    def key(self) -> tuple[float, float, int]:
        """The selection order: the figures failed, then the DTW ratios' sum, then the index."""
        dtw = self.dtw_score if math.isfinite(self.dtw_score) else math.inf
        return (self.score, dtw, self.index)


@dataclass(frozen=True)
class ValidationFidelity:
    """A trained field's fidelity on validation demos (see the module docstring).

    Attributes:
        score: :func:`verdict_score` of ``figures``, plus 1 when ``converged`` < 1: the figures
            failed (lower is better).
        ratios: per block, the DTW ratio (median rollout DTW per sample over the demos' spread).
        figures: per block, every figure's ratio (``dtw``, ``frechet``, ``end``, ``duration``).
        dtw_score: the sum of ``ratios`` (``inf`` if not finite), the tie-break.
        converged: the share of random workspace starts that converge within
            :data:`BOX_HORIZON` × the longest demo (:func:`box_convergence`); below 1 ``score``
            counts it as one failed figure more.
    """

    score: float
    ratios: dict[str, float]
    figures: dict[str, dict[str, float]]
    dtw_score: float
    converged: float = 1.0


def verdict_score(figures: dict[str, dict[str, float]], thresholds: Thresholds | None = None) -> float:
    """The figures a verdict fails: Σ over figures of ``min(1, log⁺(r/faithful) / log(fail/faithful))``.

    0 when every ratio is within its reference (good), 1 per failed figure (beyond
    ``thresholds.fail`` × the reference), a warned figure by how far into the warning band
    it is on a log scale, so no unit or block dominates by its scale and no figure by how
    tight its reference is. An infinite ratio is a failed figure like any other (the arrival
    time of a rollout that has not arrived by the demo's end); a NaN ratio (a figure that
    could not be computed) makes the score ∞.
    """
    th = thresholds or Thresholds()
    band = math.log(th.fail / th.faithful)
    total = 0.0
    for figs in figures.values():
        for r in figs.values():
            if math.isnan(r):
                return math.inf
            if math.isinf(r):
                total += 1.0
                continue
            over = math.log(max(r / th.faithful, 1.0))
            total += min(1.0, over / band) if band > 0 else float(over > 0)
    return total


def _group(data: SkillData) -> Any:
    if data.group.lower().startswith("se3"):
        return group_from_spec(data.group, chart=data.chart)
    return group_from_spec(data.group)


def _group_field(net: StableVectorField, data: SkillData) -> tuple[Any, torch.Tensor, GroupField]:
    """The skill's group, its float64 target and the field on it through the compiled field.

    The torch backend gives the same figures wherever training ran; a candidate whose field
    is not finite somewhere stands still there instead of spreading NaN into its score.
    """
    target = torch.as_tensor(np.asarray(data.target), dtype=torch.float64)
    cf = CompiledField(net, torch.float64, backend="torch")

    def finite_velocity(y: torch.Tensor) -> torch.Tensor:
        return torch.nan_to_num(cf(y).to(torch.float64), nan=0.0, posinf=0.0, neginf=0.0)

    G = _group(data)
    return G, target, GroupField(G, target, net, evaluate=finite_velocity)


def rollouts_from_starts(
    net: StableVectorField,
    data: SkillData,
    demos: list[int],
    substeps: int = 1,
    ramp: StartRamp | None = None,
) -> list[F64]:
    """Chart-coordinate rollouts from the first state of each demo, for its own length (float64).

    The skill's own rollout (:meth:`~lieskill.skill.GroupField.rollout`, Euler on the
    group, eq. 3.20, with the field's start ramp unless ``ramp`` is given) with the
    compiled field; a candidate whose field is not finite somewhere stands still there
    instead of spreading NaN into its score. ``substeps`` > 1 steps at ``dt / substeps``
    and returns every sub-step (``substeps·(n − 1) + 1`` states for a demo of n samples).
    """
    G, target, gf = _group_field(net, data)
    slices = [data.demo_slices()[i] for i in demos]
    y0 = torch.as_tensor(np.stack([data.states[sl[0]] for sl in slices]), dtype=torch.float64)
    n = substeps * (max(len(sl) for sl in slices) - 1)
    res = gf.rollout(G.exp_at(y0, target), float(data.dt) / substeps, n, ramp=ramp)
    with torch.no_grad():
        traj = gf.chart(res.desired).numpy()  # (steps + 1, B, m)
    traj[0] = y0.numpy()
    return [traj[: substeps * (len(sl) - 1) + 1, k] for k, sl in enumerate(slices)]


def converged_starts(
    net: StableVectorField,
    data: SkillData,
    n: int = BOX_STARTS,
    seed: int = 0,
    horizon_factor: float = BOX_HORIZON,
    every: int = 25,
) -> tuple[F64, NDArray[np.bool_]]:
    """Random starts in the workspace box and which of them converge within the horizon.

    The report's stability check (:mod:`lieskill.fidelity.workspace`: its box around the
    skill's demos, its tolerances) on fewer starts and within ``horizon_factor`` × the
    longest demo, with the skill's own rollout (Euler on the group, eq. 3.20, the start ramp
    included). A point primitive's start has converged once its position is within
    :data:`BOX_TOL_FRACTION` of the demos' position extent of the target and its rotation and
    gripper within the report's tolerances; a limit cycle's once its latent orbital distance is within
    :data:`~lieskill.fidelity.workspace.TOL_CYCLE`, stepped in sub-steps of at most
    :data:`CYCLE_STEP_S` as the report steps cycles. Unlike the report's rollouts these do
    not saturate the command at the package's velocity limits (2× the demos' peak speed by
    default, set by the package stage): where a start needs more, it arrives later there.

    Args:
        net: the trained field.
        data: the skill's data (all its demos make the box).
        n: the number of random starts.
        seed: the starts' seed.
        horizon_factor: the horizon in multiples of the longest demo (:data:`BOX_HORIZON`).
        every: check the starts every this many control steps; those arrived stop there.

    Returns:
        ``(starts, ok)``: the (n, m) chart starts at the target and, per start, whether it converged.

    Raises:
        ValueError: ``n`` < 0 or ``every`` < 1.
    """
    if n < 0 or every < 1:
        raise ValueError(f"box convergence needs n >= 0 and every >= 1, got n={n}, every={every}")
    pos, rot = net.layout.dims("pos"), net.layout.dims("rot")
    prim = net.primitive
    cycle = isinstance(prim, LimitCyclePrimitive)
    scale = net.scale.detach().double().numpy()
    chart = [np.asarray(data.states[sl], dtype=np.float64) for sl in data.demo_slices() if len(sl) >= 2]
    lo, hi, extent = ST.workspace_box(chart, scale, pos, rot)
    tol_pos = BOX_TOL_FRACTION * extent
    ys = ST.clip_rotations(np.random.default_rng(seed).uniform(lo, hi, size=(n, len(lo))), rot)
    G, target, gf = _group_field(net, data)
    ptype = next(net.parameters()).dtype

    def arrived(y: F64) -> NDArray[np.bool_]:
        if not isinstance(prim, LimitCyclePrimitive):
            return ST.at_target(y, pos, rot, scale, tol_pos=tol_pos)
        finite: NDArray[np.bool_] = np.asarray(np.isfinite(y).all(1), dtype=bool)
        with torch.no_grad():
            z = net.latent(torch.as_tensor(np.where(finite[:, None], y, 0.0), dtype=ptype))
            d = prim.orbital_distance(z).double().numpy()
        out: NDArray[np.bool_] = finite & (d <= ST.TOL_CYCLE)
        return out

    if n == 0:
        return ys, np.zeros(0, dtype=bool)
    sub = max(1, math.ceil(float(data.dt) / CYCLE_STEP_S - 1e-9)) if cycle else 1
    steps = sub * math.ceil(horizon_factor * max(len(c) for c in chart))
    x = G.exp_at(torch.as_tensor(ys, dtype=torch.float64), target)
    # checked every ``every`` control steps of ``sub`` sub-steps, as the report checks
    return ys, _arrivals(gf, net.ramp, x, float(data.dt) / sub, steps, every * sub, arrived)


def _arrivals(
    gf: GroupField,
    ramp: StartRamp,
    x: torch.Tensor,
    h: float,
    steps: int,
    check: int,
    arrived: Callable[[F64], NDArray[np.bool_]],
) -> NDArray[np.bool_]:
    """Step the starts ``x`` ``steps`` times by ``h``; which arrived at a check (every ``check`` steps)."""
    live = np.ones(x.shape[0], dtype=bool)
    with torch.no_grad():
        for t in range(steps + 1):
            if t % check == 0 or t == steps:
                done = arrived(gf.chart(x).numpy())
                idx = np.flatnonzero(live)
                live[idx[done]] = False
                x = x[torch.from_numpy(~done)]
                if not live.any() or t == steps:
                    break
            x = gf.step(x, ramp.step_dt(t * h, h))
    out: NDArray[np.bool_] = ~live
    return out


def box_convergence(net: StableVectorField, data: SkillData, n: int = BOX_STARTS, seed: int = 0) -> float:
    """The share of :func:`converged_starts` that converged (1 without starts)."""
    _, ok = converged_starts(net, data, n, seed)
    return float(ok.mean()) if len(ok) else 1.0


def validation_fidelity(net: StableVectorField, data: SkillData, demos: list[int]) -> ValidationFidelity:
    """Model selection's figures of a trained field on the demos ``demos`` (module docstring).

    Per block of the chart (positions, rotations, gripper), the rollouts from the demos'
    starts against the demos by :func:`~lieskill.fidelity.judge.judge_paths` in chart
    coordinates at the target (the target is the origin), so the references are the
    report's: the demos' spread, or 5 % of the block's extent for one demo or no spread.
    Limit cycles record DTW and Fréchet only (no end, no arrival). The score is
    :func:`verdict_score` of the figures, plus 1 when a random start of the workspace box has
    not converged within :data:`BOX_HORIZON` × the longest demo (:func:`box_convergence`).

    Args:
        net: the trained field.
        data: the skill's data.
        demos: the validation demos' indices.

    Returns:
        The :class:`ValidationFidelity`.
    """
    rolls = rollouts_from_starts(net, data, demos)
    demo_y = [np.asarray(data.states[data.demo_slices()[i]], dtype=np.float64) for i in demos]
    point = net.spec.primitive != "limit_cycle"
    ratios: dict[str, float] = {}
    figures: dict[str, dict[str, float]] = {}
    for b in net.layout.blocks:
        d = [y[:, b.slice] for y in demo_y]
        r = [y[:, b.slice] for y in rolls]
        fid = judge_paths(d, r, dt=float(data.dt), duration=point)
        key = b.kind if b.kind not in ratios else f"{b.kind}{b.start}"
        # a cycle has no end: its report judges the period, radius and shape instead
        figures[key] = {c.name: float(c.ratio) for c in fid.comparisons if point or c.name != "end"}
        ratios[key] = figures[key]["dtw"]
    dtw = float(sum(ratios.values()))
    dtw = dtw if math.isfinite(dtw) else math.inf
    converged = box_convergence(net, data)
    score = verdict_score(figures) + (0.0 if converged >= 1.0 else 1.0)
    return ValidationFidelity(score, ratios, figures, dtw, converged)


def write_selection(out_dir: Path, scores: list[CandidateScore], chosen: int) -> None:
    """``selection.json``: every candidate and the chosen one."""
    payload = {"selected": chosen, "candidates": [vars(s) for s in scores]}
    atomic.write_text(out_dir / SELECTION_FILE, json.dumps(payload, indent=2, sort_keys=True, default=str))


def replace_dir(src: Path, dst: Path) -> None:
    """Put a candidate's finished output folder at ``dst`` in one step (copy, then atomic swap)."""
    with atomic.atomic_directory(dst) as tmp:
        for p in src.iterdir():
            if p.is_dir():
                shutil.copytree(p, tmp / p.name)
            else:
                shutil.copy2(p, tmp / p.name)
