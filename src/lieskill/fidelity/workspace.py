"""The stability check's workspace and tolerances: where random starts are drawn, when one has arrived.

One definition for the report's stability check (:mod:`lieskill.reports.evaluate`) and for
model selection (:func:`lieskill.stages.train.select.box_convergence`), so that the candidate
training keeps is judged as the report will judge it:

- the *workspace box*: the demos' chart bounding box at the target, enlarged by
  ``margin`` × its range per side (at least a tenth of the chart's scale), rotation
  coordinates kept within 0.9·π of the identity;
- a point primitive's state has *arrived* when its position coordinates are within
  ``tol_pos`` of the target (chart norm), its rotation vector within ``tol_rot`` and every
  other (gripper) coordinate within ``tol_lin`` of its scale;
- the *horizon*: ``HORIZON_FACTOR`` × the longest demo.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BOX_MARGIN",
    "HORIZON_FACTOR",
    "MAX_ANGLE",
    "TOL_CYCLE",
    "TOL_LIN",
    "TOL_POS",
    "TOL_ROT",
    "at_target",
    "clip_rotations",
    "workspace_box",
]

F64 = NDArray[np.float64]

TOL_POS = 0.01
"""Position tolerance at the target (chart units: m)."""
TOL_ROT = 0.05
"""Rotation tolerance at the target (rad)."""
TOL_LIN = 0.05
"""Tolerance of other (gripper) coordinates, in units of their scale."""
TOL_CYCLE = 0.05
"""Limit cycles: the latent orbital distance of a state on the cycle (cycle radius 1)."""
HORIZON_FACTOR = 3.0
"""The convergence horizon in multiples of the longest demo."""
BOX_MARGIN = 0.25
"""The workspace box: the demos' bounding box enlarged by this share of its range per side."""
MAX_ANGLE = 0.9 * math.pi
"""Rotation vectors of drawn starts stay within this angle (away from the cut locus at π)."""


def clip_rotations(y: F64, rot: Sequence[int], max_angle: float = MAX_ANGLE) -> F64:
    """Scale the rotation-vector part ``y[:, rot]`` of each row to an angle ≤ ``max_angle`` (in place)."""
    if not rot:
        return y
    idx = list(rot)
    r = y[:, idx]
    n = np.linalg.norm(r, axis=1, keepdims=True)
    y[:, idx] = r * np.minimum(1.0, max_angle / np.maximum(n, 1e-12))
    return y


def workspace_box(
    chart: Sequence[NDArray[np.floating]],
    scale: NDArray[np.floating],
    pos: Sequence[int],
    rot: Sequence[int],
    margin: float = BOX_MARGIN,
) -> tuple[F64, F64, float]:
    """The workspace box of demos (chart coordinates at the target) and their position extent.

    Args:
        chart: per demo, its (T, m) chart states.
        scale: (m,) the chart's per-coordinate scale (the box is at least a tenth of it per side).
        pos: the position coordinates.
        rot: the rotation-vector coordinates.
        margin: the share of the box's range added on each side.

    Returns:
        ``(lo, hi, extent)``: the box's corners (m,) each and the demos' largest position range
        (1 without positions, at least 1e-3).
    """
    allc = np.concatenate([np.asarray(c, dtype=np.float64) for c in chart])
    lo, hi = allc.min(0), allc.max(0)
    rng_w = hi - lo
    pad = np.maximum(margin * rng_w, 0.1 * np.asarray(scale, dtype=np.float64))
    box_lo, box_hi = lo - pad, hi + pad
    if rot:
        idx = list(rot)
        rb = np.minimum(np.maximum(np.abs(box_lo[idx]), np.abs(box_hi[idx])), MAX_ANGLE)
        box_lo[idx], box_hi[idx] = np.maximum(box_lo[idx], -rb), np.minimum(box_hi[idx], rb)
    extent = max(float(np.max(rng_w[list(pos)])) if pos else 1.0, 1e-3)
    return box_lo, box_hi, extent


def at_target(
    y: NDArray[np.floating],
    pos: Sequence[int],
    rot: Sequence[int],
    scale: NDArray[np.floating],
    tol_pos: float = TOL_POS,
    tol_rot: float = TOL_ROT,
    tol_lin: float = TOL_LIN,
) -> NDArray[np.bool_]:
    """Which chart states (N, m) at the target have arrived (module docstring); non-finite ones never."""
    y = np.asarray(y, dtype=np.float64)
    finite: NDArray[np.bool_] = np.asarray(np.isfinite(y).all(1), dtype=bool)
    yc = np.where(finite[:, None], y, 0.0)
    ok = finite.copy()
    if pos:
        ok &= np.linalg.norm(yc[:, list(pos)], axis=1) <= tol_pos
    if rot:
        ok &= np.linalg.norm(yc[:, list(rot)], axis=1) <= tol_rot
    lin = [i for i in range(y.shape[1]) if i not in pos and i not in rot]
    if lin:
        sc = np.asarray(scale, dtype=np.float64)[lin]
        ok &= (np.abs(yc[:, lin]) <= tol_lin * sc).all(1)
    return ok
