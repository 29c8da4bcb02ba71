"""The packer writes the kernel's ABI-3 layout byte for byte, from each part's own packed form.

The expected arrays are written out here from the model's attributes in the order
the C reader (``_native/field_kernel.c``) consumes them, independently of the
``kernel_form`` / ``packed`` methods that :func:`~lieskill.skill.native.pack` uses,
so a change of the packer that moves, drops or converts a single value fails.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from conftest import make_spec, perturb
from lieskill.skill import FieldSpec, StableVectorField
from lieskill.skill.fast import CompiledField
from lieskill.skill.native import ABI, kernel, pack
from lieskill.skill.networks import MLP
from lieskill.skill.primitives import (
    KernelForm,
    LimitCyclePrimitive,
    LinearPrimitive,
    Primitive,
    TanhPrimitive,
)

# the C source's enums (ACT_*, BLK_*, PRIM_*)
_ACT = {"relu": 0, "tanh": 1, "elu": 2, "softplus": 3}
_BLK = {"pos": 0, "rot": 1, "lin": 2}
_BOX = {"center": [0.1, 0.0, 0.0], "half_width": [0.5, 0.6, 0.4]}


def _f64(t: Tensor) -> NDArray[np.float64]:
    return t.detach().double().numpy().ravel()


def _nets(prim: Primitive) -> tuple[int, list[MLP]]:
    if isinstance(prim, LimitCyclePrimitive):
        return 2, [prim.beta_net, prim.omega_net]
    if isinstance(prim, TanhPrimitive):
        return 1, [prim.beta_net] if prim.skew_net is None else [prim.beta_net, prim.skew_net]
    assert isinstance(prim, LinearPrimitive)
    return 0, []


def _expected_ints(cf: CompiledField) -> list[int]:
    c = cf.constraint
    ints = [ABI, cf.m, len(cf.wt), cf.wt[0].shape[0], *[w.shape[1] for w in cf.wt], _ACT[cf.act], cf.steps]
    idx: list[int] = []
    if cf.bound is not None:
        sel = cf.bound[0]
        idx = list(range(cf.m))[sel] if isinstance(sel, slice) else [int(i) for i in sel]
    ints += [len(idx), *idx, int(cf.origin is not None), len(cf.blocks)]
    for b in cf.blocks:
        bounded = b.kind == "rot" or (b.kind == "pos" and c.box is not None)
        ints += [b.start, b.size, _BLK[b.kind], int(c.kind == "poly"), int(c.kind != "poly" and not bounded)]
    code, nets = _nets(cf.primitive)
    ints += [c.delta, int(c.box is not None), code, len(nets)]
    for net in nets:
        lins = [lin for lin in net.linears if isinstance(lin, nn.Linear)]
        ints += [len(lins), lins[0].in_features, *[lin.out_features for lin in lins], _ACT[net.activation]]
    return [*ints, -ABI]


def _expected_reals(cf: CompiledField) -> NDArray[np.float64]:
    prim = cf.primitive
    reals = [np.array([cf.h])]
    for w, b in zip(cf.wt, cf.b, strict=True):
        reals += [_f64(w), _f64(b)]
    reals.append(np.zeros(0) if cf.bound is None else _f64(cf.bound[1]))
    if cf.origin is not None:
        reals.append(_f64(cf.origin))
    box = cf.constraint.box
    if box is not None:
        reals.append(np.array([*box.center, *box.half_width]))
    reals += [_f64(cf.scale) * prim.rate, _f64(cf.inv_scale)]
    eps = prim.eps if isinstance(prim, TanhPrimitive) else 0.0
    direction = prim.direction if isinstance(prim, LimitCyclePrimitive) else 1
    reals.append(np.array([eps, float(direction)]))
    for net in _nets(prim)[1]:
        reals.append(np.array([net.bound]))
        for lin in net.linears:
            assert isinstance(lin, nn.Linear)
            reals += [_f64(lin.weight), _f64(lin.bias)]
    if isinstance(prim, LimitCyclePrimitive):
        reals += [_f64(prim.A), _f64(prim.A_inv)]
    return np.concatenate(reals)


def _model(spec: FieldSpec) -> StableVectorField:
    torch.manual_seed(0)
    return perturb(StableVectorField(spec).double(), seed=5, scale=1.0).eval()


def _assert_packs_as_the_abi(model: StableVectorField) -> None:
    for dtype in (torch.float64, torch.float32):
        cf = CompiledField(model, dtype=dtype, backend="torch")
        cfg, par = pack(cf)
        want_cfg = np.asarray(_expected_ints(cf), dtype=np.int32)
        want_par = _expected_reals(cf)
        assert cfg.dtype == np.int32 and cfg.tobytes() == want_cfg.tobytes(), f"{dtype}: config differs"
        assert par.dtype == np.float64 and par.shape == want_par.shape, f"{dtype}: {par.shape} reals"
        assert par.tobytes() == want_par.tobytes(), f"{dtype}: reals differ"


def test_pack_writes_the_abi_layout(variant: tuple[str, str, str]) -> None:
    _assert_packs_as_the_abi(_model(make_spec(*variant)))


@pytest.mark.parametrize("primitive", ["linear", "tanh", "limit_cycle"])
@pytest.mark.parametrize("constraint", ["poly", "lieflows"])
def test_pack_writes_the_abi_layout_with_a_box(constraint: str, primitive: str) -> None:
    spec = make_spec("se3", constraint, primitive)
    spec = dataclasses.replace(spec, constraint={"kind": constraint, "delta": 2, "box": _BOX})
    _assert_packs_as_the_abi(_model(spec))


@pytest.mark.parametrize(
    ("primitive", "change"),
    [
        ("tanh", {"rate": 0.3, "eps": 0.2, "activation": "elu", "prim_activation": "softplus"}),
        ("tanh", {"rotation": False}),  # a spec written before the turn: one network
        ("limit_cycle", {"rate": 2.5, "prim_activation": "tanh"}),
        ("linear", {"rate": 4.0, "activation": "tanh"}),
    ],
)
def test_pack_writes_rates_floors_and_activations(primitive: str, change: dict[str, object]) -> None:
    spec = dataclasses.replace(make_spec("se3xr1", "poly", primitive), **change)  # type: ignore[arg-type]
    _assert_packs_as_the_abi(_model(spec))


def test_limit_cycle_direction_is_packed() -> None:
    """Both directions of travel reach the kernel (the seeded fixture has only one)."""
    spec = make_spec("se3", "poly", "limit_cycle")
    plane = dict(spec.plane or {})
    plane["direction"] = -int(plane["direction"])
    model = _model(dataclasses.replace(spec, plane=plane))
    cf = CompiledField(model, dtype=torch.float64, backend="torch")
    form = cf.primitive.kernel_form()
    assert form.direction == float(plane["direction"])
    _assert_packs_as_the_abi(model)


def test_mlp_packed_form() -> None:
    torch.manual_seed(0)
    net = MLP(3, 2, [4], "elu", bound=2.5)
    cfg, arrays = net.packed(_ACT)
    assert cfg == [2, 3, 4, 2, _ACT["elu"]]
    lins = net.layers()
    want = [np.array([2.5]), *[_f64(t) for lin in lins for t in (lin.weight, lin.bias)]]
    assert len(arrays) == len(want)
    for got, exp in zip(arrays, want, strict=True):
        assert got.dtype == np.float64 and got.tobytes() == exp.tobytes()
    with pytest.raises(ValueError, match="no activation 'elu'"):
        net.packed({"relu": 0})


class _Spiral(Primitive):
    """A primitive the kernel has no formula for (it keeps the base kernel_form)."""

    kind = "spiral"

    def forward(self, z: Tensor) -> Tensor:
        return -z


class _Renamed(LinearPrimitive):
    """A primitive whose kernel form names a formula the kernel lacks."""

    def kernel_form(self) -> KernelForm:
        return KernelForm("spiral", self.rate)


@pytest.mark.parametrize("prim", [_Spiral(), _Renamed()], ids=["no-form", "unknown-form"])
def test_primitive_without_a_kernel_form_is_refused(prim: Primitive) -> None:
    model = _model(make_spec("se3", "lieflows", "linear"))
    model.primitive = prim
    cf = CompiledField(model, dtype=torch.float64, backend="torch")
    with pytest.raises(ValueError, match="no native kernel for primitive 'spiral'"):
        pack(cf)


@pytest.mark.skipif(kernel(torch.float64) is None, reason="no C compiler: native kernel unavailable")
def test_primitive_without_a_kernel_form_falls_back_to_torch() -> None:
    model = _model(make_spec("se3", "lieflows", "linear"))
    model.primitive = _Spiral()
    with pytest.warns(RuntimeWarning, match="no native kernel for primitive 'spiral'"):
        cf = CompiledField(model, dtype=torch.float64)
    assert cf.backend == "torch"
    y = 0.1 * torch.ones(1, model.dim, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(cf.velocity1(y[0].numpy()), model(y)[0].numpy(), rtol=1e-10)
    with pytest.raises(ValueError, match="no native kernel for primitive 'spiral'"):
        CompiledField(model, dtype=torch.float64, backend="native")
