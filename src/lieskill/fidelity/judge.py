"""Fidelity: how far a skill's rollouts are from the demos, against the demos' own spread.

This is DESIGN "Fidelity", the one definition the report, the benchmarks, model
selection during training and the tests share. It is plain NumPy on arrays the
caller chooses (positions for SE(3) skills, rotation vectors / angles for SO(3),
coordinates for Rⁿ, or any feature array), with no dependency on the report.

Definitions (DESIGN "Fidelity"):

- DTW per sample: ``DTW(a, b) / len(b)`` with a Euclidean point cost and the steps
  (1,0), (0,1), (1,1) (:func:`lieskill.fidelity.metrics.dtw_distance`).
- A skill's distance to demo i: the DTW per sample of the rollout from demo i's first
  state, sampled at demo i's own time stamps (same count), to demo i.
- The demos' own spread: for each demo i the DTW per sample of its nearest other demo
  to it (min over j ≠ i); the spread is the median over i.
- Faithful when the median over demos of the skill's distance is ≤ the spread
  (:attr:`Thresholds.faithful` × the spread); warn up to 2× (:attr:`Thresholds.fail`);
  fail beyond. The same for the discrete Fréchet distance, for the end pose (the
  distance of the rollout's end to the target against the demos' ends around it) and for
  the duration (arrival time, :func:`arrival_time`). The arrival's spread is never below
  what a skill can reach: demos that start together (within 1 % of the extent) get one
  rollout, which arrives once (:func:`lieskill.fidelity.floor.arrival_floor`).
- The worst start (``dtw_worst``, :func:`worst_start_figure`): the largest of the skill's
  DTW distances against the same spread, in the same bands — every demo start's rollout
  as close to its demo as the demos are to each other, so one start that goes elsewhere
  (a demo set that splits, a start the field sends down the wrong branch) is not hidden
  by the median.
- One demo (or demos whose spread is 0, below 0.01 % of the extent): no spread; the reference falls back to
  :attr:`Thresholds.fallback_fraction` of the motion's extent (:func:`motion_extent`),
  and the :class:`Comparison` says so in its ``note``.

Limit cycles (period, radius/amplitude, plane, one cycle's phase-free shape, and whether
the cycle's centre lies inside the demonstrated loop) are in
:mod:`lieskill.fidelity.cycles`, which builds on the same :class:`Comparison`.

Example::

    from lieskill.fidelity.judge import Thresholds, judge_paths
    fid = judge_paths(demos, rollouts, target=np.zeros(3), dt=0.01)
    print(fid.status, [c.sentence() for c in fid.comparisons])
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from lieskill.fidelity.floor import START_TOL_FRACTION, arrival_floor
from lieskill.fidelity.metrics import dtw_many, frechet_many

__all__ = [
    "ARRIVAL_FRACTION",
    "Comparison",
    "Fidelity",
    "Status",
    "Thresholds",
    "arrival_time",
    "compare_distance",
    "compare_relative",
    "duration_figure",
    "end_figure",
    "judge_paths",
    "motion_extent",
    "nearest_other",
    "pairwise_path_distances",
    "path_figure",
    "rollout_distances",
    "worst",
    "worst_start_figure",
]

F64 = NDArray[np.float64]
Array = NDArray[np.floating]
Status = Literal["good", "warn", "fail"]
Measure = Literal["dtw", "frechet"]
_ORDER: dict[Status, int] = {"good": 0, "warn": 1, "fail": 2}
ARRIVAL_FRACTION = 0.05
"""A path has arrived within this share of its start's distance to the target (or at its demo's end)."""
_ZERO = 1e-4
"""A spread below this share of the extent counts as no spread (identical demos, up to rounding)."""


@dataclass(frozen=True)
class Thresholds:
    """When a figure is good, a warning or a failure (DESIGN "Fidelity" defaults).

    Attributes:
        faithful: good when the skill's figure is ≤ this × the demos' spread.
        fail: fail when it is > this × the spread (warn in between).
        period_good: limit cycles: good when the period is within this share of the demos'.
        period_fail: fail when it is off by more than this share (warn in between).
        fallback_fraction: one demo, or no spread: the reference is this share of the
            motion's extent (duration: of the demos' median duration).
        tilt_floor_rad: the cycle plane's tilt is compared with at least this angle (also
            its fallback: an angle has no extent); below ~2° a plane is within any
            recording's precision.
        spread_floor_fraction: the reference is never below this share of the extent
            (0: the demos' spread as it is, DESIGN's rule).
    """

    faithful: float = 1.0
    fail: float = 2.0
    period_good: float = 0.05
    period_fail: float = 0.10
    fallback_fraction: float = 0.05
    tilt_floor_rad: float = 0.035
    spread_floor_fraction: float = 0.0

    def __post_init__(self) -> None:
        if not 0 < self.faithful <= self.fail:
            raise ValueError(f"thresholds need 0 < faithful ≤ fail, got {self.faithful} and {self.fail}")
        if not 0 <= self.period_good <= self.period_fail:
            raise ValueError(
                f"thresholds need 0 ≤ period_good ≤ period_fail, got {self.period_good}, {self.period_fail}"
            )
        if not (self.fallback_fraction > 0 and self.tilt_floor_rad > 0 and self.spread_floor_fraction >= 0):
            raise ValueError(
                "thresholds need fallback_fraction > 0, tilt_floor_rad > 0 and spread_floor_fraction ≥ 0"
            )


@dataclass(frozen=True)
class Comparison:
    """One fidelity figure of a skill next to the demos' own.

    Attributes:
        name: short key (``dtw``, ``frechet``, ``end``, ``duration``, ``period``, ...).
        label: what it measures, in words.
        unit: unit of ``value`` and ``reference`` (``m``, ``rad``, ``s``, or ``""``).
        value: the skill's figure (median over the demos of the per-demo values; their
            largest for a worst-start figure, :func:`worst_start_figure`).
        reference: what it is compared with: the demos' spread (distance figures) or the
            demos' own value (relative figures such as the period).
        ratio: ``value / reference``.
        status: ``good``, ``warn`` or ``fail``.
        rule: the thresholds applied, in words.
        per_demo: the skill's figure per demo (``inf`` where a rollout is not finite).
        demo_spread: the demos' own figure per demo (e.g. its nearest other demo's distance).
        note: why the reference is not the demos' spread (one demo, no spread), if so.
        kind: ``distance`` (value vs a spread), ``relative`` (value vs the demos' value) or
            ``check`` (a yes/no condition).
    """

    name: str
    label: str
    unit: str
    value: float
    reference: float
    ratio: float
    status: Status
    rule: str
    per_demo: tuple[float, ...] = ()
    demo_spread: tuple[float, ...] = ()
    note: str | None = None
    kind: Literal["distance", "relative", "check"] = "distance"

    def sentence(self) -> str:
        """The comparison in one line.

        E.g. ``DTW per sample 12.3 mm = 1.4× the demos' spread (8.8 mm): warn``.
        """
        v, r = _fmt(self.value, self.unit), _fmt(self.reference, self.unit)
        if self.kind == "relative":
            off = "n/a" if not math.isfinite(self.ratio) else f"{self.ratio - 1:+.1%}"
            text = f"{self.label} {v} vs the demos' {r} ({off})"
        elif self.kind == "check":
            text = f"{self.label}: {self.note or ''}".rstrip(": ")
            return f"{text}: {self.status}"
        else:
            ratio = "∞" if not math.isfinite(self.ratio) else f"{self.ratio:.2g}"
            text = f"{self.label} {v} = {ratio}× the demos' spread ({r})"
        if self.note:
            text += f" [{self.note}]"
        return f"{text}: {self.status}"

    def to_dict(self) -> dict[str, object]:
        """JSON-ready (non-finite numbers as ``None``)."""
        d = asdict(self)
        for k in ("value", "reference", "ratio"):
            d[k] = _finite(d[k])
        d["per_demo"] = [_finite(x) for x in self.per_demo]
        d["demo_spread"] = [_finite(x) for x in self.demo_spread]
        return d


@dataclass(frozen=True)
class Fidelity:
    """The fidelity figures of one skill.

    Attributes:
        comparisons: one :class:`Comparison` per figure.
        extent: the motion's extent the fallbacks are fractions of.
        n_demos: demos compared.
    """

    comparisons: tuple[Comparison, ...]
    extent: float
    n_demos: int
    thresholds: Thresholds = field(default_factory=Thresholds)

    @property
    def status(self) -> Status:
        """The worst status of the figures (``good`` when there are none)."""
        return worst(c.status for c in self.comparisons)

    def failed(self) -> list[Comparison]:
        """The figures that fail."""
        return [c for c in self.comparisons if c.status == "fail"]

    def warned(self) -> list[Comparison]:
        """The figures that warn."""
        return [c for c in self.comparisons if c.status == "warn"]

    def get(self, name: str) -> Comparison | None:
        """The figure called ``name`` (``None`` if absent)."""
        return next((c for c in self.comparisons if c.name == name), None)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: status, extent, thresholds and every figure."""
        return {
            "status": self.status,
            "n_demos": self.n_demos,
            "extent": _finite(self.extent),
            "thresholds": asdict(self.thresholds),
            "figures": [c.to_dict() for c in self.comparisons],
        }


def worst(statuses: Iterable[Status]) -> Status:
    """The worst of some statuses (``fail`` > ``warn`` > ``good``; ``good`` for none)."""
    out: Status = "good"
    for s in statuses:
        if _ORDER[s] > _ORDER[out]:
            out = s
    return out


def _status(x: float, good: float, fail: float) -> Status:
    """``good`` up to ``good``, ``warn`` up to ``fail``, ``fail`` beyond (ties up to rounding are kinder)."""
    tol = 1 + 1e-9
    return "good" if x <= good * tol else ("warn" if x <= fail * tol else "fail")


def _distance_rule(th: Thresholds) -> str:
    """The bands of a distance figure, in words."""
    return f"good ≤ {th.faithful:g}× the demos' spread, warn ≤ {th.fail:g}×, fail beyond"


def _finite(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _fmt(v: float, unit: str) -> str:
    if not math.isfinite(v):
        return "∞" if v > 0 else "n/a"
    if unit == "m":
        return f"{1000 * v:.1f} mm"
    if unit == "rad":
        return f"{v:.3g} rad"
    if unit == "s":
        return f"{v:.2f} s"
    return f"{v:.3g}{unit}"


def _path(a: Array) -> F64:
    x = np.asarray(a, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"expected a non-empty (T, d) path, got shape {x.shape}")
    return x


def motion_extent(paths: Sequence[Array]) -> float:
    """The motion's extent: the largest range of any coordinate over every sample of the paths."""
    allp = np.concatenate([_path(p) for p in paths])
    allp = allp[np.isfinite(allp).all(1)]
    if len(allp) == 0:
        return 0.0
    return float(np.max(np.ptp(allp, axis=0)))


def pairwise_path_distances(demos: Sequence[Array], measure: Measure = "dtw") -> F64:
    """(n, n) distances between the demos: ``D[i, j]`` = distance of demo j to demo i.

    ``dtw``: DTW per sample of demo i (the DTW cost is symmetric; it is divided by
    ``len(demo_i)``); ``frechet``: the discrete Fréchet distance (symmetric). The diagonal
    is ``inf`` (a demo is not its own neighbour).
    """
    paths = [_path(d) for d in demos]
    n = len(paths)
    D = np.full((n, n), np.inf)
    pairs = list(itertools.combinations(range(n), 2))
    if not pairs:
        return D
    if measure == "dtw":
        cost = dtw_many([(paths[j], paths[i]) for i, j in pairs], normalise=False)
    elif measure == "frechet":
        cost = frechet_many([(paths[j], paths[i]) for i, j in pairs])
    else:
        raise ValueError(f"unknown measure {measure!r} (dtw or frechet)")
    for (i, j), c in zip(pairs, cost, strict=True):
        if measure == "dtw":
            D[i, j], D[j, i] = c / len(paths[i]), c / len(paths[j])
        else:
            D[i, j] = D[j, i] = c
    return D


def nearest_other(D: F64) -> F64:
    """Per row i: ``min_{j ≠ i} D[i, j]`` (``nan`` for a single demo)."""
    if D.shape[0] < 2:
        return np.full(D.shape[0], np.nan)
    off = D + np.diag(np.full(D.shape[0], np.inf))
    out: F64 = off.min(axis=1)
    return out


def _clip_rollouts(demos: Sequence[F64], rollouts: Sequence[Array]) -> list[F64]:
    if len(rollouts) != len(demos):
        raise ValueError(f"one rollout per demo: got {len(rollouts)} rollouts for {len(demos)} demos")
    out = []
    for k, (d, r) in enumerate(zip(demos, rollouts, strict=True)):
        x = _path(r)
        if len(x) < len(d) or x.shape[1] != d.shape[1]:
            raise ValueError(
                f"rollout {k} has shape {x.shape}; it needs at least the demo's {len(d)} samples of "
                f"{d.shape[1]} coordinates (sampled at the demo's own time stamps)"
            )
        out.append(x)
    return out


def rollout_distances(demos: Sequence[Array], rollouts: Sequence[Array], measure: Measure = "dtw") -> F64:
    """The skill's distance to each demo: rollout i's first ``len(demo_i)`` samples vs demo i.

    ``inf`` where the rollout is not finite (a diverging or NaN rollout is never faithful).
    """
    ds = [_path(d) for d in demos]
    rs = [r[: len(d)] for r, d in zip(_clip_rollouts(ds, rollouts), ds, strict=True)]
    out = np.full(len(ds), np.inf)
    ok = [k for k, r in enumerate(rs) if np.isfinite(r).all()]
    if ok:
        pairs = [(rs[k], ds[k]) for k in ok]
        out[ok] = dtw_many(pairs) if measure == "dtw" else frechet_many(pairs)
    return out


def _reference(
    spread: F64, scale: float, th: Thresholds, n: int, what: str, unit: str, fallback: float | None
) -> tuple[float, str | None]:
    """The reference of a distance figure: the median spread, or the fallback / floor (and why).

    With ``fallback`` given, it is both the fallback and a floor of the reference.
    """
    finite = spread[np.isfinite(spread)]
    ref = float(np.median(finite)) if len(finite) else math.nan
    if fallback is None:
        fb, fb_text = (
            th.fallback_fraction * scale,
            f"{th.fallback_fraction:.0%} of the {what} ({_fmt(scale, unit)})",
        )
        floor, floor_text = th.spread_floor_fraction * scale, f"{th.spread_floor_fraction:.0%} of the {what}"
    else:
        fb, fb_text = fallback, f"the floor {_fmt(fallback, unit)}"
        floor, floor_text = fallback, _fmt(fallback, unit)
    if n < 2:
        return fb, f"one demo, no spread: {fb_text}"
    if not math.isfinite(ref) or ref <= _ZERO * max(scale, 1e-12):
        return fb, f"the demos' spread is below {_ZERO:.2%} of the {what} (none): {fb_text}"
    if ref < floor:
        return floor, f"the demos' spread {_fmt(ref, unit)} raised to the floor of {floor_text}"
    return ref, None


def compare_distance(
    name: str,
    label: str,
    per_demo: Array,
    demo_spread: Array,
    scale: float,
    thresholds: Thresholds | None = None,
    unit: str = "m",
    scale_label: str = "motion's extent",
    fallback: float | None = None,
) -> Comparison:
    """Judge a distance figure: the median of ``per_demo`` against the median of ``demo_spread``.

    Args:
        name: key of the figure.
        label: what it measures.
        per_demo: the skill's value per demo (non-finite: that rollout failed).
        demo_spread: the demos' own value per demo (e.g. its nearest other demo's distance).
        scale: what the fallback is a fraction of (the motion's extent).
        thresholds: DESIGN defaults when ``None``.
        unit: unit of the values.
        scale_label: what ``scale`` is, for the fallback note.
        fallback: the reference without a spread, and its floor (default: ``fallback_fraction ×
            scale`` without a spread, ``spread_floor_fraction × scale`` as the floor).
    """
    th = thresholds or Thresholds()
    v = np.asarray(per_demo, dtype=np.float64).reshape(-1)
    s = np.asarray(demo_spread, dtype=np.float64).reshape(-1)
    ref, note = _reference(s, scale, th, len(v), scale_label, unit, fallback)
    value = float(np.median(np.where(np.isfinite(v), v, np.inf))) if len(v) else math.inf
    ratio = value / ref if ref > 0 else math.inf
    status = _status(ratio, th.faithful, th.fail)
    if not np.isfinite(v).all():
        status = "fail"
        note = (note + "; " if note else "") + f"{int((~np.isfinite(v)).sum())} rollout(s) not finite"
    rule = _distance_rule(th)
    return Comparison(
        name, label, unit, value, ref, ratio, status, rule, tuple(v.tolist()), tuple(s.tolist()), note
    )


def compare_relative(
    name: str,
    label: str,
    value: float,
    reference: float,
    good: float,
    fail: float,
    unit: str = "s",
    per_demo: Array | Sequence[float] = (),
    demo_values: Array | Sequence[float] = (),
) -> Comparison:
    """Judge a figure by its relative error ``|value / reference − 1|`` (e.g. the cycle period).

    Good within ``good``, fail beyond ``fail``, warn between; a non-finite or missing value fails.
    """
    ratio = value / reference if reference > 0 and math.isfinite(value) else math.inf
    err = abs(ratio - 1) if math.isfinite(ratio) else math.inf
    status = _status(err, good, fail)
    rule = f"good within ±{good:.0%} of the demos', warn within ±{fail:.0%}, fail beyond"
    pd = tuple(float(x) for x in np.asarray(per_demo, dtype=np.float64).reshape(-1))
    dv = tuple(float(x) for x in np.asarray(demo_values, dtype=np.float64).reshape(-1))
    return Comparison(name, label, unit, value, reference, ratio, status, rule, pd, dv, None, "relative")


def path_figure(
    demos: Sequence[Array],
    rollouts: Sequence[Array],
    measure: Measure = "dtw",
    thresholds: Thresholds | None = None,
    unit: str = "m",
) -> Comparison:
    """DTW per sample (or discrete Fréchet) of the rollouts vs the demos' leave-one-out spread."""
    D = pairwise_path_distances(demos, measure)
    label = "DTW per sample" if measure == "dtw" else "Fréchet distance"
    return compare_distance(
        measure,
        label,
        rollout_distances(demos, rollouts, measure),
        nearest_other(D),
        motion_extent(demos),
        thresholds,
        unit,
    )


def worst_start_figure(path: Comparison, thresholds: Thresholds | None = None) -> Comparison:
    """The worst start: the largest per-demo distance of a path figure against its reference.

    ``max_i d(rollout_i, demo_i)`` against the path figure's own reference (the median over
    demos of each demo's distance to its nearest other demo, or its fallback), in the same
    bands: the issue's "each demo start's rollout no further from its demo than the median
    distance of a demo to its nearest other demo".

    Args:
        path: a DTW (or Fréchet) :class:`Comparison` from :func:`path_figure`.
        thresholds: DESIGN defaults when ``None``.
    """
    th = thresholds or Thresholds()
    v = np.asarray(path.per_demo, dtype=np.float64)
    finite = np.isfinite(v)
    value = float(v.max()) if len(v) and finite.all() else math.inf
    ratio = value / path.reference if path.reference > 0 else math.inf
    status = _status(ratio, th.faithful, th.fail)
    if len(v) and not finite.all():
        status = "fail"
    note = path.note
    if len(v) > 1 and finite.all():
        k = int(np.argmax(v))
        where = f"demo {k}'s start"
        note = f"{note}; {where}" if note else where
    rule = _distance_rule(th)
    return Comparison(
        f"{path.name}_worst",
        f"worst start's {path.label}",
        path.unit,
        value,
        path.reference,
        ratio,
        status,
        rule,
        path.per_demo,
        path.demo_spread,
        note,
    )


def end_figure(
    demos: Sequence[Array],
    rollouts: Sequence[Array],
    target: Array | None = None,
    thresholds: Thresholds | None = None,
    unit: str = "m",
    name: str = "end",
    label: str = "end distance to the target",
) -> Comparison:
    """The rollouts' end (at the demo's last time stamp) against the demos' ends around the target.

    The skill's value per demo is ``‖rollout_i(T_i) − target‖``; the demos' own is
    ``‖demo_i(T_i) − target‖`` (their spread around the target).
    """
    ds = [_path(d) for d in demos]
    rs = _clip_rollouts(ds, rollouts)
    tgt = np.zeros(ds[0].shape[1]) if target is None else np.asarray(target, dtype=np.float64).reshape(-1)
    roll_end = np.array([np.linalg.norm(r[len(d) - 1] - tgt) for r, d in zip(rs, ds, strict=True)])
    demo_end = np.array([np.linalg.norm(d[-1] - tgt) for d in ds])
    roll_end = np.where(np.isfinite(roll_end), roll_end, np.inf)
    return compare_distance(name, label, roll_end, demo_end, motion_extent(ds), thresholds, unit)


def _distances(x: F64, target: F64) -> F64:
    """‖x_t − target‖ per sample, ``inf`` where not finite."""
    d = np.linalg.norm(x - target, axis=1)
    out: F64 = np.where(np.isfinite(d), d, np.inf)
    return out


def arrival_time(path: Array, times: Array, target: Array, radius: float) -> float:
    """The first time the path is within ``radius`` of the target (``inf`` if never).

    Linear interpolation between the samples on either side of the crossing.
    """
    x, t = _path(path), np.asarray(times, dtype=np.float64).reshape(-1)
    if len(t) != len(x):
        raise ValueError(f"{len(x)} samples but {len(t)} time stamps")
    d = _distances(x, np.asarray(target, dtype=np.float64).reshape(-1))
    inside = np.flatnonzero(d <= radius)
    if not len(inside):
        return math.inf
    k = int(inside[0])
    if k == 0 or not math.isfinite(d[k - 1]):
        return float(t[k] - t[0])
    w = (d[k - 1] - radius) / max(d[k - 1] - d[k], 1e-300)
    return float(t[k - 1] + w * (t[k] - t[k - 1]) - t[0])


def _times(n: int, times: Array | None, dt: float) -> F64:
    """The first n time stamps: the given ones, continued at their last step (or ``k·dt``)."""
    if times is None:
        out: F64 = np.arange(n, dtype=np.float64) * dt
        return out
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if len(t) >= n:
        return t[:n]
    step = t[-1] - t[-2] if len(t) > 1 else dt
    return np.concatenate([t, t[-1] + step * np.arange(1, n - len(t) + 1, dtype=np.float64)])


def duration_figure(
    demos: Sequence[Array],
    rollouts: Sequence[Array],
    target: Array | None = None,
    times: Sequence[Array] | None = None,
    dt: float = 1.0,
    thresholds: Thresholds | None = None,
) -> Comparison:
    """Arrival time of the rollouts vs the demos' (DESIGN "Fidelity": duration).

    Demo i has arrived when it is within ``r_i = max(ARRIVAL_FRACTION · ‖x_i(0) − target‖,
    ‖x_i(T_i) − target‖)`` of the target (so every demo arrives by its end); the rollout
    from its start when it first comes within the same ``r_i`` (a rollout may be longer
    than its demo, continuing at its time step; ``inf`` if it never arrives). The skill's
    value per demo is ``|arrival(rollout_i) − arrival(demo_i)|``; the demos' own spread
    per demo is ``min_{j≠i} |arrival(demo_i) − arrival(demo_j)|``, but never below what one
    rollout can reach when demos start together (:func:`lieskill.fidelity.floor.arrival_floor`:
    a skill from one start arrives once, however the demos from it were timed); the fallback is
    a share of the demos' median arrival time.
    """
    ds = [_path(d) for d in demos]
    rs = _clip_rollouts(ds, rollouts)
    tgt = np.zeros(ds[0].shape[1]) if target is None else np.asarray(target, dtype=np.float64).reshape(-1)
    t_d, t_r = [], []
    for k, (d, r) in enumerate(zip(ds, rs, strict=True)):
        tk = None if times is None else times[k]
        dist = _distances(d, tgt)
        rad = max(ARRIVAL_FRACTION * dist[0], dist[-1]) * (1 + 1e-12)  # the demo is inside at its end
        t_d.append(arrival_time(d, _times(len(d), tk, dt), tgt, rad))
        t_r.append(arrival_time(r, _times(len(r), tk, dt), tgt, rad))
    td, tr = np.array(t_d), np.array(t_r)
    D = np.abs(td[:, None] - td[None, :])
    starts = np.stack([d[0] for d in ds])
    shared = arrival_floor(td, starts, START_TOL_FRACTION * motion_extent(ds))
    nearest = nearest_other(D)
    c = compare_distance(
        "duration",
        "arrival time error",
        np.abs(tr - td),
        np.maximum(nearest, shared),
        float(np.median(td)),
        thresholds,
        "s",
        "demos' median arrival time",
    )
    arrive_r, arrive_d = _fmt(float(np.median(tr)), "s"), _fmt(float(np.median(td)), "s")
    note = f"rollouts arrive in {arrive_r}, the demos in {arrive_d}"
    if len(td) > 1 and np.nanmedian(nearest) < c.reference and (shared > nearest).any():
        note += (
            f"; demos that start together arrive at different times and one rollout from their start "
            f"arrives once: the spread is what it can reach at best, {_fmt(c.reference, 's')}, not each "
            f"demo's nearest other's {_fmt(float(np.nanmedian(nearest)), 's')}"
        )
    return replace(c, note=f"{c.note}; {note}" if c.note else note)


def judge_paths(
    demos: Sequence[Array],
    rollouts: Sequence[Array],
    target: Array | None = None,
    times: Sequence[Array] | None = None,
    dt: float = 1.0,
    thresholds: Thresholds | None = None,
    unit: str = "m",
    duration: bool = True,
) -> Fidelity:
    """Every point-to-point fidelity figure of one feature (DTW, worst start, Fréchet, end, duration).

    Args:
        demos: per demo a (T_i, d) array (positions, rotation vectors, any features).
        rollouts: per demo the rollout from its first state, sampled at its time stamps:
            at least T_i samples (longer rollouts let a slow skill's arrival be measured).
        target: the target in the same coordinates (default: the origin, i.e. chart
            coordinates at the target).
        times: per demo its (T_i,) time stamps (default ``k·dt``).
        dt: sample period when ``times`` is not given (s).
        thresholds: DESIGN defaults when ``None``.
        unit: unit of the features.
        duration: include the arrival-time figure (off for limit cycles, which never arrive).
    """
    th = thresholds or Thresholds()
    dtw = path_figure(demos, rollouts, "dtw", th, unit)
    figs = [dtw, worst_start_figure(dtw, th), path_figure(demos, rollouts, "frechet", th, unit)]
    figs.append(end_figure(demos, rollouts, target, th, unit))
    if duration:
        figs.append(duration_figure(demos, rollouts, target, times, dt, th))
    return Fidelity(tuple(figs), motion_extent(demos), len(demos), th)
