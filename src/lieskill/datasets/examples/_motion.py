"""Smooth motion primitives and sensor models shared by the example generators.

Everything here is plain numpy (plus scipy's rotations): the generators must not
depend on torch. Quaternions are xyzw, rotations active, rotation vectors in
radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "FloatArray",
    "IntArray",
    "SmoothSignal",
    "add_pose_noise",
    "demo_rngs",
    "min_jerk",
    "quat_continuous",
    "receive_times",
    "stamps_ns",
]


def demo_rngs(seed: int, index: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Two independent generators for one demonstration: (motion plan, sensor model).

    Seeding by ``(seed, index)`` makes demo ``index`` the same whatever the
    number of demos generated, and lets two file formats share one motion.
    """
    return np.random.default_rng([seed, index, 0]), np.random.default_rng([seed, index, 1])


def min_jerk(t: FloatArray, t0: float, t1: float) -> FloatArray:
    """Minimum-jerk blend ``s(t) = 10τ³ − 15τ⁴ + 6τ⁵``, ``τ = clip((t − t0)/(t1 − t0), 0, 1)``.

    Zero velocity and acceleration at both ends; 0 before ``t0``, 1 after ``t1``.
    """
    tau = np.clip((np.asarray(t, dtype=np.float64) - t0) / (t1 - t0), 0.0, 1.0)
    return np.asarray(tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2), dtype=np.float64)


class SmoothSignal:
    """A smooth random signal: a sum of sinusoids with random frequencies and phases.

    ``|signal(t)|`` is bounded by ``bound`` in every dimension, by construction,
    so tests can use the bound as a tolerance.

    Args:
        rng: Random generator (consumed at construction only).
        dim: Number of channels.
        bound: Upper bound of the absolute value of every channel.
        f_lo: Lowest frequency in Hz.
        f_hi: Highest frequency in Hz.
        n_terms: Number of sinusoids per channel.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        dim: int,
        bound: float,
        f_lo: float = 0.2,
        f_hi: float = 1.2,
        n_terms: int = 4,
    ) -> None:
        self.freq = rng.uniform(f_lo, f_hi, size=(n_terms, dim))
        self.phase = rng.uniform(0.0, 2.0 * np.pi, size=(n_terms, dim))
        weights = rng.uniform(0.5, 1.0, size=(n_terms, dim))
        self.amp = bound * weights / weights.sum(axis=0, keepdims=True)

    def __call__(self, t: FloatArray) -> FloatArray:
        """Evaluate at times ``t`` (shape ``(n,)``); returns shape ``(n, dim)``."""
        arg = 2.0 * np.pi * t[:, None, None] * self.freq[None] + self.phase[None]
        return np.asarray((self.amp[None] * np.sin(arg)).sum(axis=1), dtype=np.float64)


def quat_continuous(q: FloatArray) -> FloatArray:
    """Flip signs along a sequence so that consecutive quaternions have ``q_k · q_{k−1} ≥ 0``."""
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    sign = np.concatenate([[1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))])
    return np.asarray(q * sign[:, None], dtype=np.float64)


def stamps_ns(
    rng: np.random.Generator | None, n: int, rate_hz: float, start_ns: int, jitter_s: float
) -> IntArray:
    """Sample stamps (ns) at ``rate_hz`` with Gaussian jitter, strictly increasing.

    The jitter is clipped to a quarter period, so the stamps can never reorder.
    Without a generator (or with zero jitter) the stamps are exactly periodic.
    """
    nominal = np.arange(n, dtype=np.float64) / rate_hz
    if rng is not None and jitter_s > 0.0:
        limit = 0.25 / rate_hz
        nominal = nominal + np.clip(rng.normal(0.0, jitter_s, size=n), -limit, limit)
        nominal[0] = 0.0
    return np.asarray(start_ns + np.round(nominal * 1e9).astype(np.int64), dtype=np.int64)


def add_pose_noise(
    rng: np.random.Generator,
    position: FloatArray,
    quat: FloatArray,
    sigma_pos_m: float,
    sigma_rot_rad: float,
) -> tuple[FloatArray, FloatArray]:
    """Add isotropic Gaussian sensor noise to poses.

    Positions get ``N(0, σ_p²)`` per axis; orientations are perturbed in the body
    frame, ``q ⊗ Exp(ε)`` with ``ε ~ N(0, σ_r²)`` per axis. The result is unit and
    hemisphere-continuous.
    """
    n = position.shape[0]
    noisy_p = position + rng.normal(0.0, sigma_pos_m, size=(n, 3))
    eps = rng.normal(0.0, sigma_rot_rad, size=(n, 3))
    rot = Rotation.from_quat(quat) * Rotation.from_rotvec(eps)
    noisy_q = quat_continuous(np.asarray(rot.as_quat(), dtype=np.float64))
    if np.dot(noisy_q[0], quat[0]) < 0.0:
        noisy_q = -noisy_q
    return np.asarray(noisy_p, dtype=np.float64), noisy_q


def receive_times(
    rng: np.random.Generator | None, stamps: IntArray, latency_s: float, jitter_s: float
) -> IntArray:
    """Receive (bag log) times: ``stamp + latency`` with positive jitter, non-decreasing."""
    latency = np.full(stamps.shape, latency_s)
    if rng is not None and jitter_s > 0.0:
        latency = latency + rng.normal(0.0, jitter_s, size=stamps.shape)
    log = stamps + np.round(np.abs(latency) * 1e9).astype(np.int64)
    return np.asarray(np.maximum.accumulate(log), dtype=np.int64)
