"""The skill node's control core without ROS: closed loops on the fake arm, limits, stops, retargeting."""

from __future__ import annotations

import copy
import itertools
from pathlib import Path

import numpy as np
import pytest
import torch

from lieskill.errors import ConfigError, ModelError
from lieskill.lie import group_from_spec
from lieskill.ros import geometry as G
from lieskill.ros.controller import Controller, ControlSettings, Measurement
from lieskill.ros.fake_arm import FakeArm
from lieskill.runtime import Skill, VelocityLimits, load, load_skill, operator_frame
from lieskill.skill import StartRamp

DT = 0.01
START = np.array([0.7, 0.0, 0.45, 0.0, 0.0, 0.0, 1.0])


def _quat_z(a: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(a / 2), np.cos(a / 2)])


def run(
    ctl: Controller,
    arm: FakeArm,
    seconds: float,
    t0: float = 0.0,
    frame: str = "base",
    mode: str = "twist",
    until: str | None = None,
) -> tuple[float, list]:
    """Close the loop at 1/DT Hz for ``seconds``; returns (time, the commands sent)."""
    now, sent = t0, []
    for _ in range(round(seconds / DT)):
        now += DT
        d = ctl.update(
            Measurement(arm.advance(now), now, arm.gripper.copy() if arm.gripper.size else None), now
        )
        if d.command is not None:
            c = d.command
            sent.append(c)
            if mode == "twist":
                tw = c.twist if frame == "body" else G.to_base_twist(c.pose, c.twist)
                arm.command_twist(tw, frame, now)
            else:
                arm.command_waypoint(c.waypoint, c.due)
            if c.gripper.size:
                arm.command_gripper(c.gripper)
        elif d.stop:
            arm.command_twist(np.zeros(6), "base", now)
        if until is not None and ctl.state == until:
            break
    return now, sent


# ---------------------------------------------------------------------- geometry
def test_geometry_matches_lieskill_lie() -> None:
    rng = np.random.default_rng(0)
    se3 = group_from_spec("se3")
    for _ in range(20):
        q = rng.normal(size=4)
        x = np.concatenate([rng.normal(size=3), q / np.linalg.norm(q)])
        xi = rng.normal(size=6)
        ref = se3.compose(torch.from_numpy(x), se3.exp(torch.from_numpy(0.3 * xi))).numpy()
        got = G.step_body(x, xi, 0.3)
        assert np.allclose(got[:3], ref[:3], atol=1e-12)
        assert G.rotation_angle(got[3:], ref[3:]) < 1e-7
        inv = G.compose(x, G.inverse(x))
        assert np.allclose(inv[:3], 0, atol=1e-12) and G.rotation_angle(inv[3:], [0, 0, 0, 1]) < 1e-7
        # a base-frame twist [R v, R ω] moves the pose as the body twist does (to first order)
        a, b = G.step_base(x, G.to_base_twist(x, xi), 1e-4), G.step_body(x, xi, 1e-4)
        assert np.linalg.norm(a[:3] - b[:3]) < 1e-7 and G.rotation_angle(a[3:], b[3:]) < 1e-7


def test_fake_arm_follows_twists_waypoints_and_pushes() -> None:
    arm = FakeArm(START, command_timeout=0.1)
    arm.advance(0.0)
    arm.command_twist([0.1, 0, 0, 0, 0, 0], "base", 0.0)
    for k in range(1, 11):
        arm.advance(k * 0.01)
    assert arm.pose[0] == pytest.approx(0.71, abs=1e-9)
    arm.advance(0.5)  # no command for 0.4 s > command_timeout: stands still
    assert arm.pose[0] == pytest.approx(0.71, abs=1e-9)
    arm.command_waypoint([0.5, 0.1, 0.3, *_quat_z(0.4)], stamp=0.6)
    arm.advance(0.55)
    assert 0.5 < arm.pose[0] < 0.71
    arm.advance(0.6)
    assert np.allclose(arm.pose[:3], [0.5, 0.1, 0.3]) and G.rotation_angle(arm.pose[3:], _quat_z(0.4)) < 1e-9
    arm.push([0.0, 0.0, 0.1], start=0.6, duration=0.2)
    arm.advance(0.7)
    assert arm.pose[2] == pytest.approx(0.35)
    arm.advance(1.0)
    assert arm.pose[2] == pytest.approx(0.4)


