"""The skill node on a real ROS 1 graph: roscore on 127.0.0.1, the fake robot, a TF target broadcaster.

Each test starts its own roscore at a free port, the fake robot, the skill node and the
probe (the target broadcaster and recorder, :mod:`probe`), drives the node through its
services as an operator would, and ends every process it started (checked), also when
it fails. The skills are tiny and barely trained: what is checked is what the node does
with them, which the construction guarantees for any weights.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from harness import Probe, RosGraph, ros_missing, wait_for
from ros_skills import CYCLE_TARGET, POINT_TARGET

from lieskill.ros import PACKAGE_PATH
from lieskill.ros import geometry as G
from lieskill.runtime import load, load_skill

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(900), pytest.mark.xdist_group("ros")]

RATE = 100.0
PERIOD = 1.0 / RATE
BASE, EE = "base_link", "tool0"


@pytest.fixture
def graph(tmp_path: Path) -> Iterator[RosGraph]:
    why = ros_missing()
    if why:
        if os.environ.get("LIESKILL_REQUIRE_ROS") == "1":
            pytest.fail(f"LIESKILL_REQUIRE_ROS=1 but {why}")
        pytest.skip(why)
    g = RosGraph(tmp_path)
    try:
        g.roscore()
        yield g
    finally:
        g.close()
        left = g.leftovers()
        g.kill_marked()
        assert not left, f"processes left running: {left}"


def _pose_str(x: Any) -> str:
    return "[" + ", ".join(f"{float(v):.6f}" for v in x) + "]"


def _quat_z(a: float) -> list[float]:
    return [0.0, 0.0, float(np.sin(a / 2)), float(np.cos(a / 2))]


def _fresh_ee(pr: Probe) -> list[float]:
    """Wait until the probe sees the end effector's TF, less than 50 ms old."""

    def fresh() -> list[float] | None:
        e = pr("ee")
        return e["pose"] if e["pose"] and e["now"] - e["stamp"] < 0.05 else None

    out: list[float] = wait_for(fresh, 60.0, "the fake robot's TF")
    return out


def _status(pr: Probe, pred: Any, timeout: float, what: str) -> dict[str, Any]:
    out: dict[str, Any] = wait_for(
        lambda: (lambda s: s if s and pred(s) else None)(pr.status()), timeout, what
    )
    return out


def _bring_up(g: RosGraph, artifact: Path, start: Any, *node_args: str, gripper: str = "") -> Probe:
    fake = ["fake-robot", f"_base_frame:={BASE}", f"_ee_frame:={EE}", f"_start:={_pose_str(start)}"]
    g.lieskill("fake_robot", *fake, *([f"_gripper_start:={gripper}"] if gripper else []))
    # tf_timeout 0.3 s, not the default 0.1 s: on this shared 2-core machine a loaded moment can
    # delay a TF message by ~0.1 s, and a spurious stop would fail the test for the wrong reason
    g.lieskill("node", "serve", str(artifact), "--ros", f"_rate:={RATE:g}", "_tf_timeout:=0.3", *node_args)
    pr = g.probe(BASE, EE, "lieskill_target")
    st = _status(pr, lambda s: True, 120.0, "the skill node's first status (see node.log)")
    assert st["state"] == "idle" and st["target_source"] == "trained", st
    assert st["base_frame"] == BASE and st["ee_frame"] == EE  # from the artifact's frames
    _fresh_ee(pr)
    return pr


def _start(pr: Probe) -> dict[str, Any]:
    r = pr("call", service="/lieskill/start")
    assert r["success"], r
    return r


def _near(pose: Any, target: Any, tol_m: float = 0.01, tol_rad: float = 0.03) -> bool:
    dp, da = G.pose_distance(pose, target)
    return dp < tol_m and da < tol_rad


def _moving_twists(pr: Probe, since: float) -> list[list[float]]:
    return [t for t in pr("twists", since=since)["twists"] if np.linalg.norm(t[3:]) > 0]


