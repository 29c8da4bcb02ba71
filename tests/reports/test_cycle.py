"""The report of a limit-cycle skill on R² (planar group, no rotation metrics)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from report_data import r2_cycle_skill, train_tiny_cycle

from lieskill.reports.evaluate import EvalSettings
from lieskill.reports.report import report_skill


def test_limit_cycle_report_has_cycle_metrics(tmp_path: Path) -> None:
    data = r2_cycle_skill()
    train_dir = train_tiny_cycle(data, tmp_path / "train")
    s = EvalSettings(n_random=32, grid_points=900, slice_res=17, n_perturbed=2, n_demos_perturbed=2)
    report = report_skill(train_dir, data, tmp_path / "rep", settings=s)
    rep, m = report.document, report.metrics
    for k in ("cycle_period_s", "cycle_radius_err_m", "cycle_height_dev_m", "demo_cycle_period_s"):
        assert k in rep and k in m, k
    period = m["demo_cycle_period_s"]
    assert isinstance(period, float) and math.isclose(period, 2.0, rel_tol=0.02)
    assert m["cycle_height_dev_m"] == 0.0  # planar: the rollouts lie in the plane
    assert m["demo_rmse_pos_m"] is None  # a cycle's index-aligned error is mostly phase: no reference
    assert m["rmse_floor_pos_m"] is None
    radius = m["cycle_radius_err_m"]
    assert isinstance(radius, float) and radius >= 0
    assert m["rmse_rot_rad"] is None and m["final_rot_err_rad"] is None  # R² has no rotation
    assert m["rmse_pos_m"] is not None
    assert report.primitive == "limit_cycle"
    names = [f["name"] for f in rep["fidelity"]["figures"]]
    # planar: no tilt
    assert names == ["dtw", "dtw_worst", "frechet", "period", "amplitude", "shape", "centre"]
    per = rep["fidelity"]["figures"][3]
    assert per["reference"] == m["demo_cycle_period_s"] and per["value"] == m["cycle_period_s"]
    # the period comes from rollouts at least 5 demo periods past their demo
    past = float(per["note"].split("measured over ")[1].split(" demo periods")[0])
    assert past >= 5.0
    doc = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert doc["checks"]["lyapunov_decrease_rate"] is None
    assert (tmp_path / "rep" / "rollouts.rrd").stat().st_size > 0


def test_a_cycle_centre_outside_the_demonstrated_loop_fails_with_its_reason(tmp_path: Path) -> None:
    import dataclasses

    import numpy as np

    data = r2_cycle_skill()
    # the same loops, 0.25 m to the side of the target: the target (the cycle's centre) is outside
    moved = dataclasses.replace(data, states=data.states + np.array([0.25, 0.0]))
    train_dir = train_tiny_cycle(moved, tmp_path / "train")
    s = EvalSettings(n_random=16, grid_points=300, slice_res=9, n_perturbed=1, n_demos_perturbed=2)
    rep = report_skill(train_dir, moved, tmp_path / "rep", settings=s)
    centre = next(f for f in rep.document["fidelity"]["figures"] if f["name"] == "centre")
    assert centre["status"] == "fail" and "outside the demonstrated loop" in centre["note"]
    v = rep.verdict
    assert not v.ok and v.faithful == "fail" and v.status == "FAIL"
    assert any("cycle centre inside the demonstrated loop" in f and "target inside" in f for f in v.failures)


def test_cycle_rollouts_step_at_a_controllers_period(tmp_path: Path) -> None:
    """A fixed-step orbit lies O(Δt) off the cycle: the report steps limit cycles at ≤ 10 ms."""
    import numpy as np
    import torch

    from lieskill.reports.runner import Runner
    from lieskill.runtime.skill import VelocityLimits
    from lieskill.stages.train import load_trained

    torch.set_num_threads(1)
    data = r2_cycle_skill()
    _, model = load_trained(train_tiny_cycle(data, tmp_path / "train"))
    model = model.double()
    args = (data.name, data.group, data.chart, np.asarray(data.target), model, 4096, VelocityLimits())
    coarse, fine = Runner(*args), Runner(*args, max_step=0.01)
    x0 = data.states[[0, 50, 200]] + 0.05
    # one report step of the demos' 50 ms is five runtime steps of 10 ms
    sub = x0
    for _ in range(5):
        sub = coarse.step(sub, 0.01)
    np.testing.assert_allclose(fine.step(x0, 0.05), sub, atol=1e-12)
    # on the cycle the sub-stepped orbit is closer to it than the 50 ms one
    prim = model.primitive

    def orbit(run: Runner) -> float:
        x = run.converge(x0, 0.05, 400)
        with torch.no_grad():
            return float(prim.orbital_distance(torch.as_tensor(run.latent(x))).max())

    assert orbit(fine) < 0.5 * orbit(coarse)
    assert EvalSettings().cycle_step_s == 0.01
