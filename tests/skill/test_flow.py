"""The diffeomorphism f_θ: invertible with det J > 0 and an exact Jacobian, for any weights."""

from __future__ import annotations

import math

import pytest
import torch

from conftest import GROUPS, make_spec, perturb
from lieskill.lie import SE3
from lieskill.skill import StableVectorField, layout_for_group


def random_first_cover(group_name: str, n: int, gen: torch.Generator) -> torch.Tensor:
    """Random normalised chart points: positions ~ U(-1.5, 1.5), rotation angles < π."""
    layout = layout_for_group(GROUPS[group_name]())
    cols = []
    for b in layout.blocks:
        if b.kind == "rot":
            d = torch.randn(n, 3, generator=gen, dtype=torch.float64)
            d = d / d.norm(dim=-1, keepdim=True)
            r = math.pi * torch.rand(n, 1, generator=gen, dtype=torch.float64) * 0.999
            cols.append(d * r)
        else:
            cols.append(3 * torch.rand(n, b.size, generator=gen, dtype=torch.float64) - 1.5)
    return torch.cat(cols, -1)


CASES = [(g, c) for g in ["se3", "se3xr1", "so3", "r2"] for c in ["poly", "lieflows"]]


@pytest.mark.parametrize(("group_name", "constraint"), CASES)
@pytest.mark.parametrize("perturbed", [False, True])
def test_invertible_positive_det_exact_jacobian(group_name: str, constraint: str, perturbed: bool) -> None:
    torch.manual_seed(1)
    model = StableVectorField(make_spec(group_name, constraint, "linear", hidden=(64, 64))).double()
    if perturbed:
        perturb(model, seed=2)
    flow = model.flow
    assert flow.step_lipschitz_bound() < 1.0
    gen = torch.Generator().manual_seed(3)
    u = random_first_cover(group_name, 10_000, gen)
    with torch.no_grad():
        z, J = flow.forward_with_jacobian(u)
        assert torch.allclose(z, flow(u), atol=1e-12)
        back = flow.inverse(z)
    assert (back - u).abs().max() < 1e-6
    assert torch.linalg.det(J).min() > 0
    # the rotation block stays inside the first cover
    rot = layout_for_group(GROUPS[group_name]()).first("rot")
    if rot is not None:
        assert z[:, rot.slice].norm(dim=-1).max() < math.pi
    # J equals autograd's Jacobian
    for i in range(5):
        Ja = torch.autograd.functional.jacobian(lambda x: flow(x[None])[0], u[i])
        assert torch.allclose(Ja, J[i], atol=1e-10)


@pytest.mark.parametrize(("group_name", "constraint"), CASES)
def test_target_is_pinned_for_any_weights(group_name: str, constraint: str) -> None:
    model = perturb(StableVectorField(make_spec(group_name, constraint, "tanh")).double(), seed=5)
    zero = torch.zeros(1, model.dim, dtype=torch.float64)
    assert model.flow(zero).abs().max() == 0.0
    assert model(zero).abs().max() == 0.0


def test_poly_pins_each_block_separately() -> None:
    """Poly (eq. 4.5): positions at the target stay put whatever the rotation is."""
    model = perturb(StableVectorField(make_spec("se3", "poly", "linear")).double(), seed=6)
    u = torch.randn(100, 6, dtype=torch.float64)
    u[:, :3] = 0
    assert model.flow(u)[:, :3].abs().max() == 0.0


def test_identity_on_first_cover_boundary() -> None:
    """At ‖ω‖ = π the rotation block is the identity (Φ continuous at the cover's edge)."""
    model = perturb(StableVectorField(make_spec("se3", "lieflows", "linear")).double(), seed=7)
    u = torch.randn(50, 6, dtype=torch.float64)
    u[:, 3:] = math.pi * u[:, 3:] / u[:, 3:].norm(dim=-1, keepdim=True)
    z = model.flow(u)
    assert torch.allclose(z[:, 3:], u[:, 3:], atol=1e-12)


def test_flow_actually_deforms() -> None:
    """Guard against a trivially invertible (identity) flow: untrained f moves points."""
    model = StableVectorField(make_spec("se3", "lieflows", "linear", hidden=(64, 64))).double()
    u = torch.randn(100, 6, dtype=torch.float64) * 0.5
    assert (model.flow(u) - u).norm(dim=-1).mean() > 1e-2


def test_unconstrained_map_would_fold_but_certified_flow_does_not() -> None:
    """The perturbed network without the certificate's scaling folds the space (det < 0 somewhere)."""
    torch.manual_seed(0)
    model = perturb(StableVectorField(make_spec("r2", "lieflows", "linear", hidden=(64, 64))).double(), 8)
    flow = model.flow
    u = 3 * torch.rand(4000, 2, dtype=torch.float64) - 1.5
    # an unconstrained Euler step with 20× the certified gain
    with torch.no_grad():
        flow.psi.lipschitz *= 20
        _, Jbad = flow.forward_with_jacobian(u)
        flow.psi.lipschitz /= 20
        flow.psi._cache_key = None
        _, Jgood = flow.forward_with_jacobian(u)
    assert torch.linalg.det(Jbad).min() < 0
    assert torch.linalg.det(Jgood).min() > 0


def test_log_det_matches_det() -> None:
    model = StableVectorField(make_spec("se3xr1", "poly", "tanh")).double()
    y = torch.randn(30, 7, dtype=torch.float64) * 0.2
    ld = model.log_abs_det_jacobian(y)
    d = torch.linalg.det(model.flow_jacobian(y))
    assert torch.allclose(ld, d.log(), atol=1e-10)


def test_workspace_box_identity_outside() -> None:
    spec = make_spec("se3", "poly", "linear")
    spec.constraint["box"] = {"center": [0.0, 0.0, 0.0], "half_width": [1.0, 1.0, 1.0]}
    model = perturb(StableVectorField(spec).double(), seed=9)
    assert model.flow.step_lipschitz_bound() < 1.0
    u = torch.randn(200, 6, dtype=torch.float64)
    u[:, 0] = 1.0 + torch.rand(200, dtype=torch.float64)  # outside the box along x
    z = model.flow(u)
    assert torch.allclose(z[:, :3], u[:, :3], atol=1e-12)
    assert SE3().dim == 6
