import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lieskill.skill.cycles import (
    loop_centre,
    loop_centre_3d,
    loop_period,
    polygon_centroid,
    segment_distance,
    winding_number,
)


def ellipse(a: float, b: float, n: int = 200, turns: float = 1.0, c=(0.0, 0.0)) -> np.ndarray:
    t = np.linspace(0, 2 * math.pi * turns, n, endpoint=False)
    return np.stack([c[0] + a * np.cos(t), c[1] + b * np.sin(t)], 1)


def kidney(n: int = 400) -> np.ndarray:
    """A bean-shaped loop whose samples' mean lies outside it (dense samples on the outer arc)."""
    t = np.linspace(0, 2 * math.pi, n, endpoint=False)
    r = 1.0 + 0.6 * np.cos(t)
    pts = np.stack([r * np.cos(t), r * np.sin(t)], 1)
    # bend it into a crescent around the origin
    ang = 1.6 * pts[:, 1]
    rad = 2.0 + 0.5 * pts[:, 0]
    return np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)


@settings(max_examples=40, deadline=None)
@given(
    a=st.floats(0.1, 5.0),
    b=st.floats(0.1, 5.0),
    cx=st.floats(-3, 3),
    cy=st.floats(-3, 3),
    turns=st.integers(1, 3),
    ccw=st.booleans(),
)
def test_winding_number_of_an_ellipse(a, b, cx, cy, turns, ccw):
    loop = ellipse(a, b, 300 * turns, turns, (cx, cy))
    if not ccw:
        loop = loop[::-1]
    sign = 1 if ccw else -1
    assert winding_number(loop, (cx, cy)) == pytest.approx(sign * turns, abs=1e-9)
    far = (cx + 3 * max(a, b), cy)
    assert winding_number(loop, far) == pytest.approx(0.0, abs=1e-9)


def test_polygon_centroid_ignores_sample_density():
    # a square sampled densely on one side: the area centroid stays in the middle
    side = np.linspace(0, 1, 200, endpoint=False)
    pts = np.concatenate(
        [
            np.stack([side, np.zeros_like(side)], 1),
            np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        ]
    )
    assert pts.mean(0)[1] < 0.1
    np.testing.assert_allclose(polygon_centroid(pts), [0.5, 0.5], atol=1e-9)


def test_segment_distance_to_a_square():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    d = segment_distance(sq, np.array([[0.5, 0.5], [0.5, 0.1], [2.0, 0.5]]))
    np.testing.assert_allclose(d, [0.5, 0.1, 1.0], atol=1e-12)


def test_centre_of_ellipses_is_their_common_centre():
    loops = [ellipse(2.0, 1.0, 300, 2.0, (0.05 * k, -0.03 * k)) for k in range(4)]
    lc = loop_centre(loops)
    assert lc.inside_all
    assert lc.method == "centroid"
    np.testing.assert_allclose(lc.point, [0.075, -0.045], atol=0.02)


def test_centre_of_a_crescent_is_inside_it():
    loop = kidney()
    mean = loop.mean(0)
    assert winding_number(loop, mean) == pytest.approx(0.0, abs=1e-9)  # the naive centre is outside
    lc = loop_centre([loop, loop + 0.02])
    assert lc.inside_all
    assert lc.clearance > 0.1
    assert all(abs(winding_number(lp, lc.point)) >= 0.5 for lp in (loop, loop + 0.02))


def test_centre_3d_in_a_tilted_plane():
    loop2 = ellipse(0.2, 0.1, 200, 2.0)
    R = np.array([[1, 0, 0], [0, math.cos(0.7), -math.sin(0.7)], [0, math.sin(0.7), math.cos(0.7)]])
    loop3 = np.concatenate([loop2, np.zeros((len(loop2), 1))], 1) @ R.T + np.array([1.0, 2.0, 3.0])
    c, lc = loop_centre_3d([loop3])
    assert lc.inside_all
    np.testing.assert_allclose(c, [1.0, 2.0, 3.0], atol=1e-6)


def test_loop_period():
    dt = 0.01
    n = 1000  # 10 s
    loop = ellipse(1.0, 1.0, n, turns=4.0)  # 4 turns in 10 s
    assert loop_period(loop, (0.0, 0.0), dt) == pytest.approx((n - 1) * dt / (4.0 * (n - 1) / n), rel=1e-6)
    assert loop_period(loop[:100], (0.0, 0.0), dt) is None  # less than half a turn
