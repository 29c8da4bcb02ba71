"""Sources at non-integer rates keep their true timing in an integer-fps store (issue 11, item 15).

LeRobotDataset v3.0 records one integer ``fps`` in ``meta/info.json`` and
``timestamp = frame_index / fps`` (LeRobot checks consecutive timestamps against
1/fps within 1e-4 s), so a 333.33 Hz source is resampled by time to 333 fps: frame
k is the motion at k / 333 s, the duration is kept, and the summary says so.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from ingest_writers import close, pose_table
from scipy.spatial.transform import Rotation, Slerp

from lieskill.datasets.store import read_store
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest import ingest_sources


def test_a_non_integer_rate_is_resampled_by_time_and_said_so(tmp_path):
    rate = 1000.0 / 3.0  # 333.33 Hz
    n = 1000
    df, p = pose_table(n, rate=rate, seed=5)
    path = tmp_path / "fast.csv"
    df.to_csv(path, index=False, float_format="%.17g")
    report = ingest_sources([path], IngestOptions(format="table"), tmp_path / "store")
    demo = read_store(tmp_path / "store")[0]
    assert demo.fps == report.fps == 333  # the store's rate is an integer (LeRobot v3 info.json)
    info = json.loads((tmp_path / "store" / "meta" / "info.json").read_text())
    assert info["fps"] == 333 and isinstance(info["fps"], int)
    duration = (n - 1) / rate
    assert len(demo) == math.floor(duration * 333 + 1e-3) + 1 == 999
    # the true timing is kept: frame k is the motion at k / 333 s, not sample k
    src = df["time"].to_numpy()
    grid = np.arange(len(demo)) / 333.0
    assert grid[-1] <= src[-1] < grid[-1] + 1 / 333.0
    pos = np.stack([np.interp(grid, src, p[:, k]) for k in range(3)], axis=1)
    rot = Slerp(src, Rotation.from_quat(p[:, 3:]))(grid).as_quat()
    rot *= np.sign((rot * demo.quaternions).sum(1))[:, None]
    assert close(demo.positions, pos, 1e-9) and close(demo.quaternions, rot, 1e-9)
    assert not close(demo.positions, p[: len(demo), :3], 1e-4)  # index-aligned would be wrong
    note = "resampled by time from 333.333 Hz (1000 samples) to 333 fps (999 frames)"
    assert note in demo.provenance.fixes and note in report.demos[0].fixes
    assert demo.provenance.original_rate_hz == pytest.approx(rate, rel=1e-6)
