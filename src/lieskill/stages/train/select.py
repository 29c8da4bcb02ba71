"""Model selection: train a few candidate configurations and keep the most faithful one.

With ``train.candidates`` (overrides of the training configuration: the objective's
weights, its mode, a seed, a learning rate) the train stage trains the base
configuration and every candidate, scores each by its *validation-demo fidelity* —
DESIGN "Fidelity": the DTW per sample of the rollout from each validation demo's start,
sampled at the demo's own time steps, over the validation demos' own spread (each
demo's DTW per sample to its nearest other demo, the median) — and keeps the one with
the lowest score. The score is the sum over the chart's blocks (positions, rotations,
gripper) of the median ratio, so a candidate that reproduces positions but not
orientations does not win. The ratios are the report's own (:mod:`lieskill.fidelity.judge`,
its references and fallbacks included), and every block's other figures — Fréchet, the end
at the demo's end time and, for point attractors, the arrival time, each over the demos'
spread — are recorded next to them (``figures``) though they do not enter the score, so a
reviewer sees what the chosen candidate gave up. ``selection.json`` in the skill's folder
records every candidate's configuration, score, figures and training time; the summary
names the selected one.

Rollouts integrate the control law on the group, ``x ← x·exp(Δt·ξ(x))`` (thesis
eq. 3.20), batched through :class:`~lieskill.skill.fast.CompiledField`.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from lieskill import atomic
from lieskill.fidelity.judge import judge_paths
from lieskill.lie import group_from_spec
from lieskill.skill import GroupField, StableVectorField, StartRamp
from lieskill.skill.fast import CompiledField
from lieskill.stages.skilldata import SkillData
from lieskill.stages.trained import TrainedSkillDir

__all__ = [
    "SELECTION_FILE",
    "CandidateScore",
    "ValidationFidelity",
    "fidelity_score",
    "rollouts_from_starts",
    "validation_fidelity",
]

SELECTION_FILE = TrainedSkillDir.SELECTION
F64 = NDArray[np.float64]


@dataclass
class CandidateScore:
    """One candidate's validation fidelity.

    Attributes:
        index: 0 for the base configuration, k for ``train.candidates[k − 1]``.
        overrides: the candidate's overrides of the training configuration.
        score: the sum over blocks of the median DTW-per-sample ratio (lower is better).
        ratios: per block, the median ratio of the rollouts' DTW to the demos' spread.
        train_seconds: the candidate's training time.
        best_val_loss: its best validation loss (of its own objective).
        figures: per block, every fidelity figure's ratio (``dtw``, ``frechet``, ``end``,
            ``duration``), recorded, not scored.
    """

    index: int
    overrides: dict[str, Any]
    score: float
    ratios: dict[str, float] = field(default_factory=dict)
    train_seconds: float = 0.0
    best_val_loss: float = math.nan
    figures: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class ValidationFidelity:
    """A trained field's fidelity on validation demos (see the module docstring).

    Attributes:
        score: the sum over blocks of the DTW ratio (lower is better; ``inf`` if not finite).
        ratios: per block, the DTW ratio (median rollout DTW per sample over the demos' spread).
        figures: per block, every figure's ratio (``dtw``, ``frechet``, ``end``, ``duration``).
    """

    score: float
    ratios: dict[str, float]
    figures: dict[str, dict[str, float]]


def _group(data: SkillData) -> Any:
    if data.group.lower().startswith("se3"):
        return group_from_spec(data.group, chart=data.chart)
    return group_from_spec(data.group)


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
    G = _group(data)
    target = torch.as_tensor(np.asarray(data.target), dtype=torch.float64)
    slices = [data.demo_slices()[i] for i in demos]
    y0 = torch.as_tensor(np.stack([data.states[sl[0]] for sl in slices]), dtype=torch.float64)
    cf = CompiledField(net, torch.float64, backend="torch")  # the same figures wherever training ran

    def finite_velocity(y: torch.Tensor) -> torch.Tensor:
        return torch.nan_to_num(cf(y).to(torch.float64), nan=0.0, posinf=0.0, neginf=0.0)

    gf = GroupField(G, target, net, evaluate=finite_velocity)
    n = substeps * (max(len(sl) for sl in slices) - 1)
    res = gf.rollout(G.exp_at(y0, target), float(data.dt) / substeps, n, ramp=ramp)
    with torch.no_grad():
        traj = gf.chart(res.desired).numpy()  # (steps + 1, B, m)
    traj[0] = y0.numpy()
    return [traj[: substeps * (len(sl) - 1) + 1, k] for k, sl in enumerate(slices)]


def validation_fidelity(net: StableVectorField, data: SkillData, demos: list[int]) -> ValidationFidelity:
    """Model selection's figures of a trained field on the demos ``demos`` (module docstring).

    Per block of the chart (positions, rotations, gripper), the rollouts from the demos'
    starts against the demos by :func:`~lieskill.fidelity.judge.judge_paths` in chart
    coordinates at the target (the target is the origin), so the references are the
    report's: the demos' spread, or 5 % of the block's extent for one demo or no spread.
    Limit cycles record DTW and Fréchet only (no end, no arrival).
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
    score = float(sum(ratios.values()))
    return ValidationFidelity(score if math.isfinite(score) else math.inf, ratios, figures)


def fidelity_score(
    net: StableVectorField, data: SkillData, demos: list[int]
) -> tuple[float, dict[str, float]]:
    """The selection score of a trained field on the demos ``demos`` and its per-block DTW ratios."""
    fit = validation_fidelity(net, data, demos)
    return fit.score, fit.ratios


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
