"""The fused C kernel computes what the module computes, for every model variant."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from conftest import make_spec, perturb
from lieskill.skill import StableVectorField
from lieskill.skill import native as native_mod
from lieskill.skill.fast import CompiledField
from lieskill.skill.native import NativeField, kernel, pack

pytestmark = pytest.mark.skipif(
    kernel(torch.float64) is None, reason="no C compiler: native kernel unavailable"
)


def _model(group: str, constraint: str, primitive: str, **kw: object) -> StableVectorField:
    torch.manual_seed(0)
    spec = make_spec(group, constraint, primitive, **kw)
    model = perturb(StableVectorField(spec).double(), seed=5, scale=1.0)
    return model.eval()


def _points(model: StableVectorField, n: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(1)
    return 0.5 * torch.randn(n, model.dim, generator=gen, dtype=torch.float64) * model.scale.double()


def _check(model: StableVectorField, n: int = 20) -> None:
    y = _points(model, n)
    with torch.no_grad():
        ref = model(y).numpy()
    for dtype, rtol in ((torch.float64, 1e-10), (torch.float32, 1e-5)):
        cf = CompiledField(model, dtype=dtype, backend="native")
        assert cf.backend.startswith("native")
        out = np.stack([cf.velocity1(row) for row in y.numpy()])
        err = np.abs(out - ref).max() / np.abs(ref).max()
        assert err < rtol, f"{dtype}: native differs from the module by {err:.1e}"


def test_native_matches_module(variant: tuple[str, str, str]) -> None:
    _check(_model(*variant))


def test_native_batches_match_single_queries(variant: tuple[str, str, str]) -> None:
    """Batches run in chunks of 32 states: 70 states cross two chunk boundaries."""
    model = _model(*variant)
    y = _points(model, 70)
    cf = CompiledField(model, dtype=torch.float64, backend="native")
    batch = cf(y).numpy()
    single = np.stack([cf.velocity1(row) for row in y.numpy()])
    np.testing.assert_allclose(batch, single, rtol=1e-12, atol=1e-14)
    with torch.no_grad():
        ref = model(y).numpy()
    assert np.abs(batch - ref).max() / np.abs(ref).max() < 1e-10


@pytest.mark.parametrize("activation", ["tanh", "elu", "softplus"])
def test_native_smooth_activations(activation: str) -> None:
    _check(_model("se3xr1", "poly", "tanh", activation=activation, prim_activation=activation))


def test_native_workspace_box() -> None:
    model = _model("se3", "lieflows", "tanh")
    spec = dataclasses.replace(
        model.spec,
        constraint={
            "kind": "poly",
            "delta": 3,
            "box": {"center": [0.1, 0.0, 0.0], "half_width": [0.5, 0.6, 0.4]},
        },
    )
    torch.manual_seed(0)
    boxed = perturb(StableVectorField(spec).double(), seed=5, scale=1.0).eval()
    _check(boxed)


def test_native_own_loops_match_blas() -> None:
    """Without PyTorch's BLAS the kernel's own product loops give the same field."""
    model = _model("se3xr1", "lieflows", "tanh")
    k = native_mod._load(torch.float64, False)
    assert k is not None and k.blas == "loops"
    cf = CompiledField(model, dtype=torch.float64, backend="torch")
    nf = NativeField(cf, k)
    for row in _points(model, 5).numpy():
        np.testing.assert_allclose(nf(row), cf.velocity1(row), rtol=1e-10, atol=1e-12)


def test_single_query_through_call_and_velocity1() -> None:
    model = _model("se3", "lieflows", "tanh")
    cf = CompiledField(model, dtype=torch.float64)
    y = _points(model, 1)
    np.testing.assert_allclose(cf(y)[0].numpy(), cf.velocity1(y[0].numpy()), rtol=0, atol=0)
    with torch.no_grad():
        np.testing.assert_allclose(cf(y).numpy(), model(y).numpy(), rtol=1e-10)


def test_disabled_falls_back_to_torch(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LIESKILL_NATIVE", "0")
    model = _model("se3", "lieflows", "tanh")
    cf = CompiledField(model, dtype=torch.float64)
    assert cf.backend == "torch"
    y = _points(model, 1)
    with torch.no_grad():
        np.testing.assert_allclose(cf.velocity1(y[0].numpy()), model(y)[0].numpy(), rtol=1e-9)
    with pytest.raises(RuntimeError, match="native kernel is unavailable"):
        CompiledField(model, backend="native")


def test_build_is_cached_and_keyed(tmp_path: object, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LIESKILL_CACHE", str(tmp_path))
    first = native_mod._build("double")
    assert first is not None and first.parent == tmp_path / "native"  # type: ignore[operator]
    mtime = first.stat().st_mtime_ns
    assert native_mod._build("double") == first and first.stat().st_mtime_ns == mtime
    assert native_mod._build("float") != first
    assert not list(first.parent.glob(".build-*")), "temporary build files left behind"


def test_no_compiler_means_no_kernel(tmp_path: object, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LIESKILL_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "no-such-compiler-lieskill")
    assert native_mod._build("double") is None


def test_kernel_refuses_a_foreign_configuration() -> None:
    model = _model("se3", "lieflows", "linear")
    cf = CompiledField(model, dtype=torch.float64, backend="torch")
    cfg, _ = pack(cf)
    k = kernel(torch.float64)
    assert k is not None
    bad = cfg.copy()
    bad[0] = 99  # another ABI version
    assert k.lib.lieskill_work_size(bad.ctypes.data) < 0


def test_blas_thread_count_is_restored() -> None:
    """The kernel runs its small products on one BLAS thread and leaves the setting as it was."""
    import ctypes

    addr = native_mod._torch_symbol("mkl_get_max_threads")
    if addr is None or kernel(torch.float64) is None or kernel(torch.float64).gemm is None:  # type: ignore[union-attr]
        pytest.skip("PyTorch here does not use MKL")
    max_threads = ctypes.CFUNCTYPE(ctypes.c_int)(addr)
    before_torch = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        before = max_threads()
        model = _model("se3", "lieflows", "tanh")
        cf = CompiledField(model, dtype=torch.float64, backend="native")
        cf(_points(model, 40))
        cf.velocity1(_points(model, 1)[0].numpy())
        assert max_threads() == before
    finally:
        torch.set_num_threads(before_torch)


def test_parameter_count_matches_the_packer(variant: tuple[str, str, str]) -> None:
    """The C reader and the Python packer agree on the parameter layout for every variant."""
    cf = CompiledField(_model(*variant), dtype=torch.float64, backend="torch")
    cfg, par = pack(cf)
    k = kernel(torch.float64)
    assert k is not None
    assert k.lib.lieskill_param_count(cfg.ctypes.data) == par.size
