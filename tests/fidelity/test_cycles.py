"""Limit-cycle fidelity: period from recurrence, radius, plane, phase-free shape, the centre."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lieskill.fidelity import cycles as C

DT = 0.01


def _oval(
    t: np.ndarray,
    period: float,
    a: float = 0.12,
    b: float = 0.06,
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0),
    phase: float = 0.0,
    approach: float = 0.0,
    direction: int = 1,
) -> np.ndarray:
    """An oval in the xy plane, entered by a spiral decaying from ``approach`` m off it."""
    ph = phase + direction * 2 * np.pi * t / period
    grow = 1 + approach * np.exp(-3.0 * t) / a
    x = centre[0] + a * grow * np.cos(ph)
    y = centre[1] + b * grow * np.sin(ph)
    return np.stack([x, y, np.full_like(t, centre[2]) + 0.05 * np.exp(-3.0 * t) * approach], 1)


def _demos(periods: list[float], seconds: float = 8.0, seed: int = 0, **kw: float) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, DT)
    out = []
    for p in periods:
        d = _oval(t, p, phase=rng.uniform(0, 2 * np.pi), approach=0.1, **kw)  # type: ignore[arg-type]
        out.append(d + rng.normal(scale=0.0005, size=d.shape))
    return out


def _rollouts(
    demos: list[np.ndarray], period: float, extra_periods: float = 6.0, **kw: float
) -> list[np.ndarray]:
    """Rollouts from each demo start: the demo's length plus ``extra_periods`` demo periods."""
    out = []
    for d in demos:
        t = np.arange(len(d) + round(extra_periods * 2.5 / DT)) * DT
        out.append(_oval(t, period, approach=0.1, **kw))  # type: ignore[arg-type]
    return out


@settings(max_examples=20, deadline=None)
@given(st.floats(0.8, 3.0), st.floats(0.0, 2 * np.pi), st.sampled_from([1, -1]))
def test_recurrence_period_of_an_oval_with_an_approach(period: float, phase: float, direction: int) -> None:
    t = np.arange(0.0, 4 * period + 2.0, DT)
    x = _oval(t, period, phase=phase, approach=0.1, direction=direction)
    assert C.recurrence_period(x, DT) == pytest.approx(period, rel=0.01)
    assert C.demo_period(x, DT) == pytest.approx(period, rel=0.01)


def test_no_period_for_paths_that_do_not_recur() -> None:
    t = np.arange(0.0, 5.0, DT)
    line = np.stack([t, 0 * t], 1)
    assert C.recurrence_period(line, DT) is None
    assert C.recurrence_period(np.zeros((300, 2)), DT) is None  # a point: never leaves
    assert C.recurrence_period(np.full((300, 2), np.nan), DT) is None


def test_a_figure_with_twice_the_period_is_measured_as_twice() -> None:
    t = np.arange(0.0, 20.0, DT)
    x = _oval(t, 4.0)
    assert C.recurrence_period(x, DT, window=round(2.0 / DT)) == pytest.approx(4.0, rel=0.01)


def test_amplitude_tilt_and_winding_of_known_loops() -> None:
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    circ = np.stack([0.1 * np.cos(t), 0.1 * np.sin(t), 0 * t], 1)
    assert C.amplitude(circ) == pytest.approx(0.1, rel=1e-3)
    ang = 0.3
    rot = np.array([[1, 0, 0], [0, np.cos(ang), -np.sin(ang)], [0, np.sin(ang), np.cos(ang)]])
    assert C.plane_tilt(circ, circ @ rot.T) == pytest.approx(ang, abs=1e-6)
    assert C.plane_tilt(circ, circ + np.array([0.0, 0.0, 0.2])) == pytest.approx(0.0, abs=1e-6)
    assert C.winding_number(circ[:, :2], [0.0, 0.0]) == 1
    assert C.winding_number(circ[::-1, :2], [0.02, 0.0]) == -1
    assert C.winding_number(circ[:, :2], [0.3, 0.0]) == 0


