"""Normalisation: unit quaternions, time order, duplicates, gaps, windows, resampling."""

from __future__ import annotations

import numpy as np
import pytest
from ingest_writers import close, rostopic_csv, trajectory, write_pose_bag
from scipy.spatial.transform import Rotation, Slerp

from lieskill.errors import DataError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest import load_demos

OPTS = IngestOptions()


def _csv(tmp_path, t, p, name="d.csv"):
    return rostopic_csv(tmp_path / name, t, p)


def test_small_norm_deviations_are_renormalised(tmp_path):
    t, p, _ = trajectory(60)
    q = p.copy()
    q[5:10, 3:] *= 1.003
    demo = load_demos([_csv(tmp_path, t, q)], OPTS)[0]
    assert close(demo.poses, p)
    assert "renormalised 5 quaternions" in demo.provenance.fixes


def test_large_norm_deviation_is_refused_naming_the_line(tmp_path):
    t, p, _ = trajectory(60)
    p[7, 3:] *= 1.05
    with pytest.raises(DataError, match=r"d.csv: field.pose: line 9: quaternion norm 1.05 "):
        load_demos([_csv(tmp_path, t, p)], OPTS)


def test_nan_quaternion_in_a_bag_names_the_message(tmp_path):
    t, p, _ = trajectory(60)
    p[4, 5] = np.nan
    path = write_pose_bag(tmp_path / "n.bag", "ros1", t, p)
    with pytest.raises(DataError, match=r"n.bag: /pose: message 5: pose has NaN"):
        load_demos([path], OPTS)


def test_small_reordering_is_sorted_and_duplicates_dropped(tmp_path):
    t, p, _ = trajectory(60)
    order = np.arange(60)
    order[[10, 11]] = [11, 10]
    order = np.insert(order, 30, 30)  # an exact duplicate of sample 30
    demo = load_demos([_csv(tmp_path, t[order], p[order])], OPTS)[0]
    assert close(demo.poses, p)
    fixes = demo.provenance.fixes
    assert "sorted 1 out-of-order samples" in fixes and "dropped 1 duplicate stamps" in fixes


def test_backward_jump_is_refused_naming_the_line(tmp_path):
    t, p, _ = trajectory(60)
    t = t.copy()
    t[20:] -= 1_000_000_000
    with pytest.raises(DataError, match=r"line 22: time goes back by 0.98"):
        load_demos([_csv(tmp_path, t, p)], OPTS)


def test_gap_fails_or_splits(tmp_path):
    t, p, _ = trajectory(100)
    keep = np.r_[0:30, 50:100]
    path = _csv(tmp_path, t[keep], p[keep])
    with pytest.raises(DataError, match=r"line 31: 0.420 s gap .* --on-gap split"):
        load_demos([path], OPTS)
    a, b = load_demos([path], IngestOptions(on_gap="split"))
    assert (a.name, b.name) == ("d#0", "d#1")
    assert close(a.poses, p[:30]) and close(b.poses, p[50:])
    assert (a.provenance.segment, b.provenance.segment) == (0, 1)
    assert b.provenance.start_time_s == pytest.approx(t[50] / 1e9)
    whole = load_demos([path], IngestOptions(gap_s=0.5))[0]
    assert len(whole) == 100  # bridged by interpolation


def test_time_window(tmp_path):
    t, p, _ = trajectory(100)
    demo = load_demos([_csv(tmp_path, t, p)], IngestOptions(time_window=(0.5, 1.5)))[0]
    assert close(demo.poses, p[25:76])
    with pytest.raises(DataError, match="no samples inside --time-window"):
        load_demos([_csv(tmp_path, t, p, "e.csv")], IngestOptions(time_window=(50, 60)))


def test_hemisphere_flips_are_undone(tmp_path):
    t, p, _ = trajectory(60)
    q = p.copy()
    q[1::2, 3:] *= -1
    demo = load_demos([_csv(tmp_path, t, q)], OPTS)[0]
    assert close(demo.poses, p)
    assert any(f.startswith("flipped 30 quaternion signs") for f in demo.provenance.fixes)


def test_downsampling_and_interpolating_resampling(tmp_path):
    t, p, _ = trajectory(101, rate=100.0)
    half = load_demos([_csv(tmp_path, t, p)], IngestOptions(fps=50))[0]
    assert close(half.poses, p[::2])
    assert "resampled by time from 100 Hz (101 samples) to 50 fps (51 frames)" in (half.provenance.fixes)
    t60, p60, _ = trajectory(61, rate=60.0, seed=2)
    demo = load_demos([_csv(tmp_path, t60, p60, "s.csv")], IngestOptions(fps=50))[0]
    src = (t60 - t60[0]) / 1e9
    grid = np.arange(len(demo)) / 50.0
    assert len(demo) == 51
    pos = np.stack([np.interp(grid, src, p60[:, k]) for k in range(3)], axis=1)
    rot = Slerp(src, Rotation.from_quat(p60[:, 3:]))(grid).as_quat()
    rot *= np.sign((rot * demo.quaternions).sum(1))[:, None]
    assert close(demo.positions, pos, 1e-9) and close(demo.quaternions, rot, 1e-9)


def test_default_rate_is_the_rounded_median_and_shared(tmp_path):
    t, p, _ = trajectory(60, rate=29.97)
    t2, p2, _ = trajectory(90, rate=45.0, seed=3)
    a, b = load_demos([_csv(tmp_path, t, p), _csv(tmp_path, t2, p2, "b.csv")], OPTS)
    assert a.fps == b.fps == 30
    assert a.provenance.original_rate_hz == pytest.approx(29.97, rel=1e-6)
    assert any("resampled by time from 45 Hz (90 samples) to 30 fps" in f for f in b.provenance.fixes)
    # a 0.1 % rate difference is resampled too, and said so
    assert any(f.startswith("resampled by time from 29.97 Hz") for f in a.provenance.fixes)


def test_short_demo_is_refused(tmp_path):
    t, p, _ = trajectory(20)
    with pytest.raises(DataError, match=r"demo 'd' has 20 frames .* fewer than the 25-sample"):
        load_demos([_csv(tmp_path, t, p)], OPTS)