def _still(pr: Probe, wait: float = 0.4) -> bool:
    a = np.asarray(pr("ee")["pose"])
    time.sleep(wait)
    b = np.asarray(pr("ee")["pose"])
    return bool(np.allclose(a, b, atol=1e-9))


# ---------------------------------------------------------------------- the point skill
def test_point_skill_converges_follows_its_target_recovers_a_push_and_stops_safely(
    graph: RosGraph, point_artifact: Path
) -> None:
    g = graph
    pr = _bring_up(g, point_artifact, [0.7, 0.0, 0.45, 0.0, 0.0, 0.0, 1.0])

    # 1. ~start: converges to the trained target (no target frame published yet)
    _start(pr)
    st = _status(pr, lambda s: s["state"] == "converged", 90.0, "convergence to the trained target")
    assert st["target_source"] == "trained" and st["distance"] <= st["tolerance"]
    assert _near(_fresh_ee(pr), POINT_TARGET)

    # 2. a target frame is published: the motion goes there (the runtime's retarget)
    moved = [0.45, 0.25, 0.35, *_quat_z(0.5)]
    t = pr("now")["now"]
    pr("target", pose=moved)
    st = _status(
        pr,
        lambda s: s["target_source"] == "tf" and s["state"] == "converged" and s["since"] > t,
        90.0,
        "convergence to the moved target frame",
    )
    assert np.allclose(st["target"], moved, atol=1e-5)
    assert _near(_fresh_ee(pr), moved)

    # 3. a push (6 cm over 0.2 s) is recovered
    t_push = pr("push", topic="/fake_robot/push", offset=[0.0, -0.06, 0.0])["t"]
    st = _status(pr, lambda s: s["state"] == "converged" and s["since"] > t_push + 0.2, 90.0, "recovery")
    pushed = [s for s in pr("statuses", since=t_push)["statuses"] if s.get("position_error_m") is not None]
    assert max(s["position_error_m"] for s in pushed) > 0.03  # it was pushed away
    assert any(s["state"] == "running" and "moved away" in s["reason"] for s in pushed)
    assert _near(_fresh_ee(pr), moved)

    # 4. ~abort while moving: a zero twist at once, nothing moving stamped later than one period
    t = pr("now")["now"]
    pr("target", pose=list(POINT_TARGET))
    _status(pr, lambda s: s["state"] == "running" and s["stamp"] > t + 0.3, 30.0, "moving back")
    assert _moving_twists(pr, pr("now")["now"] - 0.2), "it should be moving before the abort"
    r = pr("call", service="/lieskill/abort")
    assert r["success"] and "zero command" in r["message"]
    st = _status(pr, lambda s: s["state"] == "aborted", 5.0, "the aborted status")
    assert st["reason"] == "~abort called" and r["t0"] <= st["since"] <= r["t1"]
    _wait_quiet(pr, st["since"])
    twists = pr("twists", since=r["t0"] - 1.0)["twists"]
    late = [tw for tw in twists if tw[1] > st["since"] + PERIOD and np.linalg.norm(tw[3:]) > 0]
    assert not late, f"moving commands after the abort: {late[:3]}"
    zero = [tw for tw in twists if tw[1] >= st["since"] and np.linalg.norm(tw[3:]) == 0]
    assert zero and zero[0][1] - st["since"] <= PERIOD
    assert _still(pr), "the robot must stand after the abort"

    # 5. stale TF (the robot's driver hangs): stopped, with the reason
    _start(pr)
    t = pr("now")["now"]
    _status(pr, lambda s: s["state"] == "running" and s["stamp"] > t + 0.2, 30.0, "moving again")
    g.signal("fake_robot", signal.SIGSTOP)
    try:
        st = _status(pr, lambda s: s["state"] == "error", 10.0, "the stale-TF stop")
        assert "stale end-effector pose" in st["reason"] and "tf_timeout 0.3 s" in st["reason"]
        _wait_quiet(pr, st["since"])
        after = [tw for tw in pr("twists", since=t)["twists"] if tw[1] > st["since"] + PERIOD]
        assert all(np.linalg.norm(tw[3:]) == 0 for tw in after)
        r = pr("call", service="/lieskill/start")
        assert not r["success"] and "stale" in r["message"]  # refused while the pose is stale
    finally:
        g.signal("fake_robot", signal.SIGCONT)
    _fresh_ee(pr)
    assert _still(pr), "the robot must stand after the stale-TF stop"

    # 6. a pose jump (a 20 cm teleport) stops it too
    _start(pr)
    pr("param", name="/fake_robot/push_duration", value=0.0)
    pr("push", topic="/fake_robot/push", offset=[0.2, 0.0, 0.0])
    st = _status(pr, lambda s: s["state"] == "error", 10.0, "the pose-jump stop")
    assert st["reason"].startswith("pose jump")
    assert g.alive("node") and g.alive("fake_robot")


