"""Short-trained embedded examples on the simulated Panda: swipe over a table, the door, pushes, limits."""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from lieskill.runtime import Skill, Task, load
from lieskill.sim import PushSpec, SimOptions, simulate
from lieskill.sim.metrics import LIMIT_REACHED, summarize
from lieskill.sim.run import SimRun, as_task, commanded_motion, since_switch

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("sim")]

#: a push is recovered from within this long after it ends (the stated convergence time)
RECOVERY_S = 3.0


@cache
def _run(artifact: str, **kw: Any) -> tuple[SimRun, dict[str, Any]]:
    opts = SimOptions(frames=0, **kw)
    run = simulate(load(artifact), opts)
    return run, summarize(run)


def _pushed(artifact: Path) -> tuple[SimRun, dict[str, Any]]:
    return _run(str(artifact), pushes=PushSpec(count=1, push_m=0.06))


def test_swipe_stays_in_the_demos_plane_and_completes_cycles(swipe_artifact: Path) -> None:
    run, s = _pushed(swipe_artifact)
    c = s["cycle"]
    assert run.scene == "table" and c["plane_source"] == "demos"
    assert c["laps"] >= 2
    # the arm adds at most 5 mm to the skill's own distance from its demos' plane
    assert c["plane_deviation_max_m"] <= c["commanded_plane_deviation_max_m"] + 0.005
    assert s["contacts"]["collisions"] == 0 and s["contacts"]["self_collisions"] == 0
    assert s["tracking"]["path_position_m"]["max"] < 0.01  # on the commanded path outside the push
    assert s["joint_velocity"]["commanded_within_limits"]
    assert s["success"], s["failures"]


def test_a_push_is_recovered_from(swipe_artifact: Path) -> None:
    run, s = _pushed(swipe_artifact)
    (p,) = s["pushes"]
    assert p["force_norm_n"] > 10 and p["peak_deviation_m"] > 0.02  # a real push …
    assert p["recovered"] and p["recovery_s"] <= RECOVERY_S  # … and back on the motion
    k = np.searchsorted(run.t, p["start_s"])
    assert run.push_on[k] and not run.push_on[-1]


def test_the_door_task_opens_the_generated_door(door_artifact: Path) -> None:
    run, s = _run(str(door_artifact))
    d = s["door"]
    assert run.scene == "door" and run.door_urdf is not None and "hinge" in run.door_urdf
    assert [w["skill"] for w in s["task"]["switches"]] == ["approach", "grasp_twist_pull"]
    assert s["contacts"]["grasp_contacts"] >= 2  # both fingers on the lever
    assert d["handle_max_deg"] > 0.5 * d["demonstrated_twist_deg"] and d["latch_released_s"] is not None
    assert d["final_deg"] >= 0.9 * d["demonstrated_open_deg"]
    assert d["min_deg"] > -0.5  # never the wrong way
    assert s["contacts"]["collisions"] == 0 and not s["joint_limits"]["reached"]
    assert s["success"], s["failures"]


def test_joint_limits_kept_by_the_nullspace_term_not_without_it(swipe_artifact: Path) -> None:
    """From a start posture moved along the self-motion toward a limit: the term pulls the elbow back."""
    _, on = _run(str(swipe_artifact), perturb=True, nullspace=True)
    _, off = _run(str(swipe_artifact), perturb=True, nullspace=False)
    assert on["run"]["start_posture_rad"] == off["run"]["start_posture_rad"]  # the same start
    assert on["run"]["start_margin_rad"] < 0.3
    assert not on["joint_limits"]["reached"] and on["joint_limits"]["min_margin_rad"] > LIMIT_REACHED
    # without it the posture drifts with the motion: the margin it keeps is smaller
    assert off["joint_limits"]["min_margin_rad"] < on["joint_limits"]["min_margin_rad"]
    late = np.asarray(off["joint_limits"]["per_joint_min_margin_rad"]).min()
    assert late < on["joint_limits"]["min_margin_rad"]


def test_deterministic_for_a_seed(swipe_artifact: Path) -> None:
    a = simulate(load(swipe_artifact), SimOptions(frames=0, duration_s=1.5, perturb=True, seed=3))
    b = simulate(load(swipe_artifact), SimOptions(frames=0, duration_s=1.5, perturb=True, seed=3))
    assert np.array_equal(a.q, b.q) and np.array_equal(a.state, b.state)
    c = simulate(load(swipe_artifact), SimOptions(frames=0, duration_s=1.5, perturb=True, seed=4))
    assert not np.allclose(a.start_pose, c.start_pose)


def test_commanded_motion_is_the_runtime_rollout(door_artifact: Path) -> None:
    task = as_task(load(door_artifact))
    assert isinstance(task, Task)
    x0 = np.concatenate([task.skills[0].target[:7], [0.0]])
    x0[0] -= 0.1
    ref = task.rollout(x0, 0.01, 300, mode="reactive")
    got, act = commanded_motion(task, x0, 0.01, 300)
    assert np.allclose(got, ref.desired, atol=1e-12)
    assert np.array_equal(act, ref.active)


def test_a_skill_becomes_a_one_skill_task(swipe_artifact: Path) -> None:
    sk = load(swipe_artifact)
    assert isinstance(sk, Skill)
    t = as_task(sk)
    assert t.skills == [sk] and math.isclose(t.tolerances[0], 1e-9)


def test_since_switch_is_the_time_the_last_skill_has_run() -> None:
    assert since_switch(np.array([0, 0, 0], dtype=np.int64), 0.1) == pytest.approx(0.2)
    assert since_switch(np.array([0, 0, 1, 1, 1], dtype=np.int64), 0.1) == pytest.approx(0.2)
    assert since_switch(np.array([0, 1], dtype=np.int64), 0.1) == 0.0
    assert since_switch(np.array([], dtype=np.int64), 0.1) == 0.0
