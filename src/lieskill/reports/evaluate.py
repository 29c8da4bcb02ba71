"""Evaluate a trained skill: is it stable, and is it faithful to its demos (issues 4, 12)?

:func:`evaluate_skill` runs everything the report shows and returns an
:class:`Evaluation` (arrays for the figures and the rerun recording, the metrics of
:mod:`lieskill.fidelity.metrics` and the fidelity figures of
:mod:`lieskill.fidelity.judge` / :mod:`lieskill.fidelity.cycles`). Every rollout goes
through the runtime's :class:`~lieskill.runtime.Skill` (:class:`~lieskill.reports.runner.Runner`),
the code a packaged artifact runs.

*Faithful* (DESIGN "Fidelity"):

- a rollout from the first state of every demo at the demo's own time stamps (point
  primitives: ``rollout_factor`` × as long, so that a slow skill's arrival is seen;
  limit cycles: ``cycle_periods`` demo periods past the demo), compared with the demo
  against the demos' own leave-one-out spread: DTW per sample, Fréchet, end distance,
  arrival time; for limit cycles period, radius, plane, one cycle's shape and the
  centre. The features are positions (SE(3), SE(3) × Rᵏ), rotation vectors at the
  target (SO(3); also the end orientation of SE(3) skills) or coordinates (Rⁿ).

*Stable*:

- rollouts from perturbed demo starts (random position and orientation offsets) and
  reactive rollouts with a push in the middle (eq. 3.21);
- ``convergence_rate`` over N random starts in the workspace box (the demos' chart
  bounding box, enlarged): a point primitive converges when its chart distance to the
  target is within the position / rotation tolerance at the end of the horizon, a limit
  cycle when its latent orbital distance is within ``tol_cycle``; the latent Lyapunov
  decrease ``V̇ = 2 z·g(z) < 0`` is checked at the same starts (point primitives);
- det J_f on a dense grid of the box, on 2-D slices through the target and at every
  demo sample (``min_det_jacobian``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from lieskill.fidelity import cycles as CY
from lieskill.fidelity import floor as FL
from lieskill.fidelity import judge as FI
from lieskill.fidelity import metrics as M
from lieskill.fidelity import workspace as ST
from lieskill.reports.runner import Runner
from lieskill.runtime.skill import VelocityLimits
from lieskill.skill import StableVectorField
from lieskill.skill.primitives import LimitCyclePrimitive
from lieskill.skill.threads import torch_threads
from lieskill.stages.skilldata import SkillData
from lieskill.stages.trained import TrainSummary

__all__ = ["EvalSettings", "Evaluation", "SliceResult", "evaluate_skill", "split_from_summary"]

F64 = NDArray[np.float64]


@dataclass
class EvalSettings:
    """Tolerances and sizes of the evaluation (written into ``metrics.json``).

    Attributes:
        n_random: random starts for ``convergence_rate``.
        seed: seed of every random draw.
        tol_pos_m: point primitives: position tolerance at the target (m).
        tol_rot_rad: point primitives: rotation tolerance at the target (rad).
        tol_lin: point primitives: tolerance of extra (gripper) dims, in their scale units.
        tol_cycle: limit cycles: latent orbital distance tolerance (cycle radius = 1).
        horizon_factor: convergence horizon in multiples of the longest demo.
        box_margin: workspace box = demos' bounding box enlarged by this share of its range per side.
        n_perturbed: perturbed starts per demo (on up to ``n_demos_perturbed`` demos).
        n_demos_perturbed: demos whose starts are perturbed and pushed.
        perturb_pos_frac: position offset, as a share of the demos' position extent.
        perturb_rot_rad: orientation offset (rad).
        push_pos_frac: push size, as a share of the demos' position extent.
        push_rot_rad: push rotation (rad).
        grid_points: points of the dense det J grid (spread over the chart dims).
        slice_res: resolution of each 2-D slice (per side).
        chunk: batch size of field evaluations.
        rollout_factor: point primitives: rollouts from the demo starts run this × the
            demo's length (the fidelity figures use the demo's own time stamps; the rest
            lets a slow skill's arrival time be measured).
        cycle_periods: limit cycles: rollouts from the demo starts run this many demo
            periods past the demo (plus 1.5 for the recurrence window), where the cycle
            figures are measured.
        cycle_step_s: limit cycles: the longest control step (s) of every rollout; a
            longer sample period is stepped in equal sub-steps. A fixed-step orbit lies
            O(Δt) off the cycle (the swipe example: 0.07 latent units at the demos' 30 ms,
            0.02 at 10 ms, 0.006 at 3 ms; ``tol_cycle`` is 0.05), so a sample period
            coarser than a controller's would fail converged starts; 10 ms is a 100 Hz
            controller. Point attractors need none: the target is a fixed point of every step.
        threads: torch threads of the evaluation, whatever the process has: the figures
            are bit-equal on a laptop, a CI runner and a Ray worker of any CPU count
            (matrix products of the default 128-wide networks are split across threads,
            which changes their rounding).
    """

    n_random: int = 1000
    seed: int = 0
    tol_pos_m: float = ST.TOL_POS
    tol_rot_rad: float = ST.TOL_ROT
    tol_lin: float = ST.TOL_LIN
    tol_cycle: float = ST.TOL_CYCLE
    horizon_factor: float = ST.HORIZON_FACTOR
    box_margin: float = ST.BOX_MARGIN
    n_perturbed: int = 4
    n_demos_perturbed: int = 3
    perturb_pos_frac: float = 0.1
    perturb_rot_rad: float = 0.3
    push_pos_frac: float = 0.15
    push_rot_rad: float = 0.2
    grid_points: int = 50_000
    slice_res: int = 61
    chunk: int = 4096
    rollout_factor: float = 2.0
    cycle_periods: float = 5.0
    cycle_step_s: float = 0.01
    threads: int = 1


@dataclass
class SliceResult:
    """det J and the field's velocity on a 2-D slice through the target (other chart coords 0).

    Attributes:
        dims: the two chart dims (i, j).
        names: their names.
        xs, ys: grid coordinates (r,) each.
        det: det J_f (r, r), ``det[b, a]`` at ``(xs[a], ys[b])``.
        vel: the chart velocity's (i, j) components (r, r, 2).
    """

    dims: tuple[int, int]
    names: tuple[str, str]
    xs: F64
    ys: F64
    det: F64
    vel: F64


@dataclass
class Evaluation:
    """Everything the report shows about one skill (arrays in chart coordinates unless noted).

    ``rollout_chart[k]`` is the rollout from demo k's start at its time stamps (as many
    samples as the demo); ``rollout_long_chart[k]`` the whole rollout (longer: arrival,
    cycles). ``fidelity`` holds the faithful figures, ``feature`` what they were measured on.
    """

    skill: str
    group: str
    dim_names: list[str]
    pos_dims: list[int]
    rot_dims: list[int]
    is_cycle: bool
    dt: float
    demo_names: list[str]
    train_demos: list[int]
    val_demos: list[int]
    demo_chart: list[F64]
    rollout_chart: list[F64]
    rollout_long_chart: list[F64]
    demo_pos: list[F64 | None]
    rollout_pos: list[F64 | None]
    per_demo: list[dict[str, Any]]
    perturbed_chart: list[F64]
    perturbed_demo: list[int]
    push_chart: list[F64]
    push_demo: list[int]
    push_step: int
    random_starts: F64
    random_final: F64
    random_converged: NDArray[np.bool_]
    box_lo: F64
    box_hi: F64
    slices: list[SliceResult]
    min_det_jacobian: float
    min_det_at: F64
    metrics: dict[str, Any]
    checks: dict[str, Any]
    fidelity: FI.Fidelity
    feature: str
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def view_dims(self) -> list[int]:
        """The chart dims the figures draw: the positions, else the first (up to 3) dims."""
        return self.pos_dims[:3] if self.pos_dims else list(range(min(3, len(self.dim_names))))


@dataclass
class _Demos:
    """The skill's demos in chart coordinates and as states, with the split."""

    ids: list[int]
    chart: list[F64]
    states: list[F64]
    split: tuple[list[int], list[int]]

    @property
    def lens(self) -> list[int]:
        return [len(d) for d in self.chart]


