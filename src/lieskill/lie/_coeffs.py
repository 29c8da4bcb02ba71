"""Scalar coefficients of SO(3)/SE(3) exp, log and Jacobians, stable near angle 0.

Every coefficient is a function of ``t = θ²`` (never of ``θ``, so no square
root is taken at 0). Below a per-dtype threshold a Taylor polynomial in ``t``
is used; above it the closed form. Both branches use the "double where" trick:
the closed form is evaluated on a *safe* input (``t = 1`` inside the small
region), so that neither branch produces ``inf``/``NaN`` whose gradient would
leak through ``torch.where`` (0·NaN = NaN in the backward pass).

Thresholds were chosen by comparing both branches in float32 and float64 with
a 50-digit mpmath reference on ``θ ∈ [1e-3, 3]`` and taking the crossover that
minimises the worst relative error (float64 ≲ 8e-15, float32 ≲ 3e-7). Series
coefficients are exact (sympy); references: Barfoot, *State Estimation for
Robotics* (2017), §7.1 (SO(3) Jacobians) and eq. 7.86 (SE(3) Q matrix);
Solà et al., *A micro Lie theory* (2018), App. B (SO(3)) and D (SE(3)).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor

__all__ = [
    "cos_half",
    "jl_inv_coef",
    "one_minus_cos_over_sq",
    "quat_log_scale",
    "se3_q2",
    "se3_q3",
    "sin_half_over",
    "sin_over",
    "theta_minus_sin_over_cube",
]

# Taylor coefficients in t = θ² (exact rationals, printed as floats).
_A = [1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880, -1 / 39916800]
_B = [1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800, -1 / 479001600]
_C = [
    1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800, -1 / 6227020800,
    1 / 1307674368000, -1 / 355687428096000, 1 / 121645100408832000,
]  # fmt: skip
_D = [
    1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160, 691 / 1307674368000,
    1 / 74724249600, 3617 / 10670622842880000, 43867 / 5109094217170944000,
]  # fmt: skip
_Q2 = [
    1 / 24, -1 / 720, 1 / 40320, -1 / 3628800, 1 / 479001600, -1 / 87178291200,
    1 / 20922789888000, -1 / 6402373705728000, 1 / 2432902008176640000,
]  # fmt: skip
_Q3 = [
    1 / 120, -1 / 2520, 1 / 120960, -1 / 9979200, 1 / 1245404160, -1 / 217945728000,
    1 / 50812489728000, -1 / 15205637551104000, 1 / 5676771352412160000,
]  # fmt: skip
_SH = [1 / 2, -1 / 48, 1 / 3840, -1 / 645120, 1 / 185794560, -1 / 81749606400]
_CH = [1.0, -1 / 8, 1 / 384, -1 / 46080, 1 / 10321920, -1 / 3715891200]

# Taylor thresholds on θ: (float64, float32 and lower precisions).
_THR: dict[str, tuple[float, float]] = {
    "A": (1e-2, 1e-1),
    "B": (1e-2, 1e-1),
    "C": (0.7, 2.0),
    "D": (0.6, 1.8),
    "Q2": (0.9, 2.5),
    "Q3": (1.6, 2.8),
    "half": (1e-2, 1e-1),
    "quat": (1e-3, 1e-2),
}


def _threshold(key: str, dtype: torch.dtype) -> float:
    """Return the Taylor threshold on θ for coefficient ``key`` and ``dtype``."""
    hi, lo = _THR[key]
    return hi if dtype == torch.float64 else lo


def _horner(t: Tensor, coeffs: Sequence[float]) -> Tensor:
    """Evaluate ``Σ coeffs[i] tⁱ`` by Horner's scheme."""
    out = torch.full_like(t, coeffs[-1])
    for c in reversed(coeffs[:-1]):
        out = out * t + c
    return out


def _branch(
    t: Tensor, key: str, coeffs: Sequence[float], closed: Callable[[Tensor], Tensor]
) -> Tensor:
    """Taylor polynomial in ``t`` below the threshold, ``closed(θ)`` above (double where)."""
    thr = _threshold(key, t.dtype)
    small = t < thr * thr
    t_safe = torch.where(small, torch.ones_like(t), t)
    big = closed(torch.sqrt(t_safe))
    return torch.where(small, _horner(t, coeffs), big)


