"""Shared helpers for the Lie group tests (strategies, sampling, finite differences, gradients).

The group laws themselves are tests in test_group_laws.py.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from hypothesis import settings
from hypothesis import strategies as st
from torch import Tensor

from lieskill.lie import SE3, SO3, LieGroup, ProductGroup, Rn

BATCH_SHAPES: list[tuple[int, ...]] = [(), (3,), (2, 4)]
batch_shapes = st.sampled_from(BATCH_SHAPES)
seeds = st.integers(min_value=0, max_value=2**31 - 1)
PROPERTY = settings(max_examples=40, deadline=None)
F64 = torch.float64


def gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def rotation_slices(G: LieGroup) -> list[slice]:
    """Tangent slices that are rotation vectors."""
    if isinstance(G, SO3):
        return [slice(0, 3)]
    if isinstance(G, SE3):
        return [slice(3, 6)]
    if isinstance(G, Rn):
        return []
    assert isinstance(G, ProductGroup)
    out, start = [], 0
    for f in G.factors:
        out += [slice(s.start + start, s.stop + start) for s in rotation_slices(f)]
        start += f.dim
    return out


def sample_tangent(
    G: LieGroup,
    shape: tuple[int, ...],
    g: torch.Generator,
    max_angle: float = 3.0,
    dtype: torch.dtype = F64,
) -> Tensor:
    """Gaussian tangent vectors whose rotation parts have angles uniform in [0, max_angle]."""
    v = torch.randn((*shape, G.dim), generator=g, dtype=dtype)
    for s in rotation_slices(G):
        axis = v[..., s] / torch.linalg.vector_norm(v[..., s], dim=-1, keepdim=True)
        angle = torch.rand((*shape, 1), generator=g, dtype=dtype) * max_angle
        v[..., s] = axis * angle
    return v


def fd_jacobian(f: Callable[[Tensor], Tensor], v: Tensor, eps: float = 1e-6) -> Tensor:
    """Central finite-difference Jacobian of a batched map ``(..., m) -> (..., k)``."""
    cols = []
    for i in range(v.shape[-1]):
        e = torch.zeros_like(v)
        e[..., i] = eps
        cols.append((f(v + e) - f(v - e)) / (2 * eps))
    return torch.stack(cols, dim=-1)


def close_elements(G: LieGroup, a: Tensor, b: Tensor, atol: float = 1e-9) -> bool:
    """Compare group elements through their matrices (quaternion sign does not matter)."""
    return torch.allclose(G.to_matrix(a), G.to_matrix(b), atol=atol, rtol=0)


def eye_like(M: Tensor) -> Tensor:
    return torch.eye(M.shape[-1], dtype=M.dtype).expand(M.shape)


# ------------------------------------------------------------------ gradient check
def check_gradients_finite(G: LieGroup, v: Tensor, x: Tensor, h: Tensor) -> None:
    """Autograd through every map at v (tangent) and x (element) gives finite gradients."""
    maps: list[Callable[[Tensor], Tensor]] = [
        G.exp,
        G.jl,
        G.jr,
        G.jl_inv,
        G.jr_inv,
        lambda u: G.exp_at(u, h),
        lambda u: G.chart_to_body(u, torch.ones_like(u)),
        lambda u: G.body_to_chart(u, torch.ones_like(u)),
    ]
    for fn in maps:
        _check_grad(fn, v)
    for fn in (G.log, lambda y: G.log_at(y, h), G.adjoint):
        _check_grad(fn, x)


def _check_grad(fn: Callable[[Tensor], Tensor], at: Tensor) -> None:
    """The gradient of ``fn`` at ``at`` is finite; a map autograd cannot see into must be constant."""
    u = at.clone().requires_grad_(True)
    out = fn(u)
    if not out.requires_grad:  # e.g. Rⁿ's Jacobians (identity matrices): the gradient is 0
        assert torch.equal(fn(at + 1.0), out), fn
        return
    (grad,) = torch.autograd.grad(out.sum(), u)
    assert torch.isfinite(grad).all(), fn
