"""Poses ``[x, y, z, qx, qy, qz, qw]`` in plain NumPy for the ROS nodes (no torch: a fast fake robot).

The conventions are :mod:`lieskill.lie`'s: xyzw quaternions, Hamilton product, active
rotations, body twists ``[v, ω]`` with ``ẋ = x·ξ^`` and the true SE(3) exponential
``exp([ρ, ω]) = (exp(ω̂), J_l(ω) ρ)`` (Barfoot, *State Estimation for Robotics*, §7.1),
so a step here is the runtime's :meth:`lieskill.runtime.Skill.step` (tests check both
against :mod:`lieskill.lie`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "compose",
    "inverse",
    "is_valid_pose",
    "pose_distance",
    "quat_exp",
    "quat_multiply",
    "quat_rotate",
    "rotation_angle",
    "se3_exp",
    "slerp",
    "step_base",
    "step_body",
    "to_base_twist",
]

Array = NDArray[np.float64]


def _vec(x: ArrayLike, n: int) -> Array:
    out = np.asarray(x, dtype=np.float64).reshape(n)
    return out


def quat_multiply(a: ArrayLike, b: ArrayLike) -> Array:
    """Hamilton product ``a ⊗ b`` (``R(a) R(b)``) of xyzw quaternions."""
    ax, ay, az, aw = _vec(a, 4)
    bx, by, bz, bw = _vec(b, 4)
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def _cross(a: Array, b: Array) -> Array:
    """``a × b`` of two 3-vectors (np.cross costs 30× more for one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def quat_rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """``R(q) v = v + w t + u × t`` with ``t = 2 u × v`` for a unit xyzw quaternion ``[u, w]``."""
    qv = _vec(q, 4)
    u, w = qv[:3], qv[3]
    vv = _vec(v, 3)
    t = 2.0 * _cross(u, vv)
    out: Array = vv + w * t + _cross(u, t)
    return out


def quat_exp(w: ArrayLike) -> Array:
    """The unit quaternion of the rotation vector ``ω`` (angle ‖ω‖ about ω/‖ω‖)."""
    wv = _vec(w, 3)
    th = float(np.linalg.norm(wv))
    s = 0.5 - th * th / 48.0 if th < 1e-6 else math.sin(th / 2) / th
    return np.array([s * wv[0], s * wv[1], s * wv[2], math.cos(th / 2)])


def _jl(w: Array) -> Array:
    """SO(3) left Jacobian ``I + (1−cos θ)/θ² ω̂ + (θ−sin θ)/θ³ ω̂²``."""
    th2 = float(w @ w)
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if th2 < 1e-12:
        b, c = 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    else:
        th = math.sqrt(th2)
        b, c = (1 - math.cos(th)) / th2, (th - math.sin(th)) / (th2 * th)
    out: Array = np.eye(3) + b * W + c * (W @ W)
    return out


def se3_exp(xi: ArrayLike) -> Array:
    """``exp([ρ, ω]) = (exp(ω̂), J_l(ω) ρ)`` as a pose (Barfoot §7.1)."""
    x = _vec(xi, 6)
    return np.concatenate([_jl(x[3:]) @ x[:3], quat_exp(x[3:])])


def compose(a: ArrayLike, b: ArrayLike) -> Array:
    """``a·b = (R_a R_b, R_a t_b + t_a)``."""
    av, bv = _vec(a, 7), _vec(b, 7)
    q = quat_multiply(av[3:], bv[3:])
    return np.concatenate([quat_rotate(av[3:], bv[:3]) + av[:3], q / np.linalg.norm(q)])


def inverse(a: ArrayLike) -> Array:
    """``(Rᵀ, −Rᵀ t)``."""
    av = _vec(a, 7)
    qi = np.array([-av[3], -av[4], -av[5], av[6]])
    return np.concatenate([-quat_rotate(qi, av[:3]), qi])


def step_body(pose: ArrayLike, twist: ArrayLike, dt: float) -> Array:
    """``x·exp(Δt·ξ)`` for a body twist ξ (the runtime's step, thesis eq. 3.21)."""
    return compose(pose, se3_exp(dt * _vec(twist, 6)))


def step_base(pose: ArrayLike, twist: ArrayLike, dt: float) -> Array:
    """Move by a twist in the base frame: ``p + Δt·v``, ``exp(Δt·ω̂) R`` (ω about the base axes)."""
    x, t = _vec(pose, 7), _vec(twist, 6)
    q = quat_multiply(quat_exp(dt * t[3:]), x[3:])
    return np.concatenate([x[:3] + dt * t[:3], q / np.linalg.norm(q)])


def to_base_twist(pose: ArrayLike, twist: ArrayLike) -> Array:
    """A body twist ``[v, ω]`` expressed in the base frame: ``[R v, R ω]``.

    ``R v`` is the velocity of the end-effector origin and ``R ω`` its angular
    velocity, both along the base axes — what a Cartesian velocity controller takes.
    """
    x, t = _vec(pose, 7), _vec(twist, 6)
    return np.concatenate([quat_rotate(x[3:], t[:3]), quat_rotate(x[3:], t[3:])])


def rotation_angle(a: ArrayLike, b: ArrayLike) -> float:
    """The angle (rad, in [0, π]) of the rotation between two unit quaternions."""
    d = abs(float(np.dot(_vec(a, 4), _vec(b, 4))))
    return 2.0 * math.acos(min(1.0, d))


def pose_distance(a: ArrayLike, b: ArrayLike) -> tuple[float, float]:
    """(‖p_a − p_b‖ in m, the rotation angle between them in rad)."""
    av, bv = _vec(a, 7), _vec(b, 7)
    return float(np.linalg.norm(av[:3] - bv[:3])), rotation_angle(av[3:], bv[3:])


def slerp(a: ArrayLike, b: ArrayLike, s: float) -> Array:
    """Spherical interpolation from quaternion a (s = 0) to b (s = 1), the short way."""
    qa, qb = _vec(a, 4), _vec(b, 4)
    d = float(qa @ qb)
    if d < 0:
        qb, d = -qb, -d
    if d > 0.9995:
        q = qa + s * (qb - qa)
    else:
        th = math.acos(d)
        q = (math.sin((1 - s) * th) * qa + math.sin(s * th) * qb) / math.sin(th)
    out: Array = q / np.linalg.norm(q)
    return out


def is_valid_pose(x: ArrayLike) -> bool:
    """Seven finite numbers whose quaternion is not (nearly) zero."""
    try:
        v = np.asarray(x, dtype=np.float64).reshape(7)
    except (TypeError, ValueError):
        return False
    return bool(np.isfinite(v).all()) and float(np.linalg.norm(v[3:])) > 1e-6
