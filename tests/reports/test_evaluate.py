"""The report's rollouts are the runtime's (Skill.rollout): the skill's own control law, NaN and all."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from lieskill.reports.evaluate import EvalSettings
from lieskill.reports.report import report_skill
from lieskill.reports.runner import Runner
from lieskill.skill import GroupField
from lieskill.skill.fast import CompiledField
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import load_trained


def _runner(train_dir: Path, data: SkillData) -> Runner:
    _, model = load_trained(train_dir)
    return Runner(data.name, data.group, data.chart, np.asarray(data.target), model, chunk=64)


def test_runner_rollouts_are_the_skills_control_law_open_loop_and_reactive(
    train_dir: Path, skill_data: SkillData
) -> None:
    run = _runner(train_dir, skill_data)
    gf = GroupField(run.group, torch.as_tensor(skill_data.target, dtype=torch.float32), run.model)
    y0 = skill_data.states[[0, 30, 60]]
    x0 = run.from_chart(y0)
    push = np.array([0.05, -0.02, 0.0, 0.1, 0.0, -0.1])

    def dist_np(t: int, x: np.ndarray) -> np.ndarray:
        return run.from_chart(run.chart(x) + push) if t == 7 else x

    def dist_t(t: int, x: torch.Tensor) -> torch.Tensor:
        return torch.as_tensor(dist_np(t, x.double().numpy()), dtype=x.dtype)

    x0t = torch.as_tensor(x0, dtype=torch.float32)
    ref = gf.rollout(x0t, 0.1, 15).measured.double().numpy()
    assert np.allclose(run.rollout(x0, 0.1, 15), ref, atol=2e-5)
    ref = gf.rollout(x0t, 0.1, 15, mode="reactive", disturbance=dist_t).measured.double().numpy()
    assert np.allclose(run.rollout(x0, 0.1, 15, dist_np), ref, atol=2e-5)
    # the report's rollout is the runtime's Skill.rollout, bit for bit
    assert np.array_equal(run.rollout(x0, 0.1, 15), run.skill.rollout(x0, 0.1, 15).desired)
    assert run.refused == 0


def test_converge_freezes_converged_and_non_finite_states(train_dir: Path, skill_data: SkillData) -> None:
    run = _runner(train_dir, skill_data)
    x0 = run.from_chart(skill_data.states[[0, 30]])
    every = run.converge(x0, 0.1, 40)
    assert np.allclose(every, run.rollout(x0, 0.1, 40)[-1], atol=1e-9)
    frozen = run.converge(x0, 0.1, 40, done=lambda x: np.ones(len(x), bool), every=5)
    assert np.allclose(frozen, run.rollout(x0, 0.1, 5)[-1], atol=1e-9)  # frozen at the first check


def test_a_nan_velocity_near_the_target_fails_the_report(
    tmp_path: Path,
    train_dir: Path,
    skill_data: SkillData,
    small: EvalSettings,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # NaN only inside the convergence tolerance: the report's former loop replaced NaN velocities
    # by 0, froze the states there and called them converged; the runtime propagates the NaN
    monkeypatch.setenv("LIESKILL_NATIVE", "0")
    orig = CompiledField.__call__

    def nan_near_target(self: CompiledField, y: torch.Tensor) -> torch.Tensor:
        v = orig(self, y)
        near = (torch.linalg.norm(y[:, :3], dim=1) < 0.008) & (torch.linalg.norm(y[:, 3:6], dim=1) < 0.04)
        return torch.where(near[:, None], torch.full_like(v, float("nan")), v)

    monkeypatch.setattr(CompiledField, "__call__", nan_near_target)
    rep = report_skill(train_dir, skill_data, tmp_path / "nan", settings=small)
    v = rep.verdict
    assert not v.ok and v.stable is False
    assert any("non-finite" in f for f in v.failures), v.failures
    assert rep.document["checks"]["runtime_refused"] > 0
    assert any("the runtime refused to command" in f for f in v.failures)
    rate = rep.metrics["convergence_rate"]
    assert isinstance(rate, float) and rate < 1.0  # the old loop: 1.0 and PASS


def test_the_runner_commands_within_the_artifacts_velocity_limits(
    train_dir: Path, skill_data: SkillData
) -> None:
    from lieskill.runtime import VelocityLimits

    _, model = load_trained(train_dir)
    args = (skill_data.name, skill_data.group, skill_data.chart, np.asarray(skill_data.target), model)
    free = Runner(*args, limits=VelocityLimits())
    slow = Runner(*args, limits=VelocityLimits(linear=0.01, angular=0.02))
    x0 = free.from_chart(skill_data.states[[0, 30]])
    a, b = free.chart(free.rollout(x0, 0.1, 10)), slow.chart(slow.rollout(x0, 0.1, 10))
    step = np.linalg.norm(np.diff(b[:, :, :3], axis=0), axis=-1)
    assert step.max() <= 0.01 * 0.1 * (1 + 1e-4)  # at most 1 cm/s for 0.1 s per step
    assert np.linalg.norm(np.diff(a[:, :, :3], axis=0), axis=-1).max() > 2 * step.max()


def test_the_evaluation_runs_with_its_own_torch_threads(
    train_dir: Path, skill_data: SkillData, small: EvalSettings
) -> None:
    """The figures must not depend on the process's CPU count (a Ray worker, a laptop, CI)."""
    from lieskill.reports.evaluate import evaluate_skill

    _, model = load_trained(train_dir)
    seen: list[int] = []
    prev = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        split = ([0, 1, 2], [3])
        evaluate_skill(model, skill_data, split, small, lambda _m: seen.append(torch.get_num_threads()))
        assert seen and set(seen) == {small.threads} == {1}
        assert torch.get_num_threads() == 2  # restored
    finally:
        torch.set_num_threads(prev)
