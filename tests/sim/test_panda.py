"""The simulated Panda: its Jacobian in the world, inverse kinematics, self-motion, coupled fingers."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from lieskill.sim.bullet import bullet
from lieskill.sim.panda import Panda, pose_error


@pytest.fixture()
def client() -> Iterator[tuple[Any, int]]:
    pb = bullet()
    c = pb.connect(pb.DIRECT)
    try:
        yield pb, c
    finally:
        pb.disconnect(c)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0])
def test_jacobian_matches_finite_differences_in_the_world(client, yaw: float) -> None:  # type: ignore[no-untyped-def]
    """PyBullet gives a fixed base's Jacobian in the base frame; Panda.jacobian is in the world's."""
    pb, c = client
    r = Panda(pb, c, np.array([0.1, 0.2, 0.3]), yaw)
    rng = np.random.default_rng(0)
    q = r.comfort + 0.3 * rng.normal(size=7)
    r.reset(q, 0.04)
    x0 = r.tcp_pose()
    J = r.jacobian(q, np.full(2, 0.02))
    dq = 1e-4 * rng.normal(size=7)
    r.reset(q + dq, 0.04)
    fd = pose_error(r.tcp_pose(), x0)
    assert np.allclose(J @ dq, fd, atol=2e-7)


def test_ik_self_motion_and_base_move(client) -> None:  # type: ignore[no-untyped-def]
    pb, c = client
    r = Panda(pb, c, np.zeros(3), 0.0)
    pose = np.array([0.5, 0.1, 0.35, 1.0, 0.0, 0.0, 0.0])
    q, ep, er = r.solve_ik(pose, r.comfort)
    assert ep < 1e-4 and er < 1e-3
    assert np.all(q > r.lower) and np.all(q < r.upper)
    n = r.self_motion(q, np.zeros(2))
    r.reset(q + 1e-3 * n, 0.0)
    assert np.linalg.norm(pose_error(pose, r.tcp_pose())) < 5e-6  # the hand does not move (2nd order)
    r.move_base(np.array([0.2, 0.0, 0.1]), 0.5)
    _, ep2, _ = r.solve_ik(pose, q)
    assert ep2 < 1e-4


def test_the_fingers_move_together(client) -> None:  # type: ignore[no-untyped-def]
    pb, c = client
    pb.setGravity(0, 0, -9.81, physicsClientId=c)
    r = Panda(pb, c, np.zeros(3), 0.0)
    r.reset(r.comfort, 0.08)
    for _ in range(300):
        q, qd, f, fd = r.joints()
        r.command(r.inverse_dynamics(q, qd, -20 * qd, f, fd), 0.03)
        pb.stepSimulation(physicsClientId=c)
    _, _, f, _ = r.joints()
    assert f.sum() == pytest.approx(0.03, abs=2e-3)
    assert f[0] == pytest.approx(f[1], abs=1e-3)