@dataclass
class _Stability:
    """The stability evidence: perturbed and pushed rollouts, random starts, det J."""

    perturbed: list[F64]
    perturbed_demo: list[int]
    push: list[F64]
    push_demo: list[int]
    push_step: int
    ys: F64
    yf: F64
    conv: NDArray[np.bool_]
    lyap: float | None
    pert_ok: NDArray[np.bool_]
    push_ok: NDArray[np.bool_]
    horizon: int


@dataclass
class _DetJ:
    slices: list[SliceResult]
    points: F64
    dets: F64


def split_from_summary(data: SkillData, summary: TrainSummary) -> tuple[list[int], list[int]]:
    """The train/validation demo split of a training run (``train_summary.json``).

    Uses the recorded ``train_demos`` / ``val_demos`` when present, else replays
    :func:`lieskill.stages.train.split_demos` from the recorded seed and number of
    validation demos.
    """
    if summary.train_demos is not None and summary.val_demos is not None:
        return list(summary.train_demos), list(summary.val_demos)
    from lieskill.schemas.skill import TrainConfig
    from lieskill.stages.train import split_demos

    demos = [i for i, sl in enumerate(data.demo_slices()) if len(sl)]
    n = len(demos)
    n_val = summary.n_val_demos
    if summary.val_is_train or n < 3 or n_val <= 0 or n_val >= n:
        return demos, demos
    cfg = TrainConfig(seed=summary.seed or 0, val_fraction=n_val / n)
    tr, val, _ = split_demos(data, cfg)
    return tr, val


