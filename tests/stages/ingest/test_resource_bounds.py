"""The frames a source may produce are bounded before anything is allocated (issue 11, item 8).

``fps: 100000000`` used to allocate 53.5 GiB: the output grid has fps × duration
frames. The rate is capped by the options, fps × duration by the loader, which
refuses before it resamples (checked with tracemalloc: nothing large is allocated).
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from ingest_writers import rostopic_csv, trajectory
from pydantic import ValidationError

from lieskill.errors import DataError
from lieskill.schemas.ingest import MAX_FPS, IngestOptions
from lieskill.stages.ingest import load_demos
from lieskill.stages.ingest.normalize import MAX_FRAMES_PER_SOURCE


def test_the_rate_is_capped():
    with pytest.raises(ValidationError, match=r"fps\n.*less than or equal to 10000"):
        IngestOptions(fps=100_000_000)
    assert IngestOptions(fps=MAX_FPS).fps == MAX_FPS


def test_fps_times_duration_is_refused_before_allocating(tmp_path):
    # two samples 6000 s apart (no gap: the median period is 6000 s): 6·10⁶ frames at 1 kHz
    t, p, _ = trajectory(2)
    t = np.array([t[0], t[0] + 6000 * 10**9])
    path = rostopic_csv(tmp_path / "long.csv", t, p)
    tracemalloc.start()
    try:
        with pytest.raises(DataError) as exc:
            load_demos([path], IngestOptions(fps=1000))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    msg = str(exc.value)
    assert "long.csv: field.pose: 6000.0 s at 1000 fps would make 6000001 frames" in msg
    assert f"more than the {MAX_FRAMES_PER_SOURCE} one source may produce" in msg
    assert "--time-window" in msg
    assert peak < 20 * 2**20  # refused before the 6·10⁶-frame grid (≈ 340 MB) exists
    # the same source at a rate within the bound is fine
    assert len(load_demos([path], IngestOptions(fps=10))[0]) == 60_001