# ---------------------------------------------------------------------- closed loops
def test_point_skill_converges_then_a_moved_target_moves_it_and_a_push_is_recovered(
    point_artifact: Path,
) -> None:
    skill = load_skill(point_artifact)
    ctl = Controller(skill, ControlSettings(rate=1 / DT))
    arm = FakeArm(START)
    assert ctl.start(0.0)[0]
    now, _ = run(ctl, arm, 30.0, until="converged")
    assert ctl.state == "converged"
    assert np.linalg.norm(arm.pose[:3] - skill.target[:3]) < 0.01
    moved = np.array([0.45, 0.25, 0.35, *_quat_z(0.5)])
    assert ctl.set_target(moved) and ctl.target_source == "tf"
    assert not ctl.set_target(moved)  # the same frame again: nothing to do
    now, _ = run(ctl, arm, 2.0, now)  # leaves 'converged', moving to the new target
    now, _ = run(ctl, arm, 30.0, now, until="converged")
    assert ctl.state == "converged"
    dp, da = G.pose_distance(arm.pose, moved)
    assert dp < 0.01 and da < 0.02
    arm.push([0.0, -0.06, 0.0], start=now, duration=0.2)
    now, _ = run(ctl, arm, 0.3, now)
    assert ctl.state == "running" and "moved away" in ctl.reason
    now, _ = run(ctl, arm, 30.0, now, until="converged")
    assert ctl.state == "converged" and G.pose_distance(arm.pose, moved)[0] < 0.01
    assert ctl.set_target(None) and ctl.target_source == "trained"


def test_limit_cycle_is_reached_and_moves_with_its_target(cycle_artifact: Path) -> None:
    skill = load_skill(cycle_artifact)
    ctl = Controller(skill, ControlSettings(rate=1 / DT))
    arm = FakeArm([0.62, 0.05, 0.25, 0.0, 0.0, 0.0, 1.0])
    ctl.start(0.0)
    now, _ = run(ctl, arm, 20.0, frame="body")
    assert ctl.state == "running"  # a cycle never converges
    cd = ctl.cycle_distance()
    assert cd is not None and cd < 0.05
    moved = np.array([0.65, 0.1, 0.25, 0.0, 0.0, 0.0, 1.0])
    ctl.set_target(moved)
    now, _ = run(ctl, arm, 20.0, now, frame="body")
    assert ctl.cycle_distance() < 0.05
    y = skill.retarget(moved).chart(arm.pose)  # the same orbit, about the new centre
    with torch.no_grad():
        assert float(skill.model.lyapunov(torch.as_tensor(y, dtype=torch.float32)[None])[0]) < 0.05


def test_task_switches_with_the_runtime_rule_and_drives_the_gripper_by_waypoints(task_artifact: Path) -> None:
    task = load(task_artifact)
    ctl = Controller(task, ControlSettings(rate=1 / DT))
    assert ctl.tolerance == pytest.approx(0.01)  # the task's last switch tolerance
    arm = FakeArm([0.6, -0.1, 0.4, 0.0, 0.0, 0.0, 1.0], gripper=[0.0])
    ctl.start(0.0)
    seen = set()
    now = 0.0
    for _ in range(60):
        now, _ = run(ctl, arm, 0.5, now, mode="pose")
        seen.add(ctl.skill.name)
        if ctl.state == "converged":
            break
    assert seen == {"approach", "pull"} and ctl.switches == 1 and ctl.state == "converged"
    last = ctl.skills[-1]
    assert np.linalg.norm(arm.pose[:3] - last.target[:3]) < 0.01
    assert arm.gripper[0] == pytest.approx(last.target[7], abs=0.01)


def test_a_task_is_retargeted_rigidly(task_artifact: Path) -> None:
    task = load(task_artifact)
    ctl = Controller(task, ControlSettings(target_skill=0))
    a0, b0 = (s.target[:7] for s in ctl.skills)
    new = np.array([0.2, -0.3, 0.1, *_quat_z(1.0)])
    ctl.set_target(new)
    a1, b1 = (s.target[:7] for s in ctl.skills)
    assert G.pose_distance(a1, new)[0] < 1e-9
    rel0, rel1 = G.compose(G.inverse(a0), b0), G.compose(G.inverse(a1), b1)
    assert np.allclose(rel0[:3], rel1[:3], atol=1e-9) and G.rotation_angle(rel0[3:], rel1[3:]) < 1e-7
    assert [s.target[7] for s in ctl.skills] == [s.target[7] for s in task.skills]  # grippers kept
    with pytest.raises(ConfigError, match="~target_skill"):
        Controller(task, ControlSettings(target_skill=2))