def _wait_quiet(pr: Probe, since: float) -> None:
    """Let the twists published around ``since`` arrive at the probe (one more period and transport)."""
    wait_for(lambda: pr("now")["now"] > since + 0.3, 5.0, "0.3 s to pass")


# ---------------------------------------------------------------------- the limit cycle
def _orbit_distance(skill: Any, pose: Any) -> float:
    y = torch.as_tensor(skill.chart(np.asarray(pose)), dtype=torch.float32)[None]
    with torch.no_grad():
        return float(skill.model.lyapunov(y)[0])


def test_swipe_reaches_its_cycle_moves_with_the_target_and_recovers_a_push(
    graph: RosGraph, cycle_artifact: Path
) -> None:
    g = graph
    skill = load_skill(cycle_artifact)
    # autostart with the robot not up yet: the node waits for the end effector's TF, then starts
    args = [f"_rate:={RATE:g}", "_tf_timeout:=0.3", "_twist_frame:=body", "_autostart:=true"]
    g.lieskill("node", "serve", str(cycle_artifact), "--ros", *args)
    pr = g.probe(BASE, EE, "lieskill_target")
    st = _status(pr, lambda s: True, 120.0, "the skill node's first status (see node.log)")
    assert st["state"] == "idle", st
    time.sleep(1.0)
    st = pr.status()
    assert st is not None and st["state"] == "idle" and st["step"] == 0, st  # no robot: it waits
    g.lieskill("fake_robot", "fake-robot", f"_base_frame:={BASE}", f"_ee_frame:={EE}",
               f"_start:={_pose_str([0.62, 0.05, 0.25, 0.0, 0.0, 0.0, 1.0])}")  # fmt: skip
    _status(pr, lambda s: s["state"] == "running", 60.0, "the autostart once the robot's TF is there")

    def on_cycle(s: dict[str, Any]) -> bool:
        return s["state"] == "running" and s.get("cycle_distance", 1.0) < 0.05

    _status(pr, on_cycle, 90.0, "the cycle")
    assert _orbit_distance(skill, _fresh_ee(pr)) < 0.05  # checked here too, from the robot's TF

    # a moved target frame carries the cycle
    moved = [float(CYCLE_TARGET[0]) + 0.1, 0.1, float(CYCLE_TARGET[2]), 0.0, 0.0, 0.0, 1.0]
    t = pr("now")["now"]
    pr("target", pose=moved)
    _status(
        pr, lambda s: s["target_source"] == "tf" and s["stamp"] > t + 0.5 and on_cycle(s), 90.0, "new cycle"
    )
    there = skill.retarget(moved)
    assert _orbit_distance(there, _fresh_ee(pr)) < 0.05
    ps = []
    for _ in range(10):
        ps.append(_fresh_ee(pr)[:3])
        time.sleep(0.2)
    ps_a = np.asarray(ps)
    centre = ps_a.mean(0)
    assert np.linalg.norm(centre - moved[:3]) < np.linalg.norm(centre - CYCLE_TARGET[:3])
    assert np.linalg.norm(np.diff(ps_a, axis=0), axis=1).sum() > 0.05  # it goes round, not stands

    # a push off the cycle is recovered
    t_push = pr("push", topic="/fake_robot/push", offset=[0.0, 0.0, 0.06])["t"]
    _status(pr, lambda s: s["stamp"] > t_push + 0.5 and on_cycle(s), 90.0, "back on the cycle")
    off = [s.get("cycle_distance", 0.0) for s in pr("statuses", since=t_push)["statuses"]]
    assert max(off) > 0.05  # it was pushed off
    assert _orbit_distance(there, _fresh_ee(pr)) < 0.05

    # SIGINT (Ctrl-C, roslaunch shutting down) while it runs: a zero twist, the reason, an exit
    t = pr("now")["now"]
    g.signal("node", signal.SIGINT)
    code = g.procs["node"].wait(30)
    assert code == 0, g.log("node")[-3000:]
    st = _status(pr, lambda s: s["state"] == "aborted", 5.0, "the shutdown status")
    assert st["reason"] == "the node is shutting down (SIGINT)" and st["since"] > t
    twists = pr("twists", since=t)["twists"]
    assert twists and np.linalg.norm(twists[-1][3:]) == 0, twists[-3:]  # the last command: zero
    assert not [tw for tw in twists if tw[1] > st["since"] and np.linalg.norm(tw[3:]) > 0]


