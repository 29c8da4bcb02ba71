"""Unit quaternions in xyzw order (batched torch).

All functions accept any leading batch shape and float32 or float64 tensors.
The convention throughout lieskill is xyzw (ROS, scipy), Hamilton product,
active rotations: ``quat_rotate(q, v) = R(q) v``.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = [
    "matrix_to_quat",
    "quat_conjugate",
    "quat_continuous",
    "quat_identity",
    "quat_multiply",
    "quat_normalize",
    "quat_positive",
    "quat_rotate",
    "quat_slerp",
    "quat_to_matrix",
]


def _bshape(*shapes: torch.Size) -> tuple[int, ...]:
    """Typed wrapper of :func:`torch.broadcast_shapes`."""
    out: torch.Size = torch.broadcast_shapes(*shapes)  # type: ignore[no-untyped-call]
    return tuple(out)


def quat_identity(batch_shape: tuple[int, ...] = (), dtype: torch.dtype = torch.float64) -> Tensor:
    """Return identity quaternions ``[0, 0, 0, 1]`` of the given batch shape."""
    q = torch.zeros((*batch_shape, 4), dtype=dtype)
    q[..., 3] = 1.0
    return q


def quat_normalize(q: Tensor) -> Tensor:
    """Scale quaternions to unit norm (``q / ‖q‖``)."""
    n: Tensor = torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    return q / n


def quat_positive(q: Tensor) -> Tensor:
    """Flip quaternions into the hemisphere ``w ≥ 0`` (same rotation, canonical sign)."""
    sign = torch.where(q[..., 3:4] < 0, -1.0, 1.0).to(q.dtype)
    return q * sign


def quat_conjugate(q: Tensor) -> Tensor:
    """Return the conjugate ``[-x, -y, -z, w]`` (the inverse of a unit quaternion)."""
    return torch.cat([-q[..., :3], q[..., 3:]], dim=-1)


def quat_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product ``a ⊗ b`` of xyzw quaternions (``R(a) R(b)``); batches broadcast."""
    shape = (*_bshape(a.shape[:-1], b.shape[:-1]), 4)
    a, b = a.expand(shape), b.expand(shape)
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    v = aw * bv + bw * av + torch.linalg.cross(av, bv, dim=-1)
    w = aw * bw - (av * bv).sum(-1, keepdim=True)
    return torch.cat([v, w], dim=-1)


def quat_rotate(q: Tensor, v: Tensor) -> Tensor:
    """Rotate 3-vectors by unit quaternions: ``R(q) v``.

    Uses ``v' = v + 2w (u × v) + 2 u × (u × v)`` with ``q = [u, w]``.
    """
    u, w = q[..., :3], q[..., 3:]
    shape = (*_bshape(u.shape[:-1], v.shape[:-1]), 3)
    u, v = u.expand(shape), v.expand(shape)
    t = 2.0 * torch.linalg.cross(u, v, dim=-1)
    out: Tensor = v + w * t + torch.linalg.cross(u, t, dim=-1)
    return out


def quat_to_matrix(q: Tensor) -> Tensor:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``(..., 4)``."""
    x, y, z, w = q.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [
        1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
        2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
        2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
    ]  # fmt: skip
    return torch.stack(rows, dim=-1).reshape((*q.shape[:-1], 3, 3))


def matrix_to_quat(R: Tensor) -> Tensor:
    """Unit quaternions (``w ≥ 0``) of rotation matrices, by Shepperd's method.

    The largest of ``w², x², y², z²`` is used as the pivot, so the result is
    accurate for every rotation, including angles near π.
    """
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # four candidate solutions, each well-conditioned when its pivot is large
    cand_w = torch.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1],
         1 + tr], dim=-1)  # fmt: skip
    cand_x = torch.stack(
        [1 + m00 - m11 - m22, R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0],
         R[..., 2, 1] - R[..., 1, 2]], dim=-1)  # fmt: skip
    cand_y = torch.stack(
        [R[..., 0, 1] + R[..., 1, 0], 1 - m00 + m11 - m22, R[..., 1, 2] + R[..., 2, 1],
         R[..., 0, 2] - R[..., 2, 0]], dim=-1)  # fmt: skip
    cand_z = torch.stack(
        [R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], 1 - m00 - m11 + m22,
         R[..., 1, 0] - R[..., 0, 1]], dim=-1)  # fmt: skip
    # cands[..., i, :] is the (unnormalised) solution whose pivot is component i
    cands = torch.stack([cand_x, cand_y, cand_z, cand_w], dim=-1)  # (..., 4, 4)
    pivots = torch.stack(
        [1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + tr], dim=-1
    )
    idx = pivots.argmax(dim=-1)
    q = torch.take_along_dim(cands, idx[..., None, None].expand(*idx.shape, 1, 4), dim=-2)
    return quat_positive(quat_normalize(q.squeeze(-2)))


def quat_continuous(q: Tensor, dim: int = -2) -> Tensor:
    """Make a trajectory of quaternions sign-continuous along ``dim``.

    Each sample's sign is chosen so that its dot product with the previous
    (already corrected) sample is non-negative; the first sample keeps its sign.
    ``q`` has shape ``(..., T, 4)`` for the default ``dim``.
    """
    q = q.movedim(dim, 0)
    if q.shape[0] < 2:
        return q.movedim(0, dim)
    dots = (q[1:] * q[:-1]).sum(-1, keepdim=True)
    flips = (dots < 0).to(torch.int64)
    parity = torch.cumsum(flips, dim=0) % 2
    sign = torch.cat([torch.zeros_like(parity[:1]), parity], dim=0)
    out = q * (1 - 2 * sign).to(q.dtype)
    return out.movedim(0, dim)


def quat_slerp(q0: Tensor, q1: Tensor, t: Tensor | float) -> Tensor:
    """Spherical linear interpolation between unit quaternions along the short arc.

    ``t`` is a scalar, a tensor of the batch shape ``(...)`` (unsqueezed here),
    or already ``(..., 1)``; it broadcasts against the batch (``t = 0`` gives
    ``q0``, ``t = 1`` gives ``q1`` up to sign). The arc angle is computed as
    ``Ω = 2·atan2(‖q1 − q0‖, ‖q1 + q0‖)`` (accurate at both ends, unlike
    ``acos``); within 1e-6 rad normalised lerp is used, with the "double
    where" trick so that gradients stay finite when ``q0 = q1``.
    """
    t = torch.as_tensor(t, dtype=q0.dtype, device=q0.device)
    if t.dim() > 0 and t.shape[-1] != 1:
        t = t[..., None]
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    d2 = ((q1 - q0) ** 2).sum(-1, keepdim=True)
    s2 = ((q1 + q0) ** 2).sum(-1, keepdim=True)
    small = d2 < 1e-12
    d2_safe = torch.where(small, torch.ones_like(d2), d2)
    omega = 2.0 * torch.atan2(torch.sqrt(d2_safe), torch.sqrt(s2))
    sin_omega = torch.sin(omega)
    w0 = torch.where(small, 1 - t, torch.sin((1 - t) * omega) / sin_omega)
    w1 = torch.where(small, t, torch.sin(t * omega) / sin_omega)
    return quat_normalize(w0 * q0 + w1 * q1)