def sin_over(t: Tensor) -> Tensor:
    """Return ``sin θ / θ`` as a function of ``t = θ²``."""
    return _branch(t, "A", _A, lambda th: torch.sin(th) / th)


def one_minus_cos_over_sq(t: Tensor) -> Tensor:
    """Return ``(1 − cos θ)/θ²``, computed cancellation-free as ``½ (sin(θ/2)/(θ/2))²``."""
    return _branch(t, "B", _B, lambda th: 0.5 * (torch.sin(0.5 * th) / (0.5 * th)) ** 2)


def theta_minus_sin_over_cube(t: Tensor) -> Tensor:
    """Return ``(θ − sin θ)/θ³`` (SO(3) ``J_l``; Barfoot eq. 7.86, first coefficient)."""
    return _branch(t, "C", _C, lambda th: (th - torch.sin(th)) / th**3)


def jl_inv_coef(t: Tensor) -> Tensor:
    """Return ``1/θ² − cot(θ/2)/(2θ)``, the ``ω̂²`` coefficient of ``J_l⁻¹`` (finite at π)."""

    def closed(th: Tensor) -> Tensor:
        half = 0.5 * th
        return 1.0 / th**2 - torch.cos(half) / (torch.sin(half) * 2.0 * th)

    return _branch(t, "D", _D, closed)


def se3_q2(t: Tensor) -> Tensor:
    """Return ``(θ² + 2 cos θ − 2)/(2θ⁴)`` (Barfoot eq. 7.86, second coefficient)."""

    def closed(th: Tensor) -> Tensor:
        b = 0.5 * (torch.sin(0.5 * th) / (0.5 * th)) ** 2
        return (0.5 - b) / th**2

    return _branch(t, "Q2", _Q2, closed)


def se3_q3(t: Tensor) -> Tensor:
    """Return ``(2θ − 3 sin θ + θ cos θ)/(2θ⁵)`` (Barfoot eq. 7.86, third coefficient)."""
    return _branch(
        t,
        "Q3",
        _Q3,
        lambda th: (2.0 * th - 3.0 * torch.sin(th) + th * torch.cos(th)) / (2.0 * th**5),
    )


def sin_half_over(t: Tensor) -> Tensor:
    """Return ``sin(θ/2)/θ`` (vector part scale of the quaternion ``exp``)."""
    return _branch(t, "half", _SH, lambda th: torch.sin(0.5 * th) / th)


def cos_half(t: Tensor) -> Tensor:
    """Return ``cos(θ/2)`` (scalar part of the quaternion ``exp``), smooth in ``t`` at 0."""
    return _branch(t, "half", _CH, lambda th: torch.cos(0.5 * th))


def quat_log_scale(n_sq: Tensor, w: Tensor) -> Tensor:
    """Return ``k = 2·atan2(n, w)/n`` so that ``log(q) = k·v`` for ``q = [v, w]``, ``n = ‖v‖``.

    Requires ``w ≥ 0`` (flip the quaternion first); then the rotation angle is
    ``θ = 2·atan2(n, w) ∈ [0, π]``, well conditioned at both ends (unlike
    ``2·acos(w)``). For small ``n`` the series ``2/w·(1 − u/3 + u²/5 − u³/7)``
    with ``u = n²/w²`` is used. Scale-invariant in ``q``, so it also tolerates
    slightly non-unit quaternions.
    """
    thr = _threshold("quat", n_sq.dtype)
    small = n_sq < thr * thr
    n_safe = torch.sqrt(torch.where(small, torch.ones_like(n_sq), n_sq))
    big = 2.0 * torch.atan2(n_safe, w) / n_safe
    w_safe = torch.where(small, w, torch.ones_like(w))
    u = n_sq / w_safe**2
    taylor = 2.0 / w_safe * (1.0 - u * (1.0 / 3.0 - u * (1.0 / 5.0 - u / 7.0)))
    return torch.where(small, taylor, big)
