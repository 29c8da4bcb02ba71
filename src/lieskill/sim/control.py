"""Differential kinematics for a redundant arm: damped least squares with a nullspace posture term.

Each control step turns the skill's commanded end-effector twist into joint velocities
(Siciliano et al., *Robotics*, §3.5 and §3.7; Chiaverini 1997 for the damping):

* **Task.** ``q̇_task = Jᵀ (J Jᵀ + λ² I)⁻¹ V`` (damped least squares), ``V = [v; ω]`` the
  spatial twist of the tool centre point in the world, ``J`` its 6 × n geometric Jacobian.
  The damping is zero away from singularities and grows as the smallest singular value
  σ_min of J falls below ε: ``λ² = (1 − (σ_min / ε)²) λ_max²`` (Maciejewski & Klein 1988).
* **Nullspace.** ``q̇ = q̇_task + N q̇₀`` with ``N = I − J⁺J`` the orthogonal projector
  onto J's null space (from its SVD, so it stays a projector near singularities) and
  ``q̇₀ = k₀ W (q̄ − q)``: the gradient of Liégeois' joint-limit criterion
  ``H(q) = −½ Σ ((q_i − q̄_i) / Δ_i)²`` (q̄ a comfortable posture, Δ_i the joint range),
  scaled by ``W = diag(Δ̄² / Δ_i²)`` so that k₀ is a rate in 1/s. For a 7-joint arm and a
  6-D task the null space is the arm's one-dimensional self-motion (the elbow's swivel):
  the term moves the elbow toward comfort without moving the hand.
* **Joint-limit safety.** Each joint's velocity is bounded so that it slows to zero at
  ``limit_margin`` from a limit: ``q̇_i ∈ [k_s (q_min,i + m − q_i), k_s (q_max,i − m − q_i)]``.
  This keeps the arm off its stops (a real Panda stops with a reflex error there); when it
  acts the hand no longer follows the skill, and the run records how long it acted.
* **Velocity limits.** The whole vector is scaled by one factor ≤ 1 so that
  ``|q̇_i| ≤ f · q̇_max,i``: like the runtime's twist limits, the direction is kept.

Pure NumPy; the simulator (:mod:`lieskill.sim.run`) applies the result through an inverse
dynamics joint-velocity loop within the torque limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["ControlCommand", "ControllerGains", "dls_step", "joint_limit_margin", "nullspace_projector"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ControllerGains:
    """Gains of :func:`dls_step` and of the inner joint-velocity loop.

    Attributes:
        damping: λ_max, the largest damping of the least-squares inverse.
        singular_threshold: ε: damping starts when σ_min(J) < ε.
        nullspace_gain: k₀ (1/s) of the posture term; 0 switches it off.
        limit_gain: k_s (1/s) of the joint-limit safety bound.
        limit_margin: m (rad): the safety bound stops a joint this far from its limit.
        velocity_fraction: f: joint speeds stay ≤ f × the joint's velocity limit.
        velocity_gain: K_v (1/s) of the inner loop
            ``q̈_des = K_v (q̇_cmd − q̇) + K_p (q_ref − q)``.
        stiffness: K_p (1/s²) of the inner loop: q_ref integrates q̇_cmd (a velocity-controlled
            arm's own joint reference), so that a hand held back (by a lever's spring, a
            door's latch) pushes harder the longer it lags.
        windup: the largest lead |q_ref − q| (rad per joint): the force a lagging hand
            builds up is bounded, and a push is answered by the skill, not by a controller
            pulling the arm back to where it was.
    """

    damping: float = 0.1
    singular_threshold: float = 0.1
    nullspace_gain: float = 1.5
    limit_gain: float = 4.0
    limit_margin: float = 0.03
    velocity_fraction: float = 0.9
    velocity_gain: float = 90.0
    stiffness: float = 2000.0
    windup: float = 0.01


class ControlCommand(NamedTuple):
    """One step of :func:`dls_step`.

    Attributes:
        qd: the joint velocities to command (n,).
        task: their task part ``q̇_task`` (n,).
        null: their nullspace part ``N q̇₀`` (n,).
        damping: the λ used.
        sigma_min: the smallest singular value of J.
        limited: whether the joint-limit safety bound changed the command.
        scale: the velocity-limit factor applied (1: none).
    """

    qd: Array
    task: Array
    null: Array
    damping: float
    sigma_min: float
    limited: bool
    scale: float


def nullspace_projector(J: Array, rcond: float = 1e-6) -> Array:
    """``N = I − J⁺J`` from the SVD of J: the orthogonal projector onto J's null space.

    Args:
        J: an m × n Jacobian.
        rcond: singular values below ``rcond × σ_max`` count as zero.

    Returns:
        The n × n projector (symmetric, idempotent, ``J N ≈ 0``).
    """
    _, s, vt = np.linalg.svd(J)
    rank = int(np.sum(s > rcond * max(float(s[0]), 1e-300)))
    rows = vt[:rank]
    out: Array = np.eye(J.shape[1]) - rows.T @ rows
    return out


def joint_limit_margin(q: Array, lower: Array, upper: Array) -> Array:
    """Distance of each joint from its nearer limit (rad), ``min(q − q_min, q_max − q)``."""
    out: Array = np.minimum(q - lower, upper - q)
    return out


def dls_step(
    J: Array,
    twist: Array,
    q: Array,
    lower: Array,
    upper: Array,
    qd_max: Array,
    comfort: Array,
    gains: ControllerGains,
    nullspace: bool = True,
) -> ControlCommand:
    """Joint velocities for a commanded spatial twist (the module's equations, in order).

    Args:
        J: the 6 × n geometric Jacobian of the tool centre point (world frame, [v; ω] rows).
        twist: the spatial twist ``[v, ω]`` to follow (world frame).
        q: the measured joint positions (n,).
        lower: joint lower limits (n,).
        upper: joint upper limits (n,).
        qd_max: joint velocity limits (n,).
        comfort: the comfortable posture q̄ of the nullspace term (n,).
        gains: the controller's gains.
        nullspace: add the nullspace posture term (``False``: the plain DLS inverse).

    Returns:
        The :class:`ControlCommand`.
    """
    sv = np.linalg.svd(J, compute_uv=False)
    sigma_min = float(sv[-1])
    eps = gains.singular_threshold
    lam2 = 0.0 if sigma_min >= eps else (1.0 - (sigma_min / eps) ** 2) * gains.damping**2
    JJt = J @ J.T
    task = J.T @ np.linalg.solve(JJt + lam2 * np.eye(J.shape[0]), twist)
    null = np.zeros_like(task)
    if nullspace and gains.nullspace_gain > 0.0:
        rng = upper - lower
        w = float(np.mean(rng)) ** 2 / rng**2
        qd0 = gains.nullspace_gain * w * (comfort - q)
        null = nullspace_projector(J) @ qd0
    qd = task + null
    # joint-limit safety: each joint slows to zero at limit_margin from its limit
    m = gains.limit_margin
    lo = gains.limit_gain * (lower + m - q)
    hi = gains.limit_gain * (upper - m - q)
    bounded = np.minimum(np.maximum(qd, np.minimum(lo, 0.0)), np.maximum(hi, 0.0))
    limited = bool(np.any(np.abs(bounded - qd) > 1e-12))
    # velocity limits: one factor for the whole vector (the direction is kept)
    cap = gains.velocity_fraction * qd_max
    peak = np.abs(bounded) / cap
    scale = float(min(1.0, 1.0 / max(float(peak.max()), 1e-300)))
    return ControlCommand(bounded * scale, task, null, float(np.sqrt(lam2)), sigma_min, limited, scale)
