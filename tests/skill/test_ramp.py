"""The start ramp s(t) = 1 − exp(−(t/τ)²): its maths, and that it re-times a skill without moving its path.

The guarantee: ``ẋ = s(t)·ξ(x)`` has the autonomous field's integral curves (a positive
scalar gain), so a ramped rollout visits the states of the field's own rollout, starts at
rest, and converges to the target from every start, for any weights.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import GROUPS, make_spec, perturb
from lieskill.errors import ModelError
from lieskill.schemas import skill as schema
from lieskill.skill import FieldSpec, GroupField, StableVectorField, StartRamp
from lieskill.skill.ramp import MAX_START_RAMP_S

taus = st.floats(min_value=1e-3, max_value=50.0, allow_nan=False)
times = st.floats(min_value=0.0, max_value=500.0, allow_nan=False)


@given(tau=taus, t=times)
def test_gain_is_zero_at_the_start_below_one_and_the_warp_its_integral(tau: float, t: float) -> None:
    r = StartRamp(tau)
    assert r.gain(0.0) == 0.0 and r.warped(0.0) == 0.0
    assert 0.0 <= r.gain(t) <= 1.0
    assert 0.0 <= r.warped(t) <= t + 1e-12
    h = 1e-4 * tau
    numeric = (r.warped(t + h) - r.warped(max(t - h, 0.0))) / (t + h - max(t - h, 0.0))
    assert numeric == pytest.approx(r.gain(t), abs=1e-3)  # w' = s


@given(tau=taus)
def test_the_ramp_ends_and_the_warped_time_grows_without_bound(tau: float) -> None:
    r = StartRamp(tau)
    assert r.gain(5 * tau) > 1 - 1e-10
    assert r.gain(2.15 * tau) > 0.99
    t = 20 * tau
    assert r.warped(t) == pytest.approx(t - tau * math.sqrt(math.pi) / 2, rel=1e-9)  # w → ∞ (convergence)


@settings(max_examples=30)
@given(tau=taus, dt=st.floats(min_value=1e-3, max_value=0.5), n=st.integers(1, 400))
def test_warped_steps_telescope_to_the_warped_time(tau: float, dt: float, n: int) -> None:
    r = StartRamp(tau)
    steps = [r.step_dt(k * dt, dt) for k in range(n)]
    assert all(0.0 <= h <= dt * (1 + 1e-12) for h in steps)
    assert sum(steps) == pytest.approx(r.warped(n * dt), rel=1e-9, abs=1e-12)
    assert np.allclose(r.warped_array(np.arange(n) * dt), [r.warped(k * dt) for k in range(n)], rtol=1e-12)


def test_no_ramp_changes_nothing() -> None:
    r = StartRamp()
    assert not r.active and r.gain(0.0) == 1.0 and r.warped(3.0) == 3.0 and r.step_dt(2.0, 0.01) == 0.01


@pytest.mark.parametrize("tau", [-0.1, math.nan, math.inf, MAX_START_RAMP_S * 2])
def test_a_bad_ramp_is_refused(tau: float) -> None:
    with pytest.raises(ModelError, match="start ramp"):
        StartRamp(tau)
    spec = make_spec("r2", "lieflows", "tanh", start_ramp=tau)
    with pytest.raises(ModelError, match="start ramp"):
        StableVectorField(spec)


def test_the_config_bound_is_the_ramp_bound() -> None:
    assert schema.MAX_START_RAMP_S == MAX_START_RAMP_S


def test_a_field_spec_without_a_ramp_has_none_and_writes_none() -> None:
    d = make_spec("r2", "lieflows", "tanh").to_dict()
    assert "start_ramp" not in d  # none: left out, as a field_spec.json from before the ramp
    assert FieldSpec.from_dict(d).start_ramp == 0.0
    assert not StableVectorField(FieldSpec.from_dict(d)).ramp.active
    ramped = make_spec("r2", "lieflows", "tanh", start_ramp=0.3).to_dict()
    assert ramped["start_ramp"] == 0.3 and FieldSpec.from_dict(ramped).start_ramp == 0.3


def _polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Each point's distance to the polyline through ``line`` (n, m)."""
    a, ab = line[:-1], line[1:] - line[:-1]
    den = np.maximum(np.einsum("km,km->k", ab, ab), 1e-300)
    out = np.empty(len(points))
    for i, p in enumerate(points):
        u = np.clip(np.einsum("km,km->k", p - a, ab) / den, 0, 1)
        out[i] = np.min(np.linalg.norm(a + u[:, None] * ab - p, axis=1))
    return out


CASES = [("r2", "tanh", 0), ("se3", "tanh", 1), ("so3", "linear", 2), ("se3", "linear", 3)]


@pytest.mark.parametrize(("group", "primitive", "seed"), CASES)
def test_a_ramped_rollout_follows_the_fields_own_path(group: str, primitive: str, seed: int) -> None:
    torch.manual_seed(seed)
    G = GROUPS[group]()
    # the ramp is a time warp whatever g is; without the tanh primitive's turn, whose perturbed
    # weights (rotation at its bound, ~28 rad/s) Euler at this step follows only to a few %
    spec = make_spec(group, "lieflows", primitive, start_ramp=0.4, rotation=False)
    net = perturb(StableVectorField(spec).double(), seed).eval()
    free = GroupField(G, G.identity(), net)
    gen = torch.Generator().manual_seed(seed)
    y0 = 0.6 * torch.randn(3, G.dim, generator=gen, dtype=torch.float64)
    x0 = free.from_chart(y0)
    dt, steps = 0.004, 1500
    ramped = free.rollout(x0, dt, steps)  # the field's ramp (τ = 0.4 s)
    auto = free.rollout(x0, dt, steps, ramp=StartRamp())
    yr, ya = free.chart(ramped.desired).numpy(), free.chart(auto.desired).numpy()
    for k in range(3):
        extent = float(np.linalg.norm(ya[0, k] - ya[-1, k])) + 1e-9
        assert _polyline_distance(yr[::10, k], ya[:, k]).max() <= 2e-2 * extent  # the same path
        # at rest at the start: the first 12 ms move far less than the free field's
        moved_r = float(np.linalg.norm(yr[3, k] - yr[0, k]))
        moved_a = float(np.linalg.norm(ya[3, k] - ya[0, k]))
        assert moved_r <= 1e-3 * moved_a + 1e-12
    # the ramp only delays: after τ·√π/2 more seconds the ramped rollout is where the free one was
    lag = round(0.4 * math.sqrt(math.pi) / 2 / dt)
    assert np.allclose(yr[-1], ya[-1 - lag], atol=2e-2 * float(np.abs(ya[0]).max()))
