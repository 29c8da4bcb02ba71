"""Shared helpers for the Lie group tests (strategies, finite differences, generic checks)."""

from __future__ import annotations

import math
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


# ------------------------------------------------------------------ generic checks
def check_axioms(G: LieGroup, shape: tuple[int, ...], g: torch.Generator) -> None:
    a, b, c = (G.random(shape, g) for _ in range(3))
    e = G.identity(shape)
    assert G.identity(shape).shape == (*shape, G.rep_dim)
    assert close_elements(G, G.compose(G.compose(a, b), c), G.compose(a, G.compose(b, c)))
    assert close_elements(G, G.compose(e, a), a)
    assert close_elements(G, G.compose(a, e), a)
    assert close_elements(G, G.compose(a, G.inverse(a)), e)
    assert close_elements(G, G.compose(G.inverse(a), a), e)
    # matrix representation is a homomorphism and round-trips
    Mab = G.to_matrix(a) @ G.to_matrix(b)
    assert torch.allclose(G.to_matrix(G.compose(a, b)), Mab, atol=1e-12)
    assert close_elements(G, G.from_matrix(G.to_matrix(a)), a, atol=1e-12)
    # broadcasting of a single element against a batch
    single = G.random((), g)
    assert close_elements(G, G.compose(single, a), G.compose(single.expand_as(a), a))


def check_exp_log(G: LieGroup, shape: tuple[int, ...], g: torch.Generator) -> None:
    x = G.random(shape, g)
    assert close_elements(G, G.exp(G.log(x)), x, atol=1e-12)
    v = sample_tangent(G, shape, g, max_angle=math.pi - 1e-6)
    assert torch.allclose(G.log(G.exp(v)), v, atol=1e-9)
    assert torch.allclose(G.log(G.identity(shape)), torch.zeros(*shape, G.dim, dtype=F64))


def check_jacobians(G: LieGroup, shape: tuple[int, ...], g: torch.Generator) -> None:
    v = sample_tangent(G, shape, g, max_angle=math.pi - 0.05)
    X = G.exp(v)
    Xi = G.inverse(X)
    jl_fd = fd_jacobian(lambda u: G.log(G.compose(G.exp(u), Xi)), v)
    jr_fd = fd_jacobian(lambda u: G.log(G.compose(Xi, G.exp(u))), v)
    assert torch.allclose(G.jl(v), jl_fd, atol=1e-7)
    assert torch.allclose(G.jr(v), jr_fd, atol=1e-7)
    zero = torch.zeros_like(v)
    # inverses: d/dε log(exp(ε) exp(v)) = J_l⁻¹(v), d/dε log(exp(v) exp(ε)) = J_r⁻¹(v)
    jl_inv_fd = fd_jacobian(lambda u: G.log(G.compose(G.exp(u), X)), zero)
    jr_inv_fd = fd_jacobian(lambda u: G.log(G.compose(X, G.exp(u))), zero)
    assert torch.allclose(G.jl_inv(v), jl_inv_fd, atol=1e-7)
    assert torch.allclose(G.jr_inv(v), jr_inv_fd, atol=1e-7)
    assert torch.allclose(G.jl(v) @ G.jl_inv(v), eye_like(G.jl(v)), atol=1e-10)
    assert torch.allclose(G.jr(v) @ G.jr_inv(v), eye_like(G.jr(v)), atol=1e-10)
    # J_l = Ad_exp(v) J_r
    assert torch.allclose(G.jl(v), G.adjoint(X) @ G.jr(v), atol=1e-10)


def check_adjoint(G: LieGroup, shape: tuple[int, ...], g: torch.Generator) -> None:
    x, y = G.random(shape, g), G.random(shape, g)
    xi = sample_tangent(G, shape, g, max_angle=2.0)
    lhs = G.compose(G.compose(x, G.exp(xi)), G.inverse(x))
    rhs = G.exp((G.adjoint(x) @ xi.unsqueeze(-1)).squeeze(-1))
    assert close_elements(G, lhs, rhs, atol=1e-10)
    assert torch.allclose(G.adjoint(G.compose(x, y)), G.adjoint(x) @ G.adjoint(y), atol=1e-10)


