"""One contract over every primitive × constraint × group."""

from __future__ import annotations

import torch
from safetensors.torch import load, save

from conftest import make_spec
from lieskill.skill import FieldSpec, StableVectorField


def _inputs(model: StableVectorField, shape: tuple[int, ...], dtype: torch.dtype) -> torch.Tensor:
    gen = torch.Generator().manual_seed(0)
    y = 0.4 * torch.randn((*shape, model.dim), generator=gen, dtype=torch.float64)
    return (y * model.scale.double()).to(dtype)


def test_contract(variant: tuple[str, str, str]) -> None:
    group, constraint, primitive = variant
    torch.manual_seed(0)
    spec = make_spec(group, constraint, primitive)
    model = StableVectorField(spec)
    m = model.dim

    # shapes, for several leading batch shapes
    for shape in [(), (5,), (2, 3)]:
        y = _inputs(model, shape, torch.float32)
        assert model(y).shape == (*shape, m)
        assert model.latent(y).shape == (*shape, m)
        assert model.flow_jacobian(y).shape == (*shape, m, m)
        assert model.log_abs_det_jacobian(y).shape == shape

    # gradients of the training loss reach every parameter
    y = _inputs(model, (64,), torch.float32)
    target = torch.randn(64, m)
    loss = ((model(y) - target) ** 2).mean()
    loss.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None, f"{name} gets no gradient"
        assert torch.isfinite(p.grad).all(), name
        if p.numel() > 1 or "gain_logits" not in name:
            assert p.grad.abs().sum() > 0, f"{name} has a zero gradient"

    # save/load round trip through safetensors bytes and the plain-data spec
    blob = save({k: v.contiguous() for k, v in model.state_dict().items()})
    clone = StableVectorField(FieldSpec.from_dict(spec.to_dict()))
    clone.load_state_dict(load(blob))
    with torch.no_grad():
        assert torch.equal(clone(y), model(y))

    # float32 and float64 agree
    model64 = StableVectorField(FieldSpec.from_dict(spec.to_dict())).double()
    model64.load_state_dict({k: v.double() for k, v in model.state_dict().items()})
    with torch.no_grad():
        v32 = model(y)
        v64 = model64(y.double())
    assert torch.allclose(v32.double(), v64, rtol=1e-3, atol=1e-4 * float(v64.abs().max()))
