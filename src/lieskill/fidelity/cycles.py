"""Fidelity of limit cycles: period, radius, plane, one cycle's shape, the centre (DESIGN "Fidelity").

Plain NumPy on paths of any dimension d ≥ 2 sampled every ``dt`` seconds (positions
of the cycle block; the chart's origin is the skill's target, the centre every
limit-cycle skill orbits). Each figure is a :class:`~lieskill.fidelity.judge.Comparison`:

- ``period``: the period of each path from its own recurrence
  (:func:`recurrence_period`: the lag at which the path's last window comes back onto
  itself); the demos' from each demo, the rollouts' from the part of each rollout after
  its demo's duration (at least ``periods`` demo periods, see :func:`cycle_figures`).
  Good within ±5 % of the demos' median period, fail beyond ±10 %.
- ``amplitude``: RMS distance of one cycle (arc-length resampled) from its centroid —
  the radius of a circle — per demo ``|A(rollout_i) − A(demo_i)|`` against the demos'
  ``min_{j≠i} |A_i − A_j|``.
- ``tilt`` (d ≥ 3): the largest principal angle between one cycle's plane (least
  squares) and its demo's, against the demos' nearest other plane (at least
  :attr:`~lieskill.fidelity.judge.Thresholds.tilt_floor_rad`).
- ``shape``: the phase-free shape distance of one cycle to its demo's
  (:func:`shape_distance`: arc-length resampled, minimised over the cyclic shift),
  against the demos' nearest other cycle.
- ``centre``: the winding number of each demo's cycle (in its plane) around the centre;
  a limit cycle orbits its centre, so a centre outside the demonstrated loop fails.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from lieskill.fidelity.judge import (
    Array,
    Comparison,
    Fidelity,
    Thresholds,
    compare_distance,
    compare_relative,
    motion_extent,
    nearest_other,
    path_figure,
    worst_start_figure,
)

__all__ = [
    "CycleShape",
    "Loop",
    "amplitude",
    "centre_figure",
    "cycle_figures",
    "cycle_shape",
    "judge_cycle",
    "loop_of",
    "one_cycle",
    "plane_tilt",
    "recurrence_period",
    "resample_loop",
    "shape_distance",
    "smooth_loop",
    "winding_number",
    "winding_turns",
]

F64 = NDArray[np.float64]
LOOP_POINTS = 1024
"""Points of an arc-length resampled cycle (the shape distance's resolution in phase)."""
HARMONICS = 20
"""Fourier harmonics kept of one cycle (:func:`smooth_loop`)."""


def _path(a: Array) -> F64:
    x = np.asarray(a, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"expected a non-empty (T, d) path, got shape {x.shape}")
    return x


def _msd(x: F64, window: int, lags: NDArray[np.int64]) -> F64:
    """Mean squared distance of the last ``window`` samples to themselves ``lag`` samples earlier."""
    T = len(x)
    w = x[T - window :]
    out = np.empty(len(lags))
    for k, lag in enumerate(lags):
        diff = w - x[T - window - lag : T - lag]
        out[k] = float(np.mean(np.einsum("td,td->t", diff, diff)))
    return out


def recurrence_period(
    path: Array, dt: float, window: int | None = None, max_lag: int | None = None, level: float = 0.25
) -> float | None:
    """The period of a path from its recurrence: when its last window comes back onto itself.

    With ``m(L)`` the mean squared distance of the last ``window`` samples to the samples
    ``L`` earlier and ``s`` twice the mean squared distance of those samples from their mean
    (``m`` of two unrelated points of the path), the period is the first local minimum of
    ``m`` below ``level · s`` after ``m`` has risen above it, refined by a parabola through
    its neighbours. A path that never leaves its window's neighbourhood, or never returns,
    has no period (``None``).

    Args:
        path: (T, d) samples every ``dt``.
        dt: sample period (s).
        window: samples of the last window (default a quarter of the path).
        max_lag: largest lag tried (default ``T − window``).
        level: share of ``s`` below which the path counts as back on itself.
    """
    x = _path(path)
    T = len(x)
    W = max(2, T // 4 if window is None else int(window))
    L_max = T - W if max_lag is None else min(int(max_lag), T - W)
    if L_max < 3 or not np.isfinite(x).all():
        return None
    lags = np.arange(1, L_max + 1)
    m = _msd(x, W, lags)
    seg = x[max(0, T - W - L_max) :]
    s = 2.0 * float(np.mean(np.sum((seg - seg.mean(0)) ** 2, axis=1)))
    if s <= 0:
        return None
    thr = level * s
    above = np.flatnonzero(m >= thr)
    if not len(above):
        return None
    for k in range(int(above[0]) + 1, len(m) - 1):
        if m[k] < thr and m[k] <= m[k - 1] and m[k] <= m[k + 1]:
            den = m[k - 1] - 2 * m[k] + m[k + 1]
            shift = 0.5 * (m[k - 1] - m[k + 1]) / den if den > 0 else 0.0
            return float((lags[k] + np.clip(shift, -0.5, 0.5)) * dt)
    return None


def demo_period(path: Array, dt: float) -> float | None:
    """A demo's period: :func:`recurrence_period` with its last quarter as the window.

    Then with an eighth and a sixteenth: a demo may hold little more than one cycle after its approach.
    """
    x = _path(path)
    for div in (4, 8, 16):
        p = recurrence_period(x, dt, window=max(2, len(x) // div))
        if p is not None:
            return p
    return None


def one_cycle(path: Array, period: float, dt: float) -> F64 | None:
    """The path's last cycle: its last ``period / dt`` samples (``None`` if it is shorter)."""
    x = _path(path)
    n = round(period / dt)
    if n < 3 or n > len(x):
        return None
    return x[len(x) - n :]


def smooth_loop(cycle: Array, harmonics: int = HARMONICS, points: int = 4 * LOOP_POINTS) -> F64:
    """One cycle as a closed curve: its first ``harmonics`` Fourier harmonics at ``points`` points.

    The samples are one period, uniform in time; dropping the higher harmonics removes the
    sensor noise (which would otherwise lengthen the arc where the motion is slow and bias
    every arc-length measure) and keeps the loop's shape.
    """
    c = _path(cycle)
    n = len(c)
    spec = np.fft.rfft(c, axis=0)
    k = max(1, min(harmonics, (n - 1) // 2))
    spec[k + 1 :] = 0.0
    out: F64 = np.fft.irfft(spec[: k + 1], n=points, axis=0) * (points / n)
    return out


def resample_loop(cycle: Array, k: int = LOOP_POINTS) -> F64:
    """One cycle (:func:`smooth_loop`) at k points equally spaced by arc length along the closed loop."""
    closed = smooth_loop(cycle)
    closed = np.concatenate([closed, closed[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    if s[-1] <= 0:
        return np.repeat(closed[:1], k, axis=0)
    q = np.arange(k) * (s[-1] / k)
    out = np.stack([np.interp(q, s, closed[:, j]) for j in range(closed.shape[1])], axis=1)
    return out


@dataclass(frozen=True)
class Loop:
    """One cycle, resampled once (:func:`loop_of`) for every cycle figure.

    Attributes:
        points: (LOOP_POINTS, d) equally spaced by arc length (:func:`resample_loop`).
        centroid: their mean (d,).
        basis: orthonormal basis (d, 2) of their least-squares plane.
        amplitude: RMS distance of the points from the centroid (a circle's radius).
    """

    points: F64
    centroid: F64
    basis: F64
    amplitude: float


def loop_of(cycle: Array | Loop) -> Loop:
    """The :class:`Loop` of one cycle (samples of one period, uniform in time)."""
    if isinstance(cycle, Loop):
        return cycle
    p = resample_loop(cycle)
    c = p.mean(0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    amp = float(np.sqrt(np.mean(np.sum((p - c) ** 2, axis=1))))
    return Loop(p, c, vt[:2].T.copy(), amp)


def amplitude(cycle: Array | Loop) -> float:
    """RMS distance of one cycle (arc-length resampled) from its centroid: a circle's radius."""
    return loop_of(cycle).amplitude


def plane_tilt(a: Array | Loop, b: Array | Loop) -> float:
    """The largest principal angle (rad) between two cycles' planes (0 for planar paths, d = 2)."""
    la, lb = loop_of(a), loop_of(b)
    if la.points.shape[1] < 3:
        return 0.0
    sv = np.linalg.svd(la.basis.T @ lb.basis, compute_uv=False)
    return float(np.arccos(np.clip(sv.min(), -1.0, 1.0)))


def shape_distance(a: Array | Loop, b: Array | Loop, refine: int = 8) -> float:
    """Phase-free shape distance of two cycles: ``min_s mean_i ‖A_i − B_{i+s}‖``.

    A and B are the cycles resampled by arc length (so speed along the loop does not
    count) and s runs over the cyclic shifts (so phase does not count; the direction of
    travel does): the shift that minimises the squared distance (one FFT
    cross-correlation), refined on the mean distance within ``refine`` points of it.
    """
    A, B = loop_of(a).points, loop_of(b).points
    k = len(A)
    corr = np.fft.irfft(np.conj(np.fft.rfft(A, axis=0)) * np.fft.rfft(B, axis=0), n=k, axis=0).sum(axis=1)
    s0 = int(np.argmax(corr))  # Σ_i A_i·B_{i+s}: largest where Σ‖A_i − B_{i+s}‖² is smallest
    shifts = (s0 + np.arange(-refine, refine + 1)) % k
    idx = (np.arange(k)[None, :] + shifts[:, None]) % k
    diff = B[idx] - A[None, :, :]
    return float(np.sqrt(np.einsum("skd,skd->sk", diff, diff)).mean(axis=1).min())


def winding_turns(loop: Array, point: Array) -> float:
    """Total signed turning of the 2-D path (N, 2) around ``point``, in turns (closed by its chord).

    For a closed loop an integer (±1 around a point inside a simple loop, 0 outside;
    several revolutions give their count); counter-clockwise +. Fewer than 3 points: 0.
    """
    p = _path(loop)[:, :2] - np.asarray(point, dtype=np.float64).reshape(-1)[:2]
    if len(p) < 3:
        return 0.0
    ang = np.arctan2(p[:, 1], p[:, 0])
    d = np.diff(np.r_[ang, ang[:1]])
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return float(d.sum() / (2 * np.pi))


def winding_number(loop: Array, point: Array) -> int:
    """How many times the closed 2-D loop (N, 2) winds around ``point`` (sign: counter-clockwise +)."""
    return int(np.round(winding_turns(loop, point)))


@dataclass(frozen=True)
class CycleShape:
    """One path's cycle.

    Attributes:
        period: from its recurrence (s), ``None`` if it does not recur.
        cycle: its last cycle (n, d), ``None`` without a period.
    """

    period: float | None
    cycle: F64 | None


def cycle_shape(path: Array, dt: float, period: float | None) -> CycleShape:
    """A path's last cycle at the given period (``None`` parts when there is none)."""
    if period is None or not math.isfinite(period):
        return CycleShape(None, None)
    return CycleShape(period, one_cycle(path, period, dt))


def _rollout_period(r: F64, start: int, p_ref: float, dt: float) -> float | None:
    seg = r[start:]
    w = max(2, round(p_ref / dt))
    return recurrence_period(seg, dt, window=w) if len(seg) > w + 3 else None


def centre_figure(demo_cycles: Sequence[Array | Loop], centre: Array) -> Comparison:
    """Whether the demos' cycles wind around the centre (in each cycle's own plane); FAIL if not."""
    wind = []
    for c in demo_cycles:
        lp = loop_of(c)
        o, basis = lp.centroid, lp.basis
        uv = (lp.points - o) @ basis
        cp = (np.asarray(centre, dtype=np.float64).reshape(-1) - o) @ basis
        wind.append(abs(winding_number(uv, cp)))
    n_in = sum(w >= 1 for w in wind)
    ok = n_in * 2 > len(wind)
    note = (
        f"the demonstrated loop winds around the centre in {n_in} of {len(wind)} demos"
        if ok
        else f"the centre (the target) lies outside the demonstrated loop in {len(wind) - n_in} of "
        f"{len(wind)} demos: a limit cycle orbits its centre, so it cannot follow this loop; put the "
        "target inside the loop"
    )
    rule = "the demos' loop must wind around the centre (winding number ≠ 0)"
    w = tuple(float(x) for x in wind)
    return Comparison(
        "centre",
        "cycle centre inside the demonstrated loop",
        "",
        float(np.median(wind)),
        1.0,
        float(np.median(wind)),
        "good" if ok else "fail",
        rule,
        (),
        w,
        note,
        "check",
    )


def _per_demo(
    name: str,
    label: str,
    unit: str,
    dist: Callable[[Loop, Loop], float],
    rc: Sequence[Loop | None],
    dc: Sequence[Loop],
    scale: float,
    th: Thresholds,
    fallback: float | None = None,
) -> Comparison:
    """A distance figure between cycles: rollout i's vs demo i's, against the demos' nearest other."""
    n = len(dc)
    D = np.full((n, n), np.inf)
    for i in range(n):
        for j in range(n):
            if i != j:
                D[i, j] = dist(dc[j], dc[i])
    per = np.array([math.inf if r is None else dist(r, d) for r, d in zip(rc, dc, strict=True)])
    return compare_distance(name, label, per, nearest_other(D), scale, th, unit, fallback=fallback)


def _radius_error(a: Loop, b: Loop) -> float:
    return abs(a.amplitude - b.amplitude)


def _period_note(past: float, periods: float, missing: int) -> str:
    note = f"rollouts measured over {past:.1f} demo periods past their demo"
    if past < periods:
        note += f" (fewer than {periods:g})"
    if missing:
        note += f"; {missing} rollout(s) do not recur"
    return note


def cycle_figures(
    demos: Sequence[Array],
    rollouts: Sequence[Array],
    dt: float,
    centre: Array | None = None,
    thresholds: Thresholds | None = None,
    periods: float = 5.0,
) -> list[Comparison]:
    """The limit-cycle figures (period, amplitude, tilt, shape, centre) of rollouts vs the demos.

    Args:
        demos: per demo its (T_i, d) cycle-block positions, sampled every ``dt``.
        rollouts: per demo the rollout from its first state, at least T_i samples; the
            samples after T_i (past the demo's approach and cycles) are where the rollout's
            period and last cycle are measured: give at least ``periods`` demo periods there.
        dt: sample period (s).
        centre: the cycle's centre (default the origin: the target, in chart coordinates).
        thresholds: DESIGN defaults when ``None``.
        periods: demo periods the rollouts should run past their demo (for the note).
    """
    th = thresholds or Thresholds()
    ds = [_path(d) for d in demos]
    rs = [_path(r) for r in rollouts]
    d_per = [demo_period(d, dt) for d in ds]
    known = [p for p in d_per if p is not None]
    if not known:
        rule = "the demos must recur (at least about 1.5 laps each after the approach)"
        note = "no demo comes back onto itself: the demos are too short to show a cycle, or not periodic"
        return [
            Comparison(
                "period",
                "cycle period",
                "s",
                math.inf,
                math.nan,
                math.inf,
                "fail",
                rule,
                (),
                (),
                note,
                "check",
            )
        ]
    p_ref = float(np.median(known))
    r_per = [_rollout_period(r, len(d), p_ref, dt) for r, d in zip(rs, ds, strict=True)]
    past = min((len(r) - len(d)) * dt / p_ref for r, d in zip(rs, ds, strict=True))
    vals = np.array([math.inf if p is None else p for p in r_per])
    per = compare_relative(
        "period",
        "cycle period",
        float(np.median(vals)),
        p_ref,
        th.period_good,
        th.period_fail,
        "s",
        vals,
        np.array([math.nan if p is None else p for p in d_per]),
    )
    figs = [replace(per, note=_period_note(past, periods, sum(p is None for p in r_per)))]
    pairs = [
        (cycle_shape(d, dt, p if p is not None else p_ref).cycle, cycle_shape(r, dt, q).cycle)
        for d, r, p, q in zip(ds, rs, d_per, r_per, strict=True)
    ]
    dc = [loop_of(c) for c, _ in pairs if c is not None]
    rc = [None if r is None else loop_of(r) for c, r in pairs if c is not None]
    scale = motion_extent(ds)
    figs.append(_per_demo("amplitude", "cycle radius error", "m", _radius_error, rc, dc, scale, th))
    if ds[0].shape[1] >= 3:
        figs.append(
            _per_demo("tilt", "cycle plane tilt", "rad", plane_tilt, rc, dc, scale, th, th.tilt_floor_rad)
        )
    figs.append(_per_demo("shape", "one cycle's shape distance", "m", shape_distance, rc, dc, scale, th))
    figs.append(centre_figure(dc, np.zeros(ds[0].shape[1]) if centre is None else centre))
    return figs


def judge_cycle(
    demos: Sequence[Array],
    rollouts: Sequence[Array],
    dt: float,
    centre: Array | None = None,
    thresholds: Thresholds | None = None,
    unit: str = "m",
) -> Fidelity:
    """Every fidelity figure of a limit-cycle skill.

    DTW (median and worst start) and Fréchet over each demo's time, then
    :func:`cycle_figures` (no end pose or arrival: a cycle never arrives).
    """
    th = thresholds or Thresholds()
    dtw = path_figure(demos, rollouts, "dtw", th, unit)
    figs = [dtw, worst_start_figure(dtw, th), path_figure(demos, rollouts, "frechet", th, unit)]
    figs += cycle_figures(demos, rollouts, dt, centre, th)
    return Fidelity(tuple(figs), motion_extent(demos), len(demos), th)
