"""Property tests: the fused C kernel reproduces the torch CompiledField on random models.

Hypothesis draws the model (group/layout, constraint kind, δ, workspace box, ψ's
widths, depth and activation, Euler steps, primitive and its nets, perturbation of
the weights), the dtype and a batch of 1..70 chart points (crossing the kernel's
32-state chunks). The reference is ``CompiledField(..., backend="torch")``.

Non-finite inputs must give non-finite outputs (or a clean Python exception),
never a crash and never a finite velocity where the module (StableVectorField) has none.

The single cases below are defects a review found (and that are fixed): NaN through
relu, a box on a planar position block, the fallback for configurations beyond the
kernel's limits, and concurrent queries from two threads.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import make_spec, perturb
from lieskill.skill import StableVectorField
from lieskill.skill.fast import CompiledField
from lieskill.skill.native import kernel

pytestmark = pytest.mark.skipif(
    kernel(torch.float64) is None or kernel(torch.float32) is None,
    reason="no C compiler: native kernel unavailable",
)

ACTIVATIONS = ("relu", "tanh", "elu", "softplus")
SMOOTH = ("tanh", "elu", "softplus")
BOX_GROUPS = ("se3", "se3_true", "se3xr1")  # groups with a 3-dim position block
RTOL = {torch.float64: 1e-9, torch.float32: 1e-4}
FUZZ = settings(
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@dataclasses.dataclass
class Case:
    """A drawn model and the chart points to query it at."""

    model: StableVectorField
    y: np.ndarray
    dtype: torch.dtype
    label: str


def _widths(max_layers: int, lo: int, hi: int) -> st.SearchStrategy[list[int]]:
    return st.lists(st.integers(lo, hi), min_size=1, max_size=max_layers)


@st.composite
def models(draw: st.DrawFn, activations: tuple[str, ...] = ACTIVATIONS) -> StableVectorField:
    """A random StableVectorField, built through FieldSpec as the pipeline builds it."""
    primitive = draw(st.sampled_from(("linear", "tanh", "limit_cycle")))
    groups = (
        ("se3", "se3_true", "se3xr1", "r2")
        if primitive == "limit_cycle"
        else ("se3", "se3_true", "se3xr1", "so3", "r2")
    )
    group = draw(st.sampled_from(groups))
    kind = draw(st.sampled_from(("poly", "lieflows")))
    box = None
    if group in BOX_GROUPS and draw(st.booleans()):
        coord = st.floats(-0.4, 0.4)
        half = st.floats(0.2, 2.0)
        box = {"center": [draw(coord) for _ in range(3)], "half_width": [draw(half) for _ in range(3)]}
    spec = make_spec(
        group,
        kind,
        primitive,
        hidden=tuple(draw(_widths(3, 3, 40))),
        activation=draw(st.sampled_from(activations)),
        prim_activation=draw(st.sampled_from(activations)),
        steps=draw(st.integers(1, 5)),
    )
    spec = dataclasses.replace(
        spec,
        constraint={"kind": kind, "delta": draw(st.integers(1, 6)), "box": box},
        prim_hidden=draw(st.lists(st.integers(3, 24), min_size=0, max_size=2)),
        omega_hidden=draw(_widths(2, 3, 24)),
    )
    seed = draw(st.integers(0, 2**16))
    torch.manual_seed(seed)
    model = StableVectorField(spec).double()
    return perturb(model, seed=seed, scale=draw(st.sampled_from((0.0, 0.3, 1.0, 2.0)))).eval()


@st.composite
def cases(draw: st.DrawFn, activations: tuple[str, ...] = ACTIVATIONS) -> Case:
    """A model, a dtype and a batch of chart points (some coordinates exactly 0)."""
    model = draw(models(activations))
    n = draw(st.integers(1, 70))
    spread = draw(st.sampled_from((0.05, 0.3, 1.0, 2.5)))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    y = rng.normal(size=(n, model.dim)) * spread * model.scale.double().numpy()
    y[rng.random(y.shape) < 0.15] = 0.0  # sign kinks of the L1 pin, r = 0 of the rotation pin
    if draw(st.booleans()):
        y[rng.integers(n)] = 0.0  # the target itself
    dtype = draw(st.sampled_from((torch.float64, torch.float32)))
    return Case(model, y, dtype, f"{model.spec}")


FLOOR = {torch.float64: 1e-2, torch.float32: 1e-1}
"""The velocity floor of the comparison, a share of the largest chart unit. At and next to the
target the velocity is a difference of O(1) ψ values that cancels: in float32 each carries
rounding of ~1e-7, and K Euler steps and a Jacobian solve make O(10) ulps of it (a fuzzed
float32 case at the target once differed by 3.5e-7 = 1.2e-4 of a 1e-2 floor); float64's
rounding is 1e-9 of it."""


def _floor(model: StableVectorField, dtype: torch.dtype) -> float:
    return FLOOR[dtype] * float(model.scale.max())


def _pair(model: StableVectorField, dtype: torch.dtype) -> tuple[CompiledField, CompiledField]:
    ref = CompiledField(model, dtype=dtype, trace_single=False, backend="torch")
    nat = CompiledField(model, dtype=dtype, backend="native")
    assert nat.backend.startswith("native")
    return ref, nat


def _close(
    out: np.ndarray, ref: np.ndarray, rtol: float, floor: float, what: str, slack: np.ndarray | float = 0.0
) -> None:
    """Row-wise relative agreement: ``|out - ref|_inf <= rtol * max(|ref|_inf, floor)`` per state.

    ``floor`` (a velocity) keeps states at or next to the target, whose velocity is a
    difference of ψ values that cancels to rounding, from demanding relative accuracy of 0.
    ``slack`` (per state) is error the reference itself is known to carry.
    """
    assert out.shape == ref.shape, what
    assert np.isfinite(ref).all(), f"{what}: the torch reference is not finite"
    assert np.isfinite(out).all(), f"{what}: native output not finite where torch is"
    scale = np.maximum(np.abs(ref).max(-1), floor)
    err = np.maximum(np.abs(out - ref).max(-1) - slack, 0.0) / scale
    worst = int(err.argmax())
    assert err[worst] <= rtol, f"{what}: row {worst} differs by {err[worst]:.2e} (rtol {rtol:.0e})"


@settings(FUZZ, max_examples=150)
@given(case=cases())
def test_native_matches_torch(case: Case) -> None:
    """Batches (1..70 states, crossing the 32-state chunks) and single queries agree with torch."""
    ref_cf, nat_cf = _pair(case.model, case.dtype)
    y = torch.from_numpy(case.y)
    ref = ref_cf(y).double().numpy()
    out = nat_cf(y).double().numpy()
    slack: np.ndarray | float = 0.0
    if case.dtype == torch.float32:
        # the kernel solves J in double, torch in float32: allow torch's own float32 error
        exact = CompiledField(case.model, dtype=torch.float64, backend="torch")._velocity(y).numpy()
        slack = np.abs(ref - exact).max(-1)
    floor = _floor(case.model, case.dtype)
    what = f"{case.dtype} batch of {len(case.y)}: {case.label}"
    _close(out, ref, RTOL[case.dtype], floor, what, slack)
    one = nat_cf.velocity1(case.y[-1])
    slack1 = slack[-1:] if isinstance(slack, np.ndarray) else slack
    _close(one[None], ref[-1:], RTOL[case.dtype], floor, f"{case.dtype} velocity1: {case.label}", slack1)


@settings(FUZZ, max_examples=60)
@given(case=cases(), data=st.data())
def test_nan_inputs_give_nan_or_a_clean_error(case: Case, data: st.DataObject) -> None:
    """A NaN coordinate makes its state's velocity NaN (or raises), and never crashes."""
    _, nat_cf = _pair(case.model, case.dtype)
    y = case.y.copy()
    rows = data.draw(st.lists(st.integers(0, len(y) - 1), min_size=1, max_size=4, unique=True))
    for r in rows:
        y[r, data.draw(st.integers(0, y.shape[1] - 1))] = np.nan
    try:
        out = nat_cf(torch.from_numpy(y)).double().numpy()
    except (FloatingPointError, ValueError):
        out = None
    if out is not None:
        assert np.isnan(out[rows]).all(), "a NaN state got a (partly) finite velocity"
    try:
        one = nat_cf.velocity1(y[rows[0]])
    except (FloatingPointError, ValueError):
        return
    assert np.isnan(one).all(), "a NaN state got a (partly) finite velocity"


