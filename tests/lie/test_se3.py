"""SE(3) specifics: the two charts' formulas, Barfoot's Q matrix, angles near 0 and π.

The group laws over SE(3) (both charts) are in test_group_laws.py.
"""

from __future__ import annotations

import math

import pytest
import torch
from lie_helpers import F64, check_gradients_finite, fd_jacobian, gen, sample_tangent

from lieskill.lie import SE3, SO3
from lieskill.lie.se3 import se3_q_matrix
from lieskill.lie.so3 import so3_jl

CHARTS = ["decoupled", "se3"]
GROUPS = [SE3(chart=c) for c in CHARTS]
SO = SO3()


def test_exp_matches_matrix_exponential() -> None:
    G = GROUPS[0]
    v = sample_tangent(G, (50,), gen(1), max_angle=math.pi)
    expected = torch.linalg.matrix_exp(G.hat(v))
    assert torch.allclose(G.to_matrix(G.exp(v)), expected, atol=1e-12)
    assert torch.allclose(G.vee(G.hat(v)), v)


def test_group_maps_do_not_depend_on_chart() -> None:
    a, b = GROUPS
    v = sample_tangent(a, (6,), gen(2))
    x = a.random((6,), gen(3))
    for name in ("exp", "jl", "jr", "jl_inv", "jr_inv"):
        assert torch.equal(getattr(a, name)(v), getattr(b, name)(v))
    assert torch.equal(a.log(x), b.log(x))
    assert torch.equal(a.adjoint(x), b.adjoint(x))


def test_se3_chart_is_group_log() -> None:
    G = SE3(chart="se3")
    x, h = G.random((5,), gen(4)), G.random((5,), gen(5))
    assert torch.allclose(G.log_at(x, h), G.log(G.compose(G.inverse(h), x)))
    v = sample_tangent(G, (5,), gen(6))
    assert torch.allclose(G.chart_to_body(v, v), (G.jr(v) @ v[..., None])[..., 0])


def test_decoupled_chart_formula() -> None:
    """v = [R_Hᵀ(p − p_H), log(R_Hᵀ R)] computed from matrices."""
    G = SE3()
    x, h = G.random((7,), gen(7)), G.random((7,), gen(8))
    R, RH = SO.to_matrix(x[..., 3:]), SO.to_matrix(h[..., 3:])
    pos = (RH.transpose(-1, -2) @ (x[..., :3] - h[..., :3])[..., None])[..., 0]
    rot = SO.log(SO.from_matrix(RH.transpose(-1, -2) @ R))
    v = G.log_at(x, h)
    assert torch.allclose(v, torch.cat([pos, rot], dim=-1), atol=1e-12)
    # pure positional offsets give purely positional chart coordinates
    y = h.clone()
    y[..., :3] += torch.tensor([0.1, -0.2, 0.3], dtype=F64)
    assert torch.allclose(G.log_at(y, h)[..., 3:], torch.zeros(7, 3, dtype=F64), atol=1e-15)


def test_decoupled_chart_to_body_formula() -> None:
    """v_b = exp(ω̂)ᵀ v̇_pos and ω_b = J_r(ω) v̇_rot."""
    G = SE3()
    v = sample_tangent(G, (9,), gen(9))
    vd = torch.randn(9, 6, dtype=F64, generator=gen(10))
    tw = G.chart_to_body(v, vd)
    Rt = SO.to_matrix(SO.exp(v[..., 3:])).transpose(-1, -2)
    assert torch.allclose(tw[..., :3], (Rt @ vd[..., :3, None])[..., 0])
    assert torch.allclose(tw[..., 3:], (so3_jl(-v[..., 3:]) @ vd[..., 3:, None])[..., 0])
    # one chart point, many velocities (broadcast)
    assert G.chart_to_body(v[0], vd).shape == (9, 6)
    assert torch.allclose(G.chart_to_body(v[0], vd)[3], G.chart_to_body(v[0], vd[3]))


