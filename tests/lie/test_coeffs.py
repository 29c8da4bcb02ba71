"""The Taylor-branched coefficients against a 50-digit reference, in float64 and float32."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import torch

from lieskill.lie import _coeffs as C

mp = pytest.importorskip("mpmath")
mp.mp.dps = 50

REFERENCE: dict[str, Callable[[object], object]] = {
    "sin_over": lambda th: mp.sin(th) / th,
    "one_minus_cos_over_sq": lambda th: (1 - mp.cos(th)) / th**2,
    "theta_minus_sin_over_cube": lambda th: (th - mp.sin(th)) / th**3,
    "jl_inv_coef": lambda th: 1 / th**2 - mp.cot(th / 2) / (2 * th),
    "se3_q2": lambda th: (th**2 + 2 * mp.cos(th) - 2) / (2 * th**4),
    "se3_q3": lambda th: (2 * th - 3 * mp.sin(th) + th * mp.cos(th)) / (2 * th**5),
    "sin_half_over": lambda th: mp.sin(th / 2) / th,
    "cos_half": lambda th: mp.cos(th / 2),
}
LIMIT_AT_0 = {
    "sin_over": 1.0,
    "one_minus_cos_over_sq": 0.5,
    "theta_minus_sin_over_cube": 1 / 6,
    "jl_inv_coef": 1 / 12,
    "se3_q2": 1 / 24,
    "se3_q3": 1 / 120,
    "sin_half_over": 0.5,
    "cos_half": 1.0,
}
SLOPE_AT_0 = {
    "sin_over": -1 / 6,
    "one_minus_cos_over_sq": -1 / 24,
    "theta_minus_sin_over_cube": -1 / 120,
    "jl_inv_coef": 1 / 720,
    "se3_q2": -1 / 720,
    "se3_q3": -1 / 2520,
    "sin_half_over": -1 / 48,
    "cos_half": -1 / 8,
}
THETAS = np.concatenate([np.geomspace(1e-6, 3.14159, 300), [np.pi]])


@pytest.mark.parametrize(("dtype", "rtol"), [(torch.float64, 1e-14), (torch.float32, 4e-7)])
@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_relative_accuracy(name: str, dtype: torch.dtype, rtol: float) -> None:
    """Relative error over θ ∈ [1e-6, π], which covers both sides of every threshold."""
    fn = getattr(C, name)
    t = torch.tensor(THETAS, dtype=dtype) ** 2
    # reference at the input actually passed (t rounded to dtype)
    ref = np.array([float(REFERENCE[name](mp.sqrt(mp.mpf(float(a))))) for a in t.double()])
    got = fn(t).double().numpy()
    # sin θ/θ and cos(θ/2) vanish at π: measure their error against their scale there
    rel = np.abs(got - ref) / np.maximum(np.abs(ref), 0.1 * LIMIT_AT_0[name])
    assert rel.max() < rtol, (name, THETAS[rel.argmax()], rel.max())


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_value_and_gradient_at_zero(name: str, dtype: torch.dtype) -> None:
    t = torch.zeros(3, dtype=dtype, requires_grad=True)
    out = getattr(C, name)(t)
    assert torch.allclose(out.double(), torch.full((3,), LIMIT_AT_0[name], dtype=torch.float64))
    (grad,) = torch.autograd.grad(out.sum(), t)
    assert torch.isfinite(grad).all()
    # d/dt at 0 is the t¹ coefficient of the series in t = θ² (exact, from sympy)
    slope = torch.full((3,), SLOPE_AT_0[name], dtype=torch.float64)
    assert torch.allclose(grad.double(), slope, rtol=1e-6)


def test_quat_log_scale() -> None:
    """k = 2·atan2(n, w)/n, from n = 0 to w = 0 (angle π)."""
    for dtype, rtol in ((torch.float64, 1e-14), (torch.float32, 4e-7)):
        half = np.concatenate([[0.0], np.geomspace(1e-9, np.pi / 2, 200)])
        n, w = np.sin(half), np.cos(half)
        w[-1] = 0.0
        ref = np.array(
            [
                float(2 * mp.atan2(mp.mpf(a), mp.mpf(b)) / a) if a > 0 else 2.0
                for a, b in zip(n, w, strict=True)
            ]
        )
        k = C.quat_log_scale(torch.tensor(n * n, dtype=dtype), torch.tensor(w, dtype=dtype))
        rel = np.abs(k.double().numpy() - ref) / ref
        assert rel.max() < rtol, (dtype, rel.max())
