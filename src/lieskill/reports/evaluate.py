"""Evaluate a trained skill: rollouts, perturbations, pushes, convergence, det J (issue 4).

:func:`evaluate_skill` runs everything the report shows and returns an
:class:`Evaluation` (arrays for the figures and the rerun recording, and the
metrics of :mod:`lieskill.reports.metrics`):

- a rollout from the first state of every demo, as long as the demo (training and
  validation demos told apart), compared sample by sample with the demo;
- rollouts from perturbed demo starts (random position and orientation offsets)
  and reactive rollouts with a push in the middle (a ``disturbance(t, x) -> x``
  as in ``GroupField.rollout(mode="reactive")``);
- ``convergence_rate`` over N random starts in the workspace box (the demos'
  chart bounding box, enlarged): a point primitive converges when its chart
  distance to the target is within the position / rotation tolerance at the end of
  the horizon, a limit cycle when its latent orbital distance is within
  ``tol_cycle``; the latent Lyapunov decrease ``V̇ = 2 z·g(z) < 0`` is checked at the
  same starts (point primitives);
- det J_f on a dense grid of the box, on 2-D slices through the target and at
  every demo sample (``min_det_jacobian``).

Rollouts integrate the control law on the group, ``x ← x·exp(Δt·ξ(x))`` (thesis
eq. 3.20), batched, with :class:`~lieskill.skill.fast.CompiledField`.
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
from torch import Tensor

from lieskill.lie import group_from_spec
from lieskill.reports import metrics as M
from lieskill.skill import GroupField, StableVectorField
from lieskill.skill.fast import CompiledField
from lieskill.skill.primitives import LimitCyclePrimitive
from lieskill.stages.skilldata import SkillData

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
    """

    n_random: int = 1000
    seed: int = 0
    tol_pos_m: float = 0.01
    tol_rot_rad: float = 0.05
    tol_lin: float = 0.05
    tol_cycle: float = 0.05
    horizon_factor: float = 3.0
    box_margin: float = 0.25
    n_perturbed: int = 4
    n_demos_perturbed: int = 3
    perturb_pos_frac: float = 0.1
    perturb_rot_rad: float = 0.3
    push_pos_frac: float = 0.15
    push_rot_rad: float = 0.2
    grid_points: int = 50_000
    slice_res: int = 61
    chunk: int = 4096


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
    """Everything the report shows about one skill (arrays in chart coordinates unless noted)."""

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
    settings: dict[str, Any] = field(default_factory=dict)


def split_from_summary(data: SkillData, summary: dict[str, Any]) -> tuple[list[int], list[int]]:
    """The train/validation demo split of a training run (``train_summary.json``).

    Uses explicit ``train_demos`` / ``val_demos`` keys when present, else replays
    :func:`lieskill.stages.train.split_demos` from the recorded seed and number of
    validation demos.
    """
    if "train_demos" in summary and "val_demos" in summary:
        return [int(i) for i in summary["train_demos"]], [int(i) for i in summary["val_demos"]]
    from lieskill.schemas.skill import TrainConfig
    from lieskill.stages.train import split_demos

    demos = [i for i, sl in enumerate(data.demo_slices()) if len(sl)]
    n = len(demos)
    n_val = int(summary.get("n_val_demos", 0))
    if summary.get("val_is_train", False) or n < 3 or n_val <= 0 or n_val >= n:
        return demos, demos
    cfg = TrainConfig(seed=int(summary.get("seed", 0)), val_fraction=n_val / n)
    tr, val, _ = split_demos(data, cfg)
    return tr, val


