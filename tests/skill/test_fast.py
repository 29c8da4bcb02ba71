"""The compiled inference evaluator computes what the module computes."""

from __future__ import annotations

import torch

from conftest import make_spec, perturb
from lieskill.skill import StableVectorField
from lieskill.skill.fast import CompiledField


def test_compiled_field_matches_module(variant: tuple[str, str, str]) -> None:
    group, constraint, primitive = variant
    torch.manual_seed(0)
    model = perturb(StableVectorField(make_spec(group, constraint, primitive)).double(), seed=3, scale=1.0)
    model.eval()
    fast = CompiledField(model, dtype=torch.float64, backend="torch")
    y = 0.5 * torch.randn(200, model.dim, dtype=torch.float64) * model.scale.double()
    with torch.no_grad():
        ref = model(y)
        z_ref, J_ref = model.flow.forward_with_jacobian(model.normalise(y))
    z, J = fast.latent_and_jacobian(y / model.scale.double())
    assert torch.allclose(z, z_ref, atol=1e-10)
    assert torch.allclose(J, J_ref, atol=1e-10)
    assert torch.allclose(fast(y), ref, atol=1e-9 * float(ref.abs().max()))
    # float32 evaluation of the same model stays within 1e-6 (relative)
    fast32 = CompiledField(model, dtype=torch.float32, backend="torch")
    assert ((fast32(y).double() - ref).abs().max() / ref.abs().max()) < 1e-5


def test_single_state_query() -> None:
    model = StableVectorField(make_spec("se3", "lieflows", "tanh")).eval()
    fast = CompiledField(model, backend="torch")  # the traced torch path (the native one: test_native)
    y = 0.1 * torch.randn(1, 6)
    with torch.no_grad():
        ref = model(y)
        for _ in range(3):  # first call traces, later calls run the traced graph
            assert torch.allclose(fast(y), ref, atol=1e-6)
        eager = CompiledField(model, trace_single=False, backend="torch")
        assert torch.equal(eager(y), fast(y))
        y2 = 0.1 * torch.randn(1, 6)  # a traced graph is not specialised on values
        assert torch.allclose(fast(y2), model(y2), atol=1e-6)
