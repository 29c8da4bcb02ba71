"""The Lie group laws, checked once over every group the package offers.

One decorator, :func:`law`, runs a law over :data:`GROUPS` (every group class,
both SE(3) charts, and products mixing all factor kinds) with hypothesis
choosing the batch shape and the random seed. Each law tests a method of the
interface documented once in :class:`lieskill.lie.base.LieGroup`; what is
specific to one group (SO(3) near π, quaternion conventions, SE(3)'s Q matrix,
the product layout) stays in that group's module.

Tangent samples keep rotation angles below π (away from the cut locus of
``log``) wherever a round trip is asserted.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from lie_helpers import (
    F64,
    PROPERTY,
    batch_shapes,
    check_gradients_finite,
    close_elements,
    eye_like,
    fd_jacobian,
    gen,
    rotation_slices,
    sample_tangent,
    seeds,
)
from torch import Tensor

import lieskill.lie as lie
from lieskill.lie import SE3, SE3_CHARTS, SO3, LieGroup, ProductGroup, Rn, se3_rk

GROUPS: dict[str, LieGroup] = {
    "r1": Rn(1),
    "r2": Rn(2),
    "r3": Rn(3),
    "so3": SO3(),
    "se3-decoupled": SE3(chart="decoupled"),
    "se3-se3": SE3(chart="se3"),
    "se3xr1": se3_rk(1),
    "se3xr2-se3": se3_rk(2, chart="se3"),
    "so3xr3": ProductGroup([SO3(), Rn(3)]),
    "r2xso3xse3": ProductGroup([Rn(2), SO3(), SE3()]),
}

F32 = torch.float32
LawFn = Callable[[LieGroup, tuple[int, ...], int], None]


def law(fn: LawFn) -> Callable[..., None]:
    """Run ``fn(G, shape, seed)`` for every group, over hypothesis-drawn batch shapes and seeds."""
    property_test = PROPERTY(given(shape=batch_shapes, seed=seeds)(fn))
    return pytest.mark.parametrize("G", list(GROUPS.values()), ids=list(GROUPS))(property_test)


def point_dim(G: LieGroup) -> int:
    """Dimension of the points ``G.act`` moves (a product acts through its first factor)."""
    if isinstance(G, ProductGroup):
        return point_dim(G.factors[0])
    return G.dim if isinstance(G, Rn) else 3


def matrix_size(G: LieGroup) -> int:
    """Side of the square matrices of ``G.to_matrix``."""
    if isinstance(G, ProductGroup):
        return sum(matrix_size(f) for f in G.factors)
    if isinstance(G, Rn):
        return G.dim + 1
    return 3 if isinstance(G, SO3) else 4


def batch_jacobian(f: Callable[[Tensor], Tensor], u: Tensor) -> Tensor:
    """Autograd Jacobian ``(..., k, m)`` of a map acting elementwise over the batch of ``u``."""
    k = f(u).shape[-1]
    J = torch.autograd.functional.jacobian(lambda w: f(w).reshape(-1, k).sum(0), u, vectorize=True)
    return J.movedim(0, -2)  # (k, ..., m) -> (..., k, m)


# ------------------------------------------------------------------ structure
@law
def test_identity(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``e·a = a = a·e``; ``exp(0) = e``, ``log(e) = 0``, ``to_matrix(e) = I``."""
    a = G.random(shape, gen(seed))
    e = G.identity(shape)
    assert e.shape == (*shape, G.rep_dim)
    assert G.identity(shape, dtype=F32).dtype == F32
    assert close_elements(G, G.compose(e, a), a)
    assert close_elements(G, G.compose(a, e), a)
    assert close_elements(G, G.exp(torch.zeros(*shape, G.dim, dtype=F64)), e, atol=0.0)
    assert torch.allclose(G.log(e), torch.zeros(*shape, G.dim, dtype=F64))
    M = G.to_matrix(e)
    assert torch.equal(M, eye_like(M))


