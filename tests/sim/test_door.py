"""The door fitted to a task's targets, and its URDF: the model moves the grasp as the geometry says."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lieskill.datasets.examples.door import door_trajectories
from lieskill.errors import SimError
from lieskill.sim.bullet import bullet
from lieskill.sim.door import door_frame, fit_door
from lieskill.sim.scene import add_door


@pytest.fixture(scope="module")
def truth():  # type: ignore[no-untyped-def]
    _, t = door_trajectories(n_demos=1, noise=False)
    return t


def _poses(t) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    return (
        np.array([*t.grasp_position, *t.grasp_quat_xyzw]),
        np.array([*t.final_position, *t.final_quat_xyzw]),
    )


def test_fit_recovers_the_example_door(truth) -> None:  # type: ignore[no-untyped-def]
    g, f = _poses(truth)
    d = fit_door(g, f, truth.gripper_grasp_m)
    assert np.allclose(d.hinge_point[:2], truth.hinge_point[:2], atol=1e-9)
    assert np.allclose(d.pivot, truth.handle_pivot, atol=1e-9)
    assert np.allclose(d.hinge_axis, truth.hinge_axis, atol=1e-12)
    assert np.allclose(d.handle_axis, truth.handle_axis, atol=1e-12)
    assert math.degrees(d.open_angle) == pytest.approx(truth.door_angle_deg, abs=1e-6)
    assert math.degrees(d.twist_angle) == pytest.approx(truth.twist_deg, abs=1e-6)
    assert abs(d.lever_length) == pytest.approx(truth.lever_offset_m, abs=1e-9)
    assert d.residual < 1e-9
    assert np.allclose(d.grasp_at(d.open_angle, d.twist_angle), f[:3], atol=1e-9)


def test_fit_tolerates_target_noise(truth) -> None:  # type: ignore[no-untyped-def]
    g, f = _poses(truth)
    rng = np.random.default_rng(0)
    g[:3] += rng.normal(0, 0.001, 3)
    f[:3] += rng.normal(0, 0.001, 3)
    f[3:] = (Rotation.from_rotvec(rng.normal(0, 0.005, 3)) * Rotation.from_quat(f[3:])).as_quat()
    d = fit_door(g, f, 0.02)
    assert math.degrees(d.open_angle) == pytest.approx(40.0, abs=1.0)
    assert np.linalg.norm(d.hinge_point[:2] - np.array(truth.hinge_point[:2])) < 0.03


def test_targets_that_are_no_door_are_refused(truth) -> None:  # type: ignore[no-untyped-def]
    g, f = _poses(truth)
    with pytest.raises(SimError, match="only"):
        fit_door(g, g, 0.02)  # the door does not turn
    down = np.array([0.5, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0])  # approach from above
    with pytest.raises(SimError, match="from above"):
        fit_door(down, f, 0.02)


def test_the_urdf_moves_the_grasp_as_the_fitted_geometry(truth) -> None:  # type: ignore[no-untyped-def]
    """Open the generated door by φ and turn its lever by β: the grasp point is where grasp_at says."""
    g, f = _poses(truth)
    d = fit_door(g, f, 0.02)
    pb = bullet()
    c = pb.connect(pb.DIRECT)
    try:
        body, text = add_door(pb, c, d, 0.0)
        assert "<robot name='lieskill_door'>" in text
        _, quat = door_frame(d)
        for phi, beta in ((0.0, 0.0), (d.open_angle, 0.0), (0.0, d.twist_angle), (0.3, 0.5)):
            pb.resetJointState(body, 0, phi, physicsClientId=c)
            pb.resetJointState(body, 1, beta, physicsClientId=c)
            ls = pb.getLinkState(body, 1, computeForwardKinematics=True, physicsClientId=c)
            lever_origin, lever_quat = np.array(ls[4]), ls[5]
            # the grasp point rides on the lever: its offset from the pivot in the lever's frame
            local = Rotation.from_quat(quat).inv().apply(d.grasp - d.pivot)
            got = lever_origin + Rotation.from_quat(lever_quat).apply(local)
            assert np.allclose(got, d.grasp_at(phi, beta), atol=1e-6), (phi, beta)
        info = pb.getJointInfo(body, 0, physicsClientId=c)
        assert info[8] == 0.0 and info[9] > d.open_angle  # closed is a stop; it opens past the demos
    finally:
        pb.disconnect(c)