def test_shape_distance_ignores_phase_and_speed_but_not_shape_or_direction() -> None:
    t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    a = np.stack([0.12 * np.cos(t), 0.06 * np.sin(t), 0 * t], 1)
    shifted = np.roll(a, 77, axis=0)
    s = t + 0.4 * np.sin(t)  # uneven speed along the same loop
    uneven = np.stack([0.12 * np.cos(s), 0.06 * np.sin(s), 0 * s], 1)
    assert C.shape_distance(shifted, a) < 2e-4
    assert C.shape_distance(uneven, a) < 2e-4
    assert C.shape_distance(a + np.array([0.0, 0.0, 0.01]), a) == pytest.approx(0.01, rel=1e-3)
    assert C.shape_distance(a[::-1], a) > 0.05  # the other way round


def test_a_faithful_cycle_is_good_on_every_figure() -> None:
    demos = _demos([2.4, 2.5, 2.6, 2.5])
    rolls = _rollouts(demos, 2.5)
    figs = {c.name: c for c in C.cycle_figures(demos, rolls, DT)}
    assert set(figs) == {"period", "amplitude", "tilt", "shape", "centre"}
    assert figs["period"].value == pytest.approx(2.5, rel=0.01)
    assert figs["period"].reference == pytest.approx(2.5, rel=0.02)
    for name in ("period", "centre"):
        assert figs[name].status == "good", figs[name].sentence()
    # the rollout is the noise-free oval: closer to each demo than the demos to each other
    for name in ("amplitude", "shape", "tilt"):
        assert figs[name].status in ("good", "warn"), figs[name].sentence()
    assert figs["shape"].ratio < 1.5


@pytest.mark.parametrize(("factor", "status"), [(1.02, "good"), (1.08, "warn"), (1.3, "fail"), (2.0, "fail")])
def test_a_cycle_with_the_wrong_period_warns_or_fails(factor: float, status: str) -> None:
    demos = _demos([2.5, 2.5, 2.5])
    rolls = _rollouts(demos, 2.5 * factor)
    per = C.cycle_figures(demos, rolls, DT)[0]
    assert per.name == "period"
    assert per.value == pytest.approx(2.5 * factor, rel=0.01)
    assert per.status == status, per.sentence()
    assert per.note is not None and "demo periods past their demo" in per.note


def test_a_centre_outside_the_demonstrated_loop_fails_with_its_reason() -> None:
    demos = _demos([2.5, 2.5, 2.5], centre=(0.3, 0.0, 0.0))  # the target at the origin: outside
    rolls = _rollouts(demos, 2.5, centre=(0.3, 0.0, 0.0))
    figs = {c.name: c for c in C.cycle_figures(demos, rolls, DT)}
    c = figs["centre"]
    assert c.status == "fail" and c.kind == "check"
    assert c.note is not None and "outside the demonstrated loop" in c.note and "target inside" in c.note
    inside = {c.name: c for c in C.cycle_figures(demos, rolls, DT, centre=np.array([0.3, 0.0, 0.0]))}
    assert inside["centre"].status == "good"


def test_a_different_loop_fails_shape_and_radius() -> None:
    demos = _demos([2.5, 2.5, 2.5])
    rolls = _rollouts(demos, 2.5, a=0.06, b=0.06)  # a circle instead of the oval
    figs = {c.name: c for c in C.cycle_figures(demos, rolls, DT)}
    assert figs["shape"].status == "fail" and figs["amplitude"].status == "fail"


def test_demos_without_recurrence_fail_the_period_with_a_reason() -> None:
    t = np.arange(0.0, 3.0, DT)
    demos = [np.stack([t, 0 * t, 0 * t], 1) for _ in range(3)]
    figs = C.cycle_figures(demos, [np.concatenate([d, d]) for d in demos], DT)
    assert len(figs) == 1 and figs[0].status == "fail" and "too short" in (figs[0].note or "")


def test_judge_cycle_has_path_and_cycle_figures_and_short_rollouts_are_said() -> None:
    demos = _demos([2.5, 2.5, 2.5])
    rolls = _rollouts(demos, 2.5, extra_periods=2.0)
    fid = C.judge_cycle(demos, rolls, DT)
    names = [c.name for c in fid.comparisons]
    assert names == ["dtw", "dtw_worst", "frechet", "period", "amplitude", "tilt", "shape", "centre"]
    per = fid.get("period")
    assert per is not None and per.note is not None and "fewer than 5" in per.note
    assert math.isfinite(fid.extent)