def _dim_names(model: StableVectorField) -> tuple[list[str], list[int], list[int]]:
    names: list[str] = []
    pos: list[int] = []
    rot: list[int] = []
    for b in model.layout.blocks:
        for k in range(b.size):
            if b.kind == "pos":
                names.append("xyz"[k] if b.size <= 3 else f"p{k}")
                pos.append(b.start + k)
            elif b.kind == "rot":
                names.append(f"r{'xyz'[k]}")
                rot.append(b.start + k)
            else:
                names.append(f"g{k}")
    return names, pos, rot


def _random_unit(rng: np.random.Generator, n: int, d: int) -> F64:
    v = rng.normal(size=(n, d))
    out: F64 = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    return out


def _clip_rot(y: F64, rot: list[int], max_angle: float = ST.MAX_ANGLE) -> F64:
    return ST.clip_rotations(y, rot, max_angle)


def _offsets(
    rng: np.random.Generator, n: int, m: int, pos: list[int], rot: list[int], dp: float, dr: float
) -> F64:
    off = np.zeros((n, m))
    if pos:
        off[:, pos] = _random_unit(rng, n, len(pos)) * dp
    if rot:
        off[:, rot] = _random_unit(rng, n, len(rot)) * dr
    return off


def _grid(lo: F64, hi: F64, budget: int) -> F64:
    m = len(lo)
    per = max(3, int(budget ** (1.0 / m)))
    axes = [np.linspace(lo[i], hi[i], per) for i in range(m)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.reshape(-1) for g in mesh], 1)


def _slice_pairs(pos: list[int], rot: list[int]) -> list[tuple[int, int]]:
    pairs = list(itertools.combinations(pos, 2)) + list(itertools.combinations(rot, 2))
    if not pairs and len(pos) + len(rot) >= 1:
        dims = pos + rot
        pairs = [(dims[0], dims[1])] if len(dims) > 1 else []
    return pairs


def _is_cycle(model: StableVectorField) -> bool:
    return isinstance(model.primitive, LimitCyclePrimitive) or bool(
        getattr(model.primitive, "is_cycle", False)
    )


def _demos(run: Runner, data: SkillData, split: tuple[list[int], list[int]]) -> _Demos:
    sl = data.demo_slices()
    ids = [i for i, s in enumerate(sl) if len(s) >= 2]
    chart = [np.asarray(data.states[sl[i]], dtype=np.float64) for i in ids]
    return _Demos(ids, chart, [run.from_chart(c) for c in chart], split)


