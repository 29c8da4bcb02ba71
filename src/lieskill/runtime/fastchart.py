"""NumPy chart and twist conversions of the decoupled SE(3) (× Rᵏ) chart for the query hot path.

The same maps as :class:`lieskill.lie.SE3` with ``chart="decoupled"`` (DESIGN
"The method" 1; a test checks them against it to 1e-9): with ``R = R_H exp(ω̂)``

* chart ``ŷ = [R_Hᵀ(p − p_H), log(R_Hᵀ R), r − r_H]``,
* body twist ``ξ = [exp(ω̂)ᵀ ẏ_pos, J_r(ω) ẏ_rot, ẏ_grip]`` with
  ``J_r(ω) = I − a ω̂ + b ω̂²``, ``a = (1 − cos θ)/θ²``, ``b = (θ − sin θ)/θ³``.

A handful of small NumPy operations instead of dozens of torch ones, and plain
Python float arithmetic for a single state (:meth:`DecoupledChart.chart1`,
:meth:`DecoupledChart.to_body1`): for one query the per-operation overhead is
what costs.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["DecoupledChart"]

Array = NDArray[np.float64]


def _quat_mul(a: Array, b: Array) -> Array:
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def _quat_matrix(q: Array) -> Array:
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


class DecoupledChart:
    """Chart at a fixed target x_H and the chart-to-body conversion, for ``(N, 7 + k)`` states.

    Args:
        target: x_H ``[x, y, z, qx, qy, qz, qw, r_1 … r_k]``.
    """

    def __init__(self, target: Array) -> None:
        t = np.asarray(target, dtype=np.float64)
        self.p_h = t[:3].copy()
        q = t[3:7] / np.linalg.norm(t[3:7])
        self.q_h_conj = np.array([-q[0], -q[1], -q[2], q[3]])
        self.r_h_t = _quat_matrix(q).T.copy()
        self.r_h = t[7:].copy()

    def chart(self, x: Array) -> tuple[Array, Array]:
        """(ŷ (N, 6 + k), R_rel (N, 3, 3)) of states x (N, 7 + k) (quaternions need not be unit)."""
        q = x[:, 3:7] / np.linalg.norm(x[:, 3:7], axis=1, keepdims=True)
        qr = _quat_mul(self.q_h_conj[None, :], q)
        qr *= np.where(qr[:, 3:4] < 0, -1.0, 1.0)
        v = qr[:, :3]
        s = np.linalg.norm(v, axis=1)
        w = qr[:, 3]
        theta = 2.0 * np.arctan2(s, w)
        # θ/s with its series 2/w·(1 + s²/(3w²)) near 0 (w ≈ 1 there)
        small = s < 1e-6
        ratio = np.where(small, 2.0 / np.where(small, w, 1.0), theta / np.where(small, 1.0, s))
        out = np.empty((x.shape[0], 6 + self.r_h.shape[0]))
        out[:, :3] = (x[:, :3] - self.p_h) @ self.r_h_t.T
        out[:, 3:6] = v * ratio[:, None]
        out[:, 6:] = x[:, 7:] - self.r_h
        return out, _quat_matrix(qr)

    @staticmethod
    def to_body(y: Array, ydot: Array, r_rel: Array) -> Array:
        """Body twists (N, 6 + k) of chart velocities ``ydot`` at chart points ``y``."""
        w = y[:, 3:6]
        wd = ydot[:, 3:6]
        t2 = (w * w).sum(1)
        th = np.sqrt(t2)
        small = t2 < 1e-8
        ts = np.where(small, 1.0, th)
        a = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / (ts * ts))
        b = np.where(small, 1.0 / 6.0 - t2 / 120.0, (ts - np.sin(ts)) / (ts * ts * ts))
        c1 = np.cross(w, wd)
        c2 = np.cross(w, c1)
        out = np.empty_like(ydot)
        out[:, :3] = np.einsum("nji,nj->ni", r_rel, ydot[:, :3])
        out[:, 3:6] = wd - a[:, None] * c1 + b[:, None] * c2
        out[:, 6:] = ydot[:, 6:]
        return out

    # ------------------------------------------------------------ one state, plain floats
    def chart1(self, x: list[float]) -> tuple[list[float], tuple[float, ...]]:
        """:meth:`chart` of one state (a list of floats); returns (ŷ, R_rel row-major)."""
        n = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
        bx, by, bz, bw = x[3] / n, x[4] / n, x[5] / n, x[6] / n
        ax, ay, az, aw = (float(v) for v in self.q_h_conj)
        qx = aw * bx + ax * bw + ay * bz - az * by
        qy = aw * by - ax * bz + ay * bw + az * bx
        qz = aw * bz + ax * by - ay * bx + az * bw
        qw = aw * bw - ax * bx - ay * by - az * bz
        if qw < 0:
            qx, qy, qz, qw = -qx, -qy, -qz, -qw
        s = math.sqrt(qx * qx + qy * qy + qz * qz)
        ratio = 2.0 / qw if s < 1e-6 else 2.0 * math.atan2(s, qw) / s
        d = (x[0] - self.p_h[0], x[1] - self.p_h[1], x[2] - self.p_h[2])
        rt = self.r_h_t
        y = [float(rt[i, 0] * d[0] + rt[i, 1] * d[1] + rt[i, 2] * d[2]) for i in range(3)]
        y += [qx * ratio, qy * ratio, qz * ratio]
        y += [float(v - r) for v, r in zip(x[7:], self.r_h, strict=True)]
        R = (
            1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw),
            2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw),
            2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy),
        )  # fmt: skip
        return y, R

    @staticmethod
    def to_body1(y: list[float], yd: list[float], R: tuple[float, ...]) -> list[float]:
        """:meth:`to_body` of one state (plain floats)."""
        wx, wy, wz = y[3], y[4], y[5]
        dx, dy, dz = yd[3], yd[4], yd[5]
        t2 = wx * wx + wy * wy + wz * wz
        if t2 < 1e-8:
            a, b = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
        else:
            th = math.sqrt(t2)
            a, b = (1.0 - math.cos(th)) / t2, (th - math.sin(th)) / (t2 * th)
        c1 = (wy * dz - wz * dy, wz * dx - wx * dz, wx * dy - wy * dx)
        c2 = (wy * c1[2] - wz * c1[1], wz * c1[0] - wx * c1[2], wx * c1[1] - wy * c1[0])
        v0, v1, v2 = yd[0], yd[1], yd[2]
        out = [
            R[0] * v0 + R[3] * v1 + R[6] * v2,
            R[1] * v0 + R[4] * v1 + R[7] * v2,
            R[2] * v0 + R[5] * v1 + R[8] * v2,
            dx - a * c1[0] + b * c2[0],
            dy - a * c1[1] + b * c2[1],
            dz - a * c1[2] + b * c2[2],
        ]
        return out + list(yd[6:])
