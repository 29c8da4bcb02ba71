"""Model selection's score: the figures the validation verdict fails (``lieskill.stages.train.select``)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from lieskill.fidelity.judge import Thresholds
from lieskill.fidelity.workspace import at_target, workspace_box
from lieskill.lie import group_from_spec
from lieskill.schemas.skill import FlowConfig, ModelConfig, PrimitiveConfig
from lieskill.skill import GroupField, StableVectorField, StartRamp
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import build_field_spec
from lieskill.stages.train.select import (
    CandidateScore,
    box_convergence,
    converged_starts,
    validation_fidelity,
    verdict_score,
)


def test_score_counts_failed_figures_and_warnings_by_their_band() -> None:
    assert verdict_score({"pos": {"dtw": 0.4, "end": 1.0}, "rot": {"dtw": 0.9}}) == 0.0
    # a fail counts 1 however far out; a warning by its place in the band (log scale): √2 is half-way
    assert verdict_score({"pos": {"dtw": 2.5, "end": 0.1}, "rot": {"dtw": 400.0}}) == pytest.approx(2.0)
    assert verdict_score({"pos": {"dtw": math.sqrt(2.0)}}) == pytest.approx(0.5)
    assert verdict_score({"pos": {"dtw": 2.0}}) == pytest.approx(1.0)
    # scale-free: a block's figures count by their ratio, not by the block's unit
    assert verdict_score({"pos": {"dtw": 1.7}}) == verdict_score({"rot": {"frechet": 1.7}})
    # the report's own bands: with good ≤ 2×, fail > 4×, a 2× figure is good
    assert verdict_score({"pos": {"dtw": 2.0}}, Thresholds(faithful=2.0, fail=4.0)) == 0.0
    assert verdict_score({"pos": {"dtw": 2.1}}, Thresholds(faithful=2.0, fail=2.0)) == 1.0


def test_a_figure_that_could_not_be_computed_makes_the_score_infinite() -> None:
    assert verdict_score({"pos": {"dtw": 0.5, "duration": math.nan}}) == math.inf


def test_an_infinite_ratio_is_one_failed_figure() -> None:
    """A rollout that has not arrived by the demo's end fails arrival: once, not infinitely.

    LASA's BendedLine: the trajectory-term model (DTW 2.1×, Fréchet 1.5×, arrival ∞) is
    nearer a pass than the velocity regression (DTW 13×, Fréchet 11×, arrival 49×).
    """
    late = {"pos": {"dtw": 2.13, "frechet": 1.51, "end": 0.83, "duration": math.inf}}
    off = {"pos": {"dtw": 13.2, "frechet": 11.5, "end": 0.05, "duration": 49.0}}
    assert verdict_score(late) == pytest.approx(2.0 + math.log2(1.51))
    assert verdict_score(late) < verdict_score(off) == 3.0


def test_selection_keeps_the_candidate_nearest_a_pass_not_the_lowest_dtw() -> None:
    """The door grasp's case: a lower DTW sum that fails end and arrival loses to the whole verdict."""
    path_only = {"pos": {"dtw": 4.5, "frechet": 2.6, "end": 4.3, "duration": 3.2}, "lin": {"dtw": 13.7}}
    timed = {"pos": {"dtw": 5.9, "frechet": 6.3, "end": 0.2, "duration": 1.1}, "lin": {"dtw": 16.0}}
    cands = [
        CandidateScore(0, {}, verdict_score(path_only), {"pos": 4.5, "lin": 13.7}, dtw_score=18.2),
        CandidateScore(1, {}, verdict_score(timed), {"pos": 5.9, "lin": 16.0}, dtw_score=21.9),
    ]
    assert min(cands, key=CandidateScore.key).index == 1


def test_a_tight_reference_does_not_outweigh_the_path() -> None:
    """LASA's case: both fail arrival (a 0.02 s spread); the one on the path is kept.

    Summed logs of the ratios would keep the other: 300× against 3× on arrival outweighs
    13.5× against 2.2× on DTW and 12× against 1.5× on Fréchet.
    """
    on_path = {"pos": {"dtw": 2.2, "frechet": 1.5, "end": 0.7, "duration": 300.0}}
    off_path = {"pos": {"dtw": 13.5, "frechet": 12.0, "end": 0.7, "duration": 3.0}}
    logs = [sum(math.log(max(r, 1.0)) for r in f["pos"].values()) for f in (off_path, on_path)]
    assert logs[0] < logs[1]
    cands = [
        CandidateScore(0, {}, verdict_score(off_path), dtw_score=13.5),
        CandidateScore(1, {}, verdict_score(on_path), dtw_score=2.2),
    ]
    assert min(cands, key=CandidateScore.key).index == 1


def test_ties_go_to_the_lower_dtw_then_the_earlier_candidate() -> None:
    a = CandidateScore(0, {}, 0.0, dtw_score=1.5)
    b = CandidateScore(1, {}, 0.0, dtw_score=0.7)
    c = CandidateScore(2, {}, 0.0, dtw_score=math.nan)
    d = CandidateScore(3, {}, 0.0, dtw_score=0.7)
    assert [s.index for s in sorted([c, d, a, b], key=CandidateScore.key)] == [1, 3, 0, 2]


