"""prepare: SG velocities of analytic trajectories, chart-correct rotations, short demos."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lieskill.datasets.demo import Demo
from lieskill.errors import DataError
from lieskill.schemas.config import PrepareConfig
from lieskill.stages.prepare import PreparedSet, prepare_demos

FPS = 100


def _circle_demo(noise: float = 0.0, seed: int = 0) -> tuple[Demo, dict[str, Any]]:
    """Constant-speed circle (r = 0.2 m, period 3 s), turning at 0.5 rad/s about a tilted axis."""
    t = np.arange(0.0, 6.0, 1.0 / FPS)
    w, r = 2 * np.pi / 3.0, 0.2
    pos = np.stack([0.5 + r * np.cos(w * t), r * np.sin(w * t), 0.8 + 0 * t], axis=1)
    vel = np.stack([-r * w * np.sin(w * t), r * w * np.cos(w * t), 0 * t], axis=1)
    axis = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    rate = 0.5
    rot = Rotation.from_rotvec([0.4, 0.1, 0.0]) * Rotation.from_rotvec(np.outer(rate * t, axis))
    rng = np.random.default_rng(seed)
    q = rot.as_quat()
    pos_n = pos + noise * rng.normal(size=pos.shape)
    g = (0.04 + 0.03 * np.sin(t))[:, None]
    demo = Demo("circle", FPS, np.concatenate([pos_n, q], axis=1), g, ("finger",), "test")
    return demo, {
        "vel": vel,
        "rot": rot,
        "omega_body": np.tile(rate * axis, (t.size, 1)),
        "g_rate": 0.03 * np.cos(t)[:, None],
        "pos": pos,
    }


def test_circle_velocities_and_body_rates() -> None:
    demo, truth = _circle_demo()
    prep = prepare_demos([demo], PrepareConfig())
    d = prep.demos[0]
    inner = slice(25, -25)
    v_world = truth["rot"].apply(d.twists[:, :3])
    err = np.linalg.norm(v_world - truth["vel"], axis=1)
    speed = np.linalg.norm(truth["vel"], axis=1)
    assert err[inner].max() < 1e-3 * speed.max()
    assert err.max() < 2e-2 * speed.max()  # filter edges (interp mode)
    assert np.abs(d.twists[inner, 3:] - truth["omega_body"][inner]).max() < 1e-4
    assert np.abs(d.poses[:, :3] - truth["pos"]).max() < 1e-4
    assert np.abs(d.gripper_rate[inner] - truth["g_rate"][inner]).max() < 1e-4
    # quaternions stay unit and hemisphere-continuous
    q = d.poses[:, 3:]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    assert ((q[1:] * q[:-1]).sum(1) > 0).all()


def test_noisy_circle_speed_tolerance() -> None:
    demo, truth = _circle_demo(noise=5e-4, seed=1)
    d = prepare_demos([demo], PrepareConfig()).demos[0]
    inner = slice(25, -25)
    speed = np.linalg.norm(d.twists[inner, :3], axis=1)
    true = np.linalg.norm(truth["vel"][inner], axis=1)
    assert np.abs(speed - true).mean() < 0.01 * true.mean()


def test_reference_last_gives_same_result() -> None:
    demo, _ = _circle_demo()
    a = prepare_demos([demo], PrepareConfig()).demos[0]
    b = prepare_demos([demo], PrepareConfig(reference="last")).demos[0]
    assert np.abs(a.twists - b.twists)[25:-25].max() < 1e-6


def test_short_demo_is_named() -> None:
    t = 20
    poses = np.tile([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], (t, 1))
    demo = Demo("tiny_one", FPS, poses, np.zeros((t, 0)), (), "x")
    with pytest.raises(DataError, match=r"'tiny_one' has 20 frames.*window of 25"):
        prepare_demos([demo], PrepareConfig())


def test_round_trip(tmp_path: Path) -> None:
    demo, _ = _circle_demo()
    prep = prepare_demos(
        [demo, Demo("b", FPS, demo.poses[::-1].copy(), demo.gripper, ("finger",), "x")],
        PrepareConfig(),
    )
    prep.save(tmp_path / "p")
    back = PreparedSet.load(tmp_path / "p")
    assert [d.name for d in back.demos] == ["circle", "b"]
    assert back.fps == FPS and back.gripper_names == ("finger",)
    for x, y in zip(prep.demos, back.demos, strict=True):
        assert np.array_equal(x.poses, y.poses) and np.array_equal(x.twists, y.twists)