# ---------------------------------------------------------------------------------------------
class _Engine:
    """Batched, chunked evaluation of the field and Euler rollouts on the group."""

    def __init__(self, data: SkillData, model: StableVectorField, chunk: int) -> None:
        self.model = model
        self.dtype = next(model.parameters()).dtype
        self.cf = CompiledField(model, self.dtype)
        chart = data.chart if data.group.startswith("se3") else None
        self.group: Any = group_from_spec(data.group, **({"chart": chart} if chart else {}))
        self.target = torch.as_tensor(np.asarray(data.target), dtype=self.dtype)
        self.gf = GroupField(self.group, self.target, model)
        self.scale = model.scale.detach().to(self.dtype)
        self.chunk = chunk
        self.gname = data.group.lower()

    def t(self, a: NDArray[np.floating]) -> Tensor:
        return torch.as_tensor(np.asarray(a), dtype=self.dtype)

    def _chunked(self, fn: Callable[[Tensor], Tensor], y: Tensor) -> Tensor:
        if y.shape[0] <= self.chunk:
            return fn(y)
        return torch.cat([fn(y[i : i + self.chunk]) for i in range(0, y.shape[0], self.chunk)])

    def velocity(self, y: Tensor) -> Tensor:
        return self._chunked(self.cf, y)

    def det(self, y: Tensor) -> Tensor:
        def one(c: Tensor) -> Tensor:
            with torch.no_grad():
                _, J = self.cf.latent_and_jacobian(c * (1.0 / self.scale))
                det: Tensor = torch.linalg.det(J.double())
                return det.to(self.dtype)

        return self._chunked(one, y)

    def latent(self, y: Tensor) -> Tensor:
        def one(c: Tensor) -> Tensor:
            with torch.no_grad():
                return self.cf.latent_and_jacobian(c * (1.0 / self.scale))[0].clone()

        return self._chunked(one, y)

    def chart(self, x: Tensor) -> Tensor:
        with torch.no_grad():
            return self.gf.chart(x)

    def from_chart(self, y: Tensor) -> Tensor:
        with torch.no_grad():
            return self.gf.from_chart(y)

    def rollout(
        self,
        x0: Tensor,
        dt: float,
        steps: int,
        disturbance: Callable[[int, Tensor], Tensor] | None = None,
    ) -> Tensor:
        """(steps+1, B, rep) states of the Euler control law from x0 (B, rep).

        Without a disturbance this is eq. 3.20; with one it is the reactive law
        (eq. 3.21, the semantics of ``GroupField.rollout(mode="reactive")``): the
        measured state ``x(t) = disturbance(t, x_des(t))`` is recorded and stepped from.
        """
        x = x0 if disturbance is None else disturbance(0, x0)
        xs = [x]
        with torch.no_grad():
            for t in range(steps):
                y = self.group.log_at(x, self.target)
                yd = self.velocity(y)
                yd = torch.nan_to_num(yd, nan=0.0, posinf=0.0, neginf=0.0)
                x = self.group.compose(x, self.group.exp(dt * self.group.chart_to_body(y, yd)))
                if disturbance is not None:
                    x = disturbance(t + 1, x)
                xs.append(x)
        return torch.stack(xs)

    def pos_quat(self, x: Tensor) -> tuple[F64 | None, F64 | None]:
        """Positions (…, 3 or n) and quaternions (…, 4) of states (None where the group has none)."""
        a = x.detach().double().numpy()
        if self.gname.startswith("se3"):
            return a[..., :3], a[..., 3:7]
        if self.gname == "so3":
            return None, a
        return a, None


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


def _clip_rot(y: F64, rot: list[int], max_angle: float = 0.9 * math.pi) -> F64:
    if not rot:
        return y
    r = y[:, rot]
    n = np.linalg.norm(r, axis=1, keepdims=True)
    y[:, rot] = r * np.minimum(1.0, max_angle / np.maximum(n, 1e-12))
    return y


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