@pytest.mark.parametrize(("time_scale", "converged"), [(0.04, 1.0), (400.0, 0.0)])
def test_starts_that_do_not_converge_within_the_horizon_count_as_one_failed_figure(
    r2_data: SkillData, time_scale: float, converged: float
) -> None:
    """ż = −z/T: with T a hundredth of the 4 s demos every box start arrives; with 100× none does.

    The flow is untrained (the path figures are whatever they are): the field that does not
    bring the workspace home within twice the longest demo scores one failed figure more.
    """
    model = ModelConfig(
        group="r2",
        time_scale=time_scale,
        flow=FlowConfig(hidden=[8], steps=2),
        primitive=PrimitiveConfig(kind="linear", hidden=[8]),
    )
    torch.manual_seed(0)
    net = StableVectorField(build_field_spec(r2_data, model)).eval()
    assert box_convergence(net, r2_data, n=32) == converged
    fit = validation_fidelity(net, r2_data, [0, 1])
    assert fit.converged == converged
    assert fit.score == pytest.approx(verdict_score(fit.figures) + (converged < 1.0))


def _linear_field(data: SkillData, time_scale: float, seed: int = 1) -> StableVectorField:
    flow, prim = FlowConfig(hidden=[8], steps=2), PrimitiveConfig(kind="linear")
    model = ModelConfig(group="r2", time_scale=time_scale, flow=flow, primitive=prim)
    torch.manual_seed(seed)
    return StableVectorField(build_field_spec(data, model)).eval()


def test_each_start_stops_where_it_arrives_and_the_checks_are_the_rollouts(r2_data: SkillData) -> None:
    """The starts that converged are those a full rollout brings within the tolerance at a check.

    ż = −z/T with T = 2 s: within 8 s the latent shrinks by e⁻⁴, so the far part of the box
    has not arrived (35 of 64 starts have).
    """
    net = _linear_field(r2_data, 2.0)
    starts, ok = converged_starts(net, r2_data, n=64, every=25)
    assert 0 < ok.sum() < 64
    # by hand: the whole rollout over the horizon (2 × the 60-sample demos), checked every 25 steps
    G, tgt = group_from_spec("r2"), torch.zeros(2, dtype=torch.float64)
    net64 = copy.deepcopy(net).double()
    res = GroupField(G, tgt, net64).rollout(G.exp_at(torch.as_tensor(starts), tgt), r2_data.dt, 120)
    traj = res.desired.numpy()  # (121, 64, 2)
    checks = [*range(0, 121, 25), 120]
    scale = net.scale.double().numpy()
    _, _, extent = workspace_box([r2_data.states[sl] for sl in r2_data.demo_slices()], scale, [0, 1], [])
    hit = np.zeros(64, dtype=bool)
    for t in checks:  # positions within 1 % of the demos' extent
        hit |= at_target(traj[t], [0, 1], [], scale, tol_pos=0.01 * extent)
    assert np.array_equal(ok, hit)
    # checked at every step or only at the horizon: the same converged set for this contracting field
    assert np.array_equal(converged_starts(net, r2_data, n=64, every=1)[1], ok)
    assert box_convergence(net, r2_data, n=64) == ok.mean()


def test_the_tolerance_is_scale_free(r2_data: SkillData) -> None:
    """The same demos in millimetres: the same starts converge (the report's 1 cm would be 0.01 mm)."""
    mm = SkillData.from_demos(
        "reach_mm",
        "r2",
        np.zeros(2),
        [1000.0 * r2_data.states[sl] for sl in r2_data.demo_slices()],
        [1000.0 * r2_data.velocities[sl] for sl in r2_data.demo_slices()],
        r2_data.dt,
    )
    ok_m = converged_starts(_linear_field(r2_data, 2.0), r2_data, n=64)[1]
    ok_mm = converged_starts(_linear_field(mm, 2.0), mm, n=64)[1]
    assert 0 < ok_m.sum() < 64 and np.array_equal(ok_m, ok_mm)


def test_the_start_ramp_delays_the_arrival(r2_data: SkillData) -> None:
    """The rollouts start from rest as the skill does: a long ramp leaves more of the box out."""
    net = _linear_field(r2_data, 2.0)
    fast = box_convergence(net, r2_data, n=64)
    net.ramp = StartRamp(2.0)
    assert box_convergence(net, r2_data, n=64) < fast


def test_a_limit_cycle_converges_onto_its_orbit() -> None:
    """A cycle's starts converge when their latent orbital distance is within the tolerance."""
    th = np.linspace(0, 4 * np.pi, 120)
    states = [r * np.stack([np.cos(th), np.sin(th)], 1) for r in (0.19, 0.2, 0.21)]
    vels = [r * np.stack([-np.sin(th), np.cos(th)], 1) * 2.0 for r in (0.19, 0.2, 0.21)]
    data = SkillData.from_demos("loop", "r2", np.zeros(2), states, vels, float(th[1] - th[0]) / 2.0)
    prim = PrimitiveConfig(kind="limit_cycle", hidden=[8], omega_hidden=[8])
    model = ModelConfig(group="r2", flow=FlowConfig(hidden=[8], steps=2), primitive=prim)
    torch.manual_seed(0)
    net = StableVectorField(build_field_spec(data, model)).eval()
    _, ok = converged_starts(net, data, n=32)
    assert ok.all()  # the untrained cycle attracts within 2 demo durations (4 periods each)
    assert converged_starts(net, data, n=32, horizon_factor=1e-6)[1].sum() < 32  # not at the start


def test_no_starts_converge_trivially_and_bad_arguments_are_refused(r2_data: SkillData) -> None:
    net = _linear_field(r2_data, 2.0)
    starts, ok = converged_starts(net, r2_data, n=0)
    assert starts.shape == (0, 2) and ok.shape == (0,)
    assert box_convergence(net, r2_data, n=0) == 1.0
    with pytest.raises(ValueError, match="every >= 1"):
        converged_starts(net, r2_data, n=4, every=0)
