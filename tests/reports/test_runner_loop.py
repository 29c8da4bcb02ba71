"""The report's rollouts are the runtime's: the same loop, the same states, with and without a push."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lieskill.reports.runner import Runner
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import load_trained


def _runner(train_dir: Path, data: SkillData) -> Runner:
    _, model = load_trained(train_dir)
    return Runner(data.name, data.group, data.chart, np.asarray(data.target), model.eval())


def _starts(run: Runner, data: SkillData) -> np.ndarray:
    y0 = np.stack([data.states[sl[0]] for sl in data.demo_slices()])
    return run.from_chart(y0)


def test_open_loop_rollout_is_the_runtime_skills(train_dir: Path, skill_data: SkillData) -> None:
    run = _runner(train_dir, skill_data)
    x0 = _starts(run, skill_data)
    mine = run.rollout(x0, 0.05, 30)
    theirs = run.skill.rollout(x0, 0.05, 30).desired
    assert mine.shape == (31, *x0.shape)
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-12)


def test_pushed_rollout_is_the_runtime_skills_reactive_one(train_dir: Path, skill_data: SkillData) -> None:
    run = _runner(train_dir, skill_data)
    x0 = _starts(run, skill_data)

    def push(t: int, x: np.ndarray) -> np.ndarray:
        if t != 10:
            return x
        y = x.copy()
        y[..., :3] += 0.05  # 5 cm along every axis at step 10
        return y

    mine = run.rollout(x0, 0.05, 30, disturbance=push)
    theirs = run.skill.rollout(x0, 0.05, 30, mode="reactive", disturbance=push).measured
    np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-12)
    # the push is in the measured states and the skill corrects it from there
    assert np.abs(mine[10, :, :3] - run.rollout(x0, 0.05, 10)[10, :, :3]).max() > 0.04
