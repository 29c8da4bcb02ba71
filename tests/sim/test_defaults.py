"""The defaults an artifact's report gives `lieskill sim` (sim/defaults.py), read from its files."""

from __future__ import annotations

import json

import pytest

from lieskill.sim.defaults import report_defaults, with_report_defaults
from lieskill.sim.options import PushSpec, SimOptions

REPORT = {
    "checks": {"pos_extent_m": 0.4, "push_step": 30},
    "settings": {"push_pos_frac": 0.15, "perturb_pos_frac": 0.1, "push_rot_rad": 0.2, "perturb_rot_rad": 0.3},
    "provenance": {"dt": 0.02},
}


def _files(prefix: str, report: object) -> dict[str, bytes]:
    return {f"{prefix}report/metrics.json": json.dumps(report).encode()}


def test_a_skill_report_gives_every_default() -> None:
    d = report_defaults(_files("", REPORT), {"kind": "skill"})
    assert d == pytest.approx(
        {"push_m": 0.06, "perturb_m": 0.04, "push_rad": 0.2, "perturb_rad": 0.3, "push_s": 0.6}
    )


def test_a_task_reads_its_first_skills_report() -> None:
    manifest = {"kind": "task", "skills": [{"name": "approach"}, {"name": "open"}]}
    files = {**_files("skills/approach/", REPORT), **_files("skills/open/", {"checks": {}})}
    assert report_defaults(files, manifest)["push_s"] == pytest.approx(0.6)
    assert report_defaults(files, {"kind": "task", "skills": [{"name": 3}]}) == {}


@pytest.mark.parametrize(
    "report",
    [b"\xff not utf-8", b"[1, 2]", b"{not json", json.dumps({"checks": {"pos_extent_m": True}}).encode()],
)
def test_a_missing_or_bad_report_gives_none(report: bytes) -> None:
    assert report_defaults({"report/metrics.json": report}, {"kind": "skill"}) == {}
    assert report_defaults({}, {"kind": "skill"}) == {}


def test_options_take_the_reports_figures_and_keep_their_own_elsewhere() -> None:
    opts = SimOptions(seed=4, pushes=PushSpec(count=2, every_s=1.5))
    got = with_report_defaults(opts, {"push_m": 0.06, "push_s": 0.6, "perturb_rad": 0.1})
    assert got.pushes == PushSpec(count=2, every_s=1.5, default_s=0.6, push_m=0.06)
    assert (got.seed, got.perturb_rad, got.perturb_m) == (4, 0.1, SimOptions.perturb_m)
    assert with_report_defaults(opts, {}) == opts
