"""The report folder's type: written and read back the same, an earlier version read, a broken one refused."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from lieskill.errors import InputError
from lieskill.stages.reported import SkillReport, SkillReportDir, parse_report, report_text

#: ``metrics.json`` as the first report version wrote it (before issue 12): a verdict
#: without status, stable and faithful; files without ``sim``.
EARLIER: dict[str, Any] = {
    "skill": "reach",
    "group": "se3",
    "chart": "decoupled",
    "primitive": "tanh",
    "n_demos": 4,
    "verdict": {
        "ok": False,
        "text": "The skill failed 1 check(s).",
        "failures": ["det J ≤ 0"],
        "warnings": [],
    },
    "rmse_pos_m": 0.004,
    "convergence_rate": 0.75,
    "epochs": 3,
    "metrics": {"rmse_pos_m": 0.004, "convergence_rate": 0.75, "epochs": 3, "min_det_jacobian": None},
    "per_demo": [{"demo": "d0", "split": "train", "samples": 40, "rmse_pos_m": 0.004}],
    "train": None,
    "val": None,
    "checks": {"n_random": 8, "n_converged": 6},
    "settings": {"n_random": 8, "seed": 0},
    "config": {"field_spec": {}, "train_summary": {}},
    "provenance": {"train_dir": "/somewhere/skills/reach"},
    "files": {
        "html": "index.html",
        "metrics": "metrics.json",
        "rerun": "rollouts.rrd",
        "figures": ["loss.png"],
    },
}


def _current() -> dict[str, Any]:
    """``metrics.json`` as this version writes it (issue 12's verdict, the thresholds, ``files.sim``)."""
    doc = copy.deepcopy(EARLIER)
    doc["verdict"] = {
        "ok": True,
        "status": "WARN",
        "stable": True,
        "faithful": "warn",
        "text": "Stable: yes. Faithful: borderline.",
        "failures": [],
        "warnings": ["Fidelity: DTW per sample 1.4× the demos' spread."],
    }
    doc["metrics"].update(
        {"stable": True, "faithful": True, "fidelity_dtw_ratio": 1.4, "min_det_jacobian": 0.3}
    )
    doc["fidelity"] = {"status": "warn", "figures": [{"name": "dtw", "ratio": 1.4}], "feature": "positions"}
    doc["files"]["sim"] = "sim/sim.json"
    return doc


def _write(folder: Path, text: str) -> SkillReportDir:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / SkillReportDir.METRICS).write_text(text)
    return SkillReportDir(folder)


def test_a_report_reads_back_as_written_with_its_typed_parts(tmp_path: Path) -> None:
    doc = _current()
    rep = SkillReport.from_document(doc)
    where = SkillReportDir(tmp_path / "reach")
    where.root.mkdir()
    where.write(rep)
    # the file is the document, key order kept, as the report stage always wrote it
    assert where.metrics.read_text() == json.dumps(doc, indent=2, sort_keys=False, allow_nan=False)
    assert report_text(rep) == where.metrics.read_text()
    back = where.read()
    assert back == rep and back.document == doc and list(back.document) == list(doc)
    assert (back.skill, back.group, back.chart, back.primitive, back.n_demos) == (
        "reach",
        "se3",
        "decoupled",
        "tanh",
        4,
    )
    v = back.verdict
    assert (v.ok, v.status, v.stable, v.faithful) == (True, "WARN", True, "warn")
    assert v.to_json() == doc["verdict"] and list(v.to_json()) == list(doc["verdict"])
    assert back.files.to_json() == doc["files"] and back.files.sim == "sim/sim.json"
    assert back.metrics == doc["metrics"]
    assert isinstance(back.metrics["epochs"], int) and back.metrics["stable"] is True  # types kept
    assert where.is_reported() and where.html == tmp_path / "reach" / "index.html"
    assert where.rerun.name == "rollouts.rrd" and where.figure("loss.png").parent == where.root


def test_a_report_of_an_earlier_version_is_read(tmp_path: Path) -> None:
    rep = _write(tmp_path / "old", json.dumps(EARLIER)).read()
    v = rep.verdict
    assert (v.ok, v.status, v.stable, v.faithful) == (False, "FAIL", None, None)  # unknown, not guessed
    assert v.failures == ["det J ≤ 0"] and v.text.startswith("The skill failed")
    assert rep.files.sim is None and "sim" not in rep.files.to_json()
    assert rep.metrics["min_det_jacobian"] is None and rep.metrics["convergence_rate"] == 0.75
    assert rep.document == EARLIER
    passed = copy.deepcopy(EARLIER)
    passed["verdict"].update(ok=True, failures=[])
    assert SkillReport.from_document(passed).verdict.status == "PASS"


def test_keys_of_a_later_version_are_ignored_and_kept_in_the_document(tmp_path: Path) -> None:
    doc = _current()
    doc["verdict"]["severity"] = 3
    doc["metrics"]["per_part"] = [0.1, 0.2]  # not a scalar: no headline metric, still in the document
    doc["files"]["video"] = "run.mp4"
    doc["new_section"] = {"a": 1}
    rep = parse_report(json.dumps(doc), tmp_path / "metrics.json")
    assert "per_part" not in rep.metrics and rep.document["metrics"]["per_part"] == [0.1, 0.2]
    assert rep.document["new_section"] == {"a": 1} and rep.verdict.status == "WARN"


@pytest.mark.parametrize(
    ("text", "why"),
    [
        (None, "no such file"),
        ('{"skill": "reach", ', "Expecting"),
        ("[1, 2]", "a JSON list, not an object"),
        ("NaN", "a JSON float, not an object"),
        (json.dumps({k: v for k, v in EARLIER.items() if k != "metrics"}), "metrics: Field required"),
        (json.dumps({**EARLIER, "verdict": {"ok": True, "text": "x", "failures": []}}), "verdict.warnings"),
        (json.dumps({**EARLIER, "verdict": {**EARLIER["verdict"], "ok": "maybe"}}), "verdict.ok: "),
        (json.dumps({**EARLIER, "verdict": {**EARLIER["verdict"], "status": "GOOD"}}), "verdict.status: "),
        (json.dumps({**EARLIER, "files": {"html": "index.html"}}), "files.metrics: Field required"),
    ],
    ids=[
        "missing",
        "truncated",
        "list",
        "nan",
        "no-metrics",
        "no-warnings",
        "bad-ok",
        "bad-status",
        "bad-files",
    ],
)
def test_a_broken_report_is_refused_naming_the_file_the_key_and_the_fix(
    tmp_path: Path, text: str | None, why: str
) -> None:
    folder = tmp_path / "reach"
    folder.mkdir()
    if text is not None:
        (folder / "metrics.json").write_text(text)
    with pytest.raises(InputError) as exc:
        SkillReportDir(folder).read()
    msg = str(exc.value)
    assert msg.startswith(f"{folder / 'metrics.json'}: cannot read the report (")
    assert why in msg and msg.endswith("; re-run `lieskill report`")
    assert len(msg.splitlines()) == 1 and exc.value.__cause__ is None