def test_act_and_matrix() -> None:
    G = SE3()
    x = G.random((4,), gen(12))
    p = torch.randn(4, 3, dtype=F64, generator=gen(13))
    M = G.to_matrix(x)
    ph = torch.cat([p, torch.ones(4, 1, dtype=F64)], dim=-1)
    assert torch.allclose(G.act(x, p), (M @ ph[..., None])[..., :3, 0])
    assert torch.allclose(M[..., 3, :], torch.tensor([0, 0, 0, 1], dtype=F64).expand(4, 4))
    assert torch.allclose(G.act(G.inverse(x), G.act(x, p)), p)
    assert torch.equal(G.translation(x), x[..., :3])
    assert torch.equal(G.rotation(x), x[..., 3:])
    assert torch.allclose(G.from_pos_quat(x[..., :3], 2 * x[..., 3:]), x)
    assert torch.allclose(G.rotation_angle(x), SO.rotation_angle(x[..., 3:]))


def test_pure_translation_and_pure_rotation() -> None:
    G = SE3()
    rho = torch.tensor([0.3, -1.0, 2.0], dtype=F64)
    v = torch.cat([rho, torch.zeros(3, dtype=F64)])
    assert torch.allclose(G.exp(v), torch.cat([rho, SO.identity()]))
    w = torch.tensor([0.0, 0.0, math.pi / 2], dtype=F64)
    x = G.exp(torch.cat([torch.zeros(3, dtype=F64), w]))
    assert torch.allclose(x[:3], torch.zeros(3, dtype=F64))


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.6, 0.9, 1.0, 1.6, 1.8, 2.5, 2.8, 3.0, math.pi - 1e-6])
def test_q_matrix_branches(angle: float) -> None:
    """Q (Barfoot 7.86) matches finite differences and float32 around every Taylor threshold."""
    G = SE3()
    rho = torch.randn(4, 3, dtype=F64, generator=gen(14))
    axis = torch.randn(4, 3, dtype=F64, generator=gen(15))
    for a in (angle * (1 - 1e-7), angle, angle * (1 + 1e-7)):
        phi = axis / axis.norm(dim=-1, keepdim=True) * a
        v = torch.cat([rho, phi], dim=-1)
        if a < math.pi - 0.01:
            Xi = G.inverse(G.exp(v))
            fd = fd_jacobian(lambda u, Xi=Xi: G.log(G.compose(G.exp(u), Xi)), v)
            assert torch.allclose(G.jl(v), fd, atol=1e-7)
        Q64 = se3_q_matrix(rho, phi)
        Q32 = se3_q_matrix(rho.float(), phi.float()).double()
        assert torch.allclose(Q32, Q64, atol=2e-6 * (1 + rho.norm().item()))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("angle", [0.0, 1e-7, math.pi - 1e-6, math.pi])
def test_gradients_finite_at_edges(angle: float, dtype: torch.dtype) -> None:
    a = torch.randn(4, 3, dtype=F64, generator=gen(16))
    w = a / a.norm(dim=-1, keepdim=True) * angle
    v = torch.cat([torch.randn(4, 3, dtype=F64, generator=gen(17)), w], dim=-1).to(dtype)
    x = GROUPS[0].exp(v.double()).to(dtype)
    if angle == math.pi:
        x[..., 3:] = torch.cat([a / a.norm(dim=-1, keepdim=True), torch.zeros(4, 1, dtype=F64)], -1)
    for G in GROUPS:
        h = G.random((4,), gen(18), dtype=dtype)
        check_gradients_finite(G, v, x, h)
        # log_at at the target itself (v = 0 exactly)
        y = h.clone().requires_grad_(True)
        (grad,) = torch.autograd.grad(G.log_at(y, h).sum(), y)
        assert torch.isfinite(grad).all()


@pytest.mark.parametrize("G", GROUPS, ids=CHARTS)
def test_log_exp_near_pi_and_zero(G: SE3) -> None:
    rho = torch.randn(6, 3, dtype=F64, generator=gen(19))
    axis = torch.randn(6, 3, dtype=F64, generator=gen(20))
    axis = axis / axis.norm(dim=-1, keepdim=True)
    for angle in (0.0, 1e-6, 1e-12, math.pi - 1e-6):
        v = torch.cat([rho, axis * angle], dim=-1)
        assert torch.allclose(G.log(G.exp(v)), v, atol=1e-8)
        h = G.random((6,), gen(21))
        assert torch.allclose(G.log_at(G.exp_at(v, h), h), v, atol=1e-8)
    v = torch.cat([rho, axis * math.pi], dim=-1)
    assert torch.allclose(G.to_matrix(G.exp(G.log(G.exp(v)))), G.to_matrix(G.exp(v)), atol=1e-9)


def test_bad_chart_name() -> None:
    with pytest.raises(ValueError, match="decoupled"):
        SE3(chart="euler")
