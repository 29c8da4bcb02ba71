"""The report's figures (PNG, matplotlib's Agg canvas; no pyplot state, no display).

Each ``fig_*`` function draws one figure from an
:class:`~lieskill.reports.evaluate.Evaluation` (or the training log, or a task's
segment info) and writes it to ``path``. Coordinates are the skill's chart at the
target (decoupled SE3 chart: positions in metres in the target frame, rotation
vectors in rad).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure
from numpy.typing import NDArray

from lieskill.reports.evaluate import Evaluation

__all__ = [
    "DemoTimeline",
    "fig_convergence",
    "fig_detj_slices",
    "fig_fidelity",
    "fig_loss",
    "fig_perturbed",
    "fig_rollouts_3d",
    "fig_rollouts_time",
    "fig_streamplot",
    "fig_task_timeline",
]

TRAIN_C = "#1f77b4"
VAL_C = "#ff7f0e"
DEMO_C = "0.35"
F64 = NDArray[np.float64]


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


def _grid_shape(n: int, cols: int = 3) -> tuple[int, int]:
    c = min(cols, max(1, n))
    return math.ceil(n / c), c


def _role_color(ev: Evaluation, k: int) -> str:
    return VAL_C if k in ev.val_demos and k not in ev.train_demos else TRAIN_C


def fig_detj_slices(ev: Evaluation, path: Path) -> Path:
    """Det J_f on 2-D slices through the target, demos overlaid (thesis Fig. 5.3).

    The colour scale is centred at det = 1 (volume kept); the red contour is
    det J = 0 (a fold) and appears only where the map is not a diffeomorphism.
    """
    n = len(ev.slices)
    rows, cols = _grid_shape(max(n, 1))
    fig = Figure(figsize=(4.2 * cols, 3.6 * rows), layout="constrained")
    allv = np.concatenate([s.det.ravel() for s in ev.slices]) if ev.slices else np.ones(1)
    finite = allv[np.isfinite(allv)]
    vmin = float(min(finite.min(), 0.999)) if finite.size else 0.0
    vmax = float(max(finite.max(), 1.001)) if finite.size else 2.0
    norm = TwoSlopeNorm(vcenter=1.0, vmin=vmin, vmax=vmax)
    im = None
    for k, s in enumerate(ev.slices):
        ax = fig.add_subplot(rows, cols, k + 1)
        im = ax.pcolormesh(s.xs, s.ys, s.det, cmap="RdBu_r", norm=norm, shading="auto")
        if np.nanmin(s.det) <= 0 <= np.nanmax(s.det):
            ax.contour(s.xs, s.ys, s.det, levels=[0.0], colors="red", linewidths=2)
        i, j = s.dims
        for d, demo in enumerate(ev.demo_chart):
            ax.plot(demo[:, i], demo[:, j], color="k", lw=0.7, alpha=0.6, label="demos" if d == 0 else None)
        ax.plot([0], [0], marker="*", color="gold", ms=14, mec="k", label="target")
        ax.set_xlim(s.xs[0], s.xs[-1])
        ax.set_ylim(s.ys[0], s.ys[-1])
        ax.set_xlabel(s.names[0])
        ax.set_ylabel(s.names[1])
        ax.set_title(f"det J on ({s.names[0]}, {s.names[1]}), min {np.nanmin(s.det):.3g}", fontsize=9)
        if k == 0:
            ax.legend(loc="upper right", fontsize=7)
    if im is not None:
        fig.colorbar(im, ax=fig.axes, shrink=0.8, label="det J (1 = volume kept, ≤ 0 = fold)")
    fig.suptitle(f"{ev.skill}: det J of the flow on slices through the target (others at 0)")
    return _save(fig, path)


def fig_loss(rows: Sequence[dict[str, Any]], path: Path, best_epoch: int | None = None) -> Path:
    """Training and validation loss per epoch (``metrics.jsonl`` rows), log scale."""
    fig = Figure(figsize=(6.4, 3.8), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    ep = [int(r["epoch"]) for r in rows]
    for key, c in (("train_loss", TRAIN_C), ("val_loss", VAL_C)):
        vals = [float(r[key]) for r in rows if key in r]
        if vals:
            ax.plot(ep[: len(vals)], vals, color=c, label=key.replace("_", " "))
    if best_epoch:
        ax.axvline(best_epoch, color="k", ls=":", lw=1, label=f"best epoch {best_epoch}")
    if rows and all(float(r.get("train_loss", 1)) > 0 and float(r.get("val_loss", 1)) > 0 for r in rows):
        ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (normalised velocity MSE)")
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title("Training and validation loss")
    return _save(fig, path)


def fig_rollouts_3d(ev: Evaluation, path: Path) -> Path:
    """Rollouts from every demo start (blue: training, orange: validation demos) against the demos.

    3-D axes when the skill has three view dims (positions, or rotation vectors for SO(3)),
    else 2-D (or 1-D over time).
    """
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    dims = ev.view_dims
    three = len(dims) >= 3
    ax: Any = fig.add_subplot(1, 1, 1, projection="3d" if three else None)

    def cols(a: F64) -> list[F64]:
        if len(dims) == 1:  # one dim: over time
            return [np.arange(len(a), dtype=np.float64) * ev.dt, a[:, dims[0]]]
        return [a[:, i] for i in dims]

    for k, (d, r) in enumerate(zip(ev.demo_chart, ev.rollout_chart, strict=True)):
        c = _role_color(ev, k)
        ax.plot(*cols(d), color=DEMO_C, lw=0.8, ls="--", label="demo" if k == 0 else None)
        ax.plot(*cols(r), color=c, lw=1.2)
        ax.scatter(*[v[:1] for v in cols(r)], color=c, s=10)
    ax.plot([], [], color=TRAIN_C, label="rollout (training demo)")
    ax.plot([], [], color=VAL_C, label="rollout (validation demo)")
    origin = [[0.0] for _ in range(max(len(dims), 2))]
    ax.scatter(*origin, marker="*", color="gold", s=160, edgecolors="k", label="target")
    names = ["t (s)", ev.dim_names[dims[0]]] if len(dims) == 1 else [ev.dim_names[i] for i in dims]
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    if three:
        ax.set_zlabel(names[2])
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(f"{ev.skill}: rollouts from the demo starts (target frame)")
    return _save(fig, path)


_STATUS_C = {"good": "#2e7d32", "warn": "#f9a825", "fail": "#c62828"}


def fig_fidelity(ev: Evaluation, path: Path) -> Path:
    """Faithful at a glance: each demo with the rollout from its start (small multiples).

    The last panel shows each fidelity figure as a ratio to the demos' own spread (1×
    faithful, 2× fail; the period's relative error scaled so that ±10 % sits at 2×).
    """
    n = len(ev.demo_chart)
    cols = min(4, n + 1)
    rows = math.ceil((n + 1) / cols)
    fig = Figure(figsize=(3.3 * cols, 3.0 * rows), layout="constrained")
    dims = ev.view_dims[:2] if len(ev.view_dims) >= 2 else ev.view_dims
    dtw = ev.fidelity.get("dtw")
    worst = ev.fidelity.get("dtw_worst")
    # the start the worst-start figure names gets its status colour on its title (not when good)
    marked = -1
    if worst is not None and worst.status != "good" and dtw is not None and len(dtw.per_demo) > 1:
        finite = [v if math.isfinite(v) else math.inf for v in dtw.per_demo]
        marked = int(np.argmax(finite))
    for k in range(n):
        ax = fig.add_subplot(rows, cols, k + 1)
        d, r, long = ev.demo_chart[k], ev.rollout_chart[k], ev.rollout_long_chart[k]
        if len(dims) == 1:
            t = np.arange(len(long)) * ev.dt
            ax.plot(t[: len(d)], d[:, dims[0]], color=DEMO_C, ls="--", lw=1.0)
            ax.plot(t, long[:, dims[0]], color=_role_color(ev, k), lw=1.0)
        else:
            i, j = dims
            if ev.is_cycle:
                ax.plot(long[len(d) :, i], long[len(d) :, j], color="0.7", lw=0.6, label="after the demo")
            ax.plot(d[:, i], d[:, j], color=DEMO_C, ls="--", lw=1.0, label="demo")
            ax.plot(r[:, i], r[:, j], color=_role_color(ev, k), lw=1.1, label="rollout")
            ax.plot(r[0, i], r[0, j], "o", color=_role_color(ev, k), ms=3)
            ax.set_aspect("equal", adjustable="datalim")
        title = ev.demo_names[k]
        if dtw is not None and k < len(dtw.per_demo):
            v = dtw.per_demo[k]
            title += f"\nDTW {v * 1000:.1f} mm" if dtw.unit == "m" and math.isfinite(v) else f"\nDTW {v:.3g}"
            if math.isfinite(v) and dtw.reference > 0:
                title += f" ({v / dtw.reference:.2g}× spread)"
        if k == marked and worst is not None:
            title += f"\nthe worst start: {worst.status}"
            ax.set_title(title, fontsize=8, color=_STATUS_C[worst.status])
        else:
            ax.set_title(title, fontsize=8)
        ax.tick_params(labelsize=6)
        if k == 0:
            ax.legend(fontsize=6)
    ax = fig.add_subplot(rows, cols, n + 1)
    figs = [c for c in ev.fidelity.comparisons if c.kind != "check"]
    th = ev.fidelity.thresholds
    vals = [
        (abs(c.ratio - 1) / th.period_fail * th.fail if c.kind == "relative" else c.ratio)
        if math.isfinite(c.ratio)
        else 3 * th.fail
        for c in figs
    ]
    ypos = np.arange(len(figs))
    ax.barh(ypos, np.minimum(vals, 3 * th.fail), color=[_STATUS_C[c.status] for c in figs])
    ax.axvline(th.faithful, color="k", ls="--", lw=0.8)
    ax.axvline(th.fail, color="#c62828", ls=":", lw=1.0)
    ax.set_yticks(ypos)
    ax.set_yticklabels([c.name for c in figs], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("× the demos' spread (period: scaled, ±10 % at 2×)", fontsize=7)
    ax.set_title(f"faithful: {ev.fidelity.status}", fontsize=9, color=_STATUS_C[ev.fidelity.status])
    fig.suptitle(f"{ev.skill}: rollout (solid) over demo (dashed), per demo; fidelity figures", fontsize=10)
    return _save(fig, path)


def fig_rollouts_time(ev: Evaluation, path: Path) -> Path:
    """Every chart dimension over time: demos dashed grey, rollouts coloured by split."""
    m = len(ev.dim_names)
    rows, cols = _grid_shape(m)
    fig = Figure(figsize=(4.2 * cols, 2.6 * rows), layout="constrained")
    for i in range(m):
        ax = fig.add_subplot(rows, cols, i + 1)
        for k, (d, r) in enumerate(zip(ev.demo_chart, ev.rollout_chart, strict=True)):
            t = np.arange(len(d)) * ev.dt
            ax.plot(t, d[:, i], color=DEMO_C, lw=0.7, ls="--")
            ax.plot(t, r[:, i], color=_role_color(ev, k), lw=0.9)
        ax.set_title(ev.dim_names[i], fontsize=9)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{ev.skill}: per dimension over time (dashed: demos; blue/orange: train/val rollouts)")
    return _save(fig, path)


def _err_series(ev: Evaluation, a: F64) -> F64:
    """Distance to the target (point primitives) or to the demos' cycle (nearest demo-tail sample)."""
    p = ev.pos_dims if ev.pos_dims else list(range(a.shape[1]))
    pts = np.nan_to_num(a[:, p], nan=1e9)
    if ev.is_cycle:
        from scipy.spatial import cKDTree

        tails = np.concatenate([d[len(d) // 2 :, p] for d in ev.demo_chart])
        dist, _ = cKDTree(tails).query(pts)
        out: F64 = np.asarray(dist, dtype=np.float64)
        return out
    norms: F64 = np.asarray(np.linalg.norm(pts, axis=1), dtype=np.float64)
    return norms


def fig_perturbed(ev: Evaluation, path: Path) -> Path:
    """Rollouts from perturbed starts and with a push in the middle, and how they return."""
    fig = Figure(figsize=(12.0, 4.6), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    p = ev.pos_dims[:2] if len(ev.pos_dims) >= 2 else [0, 1 if len(ev.dim_names) > 1 else 0]
    for d in ev.demo_chart:
        ax.plot(d[:, p[0]], d[:, p[1]], color="0.75", lw=0.6)
    for k, r in enumerate(ev.perturbed_chart):
        ax.plot(r[:, p[0]], r[:, p[1]], color="#2ca02c", lw=0.9, label="perturbed start" if k == 0 else None)
        ax.plot(r[0, p[0]], r[0, p[1]], "o", color="#2ca02c", ms=3)
    for k, r in enumerate(ev.push_chart):
        ax.plot(
            r[:, p[0]], r[:, p[1]], color="#d62728", lw=1.1, label="push in the middle" if k == 0 else None
        )
        s = ev.push_step
        ax.annotate(
            "",
            xy=(r[s, p[0]], r[s, p[1]]),
            xytext=(r[s - 1, p[0]], r[s - 1, p[1]]),
            arrowprops={"arrowstyle": "->", "color": "#d62728", "lw": 2},
        )
    ax.plot([0], [0], marker="*", color="gold", ms=14, mec="k")
    ax.set_xlabel(ev.dim_names[p[0]])
    ax.set_ylabel(ev.dim_names[p[1]])
    ax.legend(fontsize=8)
    ax.set_title("perturbed and pushed rollouts (grey: demos)")
    ax2 = fig.add_subplot(1, 2, 2)
    for k, r in enumerate(ev.perturbed_chart):
        t = np.arange(len(r)) * ev.dt
        ax2.plot(
            t,
            np.maximum(_err_series(ev, r), 1e-6),
            color="#2ca02c",
            lw=0.8,
            label="perturbed" if k == 0 else None,
        )
    for k, r in enumerate(ev.push_chart):
        t = np.arange(len(r)) * ev.dt
        ax2.plot(
            t,
            np.maximum(_err_series(ev, r), 1e-6),
            color="#d62728",
            lw=1.4,
            zorder=3,
            label="pushed" if k == 0 else None,
        )
    if ev.push_chart:
        ax2.axvline(ev.push_step * ev.dt, color="#d62728", ls=":", lw=1)
    tol = ev.settings.get("tol_pos_m", 0.01)
    if not ev.is_cycle:
        ax2.axhline(tol, color="k", ls="--", lw=0.8, label=f"tolerance {tol} m")
        ax2.set_ylabel("position distance to target (m)")
    else:
        ax2.set_ylabel("distance to the demos' cycle (m)")
    ax2.set_yscale("log")
    lo = ax2.get_ylim()[0]
    ax2.set_ylim(bottom=max(lo, 1e-5))
    ax2.set_xlabel("t (s)")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    return _save(fig, path)


def fig_streamplot(ev: Evaluation, path: Path) -> Path:
    """The field's velocity as streamlines on the position slices (other coordinates 0)."""
    sl = [s for s in ev.slices if s.dims[0] in ev.pos_dims and s.dims[1] in ev.pos_dims] or ev.slices
    rows, cols = _grid_shape(max(len(sl), 1))
    fig = Figure(figsize=(4.4 * cols, 4.0 * rows), layout="constrained")
    for k, s in enumerate(sl):
        ax = fig.add_subplot(rows, cols, k + 1)
        u, v = s.vel[..., 0], s.vel[..., 1]
        speed = np.hypot(u, v)
        ok = np.isfinite(speed)
        u, v = np.where(ok, u, 0.0), np.where(ok, v, 0.0)
        ax.streamplot(
            s.xs, s.ys, u, v, color=np.where(ok, speed, 0.0), cmap="viridis", density=1.1, linewidth=0.8
        )
        i, j = s.dims
        for d in ev.demo_chart:
            ax.plot(d[:, i], d[:, j], color="#d62728", lw=0.6, alpha=0.7)
        ax.plot([0], [0], marker="*", color="gold", ms=14, mec="k")
        ax.set_xlim(s.xs[0], s.xs[-1])
        ax.set_ylim(s.ys[0], s.ys[-1])
        ax.set_xlabel(s.names[0])
        ax.set_ylabel(s.names[1])
        ax.set_title(f"field on ({s.names[0]}, {s.names[1]})", fontsize=9)
    fig.suptitle(f"{ev.skill}: vector field streamlines (red: demos, projected)")
    return _save(fig, path)


def fig_convergence(ev: Evaluation, path: Path) -> Path:
    """Random starts in the workspace box, coloured by whether they converged."""
    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    p = ev.pos_dims[:2] if len(ev.pos_dims) >= 2 else [0, 1 if len(ev.dim_names) > 1 else 0]
    ys, ok = ev.random_starts, ev.random_converged
    ax.scatter(ys[ok, p[0]], ys[ok, p[1]], s=5, color="#2ca02c", label=f"converged ({int(ok.sum())})")
    ax.scatter(
        ys[~ok, p[0]], ys[~ok, p[1]], s=12, color="#d62728", marker="x", label=f"did not ({int((~ok).sum())})"
    )
    for d in ev.demo_chart:
        ax.plot(d[:, p[0]], d[:, p[1]], color="0.4", lw=0.6)
    ax.plot([0], [0], marker="*", color="gold", ms=14, mec="k")
    ax.set_xlabel(ev.dim_names[p[0]])
    ax.set_ylabel(ev.dim_names[p[1]])
    ax.legend(fontsize=8)
    ax.set_title(f"{len(ys)} random starts (projected), horizon {ev.checks.get('horizon_s', 0):.1f} s")
    return _save(fig, path)


@dataclass
class DemoTimeline:
    """One demo's row in a task timeline (times in s from the demo's first frame).

    Attributes:
        name: demo name.
        segments: (skill, t_start, t_end) of each skill segment.
        gripper: (t, value) samples of the gripper signal (may be empty).
        events: (label, t) of gripper events and dwell phases.
        conflicts: times of velocity conflicts found by segmentation.
    """

    name: str
    segments: list[tuple[str, float, float]] = field(default_factory=list)
    gripper: list[tuple[float, float]] = field(default_factory=list)
    events: list[tuple[str, float]] = field(default_factory=list)
    conflicts: list[float] = field(default_factory=list)


def fig_task_timeline(task: str, rows: Sequence[DemoTimeline], path: Path) -> Path:
    """Every demo of a task: skill segments (bars), cuts, gripper signal and velocity conflicts."""
    n = max(len(rows), 1)
    fig = Figure(figsize=(11.0, 0.45 * n + 1.6), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    skills = sorted({s for r in rows for s, _, _ in r.segments})
    palette = ["#aec7e8", "#ffbb78", "#98df8a", "#ff9896", "#c5b0d5", "#c49c94"]
    color = {s: palette[i % len(palette)] for i, s in enumerate(skills)}
    gmax = max((abs(g) for r in rows for _, g in r.gripper), default=1.0) or 1.0
    for y, r in enumerate(rows):
        for s, a, b in r.segments:
            ax.barh(y, b - a, left=a, height=0.7, color=color[s], edgecolor="k", lw=0.4)
            ax.plot([a, a], [y - 0.4, y + 0.4], color="k", lw=1.2)
        if r.gripper:
            t, g = np.asarray(r.gripper).T
            ax.plot(t, y - 0.35 + 0.7 * g / gmax, color="k", lw=0.8)
        for _label, t in r.events:
            ax.plot([t], [y + 0.3], marker="v", color="#9467bd", ms=4)
        if r.conflicts:
            ax.plot(r.conflicts, [y] * len(r.conflicts), "x", color="red", ms=7, mew=2)
    for s in skills:
        ax.barh([], [], color=color[s], label=s)
    ax.plot([], [], color="k", lw=0.8, label="gripper")
    ax.plot([], [], "v", color="#9467bd", label="gripper event / dwell")
    ax.plot([], [], "x", color="red", label="velocity conflict")
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([r.name for r in rows], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("t (s)")
    fig.legend(fontsize=7, loc="outside lower center", ncols=6)
    ax.set_title(f"task {task}: demos, segment cuts, gripper and conflicts")
    return _save(fig, path)