def _features(run: Runner, states: F64, chart: F64, pos: list[int], rot: list[int]) -> tuple[F64, F64]:
    """(…, d) path features of fidelity and the target in them (DESIGN "Fidelity")."""
    if run.gname.startswith("se3"):
        return states[..., :3], run.skill.target[:3]
    if rot and not pos:  # SO(3): rotation vectors at the target (angles)
        return chart[..., rot], np.zeros(len(rot))
    return states, run.skill.target


def _rollout_steps(run: Runner, d: _Demos, s: EvalSettings, dt: float, cycle: bool, pos: list[int]) -> int:
    """Steps of the rollouts from the demo starts (see :class:`EvalSettings`)."""
    if not cycle:
        return max(math.ceil(s.rollout_factor * n) - 1 for n in d.lens)
    feats = [_features(run, st, c, pos, [])[0] for st, c in zip(d.states, d.chart, strict=True)]
    periods = [p for p in (CY.demo_period(f, dt) for f in feats) if p is not None]
    extra = (s.cycle_periods + 1.5) * float(np.median(periods)) / dt if periods else max(d.lens)
    return max(d.lens) - 1 + math.ceil(extra)


def _per_demo_rows(run: Runner, data: SkillData, d: _Demos, traj: F64) -> list[dict[str, Any]]:
    """The per-demo metrics of :mod:`lieskill.fidelity.metrics` (index-aligned, the demo's length)."""
    train_set, val_set = set(d.split[0]), set(d.split[1])
    rows: list[dict[str, Any]] = []
    for k, i in enumerate(d.ids):
        T = d.lens[k]
        pr, qr = run.pos_quat(traj[:T, k])
        pd, qd = run.pos_quat(d.states[k])
        row: dict[str, Any] = {
            "demo": data.demo_names[i],
            "index": i,
            "split": "train" if i in train_set else ("val" if i in val_set else "unused"),
            "samples": T,
        }
        finite = bool(np.isfinite(traj[:T, k]).all())
        for key, fn in (
            ("rmse_pos_m", M.rmse_pos),
            ("dtw_pos_m", M.dtw_distance),
            ("frechet_pos_m", M.frechet_distance),
            ("final_pos_err_m", M.final_pos_err),
        ):
            row[key] = None if pr is None or pd is None else (fn(pr, pd) if finite else math.inf)
        for key, rfn in (("rmse_rot_rad", M.rmse_rot), ("final_rot_err_rad", M.final_rot_err)):
            row[key] = None if qr is None or qd is None else (rfn(qr, qd) if finite else math.inf)
        rows.append(row)
    return rows


def _fidelity(
    run: Runner,
    d: _Demos,
    traj: F64,
    roll_chart: F64,
    dims: tuple[list[int], list[int]],
    dt: float,
    cycle: bool,
    th: FI.Thresholds,
) -> tuple[FI.Fidelity, str]:
    """The faithful figures of the rollouts from the demo starts (DESIGN "Fidelity")."""
    pos, rot = dims
    demo_f, roll_f = [], []
    for k in range(len(d.ids)):
        f, tgt = _features(run, d.states[k], d.chart[k], pos, rot)
        demo_f.append(f)
        roll_f.append(_features(run, traj[:, k], roll_chart[:, k], pos, rot)[0])
    unit = "rad" if (rot and not pos) else "m"
    feature = "rotation vectors at the target (rad)" if unit == "rad" else "positions (m)"
    if cycle:
        fid = CY.judge_cycle(demo_f, roll_f, dt, centre=tgt, thresholds=th, unit=unit)
        return fid, feature
    fid = FI.judge_paths(demo_f, roll_f, target=tgt, dt=dt, thresholds=th, unit=unit)
    if rot and pos:  # SE(3): the end orientation too
        rd = [c[:, rot] for c in d.chart]
        rr = [roll_chart[:, k][:, rot] for k in range(len(d.ids))]
        end_rot = FI.end_figure(rd, rr, None, th, "rad", "end_rot", "end angle to the target")
        fid = FI.Fidelity((*fid.comparisons, end_rot), fid.extent, fid.n_demos, th)
    return fid, feature


