"""Skill.velocity/step/rollout/retarget and Task switching through loaded artifacts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from lieskill.errors import ModelError
from lieskill.lie import group_from_spec, quat_to_matrix
from lieskill.runtime import Skill, Task, VelocityLimits, load_skill, load_task, operator_frame
from lieskill.skill import GroupField
from lieskill.stages.train import load_trained


def _starts(n: int, seed: int = 0) -> np.ndarray:
    g = group_from_spec("se3")
    rng = np.random.default_rng(seed)
    v = np.concatenate([rng.uniform(-0.3, 0.3, (n, 3)), rng.uniform(-1.0, 1.0, (n, 3))], axis=1)
    x_h = torch.tensor([0.5, 0.1, 0.3, 0.0, 0.0, 0.0, 1.0], dtype=torch.float64)
    return g.exp_at(torch.from_numpy(v), x_h).numpy()


def _reference(artifact: Path, dtype: torch.dtype) -> GroupField:
    _, net = load_trained(artifact.parent.parent / "skills" / artifact.name)
    net = net.to(dtype)
    g = group_from_spec("se3", chart="decoupled")
    x_h = torch.tensor([0.5, 0.1, 0.3, 0.0, 0.0, 0.0, 1.0], dtype=dtype)
    return GroupField(g, x_h, net)


@pytest.mark.parametrize("which", ["folder", "zip"])
def test_velocity_matches_trained_model(skill_artifact: Path, which: str) -> None:
    path = skill_artifact if which == "folder" else skill_artifact.with_name("reach.lieskill")
    x = _starts(64)
    ref64 = _reference(skill_artifact, torch.float64).twist(torch.from_numpy(x)).detach().numpy()
    # the field itself (the limits' scaling has its own tests in test_inputs.py)
    sk64 = load_skill(path, dtype=torch.float64).with_velocity_limits(VelocityLimits())
    v = sk64.velocity(x)
    assert v.twist.shape == (64, 6) and v.gripper.shape == (64, 0)
    np.testing.assert_allclose(v.twist, ref64, rtol=0, atol=1e-6)
    # the float32 control path agrees with the float32 module
    ref32 = _reference(skill_artifact, torch.float32).twist(torch.from_numpy(x).float()).detach().numpy()
    v32 = load_skill(path).with_velocity_limits(VelocityLimits()).velocity(x).twist
    np.testing.assert_allclose(v32, ref32, rtol=0, atol=1e-5 * max(1.0, float(np.abs(ref32).max())))


def test_single_and_batched_shapes(skill_artifact: Path) -> None:
    sk = load_skill(skill_artifact, dtype=torch.float64)
    x = _starts(6).reshape(2, 3, 7)
    vb = sk.velocity(x).twist
    assert vb.shape == (2, 3, 6)
    np.testing.assert_allclose(sk.velocity(x[1, 2]).twist, vb[1, 2], atol=1e-12)
    assert sk.step(x, 0.01).shape == (2, 3, 7)
    assert sk.rollout(x, 0.01, 4).desired.shape == (5, 2, 3, 7)
    with pytest.raises(ModelError, match="7 numbers"):
        sk.velocity([0.0, 0.0, 0.0])
    with pytest.raises(ModelError, match="finite"):
        sk.velocity([np.nan, 0, 0, 0, 0, 0, 1])


def test_step_is_the_group_euler_step(skill_artifact: Path) -> None:
    sk = load_skill(skill_artifact, dtype=torch.float64).with_velocity_limits(VelocityLimits())
    gf = _reference(skill_artifact, torch.float64)
    x = _starts(8, seed=3)
    np.testing.assert_allclose(
        sk.step(x, 0.02), gf.step(torch.from_numpy(x), 0.02).detach().numpy(), atol=1e-6
    )


def test_rollout_converges_and_modes(skill_artifact: Path) -> None:
    sk = load_skill(skill_artifact, dtype=torch.float64)
    x0 = _starts(5, seed=4)
    r = sk.rollout(x0, 0.05, 600)
    d = sk.distance(r.desired[-1])
    assert (d < 1e-2).all(), d
    np.testing.assert_array_equal(r.desired, r.measured)
    # a push at t = 100: reactive corrects from the pushed state, open loop ignores it
    push = np.array([0.15, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])

    def disturb(t: int, x: np.ndarray) -> np.ndarray:
        return x + push if t == 100 else x

    ol = sk.rollout(x0[0], 0.05, 300, mode="open_loop", disturbance=disturb)
    re = sk.rollout(x0[0], 0.05, 300, mode="reactive", disturbance=disturb)
    base = sk.rollout(x0[0], 0.05, 300)
    np.testing.assert_allclose(ol.desired, base.desired, atol=1e-12)
    assert np.abs(re.desired[101] - base.desired[101]).max() > 0.05
    assert sk.distance(re.desired[-1]) < 2e-2
    with pytest.raises(ModelError, match="mode"):
        sk.rollout(x0, 0.05, 3, mode="sideways")  # type: ignore[arg-type]


def test_retarget_moves_the_converged_pose(skill_artifact: Path) -> None:
    sk = load_skill(skill_artifact, dtype=torch.float64)
    new = np.array([0.2, -0.3, 0.6, *np.array([0.0, 0.0, np.sin(0.4), np.cos(0.4)])])
    moved = sk.retarget(new)
    assert isinstance(moved, Skill) and moved.compiled is sk.compiled
    np.testing.assert_allclose(sk.target, [0.5, 0.1, 0.3, 0, 0, 0, 1], atol=1e-12)  # original unchanged
    end = moved.rollout(_starts(4, seed=5), 0.05, 600).desired[-1]
    assert (moved.distance(end) < 1e-2).all()
    np.testing.assert_allclose(end[:, :3], np.broadcast_to(new[:3], (4, 3)), atol=1e-2)
    # expressed in the target frame: a start carried rigidly gives the carried trajectory
    g = group_from_spec("se3")
    old_h, new_h = torch.from_numpy(sk.target), torch.from_numpy(moved.target)
    carry = g.compose(new_h, g.inverse(old_h))
    x0 = _starts(1, seed=6)[0]
    a = sk.rollout(x0, 0.05, 50).desired
    b = moved.rollout(g.compose(carry, torch.from_numpy(x0)).numpy(), 0.05, 50).desired
    np.testing.assert_allclose(b, g.compose(carry, torch.from_numpy(a)).numpy(), atol=1e-6)


def test_operator_frame_z_up_x_away_from_robot() -> None:
    pose = operator_frame([0.0, 0.8, 0.2])
    R = quat_to_matrix(torch.from_numpy(pose[3:])).numpy()
    np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(R[:, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(pose[:3], [0.0, 0.8, 0.2])
    np.testing.assert_allclose(
        quat_to_matrix(torch.from_numpy(operator_frame([0, 0, 1])[3:])), np.eye(3), atol=1e-12
    )


def test_retarget_to_a_picked_point(skill_artifact: Path) -> None:
    sk = load_skill(skill_artifact, dtype=torch.float64)
    moved = sk.retarget([0.6, 0.4, 0.1])
    np.testing.assert_allclose(moved.target, operator_frame([0.6, 0.4, 0.1]), atol=1e-12)
    behind = sk.retarget([0.6, 0.4, 0.1], robot=[1.0, 0.4, 0.0])  # robot on the +x side: x points to -x
    R = quat_to_matrix(torch.from_numpy(behind.target[3:])).numpy()
    np.testing.assert_allclose(R[:, 0], [-1, 0, 0], atol=1e-12)


def test_task_switches_skills(task_artifact: Path) -> None:
    task = load_task(task_artifact, dtype=torch.float64)
    assert isinstance(task, Task) and [s.name for s in task.skills] == ["approach", "pull"]
    assert task.tolerances == [0.02, 0.01]
    a, b = task.skills
    start = np.array([0.7, -0.1, 0.45, 0.0, 0.0, 0.0, 1.0, 0.05])
    r = task.rollout(start, 0.05, 800)
    act = r.active
    assert act[0] == 0 and act[-1] == 1
    switch = int(np.argmax(act == 1))
    assert (np.diff(act) >= 0).all()  # never switches back
    # it switched where the first skill had converged, and ended at the second target
    assert a.distance(r.desired[switch]) <= 0.02 + 1e-9
    assert b.distance(r.desired[-1]) < 1e-2
    np.testing.assert_allclose(r.desired[-1][7], 0.0, atol=1e-2)  # the gripper closed to pull's target
    # batched starts switch independently
    rb = task.rollout(np.stack([start, b.target]), 0.05, 10)
    assert rb.active[0].tolist() == [0, 0] and rb.active.shape == (11, 2)


def test_gripper_velocity(task_artifact: Path) -> None:
    a = load_task(task_artifact, dtype=torch.float64).skills[0]
    pose = np.array([0.6, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0])
    v_open = a.velocity(pose, gripper=0.0)
    assert v_open.twist.shape == (6,) and v_open.gripper.shape == (1,)
    assert v_open.gripper[0] > 0  # opens towards the target's 0.08
    default = a.velocity(pose)  # default gripper: the target's value
    np.testing.assert_allclose(default.gripper, a.velocity(pose, gripper=0.08).gripper, atol=1e-12)


@pytest.mark.parametrize("k", [0, 1])
def test_fast_chart_matches_the_group(k: int) -> None:
    from lieskill.runtime.fastchart import DecoupledChart

    g = group_from_spec("se3xr1" if k else "se3", chart="decoupled")
    rng = np.random.default_rng(k)
    x_h = g.random((), generator=torch.Generator().manual_seed(k))
    xs = g.random((200,), generator=torch.Generator().manual_seed(10 + k))
    # include a tiny and a nearly-π relative rotation
    v = torch.zeros(2, g.dim, dtype=torch.float64)
    v[0, 3] = 1e-9
    v[1, 3:6] = torch.tensor([0.0, 0.0, np.pi - 1e-4])
    xs = torch.cat([xs, g.exp_at(v, x_h)])
    yd = torch.from_numpy(rng.standard_normal((xs.shape[0], g.dim)))
    fc = DecoupledChart(x_h.numpy())
    y, R = fc.chart(xs.numpy())
    y_ref = g.log_at(xs, x_h)
    np.testing.assert_allclose(y, y_ref.numpy(), atol=1e-9)
    np.testing.assert_allclose(fc.to_body(y, yd.numpy(), R), g.chart_to_body(y_ref, yd).numpy(), atol=1e-9)
    for i in (0, 5, 200, 201):
        y1, R1 = fc.chart1(xs[i].tolist())
        np.testing.assert_allclose(y1, y_ref[i].numpy(), atol=1e-9)
        np.testing.assert_allclose(
            fc.to_body1(y1, yd[i].tolist(), R1), g.chart_to_body(y_ref[i], yd[i]).numpy(), atol=1e-9
        )


def test_r2_skill_through_the_generic_path(tmp_path: Path) -> None:
    from artifact_factory import packaged, r2_skill_data

    data = r2_skill_data()
    art = packaged(tmp_path, data)
    sk = load_skill(art.with_name("plane.lieskill"), dtype=torch.float64)
    assert sk.state_dim == 2 and sk.gripper_dims == 0
    _, net = load_trained(tmp_path / "skills" / "plane")
    x = data.states[::7] + data.target
    ref = GroupField(group_from_spec("r2"), torch.tensor(data.target), net.double()).twist(
        torch.from_numpy(x)
    )
    np.testing.assert_allclose(sk.velocity(x).twist, ref.detach().numpy(), atol=1e-6)
    end = sk.rollout(x[:3], 0.05, 400).desired[-1]
    np.testing.assert_allclose(end, np.broadcast_to(data.target, (3, 2)), atol=1e-2)
    with pytest.raises(ModelError, match="no gripper"):
        sk.velocity(x[0], gripper=0.1)
