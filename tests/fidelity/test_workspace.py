"""The stability check's workspace box and arrival test (``lieskill.fidelity.workspace``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lieskill.fidelity import workspace as ST


def test_the_box_encloses_the_demos_with_the_margin_and_a_floor() -> None:
    a = np.array([[0.0, 0.0], [1.0, 0.2]])
    b = np.array([[0.5, 0.0], [0.6, 0.2]])
    lo, hi, extent = ST.workspace_box([a, b], np.array([1.0, 1.0]), [0, 1], [], margin=0.25)
    # x: range 1 → 0.25 a side; y: range 0.2 → 0.05, below the floor 0.1·scale
    assert np.allclose(lo, [-0.25, -0.1]) and np.allclose(hi, [1.25, 0.3])
    assert extent == 1.0


def test_the_box_keeps_rotations_off_the_cut_locus() -> None:
    y = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, -3.0]])
    lo, hi, extent = ST.workspace_box([y], np.ones(3), [], [0, 1, 2])
    assert hi[2] == ST.MAX_ANGLE and lo[2] == -ST.MAX_ANGLE and extent == 1.0
    assert lo[0] == -0.1 and hi[0] == 0.1  # no range: the floor, a tenth of the scale


@settings(max_examples=50)
@given(st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3))
def test_clipped_rotations_keep_their_axis_within_the_angle(v: list[float]) -> None:
    y = np.array([[7.0, *v]])
    out = ST.clip_rotations(y.copy(), [1, 2, 3])
    r = np.asarray(v)
    assert out[0, 0] == 7.0  # other coordinates untouched
    assert np.linalg.norm(out[0, 1:]) <= ST.MAX_ANGLE + 1e-12
    if np.linalg.norm(r) <= ST.MAX_ANGLE:
        assert np.array_equal(out[0, 1:], r)
    else:  # the same axis and sense, at the largest angle
        assert np.allclose(np.cross(out[0, 1:], r), 0.0, atol=1e-9) and float(out[0, 1:] @ r) > 0
        assert np.linalg.norm(out[0, 1:]) == pytest.approx(ST.MAX_ANGLE)


def test_arrival_needs_every_block_within_its_tolerance_and_finite_states() -> None:
    scale = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.08])
    pos, rot = [0, 1, 2], [3, 4, 5]
    y = np.zeros((5, 7))
    y[1, 0] = 0.011  # position out
    y[2, 4] = 0.051  # rotation out
    y[3, 6] = 0.05 * 0.08 * 1.01  # gripper out, in its scale's units
    y[4, 1] = math.nan
    assert ST.at_target(y, pos, rot, scale).tolist() == [True, False, False, False, False]
    assert ST.at_target(y[:4], pos, rot, scale, tol_pos=0.02, tol_rot=0.06, tol_lin=0.1).all()
