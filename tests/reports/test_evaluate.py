"""The evaluation's batched rollouts are the skill's own control law (GroupField.rollout)."""

from __future__ import annotations

from pathlib import Path

import torch

from lieskill.reports.evaluate import _Engine
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import load_trained


def test_fast_rollouts_match_groupfield_open_loop_and_reactive(
    train_dir: Path, skill_data: SkillData
) -> None:
    _, model = load_trained(train_dir)
    eng = _Engine(skill_data, model, chunk=64)
    y0 = torch.as_tensor(skill_data.states[[0, 30, 60]], dtype=torch.float32)
    x0 = eng.from_chart(y0)
    push = torch.tensor([0.05, -0.02, 0.0, 0.1, 0.0, -0.1])

    def disturbance(t: int, x: torch.Tensor) -> torch.Tensor:
        return eng.from_chart(eng.chart(x) + push) if t == 7 else x

    ref = eng.gf.rollout(x0, 0.1, 15).measured
    assert torch.allclose(eng.rollout(x0, 0.1, 15), ref, atol=2e-5)
    ref = eng.gf.rollout(x0, 0.1, 15, mode="reactive", disturbance=disturbance).measured
    assert torch.allclose(eng.rollout(x0, 0.1, 15, disturbance), ref, atol=2e-5)
