"""Issue 11.10: runtime inputs are checked, and commands are limited to what a robot may be sent."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from artifact_factory import packaged, r2_skill_data, se3_skill_data

from lieskill.errors import ArtifactError, ConfigError, ModelError
from lieskill.lie import group_from_spec
from lieskill.runtime import DEFAULT_VELOCITY_LIMITS, VelocityLimits, load_skill, load_task
from lieskill.runtime.artifact import manifest_digest
from lieskill.schemas.config import VelocityLimitsConfig, parse_config
from lieskill.stages.package import DEFAULT_LIMIT_MARGIN, demo_peak_speeds, velocity_limits

POSE = [0.6, 0.0, 0.35, 0.0, 0.0, 0.0, 1.0]
ZERO_Q = [0.6, 0.0, 0.75, 0.0, 0.0, 0.0, 0.0]


# ---------------------------------------------------------------------- bad states and steps
def test_zero_quaternion_is_a_model_error_for_one_pose_and_for_a_batch(skill_artifact: Path) -> None:
    sk = load_skill(skill_artifact)
    with pytest.raises(ModelError, match="zero quaternion"):
        sk.velocity(ZERO_Q)
    batch = np.array([POSE, POSE, ZERO_Q])
    with pytest.raises(ModelError, match=r"state 2\) has a zero quaternion"):
        sk.velocity(batch)
    calls = (lambda: sk.step(batch, 0.01), lambda: sk.rollout(batch, 0.01, 3), lambda: sk.distance(batch))
    for call in calls:
        with pytest.raises(ModelError, match="zero quaternion"):
            call()
    with pytest.raises(ModelError, match="zero quaternion"):
        sk.retarget(ZERO_Q)
    with pytest.raises(ModelError, match="zero quaternion"):
        sk.velocity([*POSE[:3], 1e-9, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("dt", [math.inf, -math.inf, math.nan, -1.0, 0.0, "fast", None])
def test_step_and_rollout_refuse_a_bad_dt(skill_artifact: Path, task_artifact: Path, dt: object) -> None:
    sk = load_skill(skill_artifact)
    with pytest.raises(ModelError, match="dt must be"):
        sk.step(POSE, dt)  # type: ignore[arg-type]
    with pytest.raises(ModelError, match="dt must be"):
        sk.rollout(POSE, dt, 5)  # type: ignore[arg-type]
    task = load_task(task_artifact)
    with pytest.raises(ModelError, match="dt must be"):
        task.rollout([*POSE, 0.0], dt, 5)  # type: ignore[arg-type]
    with pytest.raises(ModelError, match="dt must be"):
        task.step([*POSE, 0.0], dt, 0)  # type: ignore[arg-type]


@pytest.mark.parametrize("steps", [-1, 2.5, True, "10"])
def test_rollout_refuses_bad_step_counts(skill_artifact: Path, steps: object) -> None:
    with pytest.raises(ModelError, match="steps must be"):
        load_skill(skill_artifact).rollout(POSE, 0.01, steps)  # type: ignore[arg-type]


def test_a_disturbance_returning_nan_is_refused(skill_artifact: Path) -> None:
    sk = load_skill(skill_artifact)
    with pytest.raises(ModelError, match="finite"):
        sk.rollout(POSE, 0.01, 3, mode="reactive", disturbance=lambda t, x: x * np.nan)


# ---------------------------------------------------------------------- velocity limits
def test_limits_recorded_at_package_time_from_the_demos(skill_artifact: Path) -> None:
    m = json.loads((skill_artifact / "manifest.json").read_text())
    lim = m["limits"]
    peaks = demo_peak_speeds(se3_skill_data())
    assert lim["margin"] == DEFAULT_LIMIT_MARGIN and lim["configured"] == []
    assert set(peaks) == {"linear", "angular"} and lim["demo_peak"] == pytest.approx(peaks)
    assert lim["linear"] == pytest.approx(max(DEFAULT_LIMIT_MARGIN * peaks["linear"], 0.05))
    assert lim["angular"] == pytest.approx(max(DEFAULT_LIMIT_MARGIN * peaks["angular"], 0.25))
    sk = load_skill(skill_artifact)
    assert sk.velocity_limits == VelocityLimits(lim["linear"], lim["angular"], None)


def test_demo_peaks_are_the_training_velocities_as_body_twists() -> None:
    data = se3_skill_data()
    g = group_from_spec("se3", chart="decoupled")
    xi = g.chart_to_body(torch.from_numpy(data.states), torch.from_numpy(data.velocities)).numpy()
    peaks = demo_peak_speeds(data)
    assert peaks["linear"] == pytest.approx(np.linalg.norm(xi[:, :3], axis=1).max())
    assert peaks["angular"] == pytest.approx(np.linalg.norm(xi[:, 3:], axis=1).max())


def test_configured_limits_replace_the_derived_ones() -> None:
    data = se3_skill_data(gripper=0.04)
    lim = velocity_limits(data, VelocityLimitsConfig(margin=3.0, angular=0.5))
    peaks = demo_peak_speeds(data)
    assert lim.angular == 0.5 and lim.configured == ["angular"]
    assert lim.linear == pytest.approx(max(3.0 * peaks["linear"], 0.05))
    assert lim.gripper == pytest.approx(max(3.0 * peaks["gripper"], 0.02))
    # a bad limit never reaches packaging: the configuration refuses it, naming the key
    bad = {"skills": [{"name": "reach"}], "package": {"velocity_limits": {"linear": -1.0}}}
    with pytest.raises(ConfigError, match=r"lieskill.yaml: package\.velocity_limits\.linear: .*-1\.0"):
        parse_config(bad, "lieskill.yaml")


@pytest.mark.parametrize("primitive", ["tanh", "linear"])
def test_far_pose_is_limited_and_keeps_its_direction(
    skill_artifact: Path, task_artifact: Path, primitive: str
) -> None:
    """A position 1e9 m away gave a 1.25e8 m/s twist (linear primitive); now it is within the limits."""
    if primitive == "tanh":
        sk = load_skill(skill_artifact, dtype=torch.float64)
        far = np.array([[1e9, 0.0, 0.35, 0.0, 0.0, 0.0, 1.0], [0.9, -0.4, 0.1, 0.3, 0.0, 0.0, 0.95]])
    else:
        sk = load_task(task_artifact, dtype=torch.float64).skills[0]
        far = np.array([[1e9, 0, 0.35, 0, 0, 0, 1, 0.05], [0.9, -0.4, 0.1, 0.3, 0, 0, 0.95, 0.0]])
    free = sk.with_velocity_limits(VelocityLimits())
    lim = sk.velocity_limits
    assert lim.linear is not None and lim.angular is not None
    raw = np.concatenate(free.velocity(far), axis=-1)
    cmd = np.concatenate(sk.velocity(far), axis=-1)
    assert np.linalg.norm(raw[0, :3]) > (1e6 if primitive == "linear" else lim.linear)
    for r, c in zip(raw, cmd, strict=True):
        assert np.linalg.norm(c[:3]) <= lim.linear * (1 + 1e-9)
        assert np.linalg.norm(c[3:6]) <= lim.angular * (1 + 1e-9)
        s = np.dot(c, r) / np.dot(r, r)  # c = s·r with 0 < s ≤ 1: same direction
        assert 0 < s <= 1 + 1e-12
        np.testing.assert_allclose(c, s * r, rtol=1e-9, atol=1e-12)
    one = np.concatenate(sk.velocity(far[0]))
    np.testing.assert_allclose(one, cmd[0], rtol=1e-9)
    near = sk.target.copy()
    near[0] += 1e-3
    np.testing.assert_allclose(sk.velocity(near).twist, free.velocity(near).twist)  # within: untouched


def test_limited_skill_still_converges(skill_artifact: Path) -> None:
    """Scaling the field by s(x) > 0 keeps its integral curves: the limited rollout reaches x_H."""
    sk = load_skill(skill_artifact, dtype=torch.float64).with_velocity_limits(VelocityLimits(0.05, 0.2))
    start = np.array([[0.8, 0.3, 0.1, 0.0, 0.0, 0.38, 0.92], [0.2, -0.2, 0.6, 0.2, 0.2, 0.0, 0.96]])
    r = sk.rollout(start, 0.05, 1500)
    speed = np.linalg.norm(np.diff(r.desired[:, :, :3], axis=0), axis=-1) / 0.05
    assert speed.max() <= 0.05 * (1 + 1e-6)
    d = sk.distance(r.desired)
    assert (d[-1] < 1e-2).all(), d[-1]
    assert (np.diff(d, axis=0) <= 1e-9).mean() > 0.99  # approaches the target nearly monotonically


def test_old_manifest_without_limits_gets_the_defaults(skill_artifact: Path, tmp_path: Path) -> None:
    art = tmp_path / "old"
    shutil.copytree(skill_artifact, art)
    m = json.loads((art / "manifest.json").read_text())
    del m["limits"]
    m["manifest_sha256"] = manifest_digest(m)
    (art / "manifest.json").write_text(json.dumps(m))
    sk = load_skill(art)
    assert sk.velocity_limits == DEFAULT_VELOCITY_LIMITS
    far = sk.velocity([1e9, 0.0, 0.35, 0.0, 0.0, 0.0, 1.0]).twist
    assert np.linalg.norm(far[:3]) <= DEFAULT_VELOCITY_LIMITS.linear * (1 + 1e-6)  # type: ignore[operator]


@pytest.mark.parametrize("bad", [-1.0, 0, "fast", [1]])
def test_malformed_limits_are_an_artifact_error(skill_artifact: Path, tmp_path: Path, bad: object) -> None:
    art = tmp_path / "bad"
    shutil.copytree(skill_artifact, art)
    m = json.loads((art / "manifest.json").read_text())
    m["limits"]["linear"] = bad
    m["manifest_sha256"] = manifest_digest(m)
    (art / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ArtifactError, match=r"limits\.linear"):
        load_skill(art)


def test_rn_skill_limits_its_whole_velocity(tmp_path: Path) -> None:
    art = packaged(tmp_path, r2_skill_data())
    sk = load_skill(art, dtype=torch.float64)
    lim = sk.velocity_limits
    assert lim.linear is not None and lim.angular is None
    v = sk.velocity([1e6, -1e6]).twist
    assert np.linalg.norm(v) <= lim.linear * (1 + 1e-9)
    with pytest.raises(ModelError, match="2 numbers"):
        sk.velocity(POSE)