def _nonfinite_agree(case: Case, rows: list[int], bad: float, cols: list[int]) -> None:
    """Non-finite inputs: the native field is non-finite wherever the module is; the other rows agree.

    The module (``StableVectorField.forward``) is the judge of which states have a
    velocity: the torch CompiledField differs from it for an infinite rotation
    (``_alpha`` multiplies −∞ by the 0 mask, fast.py:126-128).
    """
    ref_cf, nat_cf = _pair(case.model, case.dtype)
    y = case.y.copy()
    for r, c in zip(rows, cols, strict=True):
        y[r, c] = bad
    yt = torch.from_numpy(y)
    with torch.no_grad():
        module = case.model(yt).numpy()
    try:
        out = nat_cf(yt).double().numpy()
    except (FloatingPointError, ValueError):
        return
    module_bad = ~np.isfinite(module).all(-1)
    native_bad = ~np.isfinite(out).all(-1)
    assert not (module_bad & ~native_bad).any(), (
        f"native velocity finite at {np.flatnonzero(module_bad & ~native_bad).tolist()} "
        "where the module's is not"
    )
    clean = np.ones(len(y), dtype=bool)
    clean[rows] = False
    if clean.any():
        ref = ref_cf(yt[clean]).double().numpy()
        exact = CompiledField(case.model, dtype=torch.float64, backend="torch")._velocity(yt[clean]).numpy()
        slack = np.abs(ref - exact).max(-1) if case.dtype == torch.float32 else 0.0
        what = "finite rows of a batch with non-finite inputs"
        _close(out[clean], ref, RTOL[case.dtype], _floor(case.model, case.dtype), what, slack)


