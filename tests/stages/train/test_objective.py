import math

import numpy as np
import pytest
import torch
from train_data import r2_field

from lieskill.skill import StableVectorField
from lieskill.stages.train.objective import Objective, build_windows, latent_flow, window_losses


@pytest.fixture(autouse=True)
def _float64():
    prev, threads = torch.get_default_dtype(), torch.get_num_threads()
    torch.set_default_dtype(torch.float64)
    torch.set_num_threads(1)  # tiny batched solves: extra threads only wait on a busy machine
    yield
    torch.set_default_dtype(prev)
    torch.set_num_threads(threads)


def _own_demos(net: StableVectorField, starts: np.ndarray, dt: float, n: int) -> tuple[np.ndarray, ...]:
    """The field's own trajectories (fine RK4 in the chart) and velocities: demos it reproduces exactly."""
    y = torch.as_tensor(starts)
    ys, vs = [], []
    h = dt / 8
    with torch.no_grad():
        for _ in range(n):
            ys.append(y.clone())
            vs.append(net(y))
            for _ in range(8):
                k1 = net(y)
                k2 = net(y + 0.5 * h * k1)
                k3 = net(y + 0.5 * h * k2)
                k4 = net(y + h * k3)
                y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    Y = torch.stack(ys, 1).numpy()  # (demos, n, m)
    V = torch.stack(vs, 1).numpy()
    return Y.reshape(-1, Y.shape[-1]), V.reshape(-1, V.shape[-1])


def test_windows_stay_inside_their_demo_and_mask_past_its_end():
    slices = [np.arange(0, 30), np.arange(30, 45)]
    w = build_windows(slices, dt=0.1, horizon_s=0.8, n_targets=4)
    np.testing.assert_allclose(w.tau.numpy(), np.tile([0.2, 0.4, 0.6, 0.8], (43, 1)), rtol=1e-6)
    assert w.start.shape[0] == 29 + 14  # every sample but the last starts a window
    for s, t, m in zip(w.start.numpy(), w.targets.numpy(), w.mask.numpy(), strict=True):
        demo = 0 if s < 30 else 1
        lo, hi = (0, 30) if demo == 0 else (30, 45)
        assert np.all((t >= lo) & (t < hi))
        for k in range(4):
            inside = s + 2 * (k + 1) < hi
            assert m[k] == (1.0 if inside else 0.0)
            assert t[k] == (s + 2 * (k + 1) if inside else hi - 1)


def test_windows_to_the_end_reach_the_demos_last_sample():
    slices = [np.arange(0, 30), np.arange(30, 45)]
    w = build_windows(slices, dt=0.1, horizon_s=0.8, n_targets=4, mode="to_end", rate=2.0)
    t, m = w.targets.numpy(), w.mask.numpy()
    for s, tt, mm, tau in zip(w.start.numpy(), t, m, w.tau.numpy(), strict=True):
        end = 29 if s < 30 else 44
        assert tt[-1] == end  # every window ends at its demo's last sample
        np.testing.assert_allclose(tau, (tt - s) * 0.1, rtol=1e-6)
        assert np.all(np.diff(tt) >= 0)
        # repeated targets (windows near the end) count once
        assert mm.sum() == len(set(tt.tolist()))
    np.testing.assert_allclose(w.weight.numpy(), m * 4.0)


def test_latent_flow_of_the_linear_primitive_is_exponential_decay():
    net = r2_field("linear", rate=0.7)
    z0 = torch.randn(5, 2)
    z = latent_flow(net.primitive, z0, torch.tensor([[0.25, 0.5, 0.75, 1.0]]).expand(5, 4), substeps=2)
    for k in range(4):
        exact = z0 * math.exp(-0.7 * 0.25 * (k + 1))
        torch.testing.assert_close(z[:, k], exact, atol=1e-6, rtol=1e-6)


@pytest.mark.parametrize("primitive", ["linear", "tanh"])
def test_trajectory_term_vanishes_on_the_fields_own_trajectories(primitive):
    net = r2_field(primitive, rate=0.8)
    dt, n = 0.05, 40
    starts = np.array([[0.6, -0.4], [-0.5, 0.7], [0.9, 0.9]])
    Y, V = _own_demos(net, starts, dt, n)
    slices = [np.arange(i * n, (i + 1) * n) for i in range(3)]
    win = build_windows(slices, dt, horizon_s=0.5, n_targets=5)
    u = torch.as_tensor(Y) / net.scale
    ud = torch.as_tensor(V) / net.scale
    sel = torch.arange(win.start.shape[0])
    with torch.no_grad():
        vel, traj = window_losses(net, u, ud, win, sel, substeps=4)
    assert float(vel) < 1e-12
    assert float(traj) < 1e-8

    # the same paths run 30 % slower: every velocity is off, and the trajectory term sees the drift
    slow = torch.as_tensor(Y) / net.scale
    slices_slow = slices
    win_slow = build_windows(slices_slow, dt / 0.7, horizon_s=0.5 / 0.7, n_targets=5)
    with torch.no_grad():
        _, traj_slow = window_losses(net, slow, 0.7 * ud, win_slow, torch.arange(win_slow.start.shape[0]))
    assert float(traj_slow) > 1e3 * float(traj) + 1e-4


def test_objective_without_the_trajectory_term_is_the_velocity_regression():
    net = r2_field("tanh")
    rng = np.random.default_rng(0)
    Y = torch.as_tensor(rng.normal(size=(50, 2)))
    V = torch.as_tensor(rng.normal(size=(50, 2)))
    idx = np.arange(10, 50, dtype=np.int64)
    obj = Objective(net, Y, V, idx, np.zeros(50, dtype=np.int64), 0.1, 0.0, 1.0, 4, batch_size=16)
    assert obj.size == 40 and obj.batch == 16 and obj.windows is None
    with torch.no_grad():
        err = (V[10:] - net(Y[10:])) / net.scale
        want = float((err * err).sum(-1).mean())
        assert obj.evaluate(net) == pytest.approx(want, rel=1e-12)
    batches = obj.batches(torch.Generator().manual_seed(0))
    assert sorted(torch.cat(batches).tolist()) == list(range(40))
    assert [b.shape[0] for b in batches] == [16, 16, 8]


def test_objective_with_the_trajectory_term_batches_windows_at_the_velocity_terms_cost():
    net = r2_field("tanh")
    rng = np.random.default_rng(1)
    Y = torch.as_tensor(rng.normal(size=(60, 2)))
    V = torch.as_tensor(rng.normal(size=(60, 2)))
    di = np.repeat([0, 1, 2], 20).astype(np.int64)
    obj = Objective(net, Y, V, np.arange(60, dtype=np.int64), di, 0.1, 1.0, 0.4, 4, batch_size=50)
    assert obj.windows is not None
    assert obj.batch == 10  # 50 evaluations / (1 start + 4 targets)
    assert obj.size == 3 * 19
    loss = obj.loss(net, torch.arange(10))
    loss.backward()
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)
    assert math.isfinite(obj.evaluate(net))
