"""Periodic demonstrations in their plane: loop centre, winding number, period (NumPy).

A limit-cycle skill maps the latent unit circle, centred at the latent origin, onto
the demonstrated loop, and the latent origin is the target (f_θ(0) = 0). A
diffeomorphism maps the inside of a closed curve onto the inside of its image, so the
target must lie *inside* every demonstrated loop — and, for a well-conditioned flow,
deep inside it. These functions work on the loops' coordinates in their fitted plane
(u, v):

- :func:`winding_number`: how often a closed polyline turns around a point (0: the
  point is outside the loop);
- :func:`loop_centre`: a point inside every loop, as deep as possible: the mean of
  the loops' area centroids when it lies well inside all of them, otherwise the grid
  point that maximises the smallest distance to the loops among the points inside
  all of them (the "pole of inaccessibility" of their common interior);
- :func:`loop_period`: the period from the unwrapped polar angle about the centre
  (time per full turn), a scale-free estimate that does not depend on a window.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lieskill.fidelity.cycles import winding_turns

__all__ = [
    "LoopCentre",
    "loop_centre",
    "loop_centre_3d",
    "loop_period",
    "plane_basis",
    "polygon_centroid",
    "segment_distance",
    "winding_number",
]

F64 = NDArray[np.float64]


def _as_loop(path: NDArray[np.floating]) -> F64:
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"a loop is an (N, 2) array of plane coordinates, got shape {p.shape}")
    return p


def winding_number(path: NDArray[np.floating], point: Sequence[float] | NDArray[np.floating]) -> float:
    """Total signed turning of ``path`` around ``point``, in turns (the path closed by its chord).

    For a closed loop it is an integer (±1 around a point inside a simple loop, 0
    outside); several revolutions give their count. Signed: + counter-clockwise.
    """
    return winding_turns(_as_loop(path), np.asarray(point, dtype=np.float64))


def polygon_centroid(path: NDArray[np.floating]) -> F64:
    """Area centroid of the closed polygon ``path`` (the mean of the vertices if it has no area).

    Unlike the mean of the samples, it does not move towards where the demonstrator
    slowed down.
    """
    p = _as_loop(path)
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    if abs(area) < 1e-12 * max(1.0, float(np.ptp(p, axis=0).prod())):
        out: F64 = p.mean(0)
        return out
    cx = ((x + xn) * cross).sum() / (6 * area)
    cy = ((y + yn) * cross).sum() / (6 * area)
    return np.array([cx, cy])


def segment_distance(path: NDArray[np.floating], points: NDArray[np.floating]) -> F64:
    """Distance of each point (P, 2) to the closed polyline ``path`` (N, 2): (P,)."""
    a = _as_loop(path)
    b = np.roll(a, -1, axis=0)
    q = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    ab = b - a  # (N, 2)
    den = np.maximum((ab * ab).sum(1), 1e-300)
    out = np.full(len(q), np.inf)
    for s in range(0, len(a), 512):  # bounded memory: P × 512 at a time
        aa, dd, dn = a[s : s + 512], ab[s : s + 512], den[s : s + 512]
        rel = q[:, None, :] - aa[None]
        t = np.clip((rel * dd[None]).sum(-1) / dn[None], 0.0, 1.0)
        d = rel - t[..., None] * dd[None]
        out = np.minimum(out, np.sqrt((d * d).sum(-1)).min(1))
    return out


@dataclass(frozen=True)
class LoopCentre:
    """The centre chosen for a set of loops.

    Attributes:
        point: the centre (u, v).
        clearance: its smallest distance to any loop.
        inside: per loop, whether the centre lies inside it (winding number ≠ 0).
        method: ``"centroid"`` or ``"deepest"`` (see :func:`loop_centre`).
    """

    point: F64
    clearance: float
    inside: list[bool]
    method: str

    @property
    def inside_all(self) -> bool:
        """Whether the centre lies inside every loop."""
        return all(self.inside)


def _inside(loops: list[F64], q: F64) -> NDArray[np.bool_]:
    ok = np.ones(len(q), dtype=bool)
    for lp in loops:
        w = np.array([abs(winding_number(lp, x)) for x in q])
        ok &= w >= 0.5
    return ok


def loop_centre(loops: Sequence[NDArray[np.floating]], grid: int = 41) -> LoopCentre:
    """A point inside every loop, as deep as possible (see the module docstring).

    Args:
        loops: per demo, its loop (N_i, 2) in plane coordinates (one or more revolutions).
        grid: resolution per side of the search grid over the loops' bounding box.
    """
    lps = [_as_loop(lp) for lp in loops if len(lp) >= 3]
    if not lps:
        raise ValueError("loop_centre needs at least one loop of 3 or more points")
    allp = np.concatenate(lps)
    cand = np.mean([polygon_centroid(lp) for lp in lps], axis=0)

    def clearance(q: F64) -> F64:
        out: F64 = np.min(np.stack([segment_distance(lp, q) for lp in lps]), axis=0)
        return out

    c0 = float(clearance(cand[None])[0])
    inside0 = [abs(winding_number(lp, cand)) >= 0.5 for lp in lps]
    # the centroid is good enough when inside every loop and at least half as deep as the deepest point
    lo, hi = allp.min(0), allp.max(0)
    mesh = np.meshgrid(np.linspace(lo[0], hi[0], grid), np.linspace(lo[1], hi[1], grid))
    g = np.stack(mesh, -1).reshape(-1, 2)
    ins = _inside(lps, g)
    if ins.any():
        cl = clearance(g[ins])
        k = int(np.argmax(cl))
        best, best_c = g[ins][k], float(cl[k])
        if all(inside0) and c0 >= 0.5 * best_c:
            return LoopCentre(cand, c0, inside0, "centroid")
        # refine around the best grid point
        step = (hi - lo) / (grid - 1)
        fine = best[None] + np.stack(
            np.meshgrid(np.linspace(-step[0], step[0], 11), np.linspace(-step[1], step[1], 11)), -1
        ).reshape(-1, 2)
        fi = _inside(lps, fine)
        if fi.any():
            cf = clearance(fine[fi])
            j = int(np.argmax(cf))
            if cf[j] > best_c:
                best, best_c = fine[fi][j], float(cf[j])
        inside = [abs(winding_number(lp, best)) >= 0.5 for lp in lps]
        return LoopCentre(best, best_c, inside, "deepest")
    return LoopCentre(cand, c0, inside0, "centroid")


def loop_period(
    path: NDArray[np.floating], centre: Sequence[float] | NDArray[np.floating], dt: float
) -> float | None:
    """The period (s) of a loop sampled every ``dt``: duration / turns about ``centre``.

    Returns None when the path turns less than half a revolution about the centre.
    """
    p = _as_loop(path) - np.asarray(centre, dtype=np.float64)[None, :]
    ang = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
    turns = abs(float(ang[-1] - ang[0])) / (2 * math.pi)
    if turns < 0.5:
        return None
    return (len(p) - 1) * dt / turns


def plane_basis(points: NDArray[np.floating]) -> tuple[F64, F64]:
    """Mean and principal axes (3 rows: the two in-plane axes, then the normal) of points (N, 3)."""
    p = np.asarray(points, dtype=np.float64)
    c = p.mean(0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    n = np.cross(vt[0], vt[1])
    return c, np.stack([vt[0], vt[1], n])


def loop_centre_3d(paths: Sequence[NDArray[np.floating]]) -> tuple[F64, LoopCentre]:
    """The centre of 3-D loops (one per demo): :func:`loop_centre` in their common plane.

    Returns the centre in the paths' coordinates (the in-plane centre, at the loops'
    mean height along the normal) and the :class:`LoopCentre` found in the plane.
    """
    ps = [np.asarray(p, dtype=np.float64) for p in paths if len(p) >= 3]
    if not ps:
        raise ValueError("loop_centre_3d needs at least one loop of 3 or more points")
    c, axes = plane_basis(np.concatenate(ps))
    loops = [(p - c) @ axes[:2].T for p in ps]
    lc = loop_centre(loops)
    return c + lc.point @ axes[:2], lc
