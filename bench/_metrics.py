"""Trajectory metrics of the benchmarks (plain numpy, vectorised over anti-diagonals).

Duplicates the definitions of ``lieskill.reports.metrics`` (``dtw_distance``,
``frechet_distance``, index-aligned RMSE), which was not committed when these
benchmarks were written; the definitions agree (DTW: sum of Euclidean distances
along the optimal warping path with steps (1,0), (0,1), (1,1), divided by the demo
length in samples; Fréchet: the discrete Fréchet distance of Eiter & Mannila 1994).
Switch to the library module once it lands.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

__all__ = ["dtw_distance", "final_error", "frechet_distance", "pairwise_distances", "quat_angle", "rmse"]


def pairwise_distances(a: NDArray[np.floating], b: NDArray[np.floating]) -> F64:
    """Euclidean distances (n, m) between the rows of a (n, d) and b (m, d)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    d: F64 = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))  # exact (no Gram cancellation)
    return d


@functools.lru_cache(maxsize=8)
def _diagonals(n: int, m: int) -> list[tuple[NDArray[np.int64], NDArray[np.int64]]]:
    out = []
    for k in range(2, n + m + 1):  # 1-based i + j
        i = np.arange(max(1, k - m), min(n, k - 1) + 1)
        out.append((i, k - i))
    return out


def _accumulate(c: F64, combine: str) -> float:
    n, m = c.shape
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i, j in _diagonals(n, m):
        prev = np.minimum(np.minimum(D[i - 1, j - 1], D[i - 1, j]), D[i, j - 1])
        if combine == "sum":
            D[i, j] = c[i - 1, j - 1] + prev
        else:
            D[i, j] = np.maximum(c[i - 1, j - 1], prev)
    return float(D[n, m])


def dtw_distance(a: NDArray[np.floating], b: NDArray[np.floating], normalise: int | None = None) -> float:
    """DTW distance of two paths (sum along the optimal warping path), / ``normalise`` if given."""
    c = pairwise_distances(np.atleast_2d(a), np.atleast_2d(b))
    d = _accumulate(c, "sum")
    return d / normalise if normalise else d


def frechet_distance(a: NDArray[np.floating], b: NDArray[np.floating]) -> float:
    """Discrete Fréchet distance of two paths."""
    return _accumulate(pairwise_distances(np.atleast_2d(a), np.atleast_2d(b)), "max")


def rmse(a: NDArray[np.floating], b: NDArray[np.floating]) -> float:
    """Index-aligned RMSE sqrt(mean_t ‖a_t − b_t‖²) of equal-length paths."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paths must have the same shape, got {a.shape} and {b.shape}")
    return float(np.sqrt(((a - b) ** 2).sum(-1).mean()))


def final_error(a: NDArray[np.floating], b: NDArray[np.floating]) -> float:
    """‖a_T − b_T‖ of the last samples."""
    return float(np.linalg.norm(np.asarray(a, np.float64)[-1] - np.asarray(b, np.float64)[-1]))


def quat_angle(q1: NDArray[np.floating], q2: NDArray[np.floating]) -> F64:
    """Geodesic angle in [0, π] between unit quaternions (…, 4), xyzw, sign-invariant."""
    a = np.asarray(q1, np.float64)
    b = np.asarray(q2, np.float64)
    # q = conj(a) ⊗ b
    av, aw = -a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    w = aw[..., 0] * bw[..., 0] - (av * bv).sum(-1)
    v = aw * bv + bw * av + np.cross(av, bv)
    ang: F64 = 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))
    return ang
