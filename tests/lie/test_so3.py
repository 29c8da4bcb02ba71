"""SO(3) specifics: matrix exponential, hat/vee, angles near 0 and π, Haar sampling, quaternions.

The group laws over SO(3) are in test_group_laws.py.
"""

from __future__ import annotations

import math

import pytest
import torch
from lie_helpers import F64, check_gradients_finite, gen, sample_tangent

from lieskill.lie import SO3
from lieskill.lie.so3 import hat, so3_jl, so3_jl_inv, vee

G = SO3()
DTYPES = [torch.float32, torch.float64]


def test_exp_matches_matrix_exponential() -> None:
    w = sample_tangent(G, (50,), gen(1), max_angle=math.pi)
    expected = torch.linalg.matrix_exp(hat(w))
    assert torch.allclose(G.to_matrix(G.exp(w)), expected, atol=1e-12)


def test_hat_vee() -> None:
    w, u = torch.randn(10, 3, dtype=F64), torch.randn(10, 3, dtype=F64)
    assert torch.allclose((hat(w) @ u[..., None])[..., 0], torch.linalg.cross(w, u))
    assert torch.allclose(vee(hat(w)), w)
    assert torch.allclose(G.vee(G.hat(w)), w)


def test_act_is_rotation() -> None:
    x = G.random((5,), gen(2))
    p = torch.randn(5, 3, dtype=F64)
    assert torch.allclose(G.act(x, p), (G.to_matrix(x) @ p[..., None])[..., 0])
    # one rotation, many points
    assert G.act(x[0], p).shape == (5, 3)
    assert torch.allclose(G.act(x[0], p), (G.to_matrix(x[0]) @ p.T).T)


# --------------------------------------------------------------- angle edge cases
def _axes(n: int, dtype: torch.dtype) -> torch.Tensor:
    a = torch.randn(n, 3, generator=gen(3), dtype=torch.float64)
    return (a / a.norm(dim=-1, keepdim=True)).to(dtype)


EDGE_ANGLES = [0.0, 1e-12, 1e-9, 1e-7, 1e-6, 1e-5, 1e-3, math.pi - 1e-3, math.pi - 1e-6]


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("angle", EDGE_ANGLES)
def test_log_exp_round_trip_at_edges(angle: float, dtype: torch.dtype) -> None:
    """Small angles stay exact (also ≤ 1e-5 in float32); angles near π stay NaN-free."""
    w = _axes(8, dtype) * torch.tensor(angle, dtype=dtype)
    out = G.log(G.exp(w))
    assert torch.isfinite(out).all()
    if angle < 1.0:
        # relative accuracy even for tiny angles (the reference code returned 0 here)
        rtol = 1e-6 if dtype == torch.float32 else 1e-12
        assert torch.allclose(out, w, rtol=rtol, atol=0.0)
    else:
        tol = 2e-6 if dtype == torch.float32 else 1e-12
        assert torch.allclose(out, w, atol=tol, rtol=0.0)


@pytest.mark.parametrize("dtype", DTYPES)
def test_log_at_exactly_pi(dtype: torch.dtype) -> None:
    axes = _axes(8, dtype)
    q = torch.cat([axes, torch.zeros(8, 1, dtype=dtype)], dim=-1)  # w = 0: angle π
    w = G.log(q)
    assert torch.allclose(w.norm(dim=-1), torch.full((8,), math.pi, dtype=dtype))
    assert torch.allclose(w / math.pi, axes, atol=1e-6)
    assert torch.allclose(G.to_matrix(G.exp(w)), G.to_matrix(q), atol=1e-6)
    assert not bool(G.in_first_cover(w * (1 + 1e-6)).any())
    assert bool(G.chart_radius_ok(w * (1 - 1e-6)).all())
    assert torch.allclose(G.rotation_angle(q), torch.full((8,), math.pi, dtype=dtype))


@pytest.mark.parametrize("dtype", DTYPES)
def test_log_near_pi_from_matrix(dtype: torch.dtype) -> None:
    """Through a rotation matrix (Shepperd) the log is still accurate within 1e-3 of π."""
    for angle in (math.pi - 1e-3, math.pi - 1e-5, math.pi):
        w = _axes(8, torch.float64) * angle
        R = torch.linalg.matrix_exp(hat(w)).to(dtype)
        out = G.log(G.from_matrix(R)).double()
        tol = 1e-5 if dtype == torch.float32 else 1e-9
        err = torch.minimum((out - w).norm(dim=-1), (out + w).norm(dim=-1))
        if angle < math.pi - 1e-4:
            err = (out - w).norm(dim=-1)
        assert bool((err < tol).all()), (angle, err.max())