@settings(FUZZ, max_examples=60)
@given(case=cases(activations=SMOOTH), data=st.data(), bad=st.sampled_from((np.inf, -np.inf, np.nan)))
def test_nonfinite_inputs_smooth(case: Case, data: st.DataObject, bad: float) -> None:
    """±inf/NaN with smooth activations: non-finite where the module is; other rows agree with torch."""
    n, m = case.y.shape
    rows = data.draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=3, unique=True))
    cols = [data.draw(st.integers(0, m - 1)) for _ in rows]
    _nonfinite_agree(case, rows, bad, cols)


def test_infinite_state_with_relu_is_not_finite() -> None:
    torch.manual_seed(0)
    model = perturb(StableVectorField(make_spec("se3", "lieflows", "tanh")).double(), seed=5, scale=1.0)
    y = np.array([[0.1, 0.0, 0.05, 0.1, 0.2, 0.0], [np.inf, 0.1, 0.0, 0.1, 0.2, 0.0]])
    _nonfinite_agree(Case(model.eval(), y, torch.float64, "se3 lieflows tanh relu"), [1], np.inf, [0])


def test_box_on_a_planar_position_block_is_refused_or_matches() -> None:
    spec = dataclasses.replace(
        make_spec("r2", "poly", "linear"),
        constraint={"kind": "poly", "delta": 3, "box": {"center": [0, 0, 0], "half_width": [0.5] * 3}},
    )
    torch.manual_seed(0)
    model = StableVectorField(spec).double().eval()
    y = torch.tensor([[0.1, 0.05]], dtype=torch.float64)
    with pytest.raises(RuntimeError):
        model(y)  # the torch field rejects the configuration ...
    with pytest.raises((RuntimeError, ValueError)):
        CompiledField(model, dtype=torch.float64, backend="native")(y)  # ... the native one must too


@pytest.mark.parametrize("change", [{"prim_hidden": [1100]}, {"hidden": [4] * 16}])
def test_auto_backend_falls_back_for_refused_configurations(change: dict[str, object]) -> None:
    spec = dataclasses.replace(make_spec("se3", "lieflows", "tanh"), **change)  # type: ignore[arg-type]
    torch.manual_seed(0)
    model = StableVectorField(spec).double().eval()
    with pytest.warns(RuntimeWarning, match="native kernel not used"):
        cf = CompiledField(model, dtype=torch.float64)
    assert cf.backend == "torch"


def test_concurrent_queries_from_two_threads() -> None:
    torch.manual_seed(0)
    spec = make_spec("se3", "lieflows", "tanh", hidden=(128, 128))
    model = perturb(StableVectorField(spec).double(), seed=5, scale=1.0).eval()
    cf = CompiledField(model, dtype=torch.float64, backend="native")
    rng = np.random.default_rng(0)
    ys = [torch.from_numpy(rng.normal(size=(40, 6)) * 0.3) for _ in range(2)]
    singles = [rng.normal(size=6) * 0.3 for _ in range(2)]
    refs = [cf(y).numpy() for y in ys]
    ref1 = [cf.velocity1(s) for s in singles]
    wrong = [0, 0]
    start = threading.Barrier(2)

    def work(i: int) -> None:
        start.wait()
        for _ in range(150):
            wrong[i] += not np.array_equal(cf(ys[i]).numpy(), refs[i])
            wrong[i] += not np.array_equal(cf.velocity1(singles[i]), ref1[i])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert wrong == [0, 0], f"wrong results from concurrent queries: {wrong}"