def evaluate_skill(
    model: StableVectorField,
    data: SkillData,
    split: tuple[list[int], list[int]],
    settings: EvalSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> Evaluation:
    """Run the report's rollouts and checks for one skill (see the module docstring).

    Args:
        model: the trained chart-level field (eval mode).
        data: the skill's data (demos, target, group, dt).
        split: (train demo indices, validation demo indices).
        settings: tolerances and sizes; defaults of :class:`EvalSettings`.
        progress: called with a short message before each phase.

    Returns:
        The :class:`Evaluation`; ``metrics`` holds the rollout metrics (the training
        metrics are added by the report).
    """
    s = settings or EvalSettings()
    say = progress or (lambda _msg: None)
    eng = _Engine(data, model, s.chunk)
    rng = np.random.default_rng(s.seed)
    names, pos, rot = _dim_names(model)
    m = model.dim
    is_cycle = isinstance(model.primitive, LimitCyclePrimitive) or bool(
        getattr(model.primitive, "is_cycle", False)
    )
    dt = float(data.dt)
    slices_idx = data.demo_slices()
    demo_ids = [i for i, sl in enumerate(slices_idx) if len(sl) >= 2]
    demo_chart = [np.asarray(data.states[slices_idx[i]], dtype=np.float64) for i in demo_ids]
    lens = [len(d) for d in demo_chart]
    train_set, val_set = set(split[0]), set(split[1])

    # ---- rollouts from every demo start ------------------------------------------------
    say("rollouts from the demo starts")
    starts = eng.from_chart(eng.t(np.stack([d[0] for d in demo_chart])))
    traj = eng.rollout(starts, dt, max(lens) - 1)
    roll_chart = eng.chart(traj).double().numpy()
    demo_states = [eng.from_chart(eng.t(d)) for d in demo_chart]
    per_demo: list[dict[str, Any]] = []
    rollout_chart: list[F64] = []
    demo_pos: list[F64 | None] = []
    rollout_pos: list[F64 | None] = []
    for k, i in enumerate(demo_ids):
        T = lens[k]
        rc = roll_chart[:T, k]
        rollout_chart.append(rc)
        pr, qr = eng.pos_quat(traj[:T, k])
        pd, qd = eng.pos_quat(demo_states[k])
        demo_pos.append(pd)
        rollout_pos.append(pr)
        row: dict[str, Any] = {
            "demo": data.demo_names[i],
            "index": i,
            "split": "train" if i in train_set else ("val" if i in val_set else "unused"),
            "samples": T,
        }
        finite = bool(np.isfinite(rc).all())
        if pr is not None and pd is not None and finite:
            row["rmse_pos_m"] = M.rmse_pos(pr, pd)
            row["dtw_pos_m"] = M.dtw_distance(pr, pd)
            row["frechet_pos_m"] = M.frechet_distance(pr, pd)
            row["final_pos_err_m"] = M.final_pos_err(pr, pd)
        else:
            for key in ("rmse_pos_m", "dtw_pos_m", "frechet_pos_m", "final_pos_err_m"):
                row[key] = None if pr is None else math.inf
        if qr is not None and qd is not None and finite:
            row["rmse_rot_rad"] = M.rmse_rot(qr, qd)
            row["final_rot_err_rad"] = M.final_rot_err(qr, qd)
        else:
            row["rmse_rot_rad"] = row["final_rot_err_rad"] = None if qr is None else math.inf
        per_demo.append(row)

    # ---- workspace box ---------------------------------------------------------------------
    allc = np.concatenate(demo_chart)
    lo, hi = allc.min(0), allc.max(0)
    rng_w = hi - lo
    scale = model.scale.detach().double().numpy()
    margin = np.maximum(s.box_margin * rng_w, 0.1 * scale)
    box_lo, box_hi = lo - margin, hi + margin
    if rot:
        rb = np.minimum(np.maximum(np.abs(box_lo[rot]), np.abs(box_hi[rot])), 0.9 * math.pi)
        box_lo[rot], box_hi[rot] = np.maximum(box_lo[rot], -rb), np.minimum(box_hi[rot], rb)
    extent = float(np.max(rng_w[pos])) if pos else 1.0
    extent = max(extent, 1e-3)

    # ---- perturbed starts and pushes -------------------------------------------------------
    say("perturbed and pushed rollouts")
    pick = _pick_demos(demo_ids, split, s.n_demos_perturbed)
    pk = [demo_ids.index(i) for i in pick]
    y0 = np.repeat(np.stack([demo_chart[k][0] for k in pk]), s.n_perturbed, 0)
    off = _offsets(rng, len(y0), m, pos, rot, s.perturb_pos_frac * extent, s.perturb_rot_rad)
    y0 = _clip_rot(y0 + off, rot)
    horizon = math.ceil(s.horizon_factor * max(lens))
    ptraj = eng.chart(eng.rollout(eng.from_chart(eng.t(y0)), dt, horizon)).double().numpy()
    perturbed_chart = [ptraj[:, b] for b in range(ptraj.shape[1])]
    perturbed_demo = [pick[b // s.n_perturbed] for b in range(len(y0))]

    push_step = max(1, int(0.5 * min(lens[k] for k in pk)))
    push = _offsets(rng, len(pk), m, pos, rot, s.push_pos_frac * extent, s.push_rot_rad)
    push_t = eng.t(push)

    def disturbance(t: int, x: Tensor) -> Tensor:
        if t != push_step:
            return x
        return eng.from_chart(eng.chart(x) + push_t)

    x0 = eng.from_chart(eng.t(np.stack([demo_chart[k][0] for k in pk])))
    pushc = eng.chart(eng.rollout(x0, dt, horizon, disturbance)).double().numpy()
    push_chart = [pushc[:, b] for b in range(pushc.shape[1])]

    # ---- convergence from random starts ------------------------------------------------------
    say(f"convergence from {s.n_random} random starts")
    ys = rng.uniform(box_lo, box_hi, size=(s.n_random, m))
    ys = _clip_rot(ys, rot)
    steps = horizon
    xr = eng.from_chart(eng.t(ys))
    xf = _converge_rollout(
        eng,
        xr,
        dt,
        steps,
        lambda x: _converged(eng, model, eng.chart(x).double().numpy(), pos, rot, s, is_cycle),
    )
    yf = eng.chart(xf).double().numpy()
    conv = _converged(eng, model, yf, pos, rot, s, is_cycle)
    lyap = _lyapunov_decrease(eng, model, ys, is_cycle)
    perturbed_final = np.stack([p[-1] for p in perturbed_chart])
    push_final = np.stack([p[-1] for p in push_chart])
    pert_ok = _converged(eng, model, perturbed_final, pos, rot, s, is_cycle)
    push_ok = _converged(eng, model, push_final, pos, rot, s, is_cycle)

    # ---- det J: dense grid, slices, demo samples ----------------------------------------------
    say("det J on a dense grid and on slices")
    grid = _grid(box_lo, box_hi, s.grid_points)
    pts = np.concatenate([grid, allc])
    dets = eng.det(eng.t(pts)).double().numpy()
    slices: list[SliceResult] = []
    for i, j in _slice_pairs(pos, rot):
        xs = np.linspace(box_lo[i], box_hi[i], s.slice_res)
        yy = np.linspace(box_lo[j], box_hi[j], s.slice_res)
        X, Y = np.meshgrid(xs, yy)
        P = np.zeros((X.size, m))
        P[:, i], P[:, j] = X.ravel(), Y.ravel()
        Pt = eng.t(P)
        d = eng.det(Pt).double().numpy().reshape(X.shape)
        v = eng.velocity(Pt).double().numpy()[:, [i, j]].reshape(*X.shape, 2)
        slices.append(SliceResult((i, j), (names[i], names[j]), xs, yy, d, v))
        pts = np.concatenate([pts, P])
        dets = np.concatenate([dets, d.ravel()])
    finite = np.isfinite(dets)
    dets_f = np.where(finite, dets, -np.inf)
    k_min = int(np.argmin(dets_f))
    min_det = float(dets_f[k_min])

    # ---- metrics ------------------------------------------------------------------------------
    avg = M.average_metrics(per_demo)
    tr_rows = [r for r in per_demo if r["split"] == "train"]
    val_rows = [r for r in per_demo if r["split"] == "val"]
    metrics: dict[str, Any] = dict(avg)
    metrics["convergence_rate"] = float(conv.mean()) if len(conv) else None
    metrics["min_det_jacobian"] = min_det
    if is_cycle and pos:
        metrics.update(_cycle(rollout_chart, demo_chart, pos, model, dt))
    checks = {
        "n_random": int(s.n_random),
        "n_converged": int(conv.sum()),
        "lyapunov_decrease_rate": lyap,
        "perturbed_converged": int(pert_ok.sum()),
        "perturbed_total": len(pert_ok),
        "push_converged": int(push_ok.sum()),
        "push_total": len(push_ok),
        "rollouts_finite": bool(all(np.isfinite(r).all() for r in rollout_chart)),
        "det_points": len(dets),
        "det_nonfinite": int((~finite).sum()),
        "min_det_at": pts[k_min].tolist(),
        "pos_extent_m": extent if pos else None,
        "horizon_steps": steps,
        "horizon_s": steps * dt,
        "grid_per_dim": max(3, int(s.grid_points ** (1.0 / m))),
        "box_lo": box_lo.tolist(),
        "box_hi": box_hi.tolist(),
        "train": M.average_metrics(tr_rows) if tr_rows else None,
        "val": M.average_metrics(val_rows) if val_rows else None,
    }
    stable = (
        metrics["convergence_rate"] == 1.0
        and (lyap is None or lyap == 1.0)
        and checks["rollouts_finite"]
        and bool(pert_ok.all())
        and bool(push_ok.all())
    )
    checks["stable"] = bool(stable)
    return Evaluation(
        skill=data.name,
        group=data.group,
        dim_names=names,
        pos_dims=pos,
        rot_dims=rot,
        is_cycle=is_cycle,
        dt=dt,
        demo_names=[data.demo_names[i] for i in demo_ids],
        train_demos=[demo_ids.index(i) for i in split[0] if i in demo_ids],
        val_demos=[demo_ids.index(i) for i in split[1] if i in demo_ids],
        demo_chart=demo_chart,
        rollout_chart=rollout_chart,
        demo_pos=demo_pos,
        rollout_pos=rollout_pos,
        per_demo=per_demo,
        perturbed_chart=perturbed_chart,
        perturbed_demo=[demo_ids.index(i) for i in perturbed_demo],
        push_chart=push_chart,
        push_demo=pk,
        push_step=push_step,
        random_starts=ys,
        random_final=yf,
        random_converged=conv,
        box_lo=box_lo,
        box_hi=box_hi,
        slices=slices,
        min_det_jacobian=min_det,
        min_det_at=pts[k_min],
        metrics=metrics,
        checks=checks,
        settings=asdict(s),
    )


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


def _converge_rollout(
    eng: _Engine,
    x: Tensor,
    dt: float,
    steps: int,
    done: Callable[[Tensor], NDArray[np.bool_]] | None = None,
    every: int = 25,
) -> Tensor:
    """The states after ``steps`` Euler steps (no history kept).

    With ``done``, every ``every`` steps the states it reports converged are frozen
    (kept as they are, no longer stepped): "converged within the horizon".
    """
    out = x.clone()
    active = torch.arange(x.shape[0])
    cur = x
    with torch.no_grad():
        for k in range(steps):
            y = eng.group.log_at(cur, eng.target)
            yd = torch.nan_to_num(eng.velocity(y), nan=0.0, posinf=0.0, neginf=0.0)
            cur = eng.group.compose(cur, eng.group.exp(dt * eng.group.chart_to_body(y, yd)))
            if done is not None and (k + 1) % every == 0 and k + 1 < steps:
                fin = torch.from_numpy(done(cur))
                out[active[fin]] = cur[fin]
                active, cur = active[~fin], cur[~fin]
                if active.numel() == 0:
                    break
        out[active] = cur
    return out


def _converged(
    eng: _Engine,
    model: StableVectorField,
    y: F64,
    pos: list[int],
    rot: list[int],
    s: EvalSettings,
    is_cycle: bool,
) -> NDArray[np.bool_]:
    """Which final chart states count as converged (see :class:`EvalSettings`)."""
    finite: NDArray[np.bool_] = np.asarray(np.isfinite(y).all(1), dtype=bool)
    yc = np.where(finite[:, None], y, 0.0)
    if is_cycle:
        z = eng.latent(eng.t(yc))
        prim = model.primitive
        assert isinstance(prim, LimitCyclePrimitive)
        with torch.no_grad():
            d = prim.orbital_distance(z).double().numpy()
        out: NDArray[np.bool_] = finite & (d <= s.tol_cycle)
        return out
    ok = finite.copy()
    if pos:
        ok &= np.linalg.norm(yc[:, pos], axis=1) <= s.tol_pos_m
    if rot:
        ok &= np.linalg.norm(yc[:, rot], axis=1) <= s.tol_rot_rad
    lin = [i for i in range(y.shape[1]) if i not in pos and i not in rot]
    if lin:
        sc = model.scale.detach().double().numpy()[lin]
        ok &= (np.abs(yc[:, lin]) <= s.tol_lin * sc).all(1)
    return ok


def _lyapunov_decrease(eng: _Engine, model: StableVectorField, ys: F64, is_cycle: bool) -> float | None:
    """Share of points (z ≠ 0) where the latent V = ‖z‖² decreases, ``2 z·g(z) < 0`` (point primitives)."""
    if is_cycle or len(ys) == 0:
        return None
    z = eng.latent(eng.t(ys))
    with torch.no_grad():
        g = model.primitive(z)
    vdot = (2 * (z * g).sum(-1)).double().numpy()
    nz = np.linalg.norm(z.double().numpy(), axis=1) > 1e-6
    if not nz.any():
        return 1.0
    return float((vdot[nz] < 0).mean())


def _cycle(
    rollout_chart: list[F64], demo_chart: list[F64], pos: list[int], model: StableVectorField, dt: float
) -> dict[str, float | None]:
    """Limit-cycle metrics in chart positions (the target frame), against the demos' plane."""
    p3 = pos[:3]

    def to3(a: F64) -> F64:
        out = np.zeros((len(a), 3))
        out[:, : len(p3)] = a[:, p3]
        return out

    demos = [to3(d) for d in demo_chart]
    rolls = [to3(r) for r in rollout_chart if np.isfinite(r).all()]
    tails = np.concatenate([d[len(d) // 2 :] for d in demos])
    frame = M.CycleFrame.fit(tails)
    if len(p3) == 2:  # planar: the plane is the chart plane
        frame = M.CycleFrame(np.r_[tails[:, :2].mean(0), 0.0], np.eye(3))
    if not rolls:
        return {
            "cycle_period_s": None,
            "demo_cycle_period_s": None,
            "cycle_radius_err_m": math.inf,
            "cycle_height_dev_m": math.inf,
        }
    return M.cycle_metrics(rolls, demos, frame, dt)
