"""Pieces shorter than ``min_frames`` after a gap split are dropped, not fatal (issue 11, item 12).

Real bags start with a stray sample before a gap (a ground-truth topic: 1 message,
then 1.98 s of nothing); ``--on-gap split`` used to fail the whole ingest on the
1-frame piece. The bags are written here.
"""

from __future__ import annotations

import numpy as np
import pytest
from ingest_writers import close, trajectory, write_pose_bag

from lieskill.datasets.store import read_store
from lieskill.errors import DataError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest import ingest_sources, load_demos

SPLIT = IngestOptions(on_gap="split")
GAP_NS = 1_980_000_000


def _with_gaps(sizes: list[int], rate: float = 50.0):
    """One smooth trajectory cut into runs of ``sizes`` samples, 1.98 s apart."""
    t, p, _ = trajectory(sum(sizes), rate=rate)
    t = t.copy()
    for edge in np.cumsum(sizes)[:-1]:
        t[edge:] += GAP_NS
    return t, p


def test_a_stray_sample_before_a_gap_is_dropped_with_a_note(tmp_path):
    t, p = _with_gaps([1, 100])
    bag = write_pose_bag(tmp_path / "gt.bag", "ros1", t, p, topic="/amcl_pose")
    demos = load_demos([bag], SPLIT)
    assert [d.name for d in demos] == ["gt"]  # one piece left: named after the track
    assert len(demos[0]) == 100 and close(demos[0].poses, p[1:])
    fixes = demos[0].provenance.fixes
    assert "dropped piece #0 (1 frame at 0.00 s), shorter than min_frames 25" in fixes
    assert any(f.startswith("split at 1 gaps") for f in fixes)
    report = ingest_sources([bag], SPLIT, tmp_path / "store")
    assert len(report.warnings) == 1
    assert "gt.bag: /amcl_pose: dropped piece #0 (1 frame" in report.warnings[0]
    assert [d.name for d in read_store(tmp_path / "store")] == ["gt"]


def test_short_pieces_anywhere_are_dropped_and_the_rest_keep_their_piece_numbers(tmp_path):
    t, p = _with_gaps([60, 3, 70, 1])
    bag = write_pose_bag(tmp_path / "d.bag", "ros1", t, p)
    demos = load_demos([bag], SPLIT)
    assert [d.name for d in demos] == ["d#0", "d#2"]
    assert [len(d) for d in demos] == [60, 70]
    assert [d.provenance.segment for d in demos] == [0, 2]
    notes = [f for f in demos[1].provenance.fixes if f.startswith("dropped piece")]
    assert len(notes) == 2 and notes[0].startswith("dropped piece #1 (3 frames at 3.18 s)")


def test_nothing_left_still_fails_naming_the_pieces(tmp_path):
    t, p = _with_gaps([10, 12])
    bag = write_pose_bag(tmp_path / "s.bag", "ros1", t, p)
    with pytest.raises(DataError, match=r"s.bag: /pose: split at gaps into 2 pieces of \[10, 12\]"):
        load_demos([bag], SPLIT)
    # without a split the short demo is refused as before
    t, p, _ = trajectory(20)
    bag = write_pose_bag(tmp_path / "short.bag", "ros1", t, p)
    with pytest.raises(DataError, match=r"demo 'short' has 20 frames .* fewer than the 25-sample"):
        load_demos([bag], SPLIT)