def test_small_angle_float32_through_matrix() -> None:
    w = _axes(8, torch.float64) * 1e-6
    R = torch.linalg.matrix_exp(hat(w)).float()
    out = G.log(G.from_matrix(R)).double()
    assert torch.allclose(out, w, rtol=1e-5, atol=1e-12)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("angle", [0.0, 1e-7, math.pi - 1e-6, math.pi])
def test_gradients_finite_at_edges(angle: float, dtype: torch.dtype) -> None:
    v = _axes(4, dtype) * torch.tensor(angle, dtype=dtype)
    x = G.exp(v.double()).to(dtype)
    if angle == math.pi:
        x = torch.cat([_axes(4, dtype), torch.zeros(4, 1, dtype=dtype)], dim=-1)
    h = G.random((4,), gen(5), dtype=dtype)
    check_gradients_finite(G, v, x, h)


def test_gradient_values_at_zero() -> None:
    """d exp/dω at 0 is ½I (vector part) and d log(exp ω)/dω at 0 is I."""
    zero = torch.zeros(3, dtype=F64)
    Jexp = torch.autograd.functional.jacobian(G.exp, zero)
    assert torch.allclose(Jexp[:3], 0.5 * torch.eye(3, dtype=F64))
    assert torch.allclose(Jexp[3], torch.zeros(3, dtype=F64))
    Jlog = torch.autograd.functional.jacobian(lambda u: G.log(G.exp(u)), zero)
    assert torch.allclose(Jlog, torch.eye(3, dtype=F64))
    Jlogq = torch.autograd.functional.jacobian(G.log, G.identity())
    assert torch.allclose(Jlogq[:, :3], 2 * torch.eye(3, dtype=F64))


def test_gradients_near_pi_match_finite_differences() -> None:
    w = (_axes(1, F64) * (math.pi - 1e-4))[0]
    q = G.exp(w)
    J_auto = torch.autograd.functional.jacobian(G.log, q)
    eps = 1e-7
    cols = []
    for i in range(4):
        e = torch.zeros(4, dtype=F64)
        e[i] = eps
        cols.append((G.log(q + e) - G.log(q - e)) / (2 * eps))
    assert torch.allclose(J_auto, torch.stack(cols, -1), atol=1e-5)


def test_jl_inv_finite_and_exact_at_pi() -> None:
    w = _axes(8, F64) * math.pi
    Ji = so3_jl_inv(w)
    assert torch.isfinite(Ji).all()
    eye = torch.eye(3, dtype=F64).expand(8, 3, 3)
    assert torch.allclose(so3_jl(w) @ Ji, eye, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-8, 1e-4, 0.1, 0.6, 1.8, 2.0, 3.0])
def test_jacobian_closed_form_branches(angle: float) -> None:
    """J_l agrees with finite differences and with float32 on both sides of each threshold."""
    w = _axes(4, F64) * angle
    X = G.exp(w)
    from lie_helpers import fd_jacobian

    fd = fd_jacobian(lambda u: G.log(G.compose(G.exp(u), G.inverse(X))), w)
    assert torch.allclose(G.jl(w), fd, atol=1e-8)
    for fn in (G.jl, G.jl_inv):
        assert torch.allclose(fn(w.float()).double(), fn(w), atol=1e-6)


def test_random_is_haar_uniform() -> None:
    """Rotation angles of Haar-uniform rotations have CDF (θ − sin θ)/π (KS test)."""
    x = G.random((20000,), gen(11))
    theta, _ = G.rotation_angle(x).sort()
    cdf = (theta - torch.sin(theta)) / math.pi
    emp = torch.arange(1, 20001, dtype=F64) / 20000
    assert float((cdf - emp).abs().max()) < 0.015
    assert bool((x[..., 3] >= 0).all())
    assert torch.allclose(x.norm(dim=-1), torch.ones(20000, dtype=F64))
    assert G.random((2, 3), dtype=torch.float32).dtype == torch.float32


def test_from_quaternion_normalises() -> None:
    q = torch.tensor([0.0, 0.0, 2.0, 2.0], dtype=F64)
    x = G.from_quaternion(q)
    assert torch.allclose(x, q / q.norm())
    assert torch.allclose(G.log(x), torch.tensor([0.0, 0.0, math.pi / 2], dtype=F64))
    # the log is scale-invariant, so a slightly drifted quaternion is harmless
    assert torch.allclose(G.log(1.001 * x), G.log(x))
