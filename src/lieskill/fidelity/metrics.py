"""Metric definitions of the report (names fixed by issue 4: other tools read ``metrics.json``).

Every function is plain, vectorised numpy on trajectories sampled at the same
period. Positions are in metres, rotations are unit quaternions ``xyzw``.

Per demo (a rollout started at the demo's first state and run for as many
steps as the demo has samples, compared sample by sample):

- ``rmse_pos_m``: ``sqrt(mean_t ‖p_r(t) − p_d(t)‖²)``.
- ``rmse_rot_rad``: ``sqrt(mean_t θ(t)²)`` with θ the geodesic angle between the
  rollout's and the demo's orientation at t (:func:`quat_angle`).
- ``dtw_pos_m``: the dynamic-time-warping distance of the position paths (sum of
  Euclidean distances along the optimal warping path, steps (1,0), (0,1), (1,1))
  divided by the demo length in samples (:func:`dtw_distance`).
- ``frechet_pos_m``: the discrete Fréchet distance of the position paths
  (Eiter & Mannila 1994) (:func:`frechet_distance`).
- ``final_pos_err_m`` / ``final_rot_err_rad``: position distance / geodesic angle
  between the last rollout sample and the last demo sample.

Whole skill: ``convergence_rate`` (fraction of random starts that converge),
``min_det_jacobian`` (minimum of det J_f over a dense grid), ``train_loss``,
``val_loss``, ``train_seconds``, ``epochs``, the references ``demo_rmse_pos_m`` (:func:`rmse_spread`)
and ``rmse_floor_pos_m`` (:mod:`lieskill.fidelity.floor`: the least RMSE one rollout per start
can have) and, for limit cycles,
``cycle_period_s``, ``cycle_radius_err_m``, ``cycle_height_dev_m``
(:func:`cycle_metrics`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PER_DEMO_METRICS",
    "CycleFrame",
    "average_metrics",
    "cycle_metrics",
    "dtw_distance",
    "dtw_many",
    "final_pos_err",
    "final_rot_err",
    "frechet_distance",
    "frechet_many",
    "pairwise_distances",
    "quat_angle",
    "rmse_pos",
    "rmse_rot",
    "rmse_spread",
]

F64 = NDArray[np.float64]

PER_DEMO_METRICS = (
    "rmse_pos_m",
    "rmse_rot_rad",
    "dtw_pos_m",
    "frechet_pos_m",
    "final_pos_err_m",
    "final_rot_err_rad",
)
"""The per-demo metric names, in table order."""


def _as2d(a: NDArray[np.floating] | Sequence[Sequence[float]]) -> F64:
    x = np.asarray(a, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"expected a non-empty (T, d) trajectory, got shape {x.shape}")
    return x


def _same_length(a: F64, b: F64) -> tuple[F64, F64]:
    if a.shape != b.shape:
        raise ValueError(f"trajectories must have the same shape, got {a.shape} and {b.shape}")
    return a, b


def quat_angle(q1: NDArray[np.floating], q2: NDArray[np.floating]) -> F64:
    """Geodesic angle in ``[0, π]`` between unit quaternions (…, 4), xyzw, sign-invariant.

    ``θ = 2·atan2(‖vec(q₁⁻¹q₂)‖, |w(q₁⁻¹q₂)|)``: accurate near 0 and π (unlike ``acos``).
    """
    a = np.asarray(q1, dtype=np.float64)
    b = np.asarray(q2, dtype=np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    # r = conj(a) * b
    ax, ay, az, aw = -a[..., 0], -a[..., 1], -a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    rw = aw * bw - ax * bx - ay * by - az * bz
    rx = aw * bx + ax * bw + ay * bz - az * by
    ry = aw * by - ax * bz + ay * bw + az * bx
    rz = aw * bz + ax * by - ay * bx + az * bw
    vec = np.sqrt(rx * rx + ry * ry + rz * rz)
    out: F64 = 2.0 * np.arctan2(vec, np.abs(rw))
    return out


def rmse_pos(rollout: NDArray[np.floating], demo: NDArray[np.floating]) -> float:
    """``rmse_pos_m``: root mean square of the per-sample position distance (T, d) vs (T, d)."""
    a, b = _same_length(_as2d(rollout), _as2d(demo))
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def rmse_rot(rollout_q: NDArray[np.floating], demo_q: NDArray[np.floating]) -> float:
    """``rmse_rot_rad``: root mean square of the per-sample geodesic angle (T, 4) vs (T, 4)."""
    a, b = _same_length(_as2d(rollout_q), _as2d(demo_q))
    return float(np.sqrt(np.mean(quat_angle(a, b) ** 2)))


def final_pos_err(rollout: NDArray[np.floating], demo: NDArray[np.floating]) -> float:
    """``final_pos_err_m``: distance between the last rollout and the last demo position."""
    a, b = _as2d(rollout), _as2d(demo)
    return float(np.linalg.norm(a[-1] - b[-1]))


def final_rot_err(rollout_q: NDArray[np.floating], demo_q: NDArray[np.floating]) -> float:
    """``final_rot_err_rad``: geodesic angle between the last rollout and the last demo orientation."""
    a, b = _as2d(rollout_q), _as2d(demo_q)
    return float(quat_angle(a[-1], b[-1]))


def rmse_spread(demos: Sequence[NDArray[np.floating]]) -> F64:
    """The demos' own index-aligned RMSE: per demo i, ``min_{j≠i} rmse_pos(demo_j, demo_i)``.

    The reference of ``rmse_pos_m`` (a rollout from demo i's start against demo i, sample by
    sample): demo j is taken at demo i's time stamps, held at its last sample past its end,
    as a rollout that has arrived stays at the target. ``nan`` per demo when there is one.
    """
    paths = [_as2d(d) for d in demos]
    out = np.full(len(paths), np.nan)
    for i, a in enumerate(paths):
        others = [b[np.minimum(np.arange(len(a)), len(b) - 1)] for j, b in enumerate(paths) if j != i]
        if others:
            out[i] = min(rmse_pos(b, a) for b in others)
    return out


def pairwise_distances(a: NDArray[np.floating], b: NDArray[np.floating]) -> F64:
    """Euclidean distance matrix (n, m) between the rows of a (n, d) and b (m, d)."""
    x, y = _as2d(a), _as2d(b)
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"paths must have the same dimension, got {x.shape[1]} and {y.shape[1]}")
    d2 = np.zeros((x.shape[0], y.shape[0]))
    for k in range(x.shape[1]):  # differences, not the expanded square: exact for equal points
        diff = x[:, k, None] - y[None, :, k]
        d2 += diff * diff
    out: F64 = np.sqrt(d2)
    return out


def dtw_distance(a: NDArray[np.floating], b: NDArray[np.floating], normalise: int | None = None) -> float:
    """DTW distance of two paths (n, d) and (m, d), divided by ``normalise``.

    The cost is the sum of Euclidean point distances along the warping path that
    minimises it (steps (1,0), (0,1), (1,1), from (0,0) to (n−1, m−1)). O(nm) time;
    each row is one vectorised sweep: with ``t_j = c_ij + min(D_{i−1,j}, D_{i−1,j−1})``
    and ``C`` the running sum of row i's costs, ``D_ij = C_j + min_{k≤j}(t_k − C_k)``.

    Args:
        a: the first path (e.g. the rollout).
        b: the second path (e.g. the demo).
        normalise: divisor; ``None`` divides by ``len(b)`` (``dtw_pos_m``: the demo length).
    """
    c = pairwise_distances(a, b)
    n, m = c.shape
    prev = np.cumsum(c[0])
    for i in range(1, n):
        row = c[i]
        t = np.empty(m)
        t[0] = prev[0] + row[0]
        if m > 1:
            t[1:] = row[1:] + np.minimum(prev[1:], prev[:-1])
        cs = np.cumsum(row)
        prev = cs + np.minimum.accumulate(t - cs)
    div = m if normalise is None else normalise
    return float(prev[-1] / div)


def frechet_distance(a: NDArray[np.floating], b: NDArray[np.floating]) -> float:
    """Discrete Fréchet distance of two paths (n, d) and (m, d) (Eiter & Mannila 1994).

    ``F_ij = max(c_ij, min(F_{i−1,j}, F_{i−1,j−1}, F_{i,j−1}))``, evaluated one
    anti-diagonal at a time (each a vectorised step), O(nm) time.
    """
    c = pairwise_distances(a, b)
    n, m = c.shape
    F = np.full((n + 1, m + 1), np.inf)
    F[0, 0] = -np.inf  # so that F[1, 1] = c[0, 0]
    for k in range(n + m - 1):
        i0, i1 = max(0, k - m + 1), min(n - 1, k)
        i = np.arange(i0, i1 + 1)
        j = k - i
        best = np.minimum(np.minimum(F[i, j + 1], F[i + 1, j]), F[i, j])
        F[i + 1, j + 1] = np.maximum(c[i, j], best)
    return float(F[n, m])


def _padded(paths: Sequence[NDArray[np.floating]]) -> tuple[F64, NDArray[np.int64]]:
    """Paths (B of (T_b, d)) as one zero-padded (B, max T, d) array and their lengths."""
    xs = [_as2d(p) for p in paths]
    d = {x.shape[1] for x in xs}
    if len(d) != 1:
        raise ValueError(f"paths must have the same dimension, got {sorted(d)}")
    lens = np.array([len(x) for x in xs], dtype=np.int64)
    out = np.zeros((len(xs), int(lens.max()), d.pop()))
    for k, x in enumerate(xs):
        out[k, : len(x)] = x
    return out, lens


def _row_costs(a: F64, i: int, b: F64) -> F64:
    """(B, M): Euclidean distance of a[:, i] to every b[:, j] (differences, exact for equal points)."""
    diff = b - a[:, i, None, :]
    out: F64 = np.sqrt(np.einsum("bmd,bmd->bm", diff, diff))
    return out


def dtw_many(
    pairs: Sequence[tuple[NDArray[np.floating], NDArray[np.floating]]], normalise: bool = True
) -> F64:
    """:func:`dtw_distance` of many (a, b) pairs at once (one vectorised row sweep for all).

    The pairs are zero-padded to a common size; a cell (i, j) only depends on cells
    with smaller or equal indices, so the padding never reaches the end cell
    ``(len(a) − 1, len(b) − 1)`` that is read for each pair.

    Args:
        pairs: (a, b) paths, (n_k, d) and (m_k, d), one dimension d for all.
        normalise: divide each cost by ``len(b)`` (``dtw_pos_m``: DTW per sample).

    Returns:
        (len(pairs),) DTW costs (per sample of b when ``normalise``).
    """
    if not pairs:
        return np.zeros(0)
    a, na = _padded([p[0] for p in pairs])
    b, mb = _padded([p[1] for p in pairs])
    B, N, M = a.shape[0], a.shape[1], b.shape[1]
    out = np.empty(B)
    prev = np.cumsum(_row_costs(a, 0, b), axis=1)
    rows = np.arange(B)
    done = na == 1
    out[done] = prev[done, mb[done] - 1]
    for i in range(1, N):
        row = _row_costs(a, i, b)
        t = np.empty((B, M))
        t[:, 0] = prev[:, 0] + row[:, 0]
        if M > 1:
            t[:, 1:] = row[:, 1:] + np.minimum(prev[:, 1:], prev[:, :-1])
        cs = np.cumsum(row, axis=1)
        prev = cs + np.minimum.accumulate(t - cs, axis=1)
        done = na == i + 1
        out[done] = prev[rows[done], mb[done] - 1]
    if normalise:
        out = out / mb
    return out


def frechet_many(pairs: Sequence[tuple[NDArray[np.floating], NDArray[np.floating]]]) -> F64:
    """:func:`frechet_distance` of many (a, b) pairs at once (one anti-diagonal sweep for all).

    ``F_ij = max(c_ij, min(F_{i−1,j}, F_{i−1,j−1}, F_{i,j−1}))`` keeping only the last two
    anti-diagonals (indexed by i); zero padding never reaches a pair's end cell (see
    :func:`dtw_many`).

    Returns:
        (len(pairs),) discrete Fréchet distances.
    """
    if not pairs:
        return np.zeros(0)
    a, na = _padded([p[0] for p in pairs])
    b, mb = _padded([p[1] for p in pairs])
    B, N, M = a.shape[0], a.shape[1], b.shape[1]
    out = np.empty(B)
    prev2 = np.full((B, N), np.inf)  # diagonal k − 2, indexed by i
    prev1 = np.full((B, N), np.inf)  # diagonal k − 1
    end_k = na + mb - 2
    for k in range(N + M - 1):
        i0, i1 = max(0, k - M + 1), min(N - 1, k)  # the cells (i, k − i) inside the padded grid
        i = np.arange(i0, i1 + 1)
        diff = a[:, i0 : i1 + 1, :] - b[:, k - i, :]
        c = np.sqrt(np.einsum("bnd,bnd->bn", diff, diff))
        cur = np.full((B, N), np.inf)
        if k == 0:
            cur[:, 0] = c[:, 0]
        else:
            lo = max(i0, 1)
            best = prev1[:, i0 : i1 + 1].copy()  # F[i, j − 1]
            best[:, lo - i0 :] = np.minimum(
                best[:, lo - i0 :], np.minimum(prev1[:, lo - 1 : i1], prev2[:, lo - 1 : i1])
            )  # F[i − 1, j] and F[i − 1, j − 1]
            cur[:, i0 : i1 + 1] = np.maximum(c, best)
        hit = end_k == k
        if hit.any():
            out[hit] = cur[hit, na[hit] - 1]
        prev2, prev1 = prev1, cur
    return out


def average_metrics(per_demo: Sequence[dict[str, float | None]]) -> dict[str, float | None]:
    """Mean of each per-demo metric over the demos (``None`` where a metric does not apply)."""
    out: dict[str, float | None] = {}
    for name in PER_DEMO_METRICS:
        vals = [d[name] for d in per_demo if d.get(name) is not None]
        out[name] = float(np.mean(np.asarray(vals, dtype=np.float64))) if vals else None
    return out


class CycleFrame:
    """The demonstrations' cycle: plane (centre, unit normal, in-plane axes) in metres.

    Args:
        center: a point of the plane (3,).
        axes: rows (e₁, e₂, n) (3, 3), orthonormal.
    """

    def __init__(self, center: NDArray[np.floating], axes: NDArray[np.floating]) -> None:
        self.center = np.asarray(center, dtype=np.float64)
        ax = np.asarray(axes, dtype=np.float64)
        self.axes = ax / np.linalg.norm(ax, axis=1, keepdims=True)

    @classmethod
    def fit(cls, points: NDArray[np.floating]) -> CycleFrame:
        """Least-squares plane of points (N, 3): centroid and principal axes."""
        p = _as2d(points)
        c = p.mean(0)
        _, _, vt = np.linalg.svd(p - c, full_matrices=False)
        e1, e2 = vt[0], vt[1]
        return cls(c, np.stack([e1, e2, np.cross(e1, e2)]))

    def plane_coords(self, points: NDArray[np.floating]) -> F64:
        """(N, 3): in-plane (u, v) and signed height h above the plane."""
        out: F64 = (_as2d(points) - self.center) @ self.axes.T
        return out


def _phase_period(uv: F64, dt: float) -> float | None:
    """Period of a path's phase in the plane; ``None`` below one revolution.

    With two or more full revolutions: the mean time between successive crossings of
    the start phase + 2πk (exact for any closed curve traversed periodically);
    with one: ``2π`` over the mean angular rate.
    """
    if len(uv) < 3:
        return None
    ang = np.unwrap(np.arctan2(uv[:, 1], uv[:, 0]))
    a = (ang - ang[0]) * (1.0 if ang[-1] >= ang[0] else -1.0)
    revs = int(np.floor(a[-1] / (2 * np.pi)))
    if revs < 1:
        return None
    t = np.arange(len(a)) * dt
    if revs == 1:
        return float(2 * np.pi * t[-1] / a[-1])
    run = np.maximum.accumulate(a)
    levels = 2 * np.pi * np.arange(1, revs + 1)
    hit = np.searchsorted(run, levels)  # first index with run >= level
    lo = np.maximum(hit - 1, 0)
    span = np.maximum(run[hit] - run[lo], 1e-300)
    th = t[lo] + (levels - run[lo]) / span * (t[hit] - t[lo])
    return float((th[-1] - th[0]) / (revs - 1))


def cycle_metrics(
    rollouts: Sequence[NDArray[np.floating]],
    demos: Sequence[NDArray[np.floating]],
    frame: CycleFrame,
    dt: float,
    tail: float = 0.5,
    bins: int = 36,
) -> dict[str, float | None]:
    """Limit-cycle metrics of rollouts against the demos' cycle, on the last ``tail`` of each path.

    - ``cycle_period_s``: mean over the rollouts of the period of the phase in the
      demos' plane (time between successive revolutions; a rollout's tail must make
      at least one revolution).
    - ``demo_cycle_period_s``: the same for the demos.
    - ``cycle_radius_err_m``: mean ``|r − r̄_demo(φ)|`` of the rollouts' in-plane
      radius r against the demos' mean radius in the same phase bin (``bins`` bins;
      exact for ellipses up to the bin width).
    - ``cycle_height_dev_m``: mean distance of the rollouts from the demos' plane.

    Args:
        rollouts: position paths (T, 3), one per rollout.
        demos: the demos' position paths (T, 3).
        frame: the demos' cycle plane (:meth:`CycleFrame.fit` of the demos' tails).
        dt: sample period (s).
        tail: share of each path, from its end, on the cycle.
        bins: phase bins of the radius profile.
    """

    def tails(paths: Sequence[NDArray[np.floating]]) -> list[F64]:
        out = []
        for p in paths:
            x = _as2d(p)
            out.append(frame.plane_coords(x[int(len(x) * (1 - tail)) :]))
        return out

    rt, dtl = tails(rollouts), tails(demos)
    edges = np.linspace(-np.pi, np.pi, bins + 1)

    def radius_phase(w: F64) -> tuple[F64, NDArray[np.int64]]:
        r = np.hypot(w[:, 0], w[:, 1])
        k = np.clip(np.searchsorted(edges, np.arctan2(w[:, 1], w[:, 0])) - 1, 0, bins - 1)
        return r, k.astype(np.int64)

    dall = np.concatenate(dtl)
    rd, kd = radius_phase(dall)
    counts = np.bincount(kd, minlength=bins)
    prof = np.bincount(kd, weights=rd, minlength=bins) / np.maximum(counts, 1)
    if (counts == 0).any():  # fill empty bins from the mean radius
        prof[counts == 0] = rd.mean()
    rall = np.concatenate(rt)
    rr, kr = radius_phase(rall)
    periods = [p for p in (_phase_period(w, dt) for w in rt) if p is not None]
    dperiods = [p for p in (_phase_period(w, dt) for w in dtl) if p is not None]
    return {
        "cycle_period_s": float(np.mean(periods)) if periods else None,
        "demo_cycle_period_s": float(np.mean(dperiods)) if dperiods else None,
        "cycle_radius_err_m": float(np.mean(np.abs(rr - prof[kr]))),
        "cycle_height_dev_m": float(np.mean(np.abs(rall[:, 2]))),
    }
