"""The door example as OptiTrack Motive CSVs: header layout, occlusions, frame, values."""

from __future__ import annotations

import csv
import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from lieskill.datasets.examples import ExampleSet, door_trajectories, generate_door

SEED = 3
N_DEMOS = 2


@pytest.fixture(scope="module")
def motive(tmp_path_factory: pytest.TempPathFactory) -> ExampleSet:
    return generate_door(
        tmp_path_factory.mktemp("motive"), n_demos=N_DEMOS, seed=SEED, fmt="motive"
    )


def rows(path: Path) -> list[list[str]]:
    with path.open(newline="") as f:
        return list(csv.reader(f))


def test_header_layout(motive: ExampleSet) -> None:
    for path, demo in zip(motive.files, motive.ground_truth.demos, strict=True):
        assert path.suffix == ".csv"
        r = rows(path)
        meta = dict(zip(r[0][::2], r[0][1::2], strict=True))
        assert r[0][:2] == ["Format Version", "1.23"]
        assert meta["Take Name"] == demo.name
        assert meta["Capture Frame Rate"] == "100.000000"
        assert meta["Export Frame Rate"] == "100.000000"
        assert meta["Rotation Type"] == "Quaternion"
        assert meta["Length Units"] == "Meters"
        assert meta["Coordinate Space"] == "Global"
        assert meta["Total Exported Frames"] == str(demo.n_samples)
        assert r[1] == []
        assert r[2][:2] == ["", "Type"] and r[3][:2] == ["", "Name"] and r[4][:2] == ["", "ID"]
        assert r[5][:2] == ["", ""]
        assert r[6][:2] == ["Frame", "Time (Seconds)"]
        assert r[2][2:10] == ["Rigid Body"] * 8
        assert r[3][2:10] == ["gripper"] * 8
        assert r[5][2:10] == ["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"]
        assert r[6][2:10] == ["X", "Y", "Z", "W", "X", "Y", "Z", ""]
        assert set(r[2][10:]) == {"Marker"} and set(r[5][10:]) == {"Position"}
        width = len(r[6])
        assert all(len(row) == width for row in r[2:])
        assert len(r) - 7 == demo.n_samples


def test_occlusions_are_blank_cells(motive: ExampleSet) -> None:
    for path, demo in zip(motive.files, motive.ground_truth.demos, strict=True):
        data = pd.read_csv(path, skiprows=7, header=None)
        assert data.shape[0] == demo.n_samples
        np.testing.assert_array_equal(data[0].to_numpy(), np.arange(demo.n_samples))
        np.testing.assert_allclose(data[1].to_numpy(), np.arange(demo.n_samples) / 100.0)
        body = data.iloc[:, 2:10].to_numpy()
        lost = np.isnan(body).all(axis=1)
        assert not np.isnan(body[~lost]).any()  # a frame is all-or-nothing for the body
        assert demo.occlusions, "every Motive demo has at least one occlusion"
        expected = np.zeros(demo.n_samples, dtype=bool)
        for first, last in demo.occlusions:
            assert 3 <= last - first + 1 <= 16
            expected[first : last + 1] = True
        np.testing.assert_array_equal(lost, expected)
        markers = data.iloc[:, 10:].to_numpy()
        assert np.isnan(markers[lost]).all()
        assert np.isnan(markers[~lost]).any()  # single markers drop out too


def test_values_in_motive_frame(motive: ExampleSet) -> None:
    gt = motive.ground_truth
    r_mb = Rotation.from_quat(gt.motive_from_base["quat_xyzw"])
    t_mb = np.asarray(gt.motive_from_base["translation"])
    # Y is up in Motive: base_link's z axis maps onto Motive's Y
    np.testing.assert_allclose(r_mb.apply([0.0, 0.0, 1.0]), [0.0, 1.0, 0.0], atol=1e-12)
    for path, traj in zip(motive.files, motive.trajectories, strict=True):
        data = pd.read_csv(path, skiprows=7, header=None).to_numpy()
        ok = ~np.isnan(data[:, 2])
        q_m, p_m = data[ok, 2:6], data[ok, 6:9]
        np.testing.assert_allclose(np.linalg.norm(q_m, axis=1), 1.0, atol=5e-6)
        assert q_m[0, 3] >= 0.0
        assert np.all(np.einsum("ij,ij->i", q_m[1:], q_m[:-1]) > 0.9)
        p_b = r_mb.inv().apply(p_m - t_mb)
        np.testing.assert_allclose(p_b, traj.position[ok], atol=2e-6)
        r_b = r_mb.inv() * Rotation.from_quat(q_m)
        err = (r_b.inv() * Rotation.from_quat(traj.quat[ok])).magnitude()
        assert err.max() < 1e-4
        assert np.all((data[ok, 9] > 0.0) & (data[ok, 9] < 0.002))  # mean marker error, m
        # height in Motive is Y: the handle is about 1 m above base_link's origin
        assert np.median(p_m[:, 1]) == pytest.approx(t_mb[1] + 0.95, abs=0.15)


def test_same_motion_as_the_bag_variant(motive: ExampleSet) -> None:
    bag_trajs, bag_truth = door_trajectories(n_demos=N_DEMOS, seed=SEED, fmt="bag")
    for a, b in zip(bag_truth.demos, motive.ground_truth.demos, strict=True):
        assert a.t_reach_s == b.t_reach_s and a.start_position == b.start_position
        assert a.occlusions == []
    m0 = motive.trajectories[0]
    assert np.all(np.diff(m0.stamps_ns) == 10_000_000)  # Motive frames are exactly periodic
    assert len(bag_trajs[0].stamps_ns) == len(m0.stamps_ns)


def test_deterministic(motive: ExampleSet, tmp_path: Path) -> None:
    again = generate_door(tmp_path, n_demos=N_DEMOS, seed=SEED, fmt="motive")

    def sha(p: Path) -> str:
        return hashlib.sha256(p.read_bytes()).hexdigest()

    assert [sha(f) for f in again.files] == [sha(f) for f in motive.files]
    assert sha(again.ground_truth_path) == sha(motive.ground_truth_path)