@law
def test_inverse(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``a·a⁻¹ = e = a⁻¹·a``, ``(a⁻¹)⁻¹ = a``, ``between(a, b) = a⁻¹·b``."""
    g = gen(seed)
    a, b = G.random(shape, g), G.random(shape, g)
    e = G.identity(shape)
    assert close_elements(G, G.compose(a, G.inverse(a)), e)
    assert close_elements(G, G.compose(G.inverse(a), a), e)
    assert close_elements(G, G.inverse(G.inverse(a)), a, atol=1e-12)
    assert close_elements(G, G.between(a, b), G.compose(G.inverse(a), b), atol=1e-12)
    assert close_elements(G, G.compose(a, G.between(a, b)), b)


@law
def test_associativity(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``(a·b)·c = a·(b·c)``; one element composes with a whole batch."""
    g = gen(seed)
    a, b, c = (G.random(shape, g) for _ in range(3))
    assert close_elements(G, G.compose(G.compose(a, b), c), G.compose(a, G.compose(b, c)))
    single = G.random((), g)
    assert close_elements(G, G.compose(single, a), G.compose(single.expand_as(a), a))
    assert close_elements(G, G.compose(a, single), G.compose(a, single.expand_as(a)))


@law
def test_matrix_representation(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``to_matrix`` is a homomorphism, inverts with the group and round-trips ``from_matrix``."""
    g = gen(seed)
    a, b = G.random(shape, g), G.random(shape, g)
    k = matrix_size(G)
    assert G.to_matrix(a).shape == (*shape, k, k)
    Mab = G.to_matrix(a) @ G.to_matrix(b)
    assert torch.allclose(G.to_matrix(G.compose(a, b)), Mab, atol=1e-12)
    assert torch.allclose(G.to_matrix(G.inverse(a)), torch.linalg.inv(G.to_matrix(a)), atol=1e-10)
    assert close_elements(G, G.from_matrix(G.to_matrix(a)), a, atol=1e-12)
    assert G.from_matrix(G.to_matrix(a)).shape == a.shape


@law
def test_action(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``act`` is a group action: ``e·p = p``, ``(a·b)·p = a·(b·p)``; one element moves many points."""
    g = gen(seed)
    a, b = G.random(shape, g), G.random(shape, g)
    d = point_dim(G)
    p = torch.randn((*shape, d), generator=g, dtype=F64)
    assert torch.allclose(G.act(G.identity(shape), p), p, atol=1e-12)
    assert torch.allclose(G.act(G.compose(a, b), p), G.act(a, G.act(b, p)), atol=1e-10)
    assert torch.allclose(G.act(G.inverse(a), G.act(a, p)), p, atol=1e-10)
    many = torch.randn((5, d), generator=g, dtype=F64)
    one = G.random((), g)
    moved = G.act(one, many)
    assert moved.shape == (5, d)
    assert torch.allclose(moved[2], G.act(one, many[2]))


# ------------------------------------------------------------------ exp and log
@law
def test_exp_log_round_trip(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``exp(log x) = x``; ``log(exp v) = v`` for rotation angles below π."""
    g = gen(seed)
    x = G.random(shape, g)
    assert close_elements(G, G.exp(G.log(x)), x, atol=1e-12)
    v = sample_tangent(G, shape, g, max_angle=math.pi - 1e-6)
    assert G.exp(v).shape == (*shape, G.rep_dim)
    assert G.log(x).shape == (*shape, G.dim)
    assert torch.allclose(G.log(G.exp(v)), v, atol=1e-9)


@law
def test_one_parameter_subgroups(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``exp(s v)·exp(t v) = exp((s + t) v)`` and ``exp(−v) = exp(v)⁻¹``."""
    g = gen(seed)
    v = sample_tangent(G, shape, g, max_angle=3.0)
    s, t = 0.3, -1.1
    assert close_elements(G, G.compose(G.exp(s * v), G.exp(t * v)), G.exp((s + t) * v), atol=1e-10)
    assert close_elements(G, G.exp(-v), G.inverse(G.exp(v)), atol=1e-12)


@law
def test_jacobians(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``J_l``, ``J_r`` and their inverses against finite differences (base.py conventions)."""
    g = gen(seed)
    v = sample_tangent(G, shape, g, max_angle=math.pi - 0.05)
    X = G.exp(v)
    Xi = G.inverse(X)
    jl_fd = fd_jacobian(lambda u: G.log(G.compose(G.exp(u), Xi)), v)
    jr_fd = fd_jacobian(lambda u: G.log(G.compose(Xi, G.exp(u))), v)
    assert G.jl(v).shape == (*shape, G.dim, G.dim)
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
    # J_r(v) = J_l(−v) and J_l = Ad_exp(v) J_r
    assert torch.allclose(G.jr(v), G.jl(-v), atol=1e-12)
    assert torch.allclose(G.jl(v), G.adjoint(X) @ G.jr(v), atol=1e-10)


@law
def test_jacobians_autograd(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """Autograd of ``exp``/``log`` gives ``J_l`` and ``J_r`` (the maps are differentiable)."""
    v = sample_tangent(G, shape, gen(seed), max_angle=math.pi - 0.05)
    Xi = G.inverse(G.exp(v))
    zero = torch.zeros_like(v)
    # exp(v + δ) ≈ exp(J_l δ)·exp(v) = exp(v)·exp(J_r δ)
    jl = batch_jacobian(lambda d: G.log(G.compose(G.exp(v + d), Xi)), zero)
    jr = batch_jacobian(lambda d: G.log(G.compose(Xi, G.exp(v + d))), zero)
    assert torch.allclose(jl, G.jl(v), atol=1e-9)
    assert torch.allclose(jr, G.jr(v), atol=1e-9)


@law
def test_adjoint(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``x·exp(ξ)·x⁻¹ = exp(Ad_x ξ)``; ``Ad`` is a homomorphism."""
    g = gen(seed)
    x, y = G.random(shape, g), G.random(shape, g)
    xi = sample_tangent(G, shape, g, max_angle=2.0)
    assert G.adjoint(x).shape == (*shape, G.dim, G.dim)
    lhs = G.compose(G.compose(x, G.exp(xi)), G.inverse(x))
    rhs = G.exp((G.adjoint(x) @ xi.unsqueeze(-1)).squeeze(-1))
    assert close_elements(G, lhs, rhs, atol=1e-10)
    assert torch.allclose(G.adjoint(G.compose(x, y)), G.adjoint(x) @ G.adjoint(y), atol=1e-10)
    assert torch.allclose(G.adjoint(G.inverse(x)) @ G.adjoint(x), eye_like(G.adjoint(x)), atol=1e-10)


# ------------------------------------------------------------------ chart at a target
@law
def test_chart_round_trip(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``exp_at``/``log_at`` invert each other; ``log_at(h, h) = 0``; left-invariant; broadcasts."""
    g = gen(seed)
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


@law
def test_chart_velocity(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``ẋ = x·ξ^`` along ``x(s) = exp_at(v + s v̇, h)``, by central differences in ``s``."""
    g = gen(seed)
    h = G.random(shape, g)
    v = sample_tangent(G, shape, g, max_angle=math.pi - 0.05)
    v_dot = torch.randn(v.shape, generator=g, dtype=F64)
    x0 = G.exp_at(v, h)
    eps = 1e-6
    xp, xm = G.exp_at(v + eps * v_dot, h), G.exp_at(v - eps * v_dot, h)
    twist_fd = (G.log(G.between(x0, xp)) - G.log(G.between(x0, xm))) / (2 * eps)
    twist = G.chart_to_body(v, v_dot)
    assert twist.shape == (*shape, G.dim)
    assert torch.allclose(twist, twist_fd, atol=1e-7)
    assert torch.allclose(G.body_to_chart(v, twist), v_dot, atol=1e-10)


@law
def test_chart_tangent_maps_autograd(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """The matrices of ``chart_to_body``/``body_to_chart`` are the autograd Jacobians of the chart.

    ``d/dδ log(x⁻¹·exp_at(v + δ, h))`` at 0 is ``chart_to_body(v, ·)``, and
    ``d/dε log_at(x·exp(ε), h)`` at 0 is ``body_to_chart(v, ·)``.
    """
    g = gen(seed)
    h = G.random(shape, g)
    v = sample_tangent(G, shape, g, max_angle=math.pi - 0.05)
    x = G.exp_at(v, h)
    xi = G.inverse(x)
    zero = torch.zeros_like(v)
    basis = torch.eye(G.dim, dtype=F64)  # columns e_j; broadcast against the batch of v
    to_body = G.chart_to_body(v.unsqueeze(-2), basis).transpose(-1, -2)
    to_chart = G.body_to_chart(v.unsqueeze(-2), basis).transpose(-1, -2)
    J_body = batch_jacobian(lambda d: G.log(G.compose(xi, G.exp_at(v + d, h))), zero)
    J_chart = batch_jacobian(lambda e: G.log_at(G.compose(x, G.exp(e)), h), zero)
    assert torch.allclose(J_body, to_body, atol=1e-9)
    assert torch.allclose(J_chart, to_chart, atol=1e-9)
    assert torch.allclose(to_body @ to_chart, eye_like(to_body), atol=1e-10)


@law
def test_first_cover(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``chart_radius_ok`` (= ``in_first_cover``) holds below π and fails once a rotation exceeds it."""
    g = gen(seed)
    v = sample_tangent(G, shape, g, max_angle=math.pi - 1e-3)
    ok = G.chart_radius_ok(v)
    assert ok.shape == shape and ok.dtype == torch.bool
    assert bool(ok.all())
    assert torch.equal(G.in_first_cover(v), ok)
    for s in rotation_slices(G):
        far = v.clone()
        far[..., s] = far[..., s] / torch.linalg.vector_norm(far[..., s], dim=-1, keepdim=True)
        far[..., s] = far[..., s] * (math.pi + 1e-3)
        assert not bool(G.chart_radius_ok(far).any())
        assert not bool(G.in_first_cover(far).any())
    if not rotation_slices(G):  # no rotation: every chart point is fine
        assert bool(G.chart_radius_ok(1e6 * v).all())


# ------------------------------------------------------------------ derived maps
@law
def test_distance(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``distance = ‖log(a⁻¹ b)‖``: zero on the diagonal, symmetric, left-invariant."""
    g = gen(seed)
    a, b, t = G.random(shape, g), G.random(shape, g), G.random((), g)
    d = G.distance(a, b)
    assert d.shape == shape
    assert torch.allclose(d, torch.linalg.vector_norm(G.log(G.between(a, b)), dim=-1))
    assert torch.allclose(G.distance(a, a), torch.zeros(shape, dtype=F64), atol=1e-12)
    assert torch.allclose(G.distance(b, a), d, atol=1e-10)
    assert torch.allclose(G.distance(G.compose(t, a), G.compose(t, b)), d, atol=1e-9)


@law
def test_normalize(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``normalize`` leaves valid elements alone and projects drifted storage onto the group."""
    g = gen(seed)
    x = G.random(shape, g)
    assert torch.allclose(G.normalize(x), x, atol=1e-12)
    drifted = x + 1e-3 * torch.randn(x.shape, generator=g, dtype=F64)
    y = G.normalize(drifted)
    assert y.shape == x.shape
    assert torch.allclose(G.normalize(y), y, atol=1e-12)  # idempotent
    assert close_elements(G, G.exp(G.log(y)), y, atol=1e-10)  # y is a group element
    assert torch.allclose(y, x, atol=1e-2)


@law
def test_random(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """``random`` is reproducible from its generator, valid, and honours shape and dtype."""
    x = G.random(shape, gen(seed))
    assert x.shape == (*shape, G.rep_dim) and x.dtype == F64
    assert torch.equal(G.random(shape, gen(seed)), x)
    assert torch.allclose(G.normalize(x), x, atol=1e-12)
    y = G.random((*shape, 2), gen(seed), dtype=F32)
    assert y.dtype == F32 and y.shape == (*shape, 2, G.rep_dim)
    assert not torch.equal(y[..., 0, :], y[..., 1, :])


@law
def test_karcher_mean(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """Samples ``m·exp(±ξᵢ)`` have the Karcher mean ``m``; one sample is its own mean."""
    g = gen(seed)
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
    assert close_elements(G, G.karcher_mean(m.unsqueeze(-2)), m, atol=1e-12)
    with pytest.raises(ValueError, match="N ≥ 1"):
        G.karcher_mean(torch.zeros((*shape, 0, G.rep_dim), dtype=F64))


# ------------------------------------------------------------------ numerics and batching
@law
def test_float32_agrees(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """Every map keeps float32 and agrees with float64 to float32 accuracy."""
    g = gen(seed)
    x, h = G.random(shape, g), G.random(shape, g)
    v = sample_tangent(G, shape, g, max_angle=3.1)
    vd = torch.randn(v.shape, generator=g, dtype=F64)

    def agree(fn: Callable[..., Tensor], *args: Tensor, atol: float = 2e-5) -> None:
        ref = fn(*args)
        low = fn(*(a.to(F32) for a in args))
        assert low.dtype == F32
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


@law
def test_dtype_preserved(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """Every method returns its argument's floating dtype (float32 in, float32 out)."""
    g = gen(seed)
    x, h = G.random(shape, g, dtype=F32), G.random(shape, g, dtype=F32)
    v = sample_tangent(G, shape, g, dtype=F32)
    p = torch.randn((*shape, point_dim(G)), generator=g, dtype=F32)
    outputs = [
        G.compose(x, h),
        G.inverse(x),
        G.act(x, p),
        G.exp(v),
        G.log(x),
        G.adjoint(x),
        G.jl(v),
        G.jl_inv(v),
        G.jr(v),
        G.jr_inv(v),
        G.to_matrix(x),
        G.from_matrix(G.to_matrix(x)),
        G.normalize(x),
        G.between(x, h),
        G.distance(x, h),
        G.log_at(x, h),
        G.exp_at(v, h),
        G.chart_to_body(v, v),
        G.body_to_chart(v, v),
        G.karcher_mean(torch.stack([x, h], dim=-2), iters=3),
    ]
    assert [o.dtype for o in outputs] == [F32] * len(outputs)


BROADCAST_PAIRS: list[tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]] = [
    ((), (3,), (3,)),
    ((3,), (), (3,)),
    ((2, 1), (4,), (2, 4)),
    ((4,), (2, 1), (2, 4)),
    ((2, 4), (2, 4), (2, 4)),
]


@pytest.mark.parametrize("G", list(GROUPS.values()), ids=list(GROUPS))
@PROPERTY
@given(pair=st.sampled_from(BROADCAST_PAIRS), seed=seeds)
def test_batch_shapes_broadcast(
    G: LieGroup, pair: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]], seed: int
) -> None:
    """Where two arguments meet, their batch shapes broadcast, and the values are per-pair."""
    sa, sb, out = pair
    g = gen(seed)
    a, b = G.random(sa, g), G.random(sb, g)
    v, w = sample_tangent(G, sa, g), sample_tangent(G, sb, g)
    p = torch.randn((*sb, point_dim(G)), generator=g, dtype=F64)
    A, B = a.expand((*out, G.rep_dim)), b.expand((*out, G.rep_dim))
    V, W = v.expand((*out, G.dim)), w.expand((*out, G.dim))
    P = p.expand((*out, point_dim(G)))
    cases: list[tuple[Tensor, Tensor]] = [
        (G.compose(a, b), G.compose(A, B)),
        (G.between(a, b), G.between(A, B)),
        (G.distance(a, b), G.distance(A, B)),
        (G.act(a, p), G.act(A, P)),
        (G.log_at(a, b), G.log_at(A, B)),
        (G.exp_at(v, b), G.exp_at(V, B)),
        (G.chart_to_body(v, w), G.chart_to_body(V, W)),
        (G.body_to_chart(v, w), G.body_to_chart(V, W)),
    ]
    for got, want in cases:
        assert got.shape == want.shape
        assert torch.allclose(got, want, atol=1e-12)


@law
def test_gradients_finite(G: LieGroup, shape: tuple[int, ...], seed: int) -> None:
    """Autograd through every map at generic points gives finite gradients."""
    g = gen(seed)
    v = sample_tangent(G, shape, g, max_angle=3.0)
    check_gradients_finite(G, v, G.random(shape, g), G.random(shape, g))


def test_every_group_kind_is_covered() -> None:
    """The laws reach every concrete group class :mod:`lieskill.lie` exports, and both SE3 charts."""
    exported = {getattr(lie, n) for n in lie.__all__}
    classes = {c for c in exported if isinstance(c, type) and issubclass(c, LieGroup)}
    concrete = {c for c in classes if not inspect.isabstract(c)}
    assert {type(G) for G in GROUPS.values()} == concrete
    assert {G.chart for G in GROUPS.values() if isinstance(G, SE3)} == set(SE3_CHARTS)
    for G in GROUPS.values():
        assert type(G).__name__ in repr(G)
        assert G.log(G.identity()).shape == (G.dim,)
