"""The tanh primitive's turn σ(‖z‖)·Ω(z)·z: stable for every weight (primitives module docstring).

V = ‖z‖² must decrease along g whatever the networks output: the turn is orthogonal to z,
the origin the only equilibrium, its linearisation Hurwitz, the turn's speed bounded.
Property tests over random weights (pushed far from their init) and random states.
"""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st

from lieskill.errors import ModelError
from lieskill.skill.primitives import TanhPrimitive


def _primitive(dim: int, seed: int, scale: float, rate: float = 1.0) -> TanhPrimitive:
    torch.manual_seed(seed)
    prim = TanhPrimitive(dim, [16, 16], "relu", eps=0.5, rate=rate, speed_bound=3.0, rotation=True).double()
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in prim.parameters():
            p.add_(scale * torch.randn(p.shape, generator=gen, dtype=p.dtype) * (p.abs().mean() + 1.0))
    return prim


def _states(dim: int, seed: int, n: int = 256) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed + 1)
    radius = torch.logspace(-6, 2, n, dtype=torch.float64)[:, None]  # from near 0 to far out
    d = torch.randn(n, dim, generator=gen, dtype=torch.float64)
    return radius * d / d.norm(dim=-1, keepdim=True)


@settings(max_examples=25, deadline=None)
@given(dim=st.integers(2, 7), seed=st.integers(0, 10_000), scale=st.sampled_from([0.0, 1.0, 5.0]))
@example(dim=2, seed=10, scale=1.0)  # an element cancelling to 1e-3 of its row (CI, stop 24)
def test_the_turn_leaves_the_lyapunov_decrease_unchanged(dim: int, seed: int, scale: float) -> None:
    prim = _primitive(dim, seed, scale, rate=0.7)
    z = _states(dim, seed)
    with torch.no_grad():
        turn, g = prim.turn(z), prim(z)
        beta = torch.exp(prim.beta_net(z)) + prim.eps
    decay = -0.7 * beta * torch.tanh(z)
    # z·turn = 0 for every Ω (to rounding), so V̇ = 2 z·g is the turn-free decrease, < 0
    assert ((z * turn).sum(-1).abs() <= 1e-12 * (z * z).sum(-1) * (1 + turn.norm(dim=-1))).all()
    # g is the sum of the two terms to rounding, measured against their size (not elementwise:
    # an element may cancel to ~1e-3 of its row while rounding scales with the row)
    size = decay.norm(dim=-1) + 0.7 * turn.norm(dim=-1)
    assert ((g - decay - 0.7 * turn).norm(dim=-1) <= 1e-12 * size).all()
    assert ((z * g).sum(-1) < 0).all()
    # the speed bound: ‖σ Ω z‖ ≤ √2·e^b·tanh(‖z‖)
    limit = math.sqrt(2) * math.exp(3.0) * torch.tanh(z.norm(dim=-1))
    assert (turn.norm(dim=-1) <= limit * (1 + 1e-12)).all()


@pytest.mark.parametrize("dim", [2, 3, 6, 7])
def test_the_origin_is_the_only_equilibrium_and_hurwitz(dim: int) -> None:
    prim = _primitive(dim, seed=dim, scale=5.0)
    zero = torch.zeros(1, dim, dtype=torch.float64)
    with torch.no_grad():
        assert torch.equal(prim(zero), torch.zeros_like(zero))
        beta0 = torch.exp(prim.beta_net(zero))[0] + prim.eps
    jac = torch.autograd.functional.jacobian(lambda z: prim(z[None])[0], zero[0])
    real = torch.linalg.eigvals(jac).real
    assert (real <= -float(beta0.min()) * (1 - 1e-9)).all(), (real, beta0)
    # and the perturbed turn is not trivial: Ω(0) ≠ 0 rotates
    assert float((jac - jac.T).abs().max()) > 1e-3


def test_an_untrained_turn_is_small_and_a_one_dim_latent_has_none() -> None:
    prim = TanhPrimitive(3, [16], "relu", rotation=True).double()
    z = _states(3, 0)
    with torch.no_grad():
        assert float((prim.turn(z).norm(dim=-1) / z.norm(dim=-1)).max()) < 0.2
    flat = TanhPrimitive(1, [8], "relu", rotation=True)
    assert flat.skew_net is None and not flat.rotation
    assert len(flat.kernel_form().nets) == 1
    off = TanhPrimitive(3, [8], "relu", rotation=False)
    assert off.skew_net is None and torch.equal(off.turn(torch.ones(2, 3)), torch.zeros(2, 3))


def test_the_turn_stays_within_each_chart_block() -> None:
    """Ω is block-diagonal: a position turns with positions, an angle with angles, a gripper not."""
    torch.manual_seed(0)
    prim = TanhPrimitive(7, [16], "relu", rotation=True, blocks=[3, 3, 1]).double()
    with torch.no_grad():
        for p in prim.parameters():
            p.add_(torch.randn_like(p))
    assert prim.skew_net is not None and prim.skew_net.layers()[-1].out_features == 6
    zero = torch.zeros(7, dtype=torch.float64)
    jac = torch.autograd.functional.jacobian(lambda z: prim.turn(z[None])[0], zero)  # Ω(0)
    inside = torch.zeros(7, 7, dtype=torch.bool)
    inside[:3, :3] = inside[3:6, 3:6] = True
    assert float(jac[~inside].abs().max()) == 0.0 and float(jac[inside].abs().max()) > 1e-3
    assert TanhPrimitive(3, [8], "relu", rotation=True, blocks=[1, 1, 1]).skew_net is None
    with pytest.raises(ModelError, match="do not partition"):
        TanhPrimitive(3, [8], "relu", rotation=True, blocks=[2, 2])
