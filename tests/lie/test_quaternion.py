from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given
from lie_helpers import F64, PROPERTY, batch_shapes, gen, seeds

from lieskill.lie import (
    SO3,
    matrix_to_quat,
    quat_conjugate,
    quat_continuous,
    quat_identity,
    quat_multiply,
    quat_normalize,
    quat_positive,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
)
from lieskill.lie.so3 import hat

SO = SO3()


def _rand(shape: tuple[int, ...], seed: int) -> torch.Tensor:
    return quat_normalize(torch.randn((*shape, 4), dtype=F64, generator=gen(seed)))


def _same_rotation(a: torch.Tensor, b: torch.Tensor, atol: float = 1e-12) -> bool:
    return torch.allclose(quat_to_matrix(a), quat_to_matrix(b), atol=atol)


@PROPERTY
@given(shape=batch_shapes, seed=seeds)
def test_multiply_matches_matrices(shape: tuple[int, ...], seed: int) -> None:
    a, b, c = _rand(shape, seed), _rand(shape, seed + 1), _rand(shape, seed + 2)
    Ra, Rb = quat_to_matrix(a), quat_to_matrix(b)
    assert torch.allclose(quat_to_matrix(quat_multiply(a, b)), Ra @ Rb, atol=1e-12)
    ab_c = quat_multiply(quat_multiply(a, b), c)
    assert torch.allclose(ab_c, quat_multiply(a, quat_multiply(b, c)), atol=1e-12)
    assert torch.allclose(quat_multiply(a, quat_conjugate(a)), quat_identity(shape), atol=1e-12)
    assert torch.allclose(quat_multiply(quat_identity(shape), a), a)
    # rotation matrices are orthonormal with det +1
    eye = torch.eye(3, dtype=F64).expand(Ra.shape)
    assert torch.allclose(Ra @ Ra.transpose(-1, -2), eye, atol=1e-12)
    assert torch.allclose(torch.linalg.det(Ra), torch.ones(shape, dtype=F64))


@PROPERTY
@given(shape=batch_shapes, seed=seeds)
def test_rotate_matches_matrix(shape: tuple[int, ...], seed: int) -> None:
    q = _rand(shape, seed)
    v = torch.randn((*shape, 3), dtype=F64, generator=gen(seed + 3))
    assert torch.allclose(quat_rotate(q, v), (quat_to_matrix(q) @ v[..., None])[..., 0])
    assert torch.allclose(quat_rotate(-q, v), quat_rotate(q, v))
    # broadcast: one quaternion, many vectors
    many = torch.randn((5, *shape, 3), dtype=F64, generator=gen(seed + 4))
    assert quat_rotate(q, many).shape == many.shape


def test_rotation_convention_is_active_hamilton() -> None:
    """xyzw, 90° about z maps x to y."""
    q = torch.tensor([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)], dtype=F64)
    ex = torch.tensor([1.0, 0.0, 0.0], dtype=F64)
    assert torch.allclose(quat_rotate(q, ex), torch.tensor([0.0, 1.0, 0.0], dtype=F64))


@PROPERTY
@given(shape=batch_shapes, seed=seeds)
def test_matrix_round_trip(shape: tuple[int, ...], seed: int) -> None:
    q = _rand(shape, seed)
    back = matrix_to_quat(quat_to_matrix(q))
    assert torch.allclose(back, quat_positive(q), atol=1e-12)
    assert bool((back[..., 3] >= 0).all())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("angle", [0.0, 1e-8, 1.0, math.pi - 1e-6, math.pi])
def test_matrix_to_quat_every_pivot(angle: float, dtype: torch.dtype) -> None:
    """Shepperd uses all four pivots; the axes include the coordinate axes and a diagonal."""
    axes = torch.tensor([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [-1, 2, 0.5]], dtype=F64)
    w = axes / axes.norm(dim=-1, keepdim=True) * angle
    R = torch.linalg.matrix_exp(hat(w))
    q = matrix_to_quat(R.to(dtype))
    tol = 1e-6 if dtype == torch.float32 else 1e-12
    assert torch.allclose(quat_to_matrix(q).double(), R, atol=tol)
    assert torch.allclose(q.norm(dim=-1).double(), torch.ones(5, dtype=F64), atol=tol)


