"""Metric definitions on trajectories with known answers (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

from lieskill.fidelity import metrics as M


def _circle(n: int = 400) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n)
    return np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], 1)


def _brute(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    c = M.pairwise_distances(a, b)
    n, m = c.shape
    D = np.full((n + 1, m + 1), np.inf)
    F = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = F[0, 0] = 0.0
    for i in range(n):
        for j in range(m):
            D[i + 1, j + 1] = c[i, j] + min(D[i, j], D[i + 1, j], D[i, j + 1])
            F[i + 1, j + 1] = max(c[i, j], min(F[i, j], F[i + 1, j], F[i, j + 1]))
    return float(D[n, m] / m), float(F[n, m])


def test_shifted_copy_dtw_frechet_rmse_final_equal_the_shift() -> None:
    demo = _circle()
    shift = np.array([0.0, 0.0, 0.03])  # perpendicular to the motion: no warp can do better
    roll = demo + shift
    assert M.dtw_distance(roll, demo) == pytest.approx(0.03, abs=1e-9)
    assert M.frechet_distance(roll, demo) == pytest.approx(0.03, abs=1e-9)
    assert M.rmse_pos(roll, demo) == pytest.approx(0.03, abs=1e-12)
    assert M.final_pos_err(roll, demo) == pytest.approx(0.03, abs=1e-12)


def test_time_shift_is_forgiven_by_dtw_not_by_rmse() -> None:
    path = _circle(401)
    late = np.concatenate([np.repeat(path[:1], 20, 0), path])  # same path, 20 samples late
    demo = np.concatenate([path, np.repeat(path[-1:], 20, 0)])
    assert M.dtw_distance(late, demo) < 1e-9
    assert M.frechet_distance(late, demo) < 1e-9
    assert M.rmse_pos(late, demo) > 0.1


def test_dtw_frechet_match_the_recurrences_on_random_paths() -> None:
    rng = np.random.default_rng(1)
    for n, m in [(1, 1), (1, 5), (7, 3), (12, 12), (9, 20)]:
        a, b = rng.normal(size=(n, 3)), rng.normal(size=(m, 3))
        dtw, fr = _brute(a, b)
        assert M.dtw_distance(a, b) == pytest.approx(dtw, rel=1e-12)
        assert M.frechet_distance(a, b) == pytest.approx(fr, rel=1e-12)


def _quat_z(angle: np.ndarray) -> np.ndarray:
    return np.stack([0 * angle, 0 * angle, np.sin(angle / 2), np.cos(angle / 2)], -1)


def test_rotation_metrics_constant_offset_and_sign_invariance() -> None:
    t = np.linspace(0.0, 1.0, 50)
    demo = _quat_z(t)
    roll = _quat_z(t + 0.2)
    assert M.rmse_rot(roll, demo) == pytest.approx(0.2, abs=1e-12)
    assert M.final_rot_err(roll, demo) == pytest.approx(0.2, abs=1e-12)
    assert M.rmse_rot(-demo, demo) == pytest.approx(0.0, abs=1e-7)  # q and −q: one rotation
    assert M.quat_angle(_quat_z(np.array(0.0)), _quat_z(np.array(np.pi)))[()] == pytest.approx(np.pi)
    assert M.quat_angle(_quat_z(np.array(0.0)), _quat_z(np.array(1e-7)))[()] == pytest.approx(1e-7, rel=1e-6)


def test_averages_skip_metrics_that_do_not_apply() -> None:
    rows = [
        {"rmse_pos_m": 1.0, "rmse_rot_rad": None},
        {"rmse_pos_m": 3.0, "rmse_rot_rad": None},
    ]
    avg = M.average_metrics(rows)
    assert avg["rmse_pos_m"] == 2.0
    assert avg["rmse_rot_rad"] is None


def test_cycle_metrics_of_a_scaled_lifted_cycle() -> None:
    dt = 0.01
    t = np.arange(0, 12.0, dt)  # period 2 s, six revolutions
    ph = np.pi * t
    demo = np.stack([0.2 * np.cos(ph), 0.1 * np.sin(ph), 0 * ph], 1)
    frame = M.CycleFrame.fit(demo)
    roll = np.stack([0.21 * np.cos(ph / 1.25), 0.105 * np.sin(ph / 1.25), 0 * ph + 0.004], 1)
    out = M.cycle_metrics([roll], [demo], frame, dt)
    assert out["demo_cycle_period_s"] == pytest.approx(2.0, rel=1e-3)
    assert out["cycle_period_s"] == pytest.approx(2.5, rel=1e-3)
    assert out["cycle_height_dev_m"] == pytest.approx(0.004, rel=1e-6)
    # radius 5 % larger at every phase: error = 5 % of the mean radius (up to the bin width)
    r = np.hypot(demo[:, 0], demo[:, 1]).mean()
    assert out["cycle_radius_err_m"] == pytest.approx(0.05 * r, rel=0.15)


def test_dtw_is_fast_for_thousand_sample_demos() -> None:
    import time

    a = _circle(1000)
    t0 = time.perf_counter()
    M.dtw_distance(a + 0.01, a)
    M.frechet_distance(a + 0.01, a)
    assert time.perf_counter() - t0 < 5.0  # generous: a behaviour check, not a benchmark


def test_rmse_spread_is_the_nearest_other_demos_index_aligned_rmse() -> None:
    t = np.linspace(0.0, 1.0, 50)[:, None]
    a = np.hstack([t, np.zeros_like(t)])
    b = a + np.array([0.0, 0.3])  # 0.3 away at every sample
    c = a + np.array([0.0, 0.1])
    spread = M.rmse_spread([a, b, c])
    assert spread == pytest.approx([0.1, 0.2, 0.1])
    # a shorter demo is held at its last sample past its end, as an arrived rollout stays
    short = a[:25]
    got = M.rmse_spread([a, short])
    held = np.vstack([short, np.repeat(short[-1:], 25, 0)])
    assert got[0] == pytest.approx(M.rmse_pos(held, a))
    assert got[1] == pytest.approx(0.0)
    assert np.isnan(M.rmse_spread([a])).all()
