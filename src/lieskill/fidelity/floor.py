"""The least index-aligned RMSE a deterministic skill can have on a set of demos.

A skill is a vector field: from one start it runs one path. Demos that start at the
same state but take different times (a gripper that closes sooner or later, a
handle turned faster) cannot all be matched sample by sample by that one path; the
demos' own RMSE to their nearest other demo (:func:`lieskill.fidelity.metrics.rmse_spread`)
is then far below what any skill can reach, because the nearest other demo was
chosen, demo by demo, among many timings.

The floor: demos whose starts lie within ``tol`` of each other (single linkage)
share one rollout ``c``; the best ``c`` minimises the group's mean RMSE

    f(c) = (1/n) Σᵢ sqrt( (1/Lᵢ) Σ_{t<Lᵢ} ‖c_t − dᵢ(t)‖² ),

a sum of weighted Euclidean norms of ``c``, hence convex: the Weiszfeld iteration
``c_t ← Σᵢ wᵢ dᵢ(t) / Σᵢ wᵢ`` with ``wᵢ = 1 / (Lᵢ · RMSEᵢ(c))`` (over the demos still
running at t) decreases f monotonically to its global minimum. Each demo's floor is
its RMSE to its group's ``c``; a demo alone in its group has floor 0. The figure is a
lower bound up to the start differences within a group (at most ``tol``).

The same holds for the arrival time (:func:`arrival_floor`): one rollout from a shared start
arrives once, so the median over the group of ``|T − Tᵢ|`` is at least half the shortest
interval that holds half of the group's arrival times (the "shorth").
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from lieskill.fidelity.metrics import pairwise_distances, rmse_pos

__all__ = ["START_TOL_FRACTION", "arrival_floor", "common_path", "rmse_floor", "start_groups"]

F64 = NDArray[np.float64]

START_TOL_FRACTION = 0.01
"""Demos whose starts are within this share of the motion's extent count as one start."""

_ITERATIONS = 500
_REL_TOL = 1e-10


def start_groups(starts: NDArray[np.floating], tol: float) -> list[list[int]]:
    """Single-linkage groups of the rows of ``starts`` (n, d): a chain of steps ≤ ``tol`` joins two."""
    s = np.asarray(starts, dtype=np.float64)
    if len(s) == 0:
        return []
    near = pairwise_distances(s, s) <= tol
    _, label = connected_components(csr_matrix(near), directed=False)
    groups: dict[int, list[int]] = {}
    for i, g in enumerate(label.tolist()):
        groups.setdefault(g, []).append(i)
    return list(groups.values())


def _rmse_each(c: F64, demos: Sequence[F64]) -> F64:
    return np.array([rmse_pos(c[: len(d)], d) for d in demos])


def common_path(demos: Sequence[NDArray[np.floating]]) -> F64:
    """The path ``c`` (max Lᵢ, d) minimising the mean over demos of ``RMSE(c[:Lᵢ], dᵢ)`` (Weiszfeld).

    Args:
        demos: paths (Lᵢ, d), one per demo, sampled at the same period from their starts.

    Returns:
        The minimiser; one demo: that demo.
    """
    ds = [np.asarray(d, dtype=np.float64).reshape(len(d), -1) for d in demos]
    if not ds:
        raise ValueError("common_path needs at least one demo")
    length, dim = max(len(d) for d in ds), ds[0].shape[1]
    held = np.zeros((len(ds), length, dim))
    alive = np.zeros((len(ds), length))
    for i, d in enumerate(ds):
        held[i, : len(d)] = d
        alive[i, : len(d)] = 1.0
    lens = alive.sum(1)
    c: F64 = (held * alive[..., None]).sum(0) / alive.sum(0)[:, None]
    scale = max(float(np.ptp(np.concatenate(ds), axis=0).max()), 1e-300)
    prev = np.inf
    for _ in range(_ITERATIONS):
        r = _rmse_each(c, ds)
        f = float(r.mean())
        if prev - f <= _REL_TOL * max(f, scale * 1e-12):
            break
        prev = f
        w = alive / (lens * np.maximum(r, scale * 1e-9))[:, None]
        c = (held * w[..., None]).sum(0) / w.sum(0)[:, None]
    return c


def rmse_floor(demos: Sequence[NDArray[np.floating]], tol: float) -> F64:
    """Per demo, its RMSE to the best single path of the demos that start with it (see the module).

    Args:
        demos: position paths (Lᵢ, d) from each demo's start.
        tol: demos whose starts are within ``tol`` (single linkage) share one rollout.

    Returns:
        (n,) floors; 0 for a demo that starts alone.
    """
    ds = [np.asarray(d, dtype=np.float64).reshape(len(d), -1) for d in demos]
    out = np.zeros(len(ds))
    if not ds:
        return out
    for g in start_groups(np.stack([d[0] for d in ds]), tol):
        if len(g) > 1:
            members = [ds[i] for i in g]
            out[g] = _rmse_each(common_path(members), members)
    return out


def arrival_floor(arrivals: NDArray[np.floating], starts: NDArray[np.floating], tol: float) -> F64:
    """Per demo, ``|T* − Tᵢ|`` for the best single arrival time T* of the demos that start with it.

    T* is the midpoint of the shortest interval holding ``⌊m/2⌋ + 1`` of the group's m arrival
    times, the minimiser of the group's median ``|T − Tᵢ|`` (for odd m exactly; for even m the
    median averages two deviations and this is an upper bound of that minimum).

    Args:
        arrivals: (n,) demo arrival times (finite).
        starts: (n, d) demo starts.
        tol: demos whose starts are within ``tol`` (single linkage) share one rollout.

    Returns:
        (n,) floors; 0 for a demo that starts alone.
    """
    t = np.asarray(arrivals, dtype=np.float64).reshape(-1)
    out = np.zeros(len(t))
    for g in start_groups(np.asarray(starts, dtype=np.float64).reshape(len(t), -1), tol):
        if len(g) < 2:
            continue
        tg = np.sort(t[g])
        k = len(tg) // 2 + 1
        widths = tg[k - 1 :] - tg[: len(tg) - k + 1]
        j = int(np.argmin(widths))
        best = 0.5 * (tg[j] + tg[j + k - 1])
        out[g] = np.abs(t[g] - best)
    return out
