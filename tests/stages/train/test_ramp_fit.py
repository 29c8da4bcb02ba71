"""The start ramp's τ, fitted after training: recovered from demos that start from rest, 0 when they do not.

The demos are the field's own rollouts (so the field is exact for them), started from
rest with a known ramp τ₀, or without one: the fit must find τ₀ (to the grid's
resolution) and 0, and training with ``model.start_ramp`` records what it used.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from train_data import r2_field, r2_skill

from lieskill.lie import Rn
from lieskill.schemas.skill import ModelConfig, TrainConfig
from lieskill.skill import GroupField, StableVectorField, StartRamp
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import load_trained, train_skill
from lieskill.stages.train.loop import run_key
from lieskill.stages.train.objective import demo_time_scale
from lieskill.stages.train.ramp import RAMP_GRID, fit_start_ramp

DT, N = 0.02, 120


def _field(seed: int = 0) -> StableVectorField:
    return r2_field(rate=1.5, seed=seed).double()


def _own_demos(net: StableVectorField, tau: float, n_demos: int = 5) -> SkillData:
    """Demos that are ``net``'s rollouts with the ramp τ (their velocities by central differences)."""
    gf = GroupField(Rn(2), torch.zeros(2, dtype=torch.float64), net)
    gen = torch.Generator().manual_seed(7)
    y0 = 0.8 * torch.rand(n_demos, 2, generator=gen, dtype=torch.float64) + 0.4
    sub = 10
    res = gf.rollout(gf.from_chart(y0), DT / sub, sub * (N - 1), ramp=StartRamp(tau))
    ys = gf.chart(res.desired).numpy()[::sub]  # (N, B, 2) at the demo rate
    states = [ys[:, k] for k in range(n_demos)]
    vels = [np.gradient(y, DT, axis=0) for y in states]
    return SkillData.from_demos("own", "r2", np.zeros(2), states, vels, DT)


def test_the_fit_recovers_the_ramp_the_demos_started_with() -> None:
    net = _field()
    T = demo_time_scale([N] * 5, DT)
    for share in (0.1, 0.2):
        data = _own_demos(net, share * T)
        fit = fit_start_ramp(net, data, list(range(5)))
        assert fit.tau == pytest.approx(share * T, rel=0.25), fit.grid
        assert fit.error < 0.2 * fit.error_without


def test_demos_that_do_not_start_from_rest_get_no_ramp() -> None:
    net = _field(seed=1)
    data = _own_demos(net, 0.0)
    fit = fit_start_ramp(net, data, list(range(5)))
    assert fit.tau == 0.0
    assert fit.error == fit.error_without
    assert [g[0] for g in fit.grid] == pytest.approx([c * demo_time_scale([N] * 5, DT) for c in RAMP_GRID])


def test_training_fits_records_and_honours_a_fixed_ramp(tmp_path: Path, tiny_model: ModelConfig) -> None:
    net = _field()
    data = _own_demos(net, 0.15 * demo_time_scale([N] * 5, DT))
    train = TrainConfig(epochs=2, batch_size=32, threads=1, epoch_samples=None, candidates=[])
    model = tiny_model.model_copy(update={"group": "r2"})
    res = train_skill(data, model, train, tmp_path / "auto")
    spec = json.loads((tmp_path / "auto" / "field_spec.json").read_text())
    assert spec["start_ramp"] == res.summary.start_ramp.tau_s == res.spec.start_ramp
    assert res.summary.start_ramp.fitted is True and spec["start_ramp"] > 0
    fixed = train_skill(data, model.model_copy(update={"start_ramp": 0.25}), train, tmp_path / "fixed")
    given = fixed.summary.start_ramp
    assert fixed.spec.start_ramp == 0.25 and (given.tau_s, given.fitted) == (0.25, False)
    off = train_skill(data, model.model_copy(update={"start_ramp": 0.0}), train, tmp_path / "off")
    assert off.spec.start_ramp == 0.0
    # no ramp: field_spec.json leaves the key out (a pre-ramp runtime loads it), and it loads as none
    assert "start_ramp" not in json.loads((tmp_path / "off" / "field_spec.json").read_text())
    assert not load_trained(tmp_path / "off")[1].ramp.active
    # the ramp changes no weight, so it is not part of the checkpoint's run key
    assert run_key(data, model, train) == run_key(data, model.model_copy(update={"start_ramp": 0.25}), train)


def test_a_limit_cycle_gets_no_fitted_ramp(tmp_path: Path, tiny_model: ModelConfig) -> None:
    prim = tiny_model.primitive.model_copy(update={"kind": "limit_cycle", "omega_hidden": [8]})
    cyc = tiny_model.model_copy(update={"primitive": prim})
    train = TrainConfig(epochs=1, batch_size=32, threads=1, epoch_samples=None, candidates=[])
    res = train_skill(r2_skill(n_demos=3, n=40), cyc, train, tmp_path / "cycle")
    assert res.spec.start_ramp == 0.0 and res.summary.start_ramp.fitted is False
    assert "limit cycle" in (res.summary.start_ramp.why or "")