def _box(
    d: _Demos, model: StableVectorField, s: EvalSettings, pos: list[int], rot: list[int]
) -> tuple[F64, F64, float]:
    """The workspace box (demos' chart bounding box, enlarged) and the position extent."""
    return ST.workspace_box(d.chart, model.scale.detach().double().numpy(), pos, rot, s.box_margin)


def _stability(
    run: Runner,
    d: _Demos,
    box: tuple[F64, F64, float],
    dims: tuple[list[int], list[int]],
    s: EvalSettings,
    dt: float,
    cycle: bool,
    say: Callable[[str], None],
) -> _Stability:
    """Perturbed starts, pushes and random starts, all through the runtime's rollout."""
    pos, rot = dims
    box_lo, box_hi, extent = box
    rng = np.random.default_rng(s.seed)
    m = run.model.dim
    say("perturbed and pushed rollouts")
    pick = _pick_demos(d.ids, d.split, s.n_demos_perturbed)
    pk = [d.ids.index(i) for i in pick]
    y0 = np.repeat(np.stack([d.chart[k][0] for k in pk]), s.n_perturbed, 0)
    y0 = _clip_rot(
        y0 + _offsets(rng, len(y0), m, pos, rot, s.perturb_pos_frac * extent, s.perturb_rot_rad), rot
    )
    horizon = math.ceil(s.horizon_factor * max(d.lens))
    ptraj = run.chart(run.rollout(run.from_chart(y0), dt, horizon))
    push_step = max(1, int(0.5 * min(d.lens[k] for k in pk)))
    push = _offsets(rng, len(pk), m, pos, rot, s.push_pos_frac * extent, s.push_rot_rad)

    def disturbance(t: int, x: F64) -> F64:
        return run.from_chart(run.chart(x) + push) if t == push_step else x

    x0 = run.from_chart(np.stack([d.chart[k][0] for k in pk]))
    pushc = run.chart(run.rollout(x0, dt, horizon, disturbance))
    say(f"convergence from {s.n_random} random starts")
    ys = _clip_rot(rng.uniform(box_lo, box_hi, size=(s.n_random, m)), rot)

    def conv_fn(y: F64) -> NDArray[np.bool_]:
        return _converged(run, y, pos, rot, s, cycle)

    yf = run.chart(run.converge(run.from_chart(ys), dt, horizon, lambda x: conv_fn(run.chart(x))))
    return _Stability(
        perturbed=[ptraj[:, b] for b in range(ptraj.shape[1])],
        perturbed_demo=[d.ids.index(pick[b // s.n_perturbed]) for b in range(len(y0))],
        push=[pushc[:, b] for b in range(pushc.shape[1])],
        push_demo=pk,
        push_step=push_step,
        ys=ys,
        yf=yf,
        conv=conv_fn(yf),
        lyap=_lyapunov_decrease(run, ys, cycle),
        pert_ok=conv_fn(ptraj[-1]),
        push_ok=conv_fn(pushc[-1]),
        horizon=horizon,
    )


def _detj(
    run: Runner,
    d: _Demos,
    box: tuple[F64, F64, float],
    names: list[str],
    dims: tuple[list[int], list[int]],
    s: EvalSettings,
) -> _DetJ:
    """The determinant of J on a dense grid of the box, on slices through the target, at every demo sample."""
    box_lo, box_hi, _ = box
    m = run.model.dim
    pts = [_grid(box_lo, box_hi, s.grid_points), np.concatenate(d.chart)]
    dets = [run.det(pts[0]), run.det(pts[1])]
    slices: list[SliceResult] = []
    for i, j in _slice_pairs(*dims):
        xs = np.linspace(box_lo[i], box_hi[i], s.slice_res)
        yy = np.linspace(box_lo[j], box_hi[j], s.slice_res)
        X, Y = np.meshgrid(xs, yy)
        P = np.zeros((X.size, m))
        P[:, i], P[:, j] = X.ravel(), Y.ravel()
        det = run.det(P).reshape(X.shape)
        v = run.velocity(P)[:, [i, j]].reshape(*X.shape, 2)
        slices.append(SliceResult((i, j), (names[i], names[j]), xs, yy, det, v))
        pts.append(P)
        dets.append(det.ravel())
    return _DetJ(slices, np.concatenate(pts), np.concatenate(dets))


def _cycle_metrics(
    run: Runner, d: _Demos, rollouts: tuple[F64, F64], pos: list[int], ev_fid: FI.Fidelity
) -> dict[str, float | None]:
    """The limit-cycle headline metrics (issue 4 names) from the cycle figures."""
    traj, roll_chart = rollouts
    demo_f = [_features(run, x, c, pos, [])[0] for x, c in zip(d.states, d.chart, strict=True)]
    roll_f = [_features(run, traj[:, k], roll_chart[:, k], pos, [])[0] for k in range(len(d.ids))]
    lens = d.lens
    per, amp = ev_fid.get("period"), ev_fid.get("amplitude")
    tails = np.concatenate([f[len(f) // 2 :] for f in demo_f])
    if tails.shape[1] < 3:
        tails = np.concatenate([tails, np.zeros((len(tails), 3 - tails.shape[1]))], 1)
    frame = M.CycleFrame.fit(tails)
    heights = []
    for r, n in zip(roll_f, lens, strict=True):
        seg = r[n:]
        if seg.shape[1] < 3:
            seg = np.concatenate([seg, np.zeros((len(seg), 3 - seg.shape[1]))], 1)
        heights.append(float(np.mean(np.abs(frame.plane_coords(seg)[:, 2]))) if len(seg) else math.inf)
    return {
        "cycle_period_s": None if per is None or not math.isfinite(per.value) else per.value,
        "demo_cycle_period_s": None if per is None or not math.isfinite(per.reference) else per.reference,
        "cycle_radius_err_m": None if amp is None else amp.value,
        "cycle_height_dev_m": float(np.mean(heights)) if heights else None,
    }


def _checks(
    st: _Stability,
    det: _DetJ,
    roll: list[F64],
    box: tuple[F64, F64, float],
    pos: list[int],
    s: EvalSettings,
    dt: float,
    m: int,
    rows: tuple[list[dict[str, Any]], list[dict[str, Any]]],
) -> dict[str, Any]:
    finite = np.isfinite(det.dets)
    dets_f = np.where(finite, det.dets, -np.inf)
    k_min = int(np.argmin(dets_f))
    checks: dict[str, Any] = {
        "n_random": int(s.n_random),
        "n_converged": int(st.conv.sum()),
        "lyapunov_decrease_rate": st.lyap,
        "perturbed_converged": int(st.pert_ok.sum()),
        "perturbed_total": len(st.pert_ok),
        "push_converged": int(st.push_ok.sum()),
        "push_total": len(st.push_ok),
        "rollouts_finite": bool(all(np.isfinite(r).all() for r in roll)),
        "det_points": len(det.dets),
        "det_nonfinite": int((~finite).sum()),
        "min_det_jacobian": float(dets_f[k_min]),
        "min_det_at": det.points[k_min].tolist(),
        "pos_extent_m": box[2] if pos else None,
        "horizon_steps": st.horizon,
        "horizon_s": st.horizon * dt,
        "grid_per_dim": max(3, int(s.grid_points ** (1.0 / m))),
        "box_lo": box[0].tolist(),
        "box_hi": box[1].tolist(),
        "train": M.average_metrics(rows[0]) if rows[0] else None,
        "val": M.average_metrics(rows[1]) if rows[1] else None,
    }
    checks["stable"] = bool(
        st.conv.all()
        and len(st.conv) > 0
        and (st.lyap is None or st.lyap == 1.0)
        and checks["rollouts_finite"]
        and st.pert_ok.all()
        and st.push_ok.all()
    )
    return checks


def evaluate_skill(
    model: StableVectorField,
    data: SkillData,
    split: tuple[list[int], list[int]],
    settings: EvalSettings | None = None,
    progress: Callable[[str], None] | None = None,
    thresholds: FI.Thresholds | None = None,
    limits: VelocityLimits | None = None,
) -> Evaluation:
    """Run the report's rollouts and checks for one skill (see the module docstring).

    The evaluation runs with ``settings.threads`` torch threads (restored afterwards),
    so its figures are the same wherever it runs.

    Args:
        model: the trained chart-level field (eval mode).
        data: the skill's data (demos, target, group, dt).
        split: (train demo indices, validation demo indices).
        settings: tolerances and sizes; defaults of :class:`EvalSettings`.
        progress: called with a short message before each phase.
        thresholds: when a fidelity figure is good, warns or fails (DESIGN defaults).
        limits: the command limits the artifact will run with (see :class:`Runner`).

    Returns:
        The :class:`Evaluation` (the report adds the training metrics to ``metrics``).
    """
    s = settings or EvalSettings()
    with torch_threads(s.threads):
        return _evaluate(
            model, data, split, s, progress or (lambda _msg: None), thresholds or FI.Thresholds(), limits
        )


def _evaluate(
    model: StableVectorField,
    data: SkillData,
    split: tuple[list[int], list[int]],
    s: EvalSettings,
    say: Callable[[str], None],
    th: FI.Thresholds,
    limits: VelocityLimits | None,
) -> Evaluation:
    """:func:`evaluate_skill` with its defaults filled in."""
    cycle, dt = _is_cycle(model), float(data.dt)
    run = Runner(
        data.name, data.group, data.chart, np.asarray(data.target), model, s.chunk, limits,
        max_step=s.cycle_step_s if cycle else None,
    )
    names, pos, rot = _dim_names(model)
    d = _demos(run, data, split)
    say("rollouts from the demo starts")
    steps = _rollout_steps(run, d, s, dt, cycle, pos)
    traj = run.rollout(run.from_chart(np.stack([c[0] for c in d.chart])), dt, steps)
    roll_chart = run.chart(traj)
    rows = _per_demo_rows(run, data, d, traj)
    fid, feature = _fidelity(run, d, traj, roll_chart, (pos, rot), dt, cycle, th)
    box = _box(d, model, s, pos, rot)
    st = _stability(run, d, box, (pos, rot), s, dt, cycle, say)
    det = _detj(run, d, box, names, (pos, rot), s)
    rollout_chart = [roll_chart[:n, k] for k, n in enumerate(d.lens)]
    split_rows = ([r for r in rows if r["split"] == "train"], [r for r in rows if r["split"] == "val"])
    checks = _checks(st, det, rollout_chart, box, pos, s, dt, model.dim, split_rows)
    checks["velocity_limits"] = run.skill.velocity_limits._asdict()
    checks["runtime_refused"] = run.refused
    metrics: dict[str, Any] = dict(M.average_metrics(rows))
    metrics["convergence_rate"] = float(st.conv.mean()) if len(st.conv) else None
    metrics["min_det_jacobian"] = checks.pop("min_det_jacobian")
    if cycle and pos:
        metrics.update(_cycle_metrics(run, d, (traj, roll_chart), pos, fid))
    metrics["demo_rmse_pos_m"], metrics["rmse_floor_pos_m"] = _rmse_references(run, d, cycle)
    return Evaluation(
        skill=data.name,
        group=data.group,
        dim_names=names,
        pos_dims=pos,
        rot_dims=rot,
        is_cycle=cycle,
        dt=dt,
        demo_names=[data.demo_names[i] for i in d.ids],
        train_demos=[d.ids.index(i) for i in split[0] if i in d.ids],
        val_demos=[d.ids.index(i) for i in split[1] if i in d.ids],
        demo_chart=d.chart,
        rollout_chart=rollout_chart,
        rollout_long_chart=[roll_chart[:, k] for k in range(len(d.ids))],
        demo_pos=[run.pos_quat(x)[0] for x in d.states],
        rollout_pos=[run.pos_quat(traj[:n, k])[0] for k, n in enumerate(d.lens)],
        per_demo=rows,
        perturbed_chart=st.perturbed,
        perturbed_demo=st.perturbed_demo,
        push_chart=st.push,
        push_demo=st.push_demo,
        push_step=st.push_step,
        random_starts=st.ys,
        random_final=st.yf,
        random_converged=st.conv,
        box_lo=box[0],
        box_hi=box[1],
        slices=det.slices,
        min_det_jacobian=metrics["min_det_jacobian"],
        min_det_at=np.asarray(checks["min_det_at"]),
        metrics=metrics,
        checks=checks,
        fidelity=fid,
        feature=feature,
        settings=asdict(s),
    )


def _rmse_references(run: Runner, d: _Demos, cycle: bool) -> tuple[float | None, float | None]:
    """The references of ``rmse_pos_m``: ``demo_rmse_pos_m`` and ``rmse_floor_pos_m``.

    ``demo_rmse_pos_m``: the demos' own index-aligned position RMSE to their nearest other,
    the mean (:func:`lieskill.fidelity.metrics.rmse_spread`). ``rmse_floor_pos_m``: the least
    mean RMSE any deterministic skill can have here: demos that start within
    :data:`~lieskill.fidelity.floor.START_TOL_FRACTION` of the motion's extent of each other
    share one rollout (:func:`lieskill.fidelity.floor.rmse_floor`). Both ``None`` for limit
    cycles (their index-aligned error is mostly phase), one demo, or no positions.
    """
    pos = [run.pos_quat(x)[0] for x in d.states]
    if cycle or len(pos) < 2 or any(p is None for p in pos):
        return None, None
    paths = [p for p in pos if p is not None]
    tol = FL.START_TOL_FRACTION * FI.motion_extent(paths)
    return float(np.mean(M.rmse_spread(paths))), float(np.mean(FL.rmse_floor(paths, tol)))


def _pick_demos(demo_ids: list[int], split: tuple[list[int], list[int]], n: int) -> list[int]:
    """Up to n demos, alternating training and validation ones."""
    tr = [i for i in split[0] if i in demo_ids]
    val = [i for i in split[1] if i in demo_ids and i not in tr]
    out: list[int] = []
    for a, b in itertools.zip_longest(tr, val):
        for c in (a, b):
            if c is not None and c not in out and len(out) < n:
                out.append(c)
    return out or demo_ids[:n]


def _converged(
    run: Runner, y: F64, pos: list[int], rot: list[int], s: EvalSettings, is_cycle: bool
) -> NDArray[np.bool_]:
    """Which chart states count as converged (see :class:`EvalSettings`); non-finite ones never."""
    model = run.model
    if not is_cycle:
        scale = model.scale.detach().double().numpy()
        return ST.at_target(y, pos, rot, scale, s.tol_pos_m, s.tol_rot_rad, s.tol_lin)
    finite: NDArray[np.bool_] = np.asarray(np.isfinite(y).all(1), dtype=bool)
    prim = model.primitive
    assert isinstance(prim, LimitCyclePrimitive)
    with torch.no_grad():
        z = torch.as_tensor(run.latent(np.where(finite[:, None], y, 0.0)), dtype=run.dtype)
        d = prim.orbital_distance(z).double().numpy()
    out: NDArray[np.bool_] = finite & (d <= s.tol_cycle)
    return out


def _lyapunov_decrease(run: Runner, ys: F64, is_cycle: bool) -> float | None:
    """Share of points (z ≠ 0) where the latent V = ‖z‖² decreases, ``2 z·g(z) < 0`` (point primitives)."""
    if is_cycle or len(ys) == 0:
        return None
    z = torch.as_tensor(run.latent(ys), dtype=run.dtype)
    with torch.no_grad():
        g = run.model.primitive(z)
    vdot = (2 * (z * g).sum(-1)).double().numpy()
    nz = np.linalg.norm(z.double().numpy(), axis=1) > 1e-6
    if not nz.any():
        return 1.0
    return float((vdot[nz] < 0).mean())
