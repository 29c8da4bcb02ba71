"""The least RMSE a deterministic skill can have on demos that share a start."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from lieskill.fidelity import floor as FL
from lieskill.fidelity import metrics as M


def _ramp(n: int, delay: int, length: int = 60) -> np.ndarray:
    """A 2-D path that waits ``delay`` samples at the origin, then moves to (1, 1) in ``n`` samples."""
    s = np.clip((np.arange(length) - delay) / n, 0.0, 1.0)
    return np.stack([s, s**2], axis=1)


def _mean_rmse(c: np.ndarray, demos: list[np.ndarray]) -> float:
    return float(np.mean([M.rmse_pos(c[: len(d)], d) for d in demos]))


def test_demos_with_one_start_and_different_timings_have_a_floor_far_above_their_spread() -> None:
    demos = [_ramp(20, delay) for delay in (0, 2, 4, 12, 14, 16)]
    spread = M.rmse_spread(demos)
    floor = FL.rmse_floor(demos, tol=1e-6)
    # each demo has a near twin (2 samples apart), but one path cannot follow both timing groups
    assert floor.mean() > 2 * spread.mean()
    # no path does better: the floor is the minimum of a convex function (checked numerically)
    c = FL.common_path(demos)
    x0 = np.tile(c.mean(0), len(c))
    res = minimize(lambda x: _mean_rmse(x.reshape(c.shape), demos), x0, method="Powell")
    assert floor.mean() <= res.fun + 1e-6
    assert floor.mean() == pytest.approx(_mean_rmse(c, demos))
    # and every demo taken as the rollout is worse
    assert all(_mean_rmse(d, demos) >= floor.mean() for d in demos)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 6))
def test_the_common_path_is_a_minimum(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    demos = [np.cumsum(rng.normal(size=(int(rng.integers(5, 30)), 3)), axis=0) for _ in range(n)]
    for d in demos:
        d -= d[0]
    c = FL.common_path(demos)
    assert c.shape == (max(len(d) for d in demos), 3)
    best = _mean_rmse(c, demos)
    for _ in range(20):  # convex: no small step goes lower
        step = rng.normal(size=c.shape) * 10 ** rng.uniform(-4, -1)
        assert _mean_rmse(c + step, demos) >= best - 1e-9 * max(best, 1.0)


def test_identical_demos_and_separate_starts_have_no_floor() -> None:
    a = _ramp(20, 5)
    assert FL.rmse_floor([a, a.copy(), a.copy()], tol=1e-6) == pytest.approx(0.0, abs=1e-12)
    # different timings from starts 10 apart: each start is its own, so no floor
    assert FL.rmse_floor([a, _ramp(20, 15) + 10.0, a - 10.0], tol=1.0) == pytest.approx(0.0)
    assert FL.rmse_floor([], tol=1.0).shape == (0,)
    with pytest.raises(ValueError, match="at least one demo"):
        FL.common_path([])


def test_starts_are_grouped_by_single_linkage() -> None:
    starts = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [5.0, 0.0]])
    groups = sorted(sorted(g) for g in FL.start_groups(starts, tol=0.6))
    assert groups == [[0, 1, 2], [3]]  # 0 and 2 are 1.0 apart, joined through 1
    assert FL.start_groups(np.zeros((0, 2)), 1.0) == []


def test_a_longer_demo_alone_sets_the_path_past_the_others_ends() -> None:
    long, short = _ramp(40, 0, length=80), _ramp(10, 0, length=30)
    c = FL.common_path([long, short])
    np.testing.assert_allclose(c[30:], long[30:], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0.0, 10.0), min_size=2, max_size=15))
def test_the_arrival_floor_is_the_least_median_error_of_one_arrival_time(times: list[float]) -> None:
    t = np.array(times)
    starts = np.zeros((len(t), 3))  # one shared start
    floor = FL.arrival_floor(t, starts, tol=1e-9)
    best = float(np.median(floor))
    grid = np.concatenate([t, (t[:, None] + t[None, :]).ravel() / 2])  # where the minimum can lie
    lowest = min(float(np.median(np.abs(t - g))) for g in grid)
    if len(t) % 2:
        assert best == pytest.approx(lowest, abs=1e-12)
    else:  # numpy's median averages two deviations: the shorth's half width bounds it from above
        assert lowest - 1e-12 <= best <= 0.5 * float(np.ptp(t)) + 1e-12


def test_demos_that_start_apart_have_no_arrival_floor() -> None:
    t = np.array([1.0, 2.0, 5.0])
    starts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert FL.arrival_floor(t, starts, tol=0.5) == pytest.approx([0.0, 0.0, 0.0])
    both = FL.arrival_floor(t, starts, tol=1.0)  # chained into one group
    assert np.median(both) == pytest.approx(0.5)  # T* = 1.5: |1.5 − 1|, |1.5 − 2|, |1.5 − 5|
