"""Orientation-only tables and rotation-vector columns (issue 11, item 15)."""

from __future__ import annotations

import numpy as np
import pytest
from ingest_writers import close, pose_table
from scipy.spatial.transform import Rotation

from lieskill.errors import IngestError
from lieskill.schemas.ingest import IngestOptions, TableMapping
from lieskill.stages.ingest import load_demos


def test_an_orientation_only_table_needs_no_position_columns(tmp_path):
    df, p = pose_table(60)
    path = tmp_path / "imu.csv"
    df[["time", "qx", "qy", "qz", "qw"]].to_csv(path, index=False, float_format="%.17g")
    with pytest.raises(IngestError, match=r"no column\(s\) 'x', 'y', 'z'.*position_columns: null"):
        load_demos([path], IngestOptions(format="table"))
    opts = IngestOptions(format="table", table=TableMapping(position_columns=None))
    demo = load_demos([path], opts)[0]
    assert np.all(demo.positions == 0.0) and close(demo.quaternions, p[:, 3:])
    assert "no position columns: positions stored as 0 (orientation-only data)" in (demo.provenance.fixes)
    assert demo.provenance.selector == "no position columns + qx, qy, qz, qw"


def test_rotation_vector_columns_in_radians(tmp_path):
    df, p = pose_table(80, seed=3)
    rv = Rotation.from_quat(p[:, 3:]).as_rotvec()
    rv[40:] *= -1.0  # the same rotation written the other way round past π is still fine
    rv[40:] = Rotation.from_rotvec(rv[40:]).inv().as_rotvec()
    df = df.drop(columns=["qx", "qy", "qz", "qw"]).assign(rx=rv[:, 0], ry=rv[:, 1], rz=rv[:, 2])
    path = tmp_path / "rv.csv"
    df.to_csv(path, index=False, float_format="%.17g")
    opts = IngestOptions(format="table", table=TableMapping(rotvec_columns=("rx", "ry", "rz")))
    demo = load_demos([path], opts)[0]
    assert close(demo.poses, p, 1e-9)
    assert demo.provenance.selector == "columns x, y, z + rotation vector rx, ry, rz"
    with pytest.raises(ValueError, match=r"give one of quaternion_columns, euler_columns, rotvec"):
        TableMapping(rotvec_columns=("rx", "ry", "rz"), euler_columns=("a", "b", "c"))