def test_operator_orientation_takes_only_the_position(point_artifact: Path) -> None:
    ctl = Controller(load_skill(point_artifact), ControlSettings(target_orientation="operator"))
    ctl.set_target([0.4, 0.4, 0.2, *_quat_z(2.0)])
    assert np.allclose(ctl.skill.target, operator_frame([0.4, 0.4, 0.2]))


# ---------------------------------------------------------------------- limits
def test_commands_keep_the_lowered_velocity_limits_and_the_acceleration_limits(point_artifact: Path) -> None:
    skill = load_skill(point_artifact)
    s = ControlSettings(rate=1 / DT, acc_linear=0.5, acc_angular=1.0)
    ctl = Controller(skill, s, VelocityLimits(linear=0.05, angular=10.0))
    assert ctl.skill.velocity_limits.linear == 0.05
    assert ctl.skill.velocity_limits.angular == skill.velocity_limits.angular  # never raised
    arm = FakeArm(START)
    ctl.start(0.0)
    _, sent = run(ctl, arm, 3.0)
    tw = np.array([c.twist for c in sent])
    assert np.linalg.norm(tw[:, :3], axis=1).max() <= 0.05 + 1e-9
    dv = np.diff(np.vstack([np.zeros(6), tw]), axis=0)
    assert np.linalg.norm(dv[:, :3], axis=1).max() <= 0.5 * DT * 1.0001
    assert np.linalg.norm(dv[:, 3:], axis=1).max() <= 1.0 * DT * 1.0001
    assert np.linalg.norm(tw[:, :3], axis=1).max() > 0.04  # it did reach the speed limit
    for c in sent[:5]:  # the waypoint is the pose integrated to its due time
        ref = G.step_body(c.pose, c.twist, c.due - c.stamp)
        assert np.allclose(c.waypoint, ref)


# ---------------------------------------------------------------------- stops
def _running(point_artifact: Path, **kw: object) -> tuple[Controller, FakeArm, float]:
    ctl = Controller(load_skill(point_artifact), ControlSettings(rate=1 / DT, **kw))  # type: ignore[arg-type]
    arm = FakeArm(START)
    ctl.start(0.0)
    now, sent = run(ctl, arm, 0.5)
    assert ctl.state == "running" and sent
    return ctl, arm, now


def test_a_stale_pose_stops_with_its_reason(point_artifact: Path) -> None:
    ctl, arm, now = _running(point_artifact, tf_timeout=0.1)
    d = ctl.update(Measurement(arm.pose, now - 0.25), now + 0.01)
    assert (
        d.stop
        and d.command is None
        and ctl.state == "error"
        and "stale" in ctl.reason
        and "0.26" in ctl.reason
    )
    assert ctl.update(Measurement(arm.pose, now + 0.02), now + 0.02) == (None, False)  # stays stopped
    assert ctl.start(now + 0.03)[0]  # until started again


def test_no_pose_nan_and_jumps_stop(point_artifact: Path) -> None:
    ctl, arm, now = _running(point_artifact)
    assert ctl.update(None, now + DT, "no TF base_link → tool0").stop and "no TF" in ctl.reason
    ctl, arm, now = _running(point_artifact)
    bad = arm.pose.copy()
    bad[1] = np.nan
    assert ctl.update(Measurement(bad, now + DT), now + DT).stop and "not finite" in ctl.reason
    ctl, arm, now = _running(point_artifact)
    assert ctl.update(Measurement(np.r_[arm.pose[:3], 0, 0, 0, 0], now + DT), now + DT).stop
    ctl, arm, now = _running(point_artifact, jump_linear=0.05)
    far = arm.pose + np.r_[0.2, 0, 0, 0, 0, 0, 0]
    assert ctl.update(Measurement(far, now + DT), now + DT).stop and "pose jump" in ctl.reason
    ctl, arm, now = _running(point_artifact, jump_angular=0.35)
    turned = np.r_[arm.pose[:3], G.quat_multiply(_quat_z(0.6), arm.pose[3:])]
    assert ctl.update(Measurement(turned, now + DT), now + DT).stop and "pose jump" in ctl.reason


def test_abort_stops_and_start_while_running_is_refused(point_artifact: Path) -> None:
    ctl, arm, now = _running(point_artifact)
    ok, msg = ctl.start(now)
    assert not ok and "already running" in msg
    assert ctl.abort(now) and ctl.state == "aborted" and ctl.reason == "~abort called"
    assert ctl.update(Measurement(arm.pose, now + DT), now + DT) == (None, False)
    assert not ctl.abort(now)


