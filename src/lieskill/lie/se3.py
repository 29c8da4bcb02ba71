"""SE(3) with ``[x, y, z, qx, qy, qz, qw]`` storage and tangent ``[ρ, ω]``.

Group maps follow Barfoot, *State Estimation for Robotics* (2017), §7.1, and
Solà et al., *A micro Lie theory* (2018), App. D: exp/log (``t = J_l(ω) ρ``),
adjoint ``[[R, t̂R], [0, R]]``, left Jacobian ``[[J_l(ω), Q(ρ, ω)], [0, J_l(ω)]]``
with ``Q`` from Barfoot eq. 7.86, and its closed-form block inverse. These are
the true SE(3) maps regardless of the chart; the chart (DESIGN.md, "The method" 1) only changes
``log_at``/``exp_at``/``chart_to_body``/``body_to_chart``:

* ``"se3"``: ``v = log(x_H⁻¹ x)``, ``ξ = J_r(v) v̇``.
* ``"decoupled"`` (default): ``v = [R_Hᵀ(p − p_H), log(R_Hᵀ R)]``; with
  ``R = R_H exp(ω̂)`` the body twist is ``[exp(ω̂)ᵀ v̇_pos, J_r^{SO3}(ω) v̇_rot]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from lieskill.lie import _coeffs as C
from lieskill.lie.base import LieGroup, broadcast_shape, broadcast_tensors, matvec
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
from lieskill.lie.so3 import hat, so3_exp, so3_jl, so3_jl_inv, so3_log, so3_rotation_angle, vee

__all__ = ["SE3", "SE3_CHARTS", "se3_q_matrix"]

SE3_CHARTS = ("decoupled", "se3")


def se3_q_matrix(rho: Tensor, phi: Tensor) -> Tensor:
    """Barfoot's ``Q(ρ, φ)`` (eq. 7.86), the upper-right block of ``J_l^{SE3}``.

    ``Q = ½ρ̂ + c₁(φ̂ρ̂ + ρ̂φ̂ + φ̂ρ̂φ̂) + c₂(φ̂²ρ̂ + ρ̂φ̂² − 3φ̂ρ̂φ̂) + c₃(φ̂ρ̂φ̂² + φ̂²ρ̂φ̂)``
    with Taylor-branched coefficients (:mod:`lieskill.lie._coeffs`).
    """
    t = (phi * phi).sum(-1)
    P, Rh = hat(phi), hat(rho)
    c1 = C.theta_minus_sin_over_cube(t)[..., None, None]
    c2 = C.se3_q2(t)[..., None, None]
    c3 = C.se3_q3(t)[..., None, None]
    PR = P @ Rh
    RP = Rh @ P
    PRP = PR @ P
    PP = P @ P
    return (
        0.5 * Rh
        + c1 * (PR + RP + PRP)
        + c2 * (PP @ Rh + RP @ P - 3.0 * PRP)
        + c3 * (PRP @ P + PP @ RP)
    )


def _blocks(A: Tensor, B: Tensor, D: Tensor) -> Tensor:
    """Assemble ``[[A, B], [0, D]]`` from ``(..., 3, 3)`` blocks."""
    A, B, D = broadcast_tensors(A, B, D)
    top = torch.cat([A, B], dim=-1)
    bottom = torch.cat([torch.zeros_like(D), D], dim=-1)
    return torch.cat([top, bottom], dim=-2)


class SE3(LieGroup):
    """Rigid motions SE(3).

    Args:
        chart: ``"decoupled"`` (default) or ``"se3"``; see the module docstring.

    Raises:
        ValueError: If ``chart`` is not one of :data:`SE3_CHARTS`.
    """

    def __init__(self, chart: str = "decoupled") -> None:
        if chart not in SE3_CHARTS:
            raise ValueError(f"unknown SE3 chart {chart!r}; use one of {SE3_CHARTS}")
        self.chart = chart
        self.dim = 6
        self.rep_dim = 7
        self.name = "se3"

    def __repr__(self) -> str:
        return f"SE3(chart={self.chart!r})"

    # ------------------------------------------------------------ accessors
    @staticmethod
    def translation(x: Tensor) -> Tensor:
        """Return the translation part ``(..., 3)``.

        Args:
            x: Elements ``(..., 7)``.

        Returns:
            Positions ``(..., 3)``.
        """
        return x[..., :3]

    @staticmethod
    def rotation(x: Tensor) -> Tensor:
        """Return the rotation part as quaternions ``(..., 4)`` (xyzw).

        Args:
            x: Elements ``(..., 7)``.

        Returns:
            Quaternions ``(..., 4)``.
        """
        return x[..., 3:]

    @staticmethod
    def from_pos_quat(p: Tensor, q: Tensor) -> Tensor:
        """Return elements from positions and xyzw quaternions (normalised, broadcast).

        Args:
            p: Positions ``(..., 3)``.
            q: Quaternions ``(..., 4)``.

        Returns:
            Elements ``(..., 7)``.
        """
        shape = broadcast_shape(p.shape[:-1], q.shape[:-1])
        return torch.cat([p.expand((*shape, 3)), quat_normalize(q).expand((*shape, 4))], dim=-1)

    def rotation_angle(self, x: Tensor) -> Tensor:
        """Return the rotation angle in ``[0, π]`` of the rotation part.

        Args:
            x: Elements ``(..., 7)``.

        Returns:
            Angles ``(...)``.
        """
        return so3_rotation_angle(x[..., 3:])

    # ------------------------------------------------------------ structure
    def identity(
        self, batch_shape: Sequence[int] = (), dtype: torch.dtype = torch.float64
    ) -> Tensor:
        """See :meth:`LieGroup.identity`."""
        q = quat_identity(tuple(batch_shape), dtype=dtype)
        return torch.cat([torch.zeros((*batch_shape, 3), dtype=dtype), q], dim=-1)

    def compose(self, a: Tensor, b: Tensor) -> Tensor:
        """``(R_a, t_a)(R_b, t_b) = (R_a R_b, R_a t_b + t_a)``. See :meth:`LieGroup.compose`."""
        a, b = broadcast_tensors(a, b)
        qa = a[..., 3:]
        p = quat_rotate(qa, b[..., :3]) + a[..., :3]
        return torch.cat([p, quat_multiply(qa, b[..., 3:])], dim=-1)

    def inverse(self, a: Tensor) -> Tensor:
        """``(Rᵀ, −Rᵀ t)``. See :meth:`LieGroup.inverse`."""
        qi = quat_conjugate(a[..., 3:])
        return torch.cat([-quat_rotate(qi, a[..., :3]), qi], dim=-1)

    def act(self, a: Tensor, points: Tensor) -> Tensor:
        """``R p + t`` on 3-D points. See :meth:`LieGroup.act`."""
        shape = broadcast_shape(a.shape[:-1], points.shape[:-1])
        a = a.expand((*shape, 7))
        return quat_rotate(a[..., 3:], points.expand((*shape, 3))) + a[..., :3]

    def exp(self, v: Tensor) -> Tensor:
        """``exp([ρ, ω]) = (exp(ω̂), J_l(ω) ρ)`` (Barfoot §7.1). See :meth:`LieGroup.exp`."""
        rho, w = v[..., :3], v[..., 3:]
        return torch.cat([matvec(so3_jl(w), rho), so3_exp(w)], dim=-1)

    def log(self, x: Tensor) -> Tensor:
        """Principal logarithm: ``ω`` = rotation vector of R, ``ρ = J_l(ω)⁻¹ t``."""
        w = so3_log(x[..., 3:])
        return torch.cat([matvec(so3_jl_inv(w), x[..., :3]), w], dim=-1)

    def adjoint(self, x: Tensor) -> Tensor:
        """``Ad = [[R, t̂R], [0, R]]`` (Barfoot §7.1). See :meth:`LieGroup.adjoint`."""
        R = quat_to_matrix(x[..., 3:])
        return _blocks(R, hat(x[..., :3]) @ R, R)

    def jl(self, v: Tensor) -> Tensor:
        """``[[J_l(ω), Q(ρ, ω)], [0, J_l(ω)]]`` (Q: Barfoot eq. 7.86). See :meth:`LieGroup.jl`."""
        rho, w = v[..., :3], v[..., 3:]
        J = so3_jl(w)
        return _blocks(J, se3_q_matrix(rho, w), J)

    def jl_inv(self, v: Tensor) -> Tensor:
        """``[[J⁻¹, −J⁻¹ Q J⁻¹], [0, J⁻¹]]`` (block inverse). See :meth:`LieGroup.jl_inv`."""
        rho, w = v[..., :3], v[..., 3:]
        Ji = so3_jl_inv(w)
        return _blocks(Ji, -Ji @ se3_q_matrix(rho, w) @ Ji, Ji)

    def to_matrix(self, x: Tensor) -> Tensor:
        """Homogeneous ``4×4`` matrices ``[[R, t], [0, 1]]``. See :meth:`LieGroup.to_matrix`."""
        R = quat_to_matrix(x[..., 3:])
        top = torch.cat([R, x[..., :3, None]], dim=-1)
        bottom = torch.zeros_like(top[..., :1, :])
        bottom[..., 0, 3] = 1.0
        return torch.cat([top, bottom], dim=-2)

    def from_matrix(self, M: Tensor) -> Tensor:
        """Elements of homogeneous ``4×4`` matrices (Shepperd for R); see ``LieGroup``."""
        return torch.cat([M[..., :3, 3], matrix_to_quat(M[..., :3, :3])], dim=-1)

    def random(
        self,
        batch_shape: Sequence[int] = (),
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float64,
    ) -> Tensor:
        """Haar-uniform rotations, ``N(0, I)`` positions. See :meth:`LieGroup.random`."""
        p = torch.randn((*batch_shape, 3), generator=generator, dtype=dtype)
        q = torch.randn((*batch_shape, 4), generator=generator, dtype=dtype)
        return torch.cat([p, quat_positive(quat_normalize(q))], dim=-1)

    def normalize(self, x: Tensor) -> Tensor:
        """Renormalise the quaternion part. See :meth:`LieGroup.normalize`."""
        return torch.cat([x[..., :3], quat_normalize(x[..., 3:])], dim=-1)

    def hat(self, v: Tensor) -> Tensor:
        """Return Lie-algebra matrices ``[[ω̂, ρ], [0, 0]]`` ``(..., 4, 4)``.

        Args:
            v: Tangent vectors ``(..., 6)`` ordered ``[ρ, ω]``.

        Returns:
            Matrices ``(..., 4, 4)``.
        """
        top = torch.cat([hat(v[..., 3:]), v[..., :3, None]], dim=-1)
        return torch.cat([top, torch.zeros_like(top[..., :1, :])], dim=-2)

    def vee(self, W: Tensor) -> Tensor:
        """Return tangent coordinates ``[ρ, ω]`` of Lie-algebra matrices (inverse of :meth:`hat`).

        Args:
            W: Matrices ``(..., 4, 4)``.

        Returns:
            Tangent vectors ``(..., 6)``.
        """
        return torch.cat([W[..., :3, 3], vee(W[..., :3, :3])], dim=-1)

    # ------------------------------------------------------------ charts
    def log_at(self, x: Tensor, x_H: Tensor) -> Tensor:
        """Chart coordinates at ``x_H`` (chart-dependent). See :meth:`LieGroup.log_at`."""
        if self.chart == "se3":
            return super().log_at(x, x_H)
        qHi = quat_conjugate(x_H[..., 3:])
        pos = quat_rotate(qHi, x[..., :3] - x_H[..., :3])
        qHi, q = broadcast_tensors(qHi, x[..., 3:])
        return torch.cat([pos, so3_log(quat_multiply(qHi, q))], dim=-1)

    def exp_at(self, v: Tensor, x_H: Tensor) -> Tensor:
        """Inverse of :meth:`log_at`: decoupled ``p = p_H + R_H v_pos``, ``R = R_H exp(ω̂)``."""
        if self.chart == "se3":
            return super().exp_at(v, x_H)
        shape = broadcast_shape(v.shape[:-1], x_H.shape[:-1])
        qH = x_H[..., 3:].expand((*shape, 4))
        p = x_H[..., :3] + quat_rotate(qH, v[..., :3].expand((*shape, 3)))
        q = quat_multiply(qH, so3_exp(v[..., 3:]).expand((*shape, 4)))
        return torch.cat([p, q], dim=-1)

    def chart_to_body(self, v: Tensor, v_dot: Tensor) -> Tensor:
        """Body twist of a chart velocity (chart-dependent). See :meth:`LieGroup.chart_to_body`."""
        if self.chart == "se3":
            return super().chart_to_body(v, v_dot)
        w = v[..., 3:]
        # v_b = exp(ω̂)ᵀ v̇_pos = R(−ω) v̇_pos ; ω_b = J_r(ω) v̇_rot = J_l(−ω) v̇_rot
        shape = broadcast_shape(v.shape[:-1], v_dot.shape[:-1])
        q_inv = so3_exp(-w).expand((*shape, 4))
        lin = quat_rotate(q_inv, v_dot[..., :3].expand((*shape, 3)))
        ang = matvec(so3_jl(-w), v_dot[..., 3:])
        return torch.cat([lin, ang.expand((*shape, 3))], dim=-1)

    def body_to_chart(self, v: Tensor, twist: Tensor) -> Tensor:
        """Chart velocity of a body twist (inverse of :meth:`chart_to_body`)."""
        if self.chart == "se3":
            return super().body_to_chart(v, twist)
        w = v[..., 3:]
        shape = broadcast_shape(v.shape[:-1], twist.shape[:-1])
        q = so3_exp(w).expand((*shape, 4))
        lin = quat_rotate(q, twist[..., :3].expand((*shape, 3)))
        ang = matvec(so3_jl_inv(-w), twist[..., 3:])
        return torch.cat([lin, ang.expand((*shape, 3))], dim=-1)

    def chart_radius_ok(self, v: Tensor) -> Tensor:
        """Rotation part ``‖ω‖ < π`` (both charts). See :meth:`LieGroup.chart_radius_ok`."""
        w = v[..., 3:]
        return (w * w).sum(-1) < math.pi**2
