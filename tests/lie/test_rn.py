"""Rⁿ specifics: the chart is a difference, the matrix is a translation, the mean an average.

The group laws over Rⁿ (r1, r2, r3) are in test_group_laws.py.
"""

from __future__ import annotations

import pytest
import torch
from lie_helpers import F64, gen

from lieskill.lie import Rn


def test_chart_is_difference_and_velocity_identity() -> None:
    G = Rn(2)
    x, h = G.random((5,), gen(1)), G.random((5,), gen(2))
    assert torch.equal(G.log_at(x, h), x - h)
    assert torch.equal(G.exp_at(x - h, h), h + (x - h))
    vd = torch.randn(5, 2, dtype=F64)
    assert torch.equal(G.chart_to_body(x, vd), vd)
    assert torch.equal(G.body_to_chart(x, vd), vd)
    assert bool(G.chart_radius_ok(1e6 * x).all())


def test_matrix_and_act() -> None:
    G = Rn(3)
    x = torch.tensor([1.0, 2.0, 3.0], dtype=F64)
    M = G.to_matrix(x)
    assert M.shape == (4, 4)
    assert torch.equal(M[:3, :3], torch.eye(3, dtype=F64))
    assert torch.equal(M[:3, 3], x)
    assert torch.equal(G.from_matrix(M), x)
    p = torch.randn(6, 3, dtype=F64)
    assert torch.equal(G.act(x, p), p + x)


def test_karcher_mean_is_weighted_average() -> None:
    G = Rn(2)
    x = torch.randn(4, 10, 2, dtype=F64, generator=gen(3))
    w = torch.rand(4, 10, dtype=F64, generator=gen(4))
    expected = (w[..., None] * x).sum(-2) / w.sum(-1, keepdim=True)
    assert torch.allclose(G.karcher_mean(x, weights=w), expected)
    assert torch.allclose(G.karcher_mean(x), x.mean(-2))
    with pytest.raises(ValueError, match="N"):
        G.karcher_mean(torch.zeros(0, 2, dtype=F64))


def test_invalid_dimension() -> None:
    with pytest.raises(ValueError, match="n >= 1"):
        Rn(0)