def check_chart(G: LieGroup, shape: tuple[int, ...], g: torch.Generator) -> None:
    x, h = G.random(shape, g), G.random(shape, g)
    v = G.log_at(x, h)
    assert v.shape == (*shape, G.dim)
    assert bool(G.chart_radius_ok(v).all())
    assert close_elements(G, G.exp_at(v, h), x, atol=1e-10)
    assert torch.allclose(G.log_at(h, h), torch.zeros_like(v), atol=1e-12)
    u = sample_tangent(G, shape, g, max_angle=math.pi - 1e-3)
    assert torch.allclose(G.log_at(G.exp_at(u, h), h), u, atol=1e-9)
    # a single target broadcasts against a batch of states
    h1 = G.random((), g)
    assert torch.allclose(G.log_at(x, h1), G.log_at(x, h1.expand_as(x)), atol=1e-12)
    # re-targeting: the chart is left-invariant, log_at(g x, g h) = log_at(x, h)
    t = G.random((), g)
    assert torch.allclose(G.log_at(G.compose(t, x), G.compose(t, h)), v, atol=1e-9)


def check_chart_velocity(G: LieGroup, shape: tuple[int, ...], g: torch.Generator) -> None:
    """ẋ = x·ξ^ along x(s) = exp_at(v + s v̇, h), by central differences in s."""
    h = G.random(shape, g)
    v = sample_tangent(G, shape, g, max_angle=math.pi - 0.05)
    v_dot = torch.randn(v.shape, generator=g, dtype=F64)
    x0 = G.exp_at(v, h)
    eps = 1e-6
    xp, xm = G.exp_at(v + eps * v_dot, h), G.exp_at(v - eps * v_dot, h)
    twist_fd = (G.log(G.between(x0, xp)) - G.log(G.between(x0, xm))) / (2 * eps)
    twist = G.chart_to_body(v, v_dot)
    assert torch.allclose(twist, twist_fd, atol=1e-7)
    assert torch.allclose(G.body_to_chart(v, twist), v_dot, atol=1e-10)


def check_float32(G: LieGroup, shape: tuple[int, ...], g: torch.Generator) -> None:
    """Every map agrees between float32 and float64 to float32 accuracy."""
    x, h = G.random(shape, g), G.random(shape, g)
    v = sample_tangent(G, shape, g, max_angle=3.1)
    vd = torch.randn(v.shape, generator=g, dtype=F64)
    f32 = torch.float32

    def agree(fn: Callable[..., Tensor], *args: Tensor, atol: float = 2e-5) -> None:
        ref = fn(*args)
        low = fn(*(a.to(f32) for a in args))
        assert low.dtype == f32
        assert torch.allclose(low.double(), ref, atol=atol, rtol=1e-5), fn

    for fn in (G.jl, G.jr, G.jl_inv, G.jr_inv):
        agree(fn, v)
    agree(lambda u: G.to_matrix(G.exp(u)), v)
    agree(G.log, x, atol=5e-5)  # log's conditioning near π
    agree(lambda a, b: G.to_matrix(G.compose(a, b)), x, h)
    agree(lambda a, b: G.to_matrix(G.exp_at(a, b)), v, h)
    agree(G.chart_to_body, v, vd, atol=1e-4)
    agree(G.body_to_chart, v, vd, atol=1e-4)
    agree(G.adjoint, x)


def check_karcher(G: LieGroup, shape: tuple[int, ...], g: torch.Generator) -> None:
    """Samples m·exp(±ξᵢ) have the Karcher mean m."""
    m = G.random(shape, g)
    xi = sample_tangent(G, (*shape, 3), g, max_angle=0.8)
    xs = torch.cat([xi, -xi], dim=-2)
    samples = G.compose(m.unsqueeze(-2), G.exp(xs))
    start = G.compose(m.unsqueeze(-2), G.exp(0.3 * xi[..., :1, :]))  # start off the mean
    samples = torch.cat([start, samples], dim=-2)
    w = torch.ones(samples.shape[:-1], dtype=F64)
    w[..., 0] = 0.0  # zero weight: the symmetric set alone defines the mean
    mean = G.karcher_mean(samples, weights=w, iters=100)
    assert mean.shape == m.shape
    assert close_elements(G, mean, m, atol=1e-9)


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
