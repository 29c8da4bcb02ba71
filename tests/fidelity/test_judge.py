"""DESIGN "Fidelity": the skill's distance to the demos against the demos' own spread."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lieskill.fidelity import judge as FI
from lieskill.fidelity import metrics as M


def _circle(n: int = 200, z: float = 0.0, r: float = 0.2) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n)
    return np.stack([r * np.cos(t), r * np.sin(t), np.full_like(t, z)], 1)


def _reach(n: int, start: np.ndarray, rate: float = 3.0, dt: float = 0.01) -> np.ndarray:
    """A point-to-point demo decaying from ``start`` to the origin."""
    t = np.arange(n) * dt
    return np.exp(-rate * t)[:, None] * start[None, :]


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.tuples(st.integers(1, 14), st.integers(1, 14)), min_size=1, max_size=5),
    st.integers(1, 3),
    st.integers(0, 2**16),
)
def test_batched_dtw_and_frechet_equal_the_single_pair_definitions(
    sizes: list[tuple[int, int]], d: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    pairs = [(rng.normal(size=(n, d)), rng.normal(size=(m, d))) for n, m in sizes]
    dtw, fr = M.dtw_many(pairs), M.frechet_many(pairs)
    for (a, b), x, y in zip(pairs, dtw, fr, strict=True):
        assert x == pytest.approx(M.dtw_distance(a, b), rel=1e-12, abs=1e-15)
        assert y == pytest.approx(M.frechet_distance(a, b), rel=1e-12, abs=1e-15)


@settings(max_examples=20, deadline=None)
@given(st.integers(2, 5), st.integers(0, 2**16))
def test_pairwise_distances_are_symmetric_as_the_definitions_say(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    demos = [np.cumsum(rng.normal(size=(int(rng.integers(3, 20)), 2)), 0) for _ in range(n)]
    D = FI.pairwise_path_distances(demos, "dtw")
    F = FI.pairwise_path_distances(demos, "frechet")
    lens = np.array([len(x) for x in demos], dtype=float)
    cost = D * lens[:, None]  # the raw DTW cost is symmetric; per sample divides by the demo's length
    off = ~np.eye(n, dtype=bool)
    assert np.allclose(cost[off], cost.T[off], rtol=1e-12)
    assert np.allclose(F[off], F.T[off], rtol=1e-12)
    assert np.isinf(np.diag(D)).all() and np.isinf(np.diag(F)).all()
    assert FI.nearest_other(D) == pytest.approx([D[i][off[i]].min() for i in range(n)])


@settings(max_examples=20, deadline=None)
@given(st.integers(2, 5), st.integers(0, 2**16))
def test_a_rollout_equal_to_its_demo_has_distance_zero_and_is_faithful(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    demos = [_reach(int(rng.integers(30, 80)), rng.uniform(-0.3, 0.3, 3)) for _ in range(n)]
    fid = FI.judge_paths(demos, [d.copy() for d in demos], target=np.zeros(3), dt=0.01)
    for name in ("dtw", "dtw_worst", "frechet", "duration"):
        c = fid.get(name)
        assert c is not None and c.value == pytest.approx(0.0, abs=1e-12), name
        assert c.status == "good", c.sentence()
    end = fid.get("end")
    assert end is not None and end.ratio == pytest.approx(1.0) and end.status == "good"
    assert fid.status == "good" and not fid.failed()


def test_shifted_demos_give_an_exact_spread_and_the_ratio_decides_the_status() -> None:
    # circles 1 cm apart along z (perpendicular to the motion): the nearest other demo is
    # exactly 1 cm away in DTW per sample and in Fréchet, so the spread is 1 cm
    demos = [_circle(z=0.01 * k) for k in range(4)]
    D = FI.pairwise_path_distances(demos)
    assert FI.nearest_other(D) == pytest.approx([0.01] * 4, abs=1e-12)
    for off, status in ((0.005, "good"), (0.01, "good"), (0.015, "warn"), (0.02, "warn"), (0.03, "fail")):
        rolls = [d + np.array([0.0, 0.0, off]) for d in demos]
        for measure in ("dtw", "frechet"):
            c = FI.path_figure(demos, rolls, measure)  # type: ignore[arg-type]
            assert c.reference == pytest.approx(0.01, abs=1e-12)
            assert c.value == pytest.approx(off, abs=1e-12)
            assert c.ratio == pytest.approx(off / 0.01)
            assert c.status == status, (measure, off, c.sentence())
            assert c.note is None


def test_thresholds_are_configurable_and_checked() -> None:
    demos = [_circle(z=0.01 * k) for k in range(3)]
    rolls = [d + np.array([0.0, 0.0, 0.015]) for d in demos]
    assert FI.path_figure(demos, rolls).status == "warn"
    assert FI.path_figure(demos, rolls, thresholds=FI.Thresholds(faithful=1.6, fail=3.0)).status == "good"
    assert FI.path_figure(demos, rolls, thresholds=FI.Thresholds(faithful=0.5, fail=1.2)).status == "fail"
    with pytest.raises(ValueError, match="faithful"):
        FI.Thresholds(faithful=3.0, fail=2.0)
    with pytest.raises(ValueError, match="period"):
        FI.Thresholds(period_good=0.2, period_fail=0.1)


def test_identical_demos_have_no_spread_and_fall_back_to_the_extent() -> None:
    demo = _circle()
    demos = [demo.copy() for _ in range(3)]
    D = FI.pairwise_path_distances(demos)
    assert FI.nearest_other(D) == pytest.approx([0.0] * 3, abs=1e-12)
    extent = FI.motion_extent(demos)
    assert extent == pytest.approx(0.4, rel=1e-3)
    c = FI.path_figure(demos, [d + np.array([0.0, 0.0, 0.01]) for d in demos])
    assert c.reference == pytest.approx(0.05 * extent)
    assert c.note is not None and "spread is below 0.01%" in c.note and "5%" in c.note
    assert c.ratio == pytest.approx(0.01 / (0.05 * extent))


def test_one_demo_falls_back_to_a_share_of_the_extent_and_says_so() -> None:
    demo = _reach(100, np.array([0.3, 0.0, 0.1]))
    fid = FI.judge_paths([demo], [demo + 0.001], dt=0.01, thresholds=FI.Thresholds(fallback_fraction=0.1))
    dtw = fid.get("dtw")
    extent = 0.3 * (1 - math.exp(-3 * 0.99))  # the x range of the demo
    assert FI.motion_extent([demo]) == pytest.approx(extent)
    assert dtw is not None and dtw.reference == pytest.approx(0.1 * extent)
    assert dtw.note is not None and dtw.note.startswith("one demo, no spread")
    assert dtw.status == "good"
    assert "one demo" in dtw.sentence()


def test_a_non_finite_rollout_fails_even_when_the_median_is_fine() -> None:
    demos = [_circle(z=0.01 * k) for k in range(5)]
    rolls = [d.copy() for d in demos]
    rolls[2][40:] = np.nan  # a NaN in one rollout of five: the median alone would pass
    for measure in ("dtw", "frechet"):
        c = FI.path_figure(demos, rolls, measure)  # type: ignore[arg-type]
        assert c.per_demo[2] == math.inf
        assert c.value == pytest.approx(0.0, abs=1e-12)
        assert c.status == "fail" and c.note is not None and "not finite" in c.note
    assert FI.end_figure(demos, rolls, target=np.zeros(3)).status == "fail"


def test_a_slow_skill_fails_the_duration_and_end_figures() -> None:
    rng = np.random.default_rng(3)
    dt, n = 0.01, 200
    demos = [_reach(n, rng.uniform(0.1, 0.3, 3), rate=4.0 + 0.3 * k) for k in range(4)]
    slow = [_reach(2 * n, d[0], rate=1.5) for d in demos]  # the same path, far slower
    fid = FI.judge_paths(demos, slow, target=np.zeros(3), dt=dt)
    dur, end = fid.get("duration"), fid.get("end")
    assert dur is not None and end is not None and fid.get("dtw") is not None
    assert dur.status == "fail" and end.status == "fail", (dur.sentence(), end.sentence())
    assert dur.note is not None and "rollouts arrive in" in dur.note
    # its path is the demos' own: DTW forgives the timing, Fréchet too
    dtw = fid.get("dtw")
    assert dtw is not None and dtw.value < 0.05 * FI.motion_extent(demos)


def test_arrival_time_interpolates_the_crossing() -> None:
    x = np.linspace(1.0, 0.0, 11)[:, None]  # distance 1 − t/10
    t = np.arange(11) * 0.1
    assert FI.arrival_time(x, t, [0.0], 0.25) == pytest.approx(0.75)
    assert FI.arrival_time(x, t, [0.0], -1.0) == math.inf
    assert FI.arrival_time(x, t, [0.0], 2.0) == 0.0


def test_rollouts_must_cover_their_demo() -> None:
    demos = [_circle(50), _circle(60)]
    with pytest.raises(ValueError, match="at least the demo's 60 samples"):
        FI.rollout_distances(demos, [_circle(50), _circle(40)])
    with pytest.raises(ValueError, match="one rollout per demo"):
        FI.rollout_distances(demos, [_circle(50)])
    longer = [np.concatenate([d, np.repeat(d[-1:], 30, 0)]) for d in demos]  # extra samples are ignored
    assert FI.rollout_distances(demos, longer) == pytest.approx([0.0, 0.0], abs=1e-12)


def test_fidelity_serialises_to_json_with_non_finite_as_null() -> None:
    demos = [_circle(z=0.01 * k) for k in range(3)]
    rolls = [d.copy() for d in demos]
    rolls[0][:] = np.inf
    fid = FI.judge_paths(demos, rolls, dt=0.01, duration=False)
    doc = json.loads(json.dumps(fid.to_dict(), allow_nan=False))
    assert doc["status"] == "fail" and doc["thresholds"]["fail"] == 2.0
    assert [f["name"] for f in doc["figures"]] == ["dtw", "dtw_worst", "frechet", "end"]
    assert doc["figures"][0]["per_demo"][0] is None


def test_demos_from_one_start_with_different_timings_set_a_reachable_arrival_reference() -> None:
    start = np.array([0.2, 0.1, 0.0])
    rates = [2.0, 2.02, 3.0, 3.03, 4.0, 4.04]  # three timing pairs: each demo has a near twin
    demos = [_reach(300, start, rate=r) for r in rates]
    one = [_reach(450, start, rate=3.5) for _ in demos]  # one rollout, between the faster pairs
    dur = FI.judge_paths(demos, one, target=np.zeros(3), dt=0.01).get("duration")
    assert dur is not None
    twins = float(np.median(dur.demo_spread))
    td = []
    for d in demos:  # the judge's arrival: within 5 % of the start's distance (or the demo's end)
        rad = max(FI.ARRIVAL_FRACTION * np.linalg.norm(d[0]), np.linalg.norm(d[-1])) * (1 + 1e-12)
        td.append(FI.arrival_time(d, np.arange(len(d)) * 0.01, np.zeros(3), rad))
    nearest = max(abs(a - b) for a, b in zip(td[::2], td[1::2], strict=True))  # each twin pair
    assert nearest > 0 and dur.reference > 5 * nearest
    assert twins == pytest.approx(dur.reference)
    # near the best one rollout can do: no failure (against the twins' 0.01 s it would be 14×)
    assert dur.ratio < 1.2 and dur.status != "fail", dur.sentence()
    assert dur.note is not None and "start together" in dur.note
    # the same timings from separate starts: each demo's nearest other stays the reference
    apart = [_reach(300, start * (1 + k), rate=r) for k, r in enumerate(rates)]
    d2 = FI.judge_paths(apart, [d.copy() for d in apart], target=np.zeros(3), dt=0.01).get("duration")
    assert d2 is not None and d2.note is not None and "start together" not in d2.note


def test_one_start_that_goes_elsewhere_fails_the_worst_start_not_the_median() -> None:
    """Five demos close together; four rollouts follow theirs, one goes down another route."""
    rng = np.random.default_rng(3)
    demos = [_reach(120, np.array([0.3, 0.2, 0.0]) + rng.normal(0, 0.004, 3)) for _ in range(5)]
    rolls = [d.copy() for d in demos]
    t = np.linspace(0, np.pi, 120)[:, None]
    rolls[3] = demos[3] + 0.05 * np.sin(t) * np.array([[0.0, 0.0, 1.0]])  # a 5 cm detour, same ends
    fid = FI.judge_paths(demos, rolls, target=np.zeros(3), dt=0.01, duration=False)
    dtw, worst = fid.get("dtw"), fid.get("dtw_worst")
    assert dtw is not None and worst is not None
    assert dtw.status == "good" and worst.status == "fail" and fid.status == "fail"
    assert worst.reference == dtw.reference and worst.value == max(dtw.per_demo)
    assert worst.note is not None and "demo 3's start" in worst.note
    assert "worst start's DTW per sample" in worst.sentence()


@settings(max_examples=20, deadline=None)
@given(st.integers(1, 6), st.integers(0, 2**16))
def test_the_worst_start_is_never_better_than_the_median(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    demos = [_reach(int(rng.integers(20, 60)), rng.uniform(-0.3, 0.3, 3)) for _ in range(n)]
    rolls = [d + rng.normal(0, rng.uniform(0, 0.05), d.shape) for d in demos]
    if rng.uniform() < 0.3:
        rolls[int(rng.integers(n))][-1] = np.nan  # a rollout that is not finite fails both
    fid = FI.judge_paths(demos, rolls, target=np.zeros(3), dt=0.01)
    dtw, worst = fid.get("dtw"), fid.get("dtw_worst")
    assert dtw is not None and worst is not None
    assert worst.value >= dtw.value and worst.ratio >= dtw.ratio
    order = {"good": 0, "warn": 1, "fail": 2}
    assert order[worst.status] >= order[dtw.status]
    if not np.isfinite(dtw.per_demo).all():
        assert worst.status == "fail" and math.isinf(worst.value)
