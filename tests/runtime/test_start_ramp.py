"""The runtime executes a skill's start ramp: velocity at t, warped steps, rollouts, task switches."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from lieskill.errors import ArtifactError, ModelError
from lieskill.runtime import Skill, Task, VelocityLimits, load_skill, load_task
from lieskill.runtime.limits import check_field_spec
from lieskill.skill import StartRamp

TAU = 0.5


def _ramped(sk: Skill, tau: float = TAU) -> Skill:
    model = copy.deepcopy(sk.model)
    model.ramp = StartRamp(tau)
    return Skill(sk.name, sk.manifest, model, sk.target, sk.dtype, velocity_limits=VelocityLimits())


def _start() -> np.ndarray:
    return np.array([0.75, -0.1, 0.45, 0.0, 0.0, np.sin(0.3), np.cos(0.3)])


def test_velocity_at_t_is_the_field_times_the_ramp(skill_artifact: Path) -> None:
    sk = _ramped(load_skill(skill_artifact, dtype=torch.float64))
    x = _start()
    free = sk.velocity(x).twist
    assert np.abs(free).max() > 0
    np.testing.assert_array_equal(sk.velocity(x, t=0.0).twist, np.zeros(6))
    np.testing.assert_allclose(sk.velocity(x, t=TAU).twist, (1 - math.exp(-1)) * free, rtol=1e-12)
    np.testing.assert_allclose(sk.velocity(x, t=10 * TAU).twist, free, rtol=1e-12)
    batch = np.stack([x, x])
    np.testing.assert_allclose(sk.velocity(batch, t=TAU).twist[1], sk.velocity(x, t=TAU).twist, atol=1e-12)
    with pytest.raises(ModelError, match="seconds since the skill started"):
        sk.velocity(x, t=math.nan)


def test_a_held_command_is_the_ramps_mean_over_its_period(skill_artifact: Path) -> None:
    """velocity(t, period) · period = what rollout's step moves: a controller holding commands tracks it."""
    sk = _ramped(load_skill(skill_artifact, dtype=torch.float64))
    x, dt = _start(), 0.02
    free = sk.velocity(x).twist
    for t in (0.0, 0.3, 5.0):
        mean = (sk.ramp.warped(t + dt) - sk.ramp.warped(t)) / dt
        np.testing.assert_allclose(sk.velocity(x, t=t, period=dt).twist, mean * free, rtol=1e-12)
    assert 0 < sk.velocity(x, t=0.0, period=dt).twist[0] / free[0] < sk.velocity(x, t=dt).twist[0] / free[0]
    with pytest.raises(ModelError, match="dt"):
        sk.velocity(x, t=0.0, period=0.0)
    # a rollout continued from t0 does not restart the ramp: it equals the tail of the whole rollout
    whole = sk.rollout(x, dt, 60).desired
    tail = sk.rollout(whole[20], dt, 40, t0=20 * dt).desired
    np.testing.assert_allclose(tail, whole[20:], atol=1e-12)


def test_a_rollout_starts_at_rest_follows_the_fields_path_and_converges(skill_artifact: Path) -> None:
    base = load_skill(skill_artifact, dtype=torch.float64).with_velocity_limits(VelocityLimits())
    sk = _ramped(base)
    x0, dt, n = _start(), 0.01, 900
    ramped, free = sk.rollout(x0, dt, n).desired, base.rollout(x0, dt, n).desired
    assert np.linalg.norm(ramped[1, :3] - ramped[0, :3]) < 1e-3 * np.linalg.norm(free[1, :3] - free[0, :3])
    assert sk.distance(ramped[-1]) < 1e-2 and base.distance(free[-1]) < 1e-2
    lag = round(TAU * math.sqrt(math.pi) / 2 / dt)  # w(t) = t − τ√π/2 after the ramp
    np.testing.assert_allclose(ramped[400, :3], free[400 - lag, :3], atol=5e-3)
    # without a ramp the rollout is the field's own, step for step
    x = x0
    for k in range(3):
        x = base.step(x, dt)
        np.testing.assert_allclose(free[k + 1], x, atol=1e-12)


def test_each_skill_of_a_task_starts_with_its_ramp(task_artifact: Path) -> None:
    loaded = load_task(task_artifact, dtype=torch.float64)
    task = Task(loaded.name, [_ramped(s, 0.3) for s in loaded.skills], loaded.tolerances)
    start, dt = np.array([0.7, -0.1, 0.45, 0.0, 0.0, 0.0, 1.0, 0.05]), 0.02
    r = task.rollout(start, dt, 600)
    switch = int(np.argmax(r.active == 1))
    assert 0 < switch < 600
    b = task.skills[1]
    moved = np.linalg.norm(r.desired[switch + 1] - r.desired[switch])
    free = np.linalg.norm(b.step(r.desired[switch], dt) - r.desired[switch])
    assert moved < 1e-2 * free  # the second skill starts from rest at the switch
    assert b.distance(r.desired[-1]) < 1e-2
    # a batch whose states switch at different steps: each restarts its own ramp
    starts = np.stack([start, r.desired[switch // 2], r.desired[switch]])
    rb = task.rollout(starts, dt, 300)
    for k in range(3):
        one = task.rollout(starts[k], dt, 300)
        np.testing.assert_allclose(rb.desired[:, k], one.desired, atol=1e-9)
        np.testing.assert_array_equal(rb.active[:, k], one.active)


@pytest.mark.parametrize("bad", [-1.0, "soon", float("inf"), 1e9])
def test_a_manifest_with_a_bad_ramp_is_refused(skill_artifact: Path, bad: object) -> None:
    spec = load_skill(skill_artifact).spec.to_dict()
    spec["start_ramp"] = bad
    with pytest.raises(ArtifactError, match=r"network\.field_spec\.start_ramp"):
        check_field_spec(spec, "manifest.json")
