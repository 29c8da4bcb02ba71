"""Motive CSV headers of every version, read by position (issue 11, item 11).

Motive 1.x (format 1.2 / 1.21) writes the Type / Name / ID rows with empty label
cells (``,,Rigid Body,…``); Motive 2.x/3.x label them (``,Type,Rigid Body,…``) and
later versions add labelled rows. The files are generated here.
"""

from __future__ import annotations

import numpy as np
import pytest
from ingest_writers import close, motive_bodies, motive_csv

from lieskill.errors import IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest import detect_format, inspect_source, load_demos


def _bodies(n: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    return motive_bodies(n, ("wand", "Rigid Body 2"), (7, 8))


def test_motive_1x_header_without_row_labels_is_read_by_position(tmp_path):
    t, bodies = _bodies(60)
    path = motive_csv(tmp_path / "old.csv", bodies, t, version="1.21", occluded={"wand": [5, 6]})
    lines = path.read_text().splitlines()
    assert lines[2].startswith(",,Rigid Body,") and lines[3].startswith(",,wand,")  # no labels
    assert detect_format(path) == "motive"
    demo = load_demos([path], IngestOptions(rigid_body="wand"))[0]
    assert demo.fps == 120 and len(demo) == 60
    seen = np.setdiff1d(np.arange(60), [5, 6])
    assert close(demo.poses[seen], bodies["wand"][seen])
    assert "dropped 2 occluded frames" in demo.provenance.fixes
    other = load_demos([path], IngestOptions(rigid_body="Rigid Body 2"))[0]
    assert close(other.poses, bodies["Rigid Body 2"])
    summary = inspect_source(path)
    assert [r[0] for r in summary.tables[0].rows] == ["wand", "Rigid Body 2"]
    assert ("Format Version", "1.21") in summary.facts


@pytest.mark.parametrize("version", ["1.2", "1.21", "1.23"])
def test_a_missing_body_lists_the_bodies_that_exist(tmp_path, version):
    t, bodies = _bodies(30)
    path = motive_csv(tmp_path / "take.csv", bodies, t, version=version)
    with pytest.raises(IngestError, match=r"no rigid body 'hand'; rigid bodies: wand, Rigid Body 2"):
        load_demos([path], IngestOptions(rigid_body="hand"))
    with pytest.raises(IngestError, match=r"several rigid bodies; choose one with --rigid-body: wand"):
        load_demos([path], IngestOptions())


def test_later_headers_with_extra_labelled_rows(tmp_path):
    t, bodies = _bodies(40)
    path = motive_csv(tmp_path / "new.csv", {"wand": bodies["wand"]}, t, extra_rows=("Parent",))
    assert path.read_text().splitlines()[5].startswith(",Parent,")
    demo = load_demos([path], IngestOptions())[0]
    assert close(demo.poses, bodies["wand"])


def test_an_export_without_rigid_bodies_names_what_it_holds(tmp_path):
    t, bodies = _bodies(20)
    path = motive_csv(tmp_path / "m.csv", {"wand": bodies["wand"]}, t, version="1.21")
    text = path.read_text().replace("Rigid Body,", "Marker,")
    path.write_text(text)
    with pytest.raises(IngestError, match=r"no rigid bodies .*its columns are Marker"):
        load_demos([path], IngestOptions())


def test_a_header_without_description_rows_is_refused(tmp_path):
    t, bodies = _bodies(20)
    path = motive_csv(tmp_path / "m.csv", {"wand": bodies["wand"]}, t)
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], "", lines[6], *lines[7:]]) + "\n")
    with pytest.raises(IngestError, match=r"m.csv: 0 header rows before the 'Frame,' row"):
        load_demos([path], IngestOptions())