def test_without_hold_it_stops_at_the_target(point_artifact: Path) -> None:
    ctl = Controller(load_skill(point_artifact), ControlSettings(rate=1 / DT, hold=False))
    arm = FakeArm(START)
    ctl.start(0.0)
    now, _ = run(ctl, arm, 30.0, until="converged")
    assert ctl.state == "converged" and not ctl.moving
    assert ctl.update(Measurement(arm.pose, now + DT), now + DT).command is None


def test_the_node_refuses_what_it_cannot_drive(point_artifact: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="~gripper_start"):
        Controller(load_skill(point_artifact), ControlSettings(), gripper_start=[0.1])
    ctl = Controller(load_skill(point_artifact), ControlSettings())
    with pytest.raises(ModelError, match="not a pose"):
        ctl.set_target([0.1, 0.2, np.nan, 0, 0, 0, 1])


def test_the_fast_distance_is_the_runtimes(task_artifact: Path, point_artifact: Path) -> None:
    rng = np.random.default_rng(1)
    for prog in (load(task_artifact), load_skill(point_artifact)):
        ctl = Controller(prog, ControlSettings())
        ctl.set_target([0.3, 0.1, 0.2, *_quat_z(0.7)])
        for i, sk in enumerate(ctl.skills):
            for _ in range(20):
                q = rng.normal(size=4)
                x = np.concatenate([sk.target[:3] + rng.normal(scale=0.2, size=3), q / np.linalg.norm(q)])
                x = sk.state(x, None if not sk.gripper_dims else [rng.uniform(0, 0.1)])
                assert ctl.skill_distance(i, x) == pytest.approx(float(sk.distance(x)), rel=1e-5, abs=1e-6)


# ---------------------------------------------------------------------- the start ramp
def _with_ramp(point_artifact: Path, tau: float) -> Skill:
    base = load_skill(point_artifact)
    model = copy.deepcopy(base.model)
    model.ramp = StartRamp(tau)
    return Skill(base.name, base.manifest, model, base.target, base.dtype)


def _ramp_commands_match(ctl: Controller, sent: list, t_first: float) -> None:
    """The first commands are the runtime's velocity with the ramp's mean over each period."""
    skill = ctl.skill  # the skill as the node runs it (retargeted, when it was)
    for k, c in enumerate(sent[:5]):
        want = skill.velocity(c.pose, t=t_first + k * DT, period=DT).twist
        np.testing.assert_allclose(c.twist, want, rtol=1e-5, atol=1e-9)
    free = np.linalg.norm(skill.velocity(sent[0].pose).twist)
    assert np.linalg.norm(sent[0].twist) < 1e-2 * free  # from rest, not a velocity step


def test_every_start_and_a_new_target_when_held_begin_with_the_skills_ramp(point_artifact: Path) -> None:
    skill = _with_ramp(point_artifact, 0.4)
    ctl = Controller(skill, ControlSettings(rate=1 / DT))
    arm = FakeArm(START)
    assert ctl.start(0.0)[0]
    now, sent = run(ctl, arm, 0.1)
    _ramp_commands_match(ctl, sent, DT)  # the first update comes one period after ~start
    assert ctl.abort(now)
    assert ctl.start(now)[0]  # a new start: the ramp again
    now, sent = run(ctl, arm, 0.1, now)
    _ramp_commands_match(ctl, sent, DT)
    now, _ = run(ctl, arm, 30.0, now, until="converged")
    assert ctl.state == "converged"
    assert ctl.set_target(np.array([0.45, 0.25, 0.35, *_quat_z(0.5)]))  # held at rest: a new motion
    now, sent = run(ctl, arm, 0.1, now)
    _ramp_commands_match(ctl, sent, 0.0)
    # a push while running does not restart it: the commands stay continuous through it
    arm.push([0.0, -0.05, 0.0], start=now, duration=0.1)
    now, sent = run(ctl, arm, 0.3, now)
    steps = [np.linalg.norm(b.twist - a.twist) for a, b in itertools.pairwise(sent)]
    assert max(steps) < 0.5 * max(np.linalg.norm(c.twist) for c in sent)


def test_a_clock_that_goes_back_restarts_the_ramp_instead_of_freezing(point_artifact: Path) -> None:
    skill = _with_ramp(point_artifact, 0.4)
    ctl = Controller(skill, ControlSettings(rate=1 / DT))
    arm = FakeArm(START)
    ctl.start(100.0)
    run(ctl, arm, 0.5, 100.0)
    _, sent = run(ctl, arm, 0.1, 0.0)  # sim time reset
    assert ctl.state == "running" and np.linalg.norm(sent[-1].twist) > 0
