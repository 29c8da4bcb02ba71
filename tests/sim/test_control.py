"""The differential-kinematics step: damped least squares, the nullspace projector, limits."""

from __future__ import annotations

import numpy as np
import pytest

from lieskill.sim.control import ControllerGains, dls_step, joint_limit_margin, nullspace_projector

LOWER = np.array([-2.9, -1.8, -2.9, -3.1, -2.9, -0.1, -2.9])
UPPER = np.array([2.9, 1.8, 2.9, 0.0, 2.9, 3.8, 2.9])
QD_MAX = np.array([2.175] * 4 + [2.61] * 3)
MID = 0.5 * (LOWER + UPPER)


def _J(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(6, 7))


def test_projector_is_the_orthogonal_projector_onto_the_null_space() -> None:
    J = _J()
    N = nullspace_projector(J)
    assert np.allclose(J @ N, 0.0, atol=1e-10)
    assert np.allclose(N @ N, N, atol=1e-10)
    assert np.allclose(N, N.T, atol=1e-12)
    assert np.linalg.matrix_rank(N, tol=1e-8) == 1  # a 7-joint arm's self-motion


def test_task_velocity_is_followed_and_the_nullspace_term_does_not_move_the_hand() -> None:
    J = _J(1)
    V = np.array([0.05, -0.02, 0.03, 0.1, 0.0, -0.05])
    q = MID + 0.5
    gains = ControllerGains()
    plain = dls_step(J, V, q, LOWER, UPPER, QD_MAX, MID, gains, nullspace=False)
    null = dls_step(J, V, q, LOWER, UPPER, QD_MAX, MID, gains, nullspace=True)
    assert plain.scale == 1.0 and null.scale == 1.0 and not plain.limited and not null.limited
    assert plain.damping == 0.0  # far from singular: the exact least-squares inverse
    assert np.allclose(J @ plain.qd, V, atol=1e-10)
    assert np.allclose(J @ null.qd, V, atol=1e-10)  # same hand motion …
    assert np.linalg.norm(null.null) > 1e-3  # … but the posture term moved the joints
    # and it moves toward the comfortable posture (Liégeois' criterion increases)
    w = np.mean(UPPER - LOWER) ** 2 / (UPPER - LOWER) ** 2
    assert float((MID - q) @ (w * null.null)) > 0.0


def test_velocity_limits_scale_the_whole_command_keeping_its_direction() -> None:
    J = _J(2)
    V = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # far too fast
    cmd = dls_step(J, V, MID, LOWER, UPPER, QD_MAX, MID, ControllerGains(), nullspace=False)
    assert cmd.scale < 1.0
    assert np.all(np.abs(cmd.qd) <= 0.9 * QD_MAX + 1e-12)
    assert np.allclose(J @ cmd.qd, cmd.scale * V, atol=1e-9)


def test_a_joint_at_its_safety_margin_is_not_driven_into_its_limit() -> None:
    J = _J(3)
    gains = ControllerGains()
    q = MID.copy()
    q[3] = UPPER[3] - gains.limit_margin / 2  # inside the margin
    for sign in (1.0, -1.0):
        V = J @ (sign * np.eye(7)[3])  # the hand motion of joint 4 alone
        cmd = dls_step(J, V, q, LOWER, UPPER, QD_MAX, MID, gains, nullspace=False)
        assert cmd.qd[3] <= 1e-12  # never toward the upper limit
        if sign > 0:
            assert cmd.limited


def test_damping_grows_near_a_singularity_and_bounds_the_command() -> None:
    J = _J(4)
    u, s, vt = np.linalg.svd(J)
    s[-1] = 1e-4  # nearly singular
    Js = u @ np.diag(s) @ vt[:6]
    V = u[:, -1] * 0.1  # the badly conditioned direction
    cmd = dls_step(Js, V, MID, LOWER, UPPER, QD_MAX * 100, MID, ControllerGains(), nullspace=False)
    assert cmd.damping > 0.0 and cmd.sigma_min == pytest.approx(1e-4)
    assert np.linalg.norm(cmd.qd) < 0.1 / (2 * 0.05) + 1e-9  # ≤ ‖V‖ / (2λ), not ‖V‖ / σ_min = 1000


def test_margin() -> None:
    q = np.array([0.0, 1.7, -2.9, -0.01, 0.0, 3.7, 0.0])
    m = joint_limit_margin(q, LOWER, UPPER)
    assert m[1] == pytest.approx(0.1) and m[3] == pytest.approx(0.01) and m[5] == pytest.approx(0.1)
