"""SO(3) with unit-quaternion (xyzw) storage.

Formulas: Solà et al., *A micro Lie theory* (2018), App. B (exp, log, Jacobians),
Barfoot, *State Estimation for Robotics* (2017), §7.1 (``J_l`` and its inverse).
The coefficient functions in :mod:`lieskill.lie._coeffs` have
Taylor branches near 0 and are finite at π; the quaternion log uses
``θ = 2·atan2(‖v‖, w)`` after flipping to ``w ≥ 0``, which is accurate and
NaN-free (values and gradients) at 0 and at π, and keeps angles ≤ 1e-5 exact in
float32.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from lieskill.lie import _coeffs as C
from lieskill.lie.base import LieGroup, broadcast_shape, broadcast_tensors
from lieskill.lie.quaternion import (
    matrix_to_quat,
    quat_conjugate,
    quat_identity,
    quat_multiply,
    quat_normalize,
    quat_positive,
    quat_rotate,
    quat_to_matrix,
)

__all__ = [
    "SO3",
    "hat",
    "so3_exp",
    "so3_jl",
    "so3_jl_inv",
    "so3_log",
    "so3_rotation_angle",
    "vee",
]


def hat(w: Tensor) -> Tensor:
    """Skew-symmetric matrices ``ŵ`` with ``ŵ u = w × u``: ``(..., 3) → (..., 3, 3)``."""
    x, y, z = w.unbind(-1)
    o = torch.zeros_like(x)
    rows = [o, -z, y, z, o, -x, -y, x, o]
    return torch.stack(rows, dim=-1).reshape((*w.shape[:-1], 3, 3))


def vee(W: Tensor) -> Tensor:
    """Inverse of :func:`hat` (antisymmetric part): ``(..., 3, 3) → (..., 3)``."""
    return 0.5 * torch.stack(
        [W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]],
        dim=-1,
    )


def _sq(w: Tensor) -> Tensor:
    """Return ``‖w‖²`` (no square root, so smooth at 0)."""
    return (w * w).sum(-1)


def so3_exp(w: Tensor) -> Tensor:
    """Exponential map ``(..., 3) → (..., 4)``: ``q = [sin(θ/2)/θ · ω, cos(θ/2)]``."""
    t = _sq(w)
    return torch.cat([C.sin_half_over(t)[..., None] * w, C.cos_half(t)[..., None]], dim=-1)


def so3_log(q: Tensor) -> Tensor:
    """Logarithm ``(..., 4) → (..., 3)`` with rotation angle in ``[0, π]``.

    ``ω = (2·atan2(‖v‖, w)/‖v‖)·v`` after flipping ``q`` into ``w ≥ 0``; series
    ``2/w·(1 − ‖v‖²/(3w²) + …)`` for small ``‖v‖`` (see
    :func:`lieskill.lie._coeffs.quat_log_scale`).
    """
    q = quat_positive(q)
    v, w = q[..., :3], q[..., 3]
    return C.quat_log_scale(_sq(v), w)[..., None] * v


def so3_rotation_angle(q: Tensor) -> Tensor:
    """Rotation angle ``θ = 2·atan2(‖v‖, |w|) ∈ [0, π]`` of quaternions ``(..., 4)``.

    Not differentiable at θ = 0 (``‖·‖`` has no gradient there); use
    :func:`so3_log` for a smooth quantity.
    """
    return 2.0 * torch.atan2(torch.linalg.vector_norm(q[..., :3], dim=-1), q[..., 3].abs())


def _eye_like(w: Tensor) -> Tensor:
    """Return identity matrices ``(..., 3, 3)`` matching the batch of ``w``."""
    return torch.eye(3, dtype=w.dtype, device=w.device).expand((*w.shape[:-1], 3, 3))


def so3_jl(w: Tensor) -> Tensor:
    """Left Jacobian ``J_l(ω) = I + (1−cos θ)/θ² ω̂ + (θ−sin θ)/θ³ ω̂²`` (Barfoot §7.1)."""
    t = _sq(w)
    W = hat(w)
    b = C.one_minus_cos_over_sq(t)[..., None, None]
    c = C.theta_minus_sin_over_cube(t)[..., None, None]
    return _eye_like(w) + b * W + c * (W @ W)


def so3_jl_inv(w: Tensor) -> Tensor:
    """Inverse left Jacobian ``J_l⁻¹ = I − ½ω̂ + (1/θ² − cot(θ/2)/(2θ)) ω̂²`` (Barfoot §7.1)."""
    t = _sq(w)
    W = hat(w)
    d = C.jl_inv_coef(t)[..., None, None]
    return _eye_like(w) - 0.5 * W + d * (W @ W)


class SO3(LieGroup):
    """The rotation group SO(3); storage: unit quaternion ``[qx, qy, qz, qw]``; tangent ``ω``."""

    def __init__(self) -> None:
        self.dim = 3
        self.rep_dim = 4
        self.name = "so3"

    def identity(
        self, batch_shape: Sequence[int] = (), dtype: torch.dtype = torch.float64
    ) -> Tensor:
        """See :meth:`LieGroup.identity`."""
        return quat_identity(tuple(batch_shape), dtype=dtype)

    def compose(self, a: Tensor, b: Tensor) -> Tensor:
        """See :meth:`LieGroup.compose` (Hamilton product)."""
        a, b = broadcast_tensors(a, b)
        return quat_multiply(a, b)

    def inverse(self, a: Tensor) -> Tensor:
        """See :meth:`LieGroup.inverse` (conjugate)."""
        return quat_conjugate(a)

    def act(self, a: Tensor, points: Tensor) -> Tensor:
        """Rotate 3-D points: ``R(a) p``. See :meth:`LieGroup.act`."""
        shape = broadcast_shape(a.shape[:-1], points.shape[:-1])
        return quat_rotate(a.expand((*shape, 4)), points.expand((*shape, 3)))

    def exp(self, v: Tensor) -> Tensor:
        """See :meth:`LieGroup.exp` and :func:`so3_exp`."""
        return so3_exp(v)

    def log(self, x: Tensor) -> Tensor:
        """See :meth:`LieGroup.log` and :func:`so3_log`."""
        return so3_log(x)

    def adjoint(self, x: Tensor) -> Tensor:
        """``Ad_R = R``. See :meth:`LieGroup.adjoint`."""
        return quat_to_matrix(x)

    def jl(self, v: Tensor) -> Tensor:
        """See :meth:`LieGroup.jl` and :func:`so3_jl`."""
        return so3_jl(v)

    def jl_inv(self, v: Tensor) -> Tensor:
        """See :meth:`LieGroup.jl_inv` and :func:`so3_jl_inv`."""
        return so3_jl_inv(v)

    def to_matrix(self, x: Tensor) -> Tensor:
        """Rotation matrices ``(..., 3, 3)``. See :meth:`LieGroup.to_matrix`."""
        return quat_to_matrix(x)

    def from_matrix(self, M: Tensor) -> Tensor:
        """Quaternions (``w ≥ 0``) of rotation matrices (Shepperd); see ``LieGroup``."""
        return matrix_to_quat(M)

    def from_quaternion(self, q: Tensor) -> Tensor:
        """Return the element of an xyzw quaternion (normalised).

        Args:
            q: Quaternions ``(..., 4)``, xyzw, nonzero.

        Returns:
            Unit quaternions ``(..., 4)``.
        """
        return quat_normalize(q)

    def random(
        self,
        batch_shape: Sequence[int] = (),
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> Tensor:
        """Haar-uniform rotations (normalised 4-D Gaussians). See :meth:`LieGroup.random`."""
        g = torch.randn((*batch_shape, 4), generator=generator, dtype=dtype)
        return quat_positive(quat_normalize(g))

    def normalize(self, x: Tensor) -> Tensor:
        """Renormalise quaternions. See :meth:`LieGroup.normalize`."""
        return quat_normalize(x)

    def hat(self, v: Tensor) -> Tensor:
        """Return the Lie-algebra matrices ``ω̂`` ``(..., 3, 3)``.

        Args:
            v: Tangent vectors ``(..., 3)``.

        Returns:
            Skew matrices ``(..., 3, 3)``.
        """
        return hat(v)

    def vee(self, W: Tensor) -> Tensor:
        """Return tangent coordinates of Lie-algebra matrices (inverse of :meth:`hat`).

        Args:
            W: Skew matrices ``(..., 3, 3)``.

        Returns:
            Tangent vectors ``(..., 3)``.
        """
        return vee(W)

    def rotation_angle(self, x: Tensor) -> Tensor:
        """Return rotation angles in ``[0, π]``; see :func:`so3_rotation_angle`.

        Args:
            x: Elements ``(..., 4)``.

        Returns:
            Angles ``(...)``.
        """
        return so3_rotation_angle(x)

    def chart_radius_ok(self, v: Tensor) -> Tensor:
        """``‖ω‖ < π``. See :meth:`LieGroup.chart_radius_ok`."""
        return _sq(v) < math.pi**2
