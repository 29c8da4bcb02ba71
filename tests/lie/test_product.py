"""Product specifics: layout, names, blockwise maps, the first factor's action, the first cover.

The group laws over products (se3xr1, se3xr2-se3, so3xr3, r2xso3xse3) are in test_group_laws.py.
"""

from __future__ import annotations

import pytest
import torch
from lie_helpers import F64, check_gradients_finite, gen, sample_tangent

from lieskill.lie import SE3, SO3, ProductGroup, Rn, se3_rk


def test_layout_and_names() -> None:
    G = se3_rk(2)
    assert (G.dim, G.rep_dim, G.name) == (8, 9, "se3xr2")
    assert isinstance(G.factors[0], SE3) and G.factors[0].chart == "decoupled"
    assert se3_rk(1, chart="se3").factors[0].chart == "se3"  # type: ignore[attr-defined]
    assert ProductGroup([SO3(), Rn(3)]).name == "so3xr3"
    # nested products are flattened
    nested = ProductGroup([ProductGroup([SO3(), Rn(1)]), Rn(2)])
    assert [f.name for f in nested.factors] == ["so3", "r1", "r2"]
    with pytest.raises(ValueError, match="at least one"):
        ProductGroup([])


def test_blockwise_equals_factorwise() -> None:
    G = se3_rk(2)
    se3, r2 = G.factors
    x, h = G.random((5,), gen(1)), G.random((5,), gen(2))
    v = sample_tangent(G, (5,), gen(3))
    vd = torch.randn(5, 8, dtype=F64, generator=gen(4))
    assert torch.allclose(G.log_at(x, h)[..., :6], se3.log_at(x[..., :7], h[..., :7]))
    assert torch.allclose(G.log_at(x, h)[..., 6:], x[..., 7:] - h[..., 7:])
    assert torch.allclose(G.exp_at(v, h)[..., 7:], h[..., 7:] + v[..., 6:])
    assert torch.allclose(G.chart_to_body(v, vd)[..., :6], se3.chart_to_body(v[..., :6], vd[..., :6]))
    assert torch.allclose(G.chart_to_body(v, vd)[..., 6:], vd[..., 6:])
    J = G.jr(v)
    assert torch.allclose(J[..., :6, :6], se3.jr(v[..., :6]))
    assert torch.equal(J[..., 6:, :6], torch.zeros(5, 2, 6, dtype=F64))
    assert torch.equal(J[..., :6, 6:], torch.zeros(5, 6, 2, dtype=F64))
    assert torch.allclose(J[..., 6:, 6:], r2.jr(v[..., 6:]))
    parts = G.split(x)
    assert [p.shape[-1] for p in parts] == [7, 2]
    assert torch.equal(G.join(parts), x)
    assert [p.shape[-1] for p in G.split_tangent(v)] == [6, 2]


def test_act_uses_first_factor() -> None:
    G = se3_rk(1)
    x = G.random((4,), gen(5))
    p = torch.randn(4, 3, dtype=F64, generator=gen(6))
    assert torch.allclose(G.act(x, p), SE3().act(x[..., :7], p))


def test_matrix_is_block_diagonal() -> None:
    G = se3_rk(2)
    x = G.random((3,), gen(7))
    M = G.to_matrix(x)
    assert M.shape == (3, 7, 7)
    assert torch.allclose(M[..., :4, :4], SE3().to_matrix(x[..., :7]))
    assert torch.allclose(M[..., 4:, 4:], Rn(2).to_matrix(x[..., 7:]))
    assert torch.equal(M[..., :4, 4:], torch.zeros(3, 4, 3, dtype=F64))
    with pytest.raises(ValueError, match="block-diagonal"):
        G.from_matrix(torch.eye(8, dtype=F64))


def test_first_cover_needs_every_factor() -> None:
    G = ProductGroup([SO3(), SE3()])
    v = torch.zeros(3, 9, dtype=F64)
    v[1, 0] = 3.2  # SO3 factor beyond π
    v[2, 6] = 3.2  # SE3 rotation beyond π
    assert G.in_first_cover(v).tolist() == [True, False, False]


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_gradients_finite_at_target(dtype: torch.dtype) -> None:
    G = se3_rk(1)
    h = G.random((3,), gen(8), dtype=dtype)
    v = torch.zeros(3, 7, dtype=dtype)
    check_gradients_finite(G, v, h.clone(), h)