def test_positive_and_normalize() -> None:
    q = torch.tensor([[0.1, 0.2, 0.3, -0.9], [0.1, 0.2, 0.3, 0.9]], dtype=F64)
    p = quat_positive(q)
    assert torch.allclose(p[0], -q[0])
    assert torch.equal(p[1], q[1])
    n = quat_normalize(3 * q)
    assert torch.allclose(n.norm(dim=-1), torch.ones(2, dtype=F64))
    assert quat_identity((2, 3), dtype=torch.float32).shape == (2, 3, 4)


def test_continuous_removes_sign_flips() -> None:
    t = torch.linspace(0, 6, 200, dtype=F64)
    w = torch.stack([t, 0.5 * t, torch.zeros_like(t)], dim=-1)
    q = SO.exp(w)  # crosses w = 0 several times: sign flips appear after quat_positive
    flipped = quat_positive(q)
    signs = torch.where(torch.rand(200, 1, generator=gen(1), dtype=F64) < 0.5, -1.0, 1.0)
    noisy = flipped * signs
    out = quat_continuous(noisy)
    assert torch.allclose(out * out[:1, 3:].sign() * q[:1, 3:].sign(), q, atol=1e-12)
    assert bool(((out[1:] * out[:-1]).sum(-1) > 0).all())
    # batched along another dim, and short inputs
    batch = torch.stack([noisy, noisy], dim=0)
    assert torch.allclose(quat_continuous(batch, dim=-2)[1], out)
    assert torch.equal(quat_continuous(noisy[:1]), noisy[:1])
    assert torch.allclose(quat_continuous(noisy.T.contiguous(), dim=-1), out.T)


def test_slerp() -> None:
    q0, q1 = _rand((6,), 2), _rand((6,), 3)
    assert torch.allclose(quat_slerp(q0, q1, 0.0), q0, atol=1e-12)
    assert _same_rotation(quat_slerp(q0, q1, 1.0), q1)
    # geodesic: slerp(t) = q0 · exp(t log(q0⁻¹ q1)) on the short arc
    rel = SO.log(quat_multiply(quat_conjugate(q0), q1))
    for t in (0.25, 0.5, 0.9):
        expected = quat_multiply(q0, SO.exp(t * rel))
        assert _same_rotation(quat_slerp(q0, q1, t), expected)
    # per-batch t, shaped like the batch
    t = torch.linspace(0, 1, 6, dtype=F64)
    out = quat_slerp(q0, q1, t)
    expected = quat_multiply(q0, SO.exp(t[:, None] * rel))
    assert _same_rotation(out, expected)
    # the short arc is taken whatever the sign of q1
    assert _same_rotation(quat_slerp(q0, -q1, 0.5), quat_slerp(q0, q1, 0.5))


def test_slerp_identical_inputs_have_finite_gradients() -> None:
    q0 = _rand((3,), 4).requires_grad_(True)
    q1 = q0.detach().clone().requires_grad_(True)
    out = quat_slerp(q0, q1, 0.3)
    assert torch.allclose(out, q0)
    g0, g1 = torch.autograd.grad(out.sum(), (q0, q1))
    assert torch.isfinite(g0).all() and torch.isfinite(g1).all()
    # nearly identical inputs still interpolate (no jump at the lerp threshold)
    w = torch.tensor([1e-7, 0.0, 0.0], dtype=F64)
    q2 = quat_multiply(q0.detach(), SO.exp(w))
    mid = quat_slerp(q0.detach(), q2, 0.5)
    assert torch.allclose(mid, quat_multiply(q0.detach(), SO.exp(0.5 * w)), atol=1e-15)