# ---------------------------------------------------------------------- a task by waypoints
def test_task_switches_its_skills_by_waypoints_and_drives_the_gripper(
    graph: RosGraph, task_artifact: Path
) -> None:
    g = graph
    task = load(task_artifact)
    # the end-effector pose from a PoseStamped topic (the fake robot's ee_pose), not TF
    args = ("_command:=pose", "_pose_topic:=/ee_pose")
    pr = _bring_up(g, task_artifact, [0.6, -0.1, 0.4, 0.0, 0.0, 0.0, 1.0], *args, gripper="[0.0]")
    t = pr("now")["now"]
    _start(pr)
    st = _status(pr, lambda s: s["state"] == "converged", 120.0, "the task's end")
    assert st["skill"] == "pull" and st["switches"] == 1 and st["pose_source"] == "/ee_pose"
    seen = pr("statuses", since=t)["statuses"]
    assert next(s["skill"] for s in seen if s["state"] == "running") == "approach"
    assert max(s["gripper"][0] for s in seen if "gripper" in s) > 0.05  # opened for the approach
    last = task.skills[-1]
    assert _near(_fresh_ee(pr), last.target[:7])
    assert pr("gripper")["gripper"][0] == pytest.approx(float(last.target[7]), abs=0.01)
    assert pr("twists", since=t)["twists"] == []  # command:=pose sends waypoints only


# ---------------------------------------------------------------------- the launch example
def test_the_launch_example_runs_a_skill_on_the_fake_robot(graph: RosGraph, point_artifact: Path) -> None:
    g = graph
    env = {"ROS_PACKAGE_PATH": f"{PACKAGE_PATH.parent}:/usr/share"}
    g.start(
        "roslaunch",
        [
            "/usr/bin/roslaunch",
            "lieskill_ros",
            "fake_robot_demo.launch",
            f"artifact:={point_artifact}",
            f"base_frame:={BASE}",
            f"ee_frame:={EE}",
            "autostart:=true",
        ],
        env=env,
    )
    pr = g.probe(BASE, EE, "lieskill_target")
    st = _status(
        pr, lambda s: s["state"] == "converged", 150.0, "convergence under roslaunch (see roslaunch.log)"
    )
    assert st["artifact"] == "reach"
    assert _near(_fresh_ee(pr), POINT_TARGET)
