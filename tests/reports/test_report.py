"""The report stage end to end on a tiny trained skill; broken models fail with the right warning."""

from __future__ import annotations

import base64
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from report_data import train_tiny

from lieskill.reports.evaluate import EvalSettings
from lieskill.reports.report import assess, report_skill, report_task
from lieskill.stages.reported import SkillReport, SkillReportDir
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import load_trained

NAMES = [
    "rmse_pos_m",
    "demo_rmse_pos_m",
    "rmse_rot_rad",
    "dtw_pos_m",
    "frechet_pos_m",
    "final_pos_err_m",
    "final_rot_err_rad",
    "convergence_rate",
    "min_det_jacobian",
    "train_loss",
    "val_loss",
    "train_seconds",
    "epochs",
]
PNG = b"\x89PNG\r\n\x1a\n"


def _images(html: str) -> list[str]:
    return re.findall(r"<img src='([^']*)'", html)


@pytest.fixture(scope="module")
def good_report(
    tmp_path_factory: pytest.TempPathFactory, train_dir: Path, skill_data: SkillData
) -> tuple[Path, SkillReport]:
    out = tmp_path_factory.mktemp("rep") / "reach"
    out.mkdir()
    (out / "stale.txt").write_text("from an older report")
    s = EvalSettings(n_random=48, grid_points=800, slice_res=17, n_perturbed=2, n_demos_perturbed=2)
    return out, report_skill(train_dir, skill_data, out, settings=s)


def test_report_writes_every_file_with_the_fixed_metric_names(
    good_report: tuple[Path, SkillReport], skill_data: SkillData
) -> None:
    out, rep = good_report
    assert not (out / "stale.txt").exists()  # replaced as a whole
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temp dirs left
    for name in (
        "index.html",
        "metrics.json",
        "rollouts.rrd",
        "detj_slices.png",
        "loss.png",
        "rollouts_3d.png",
    ):
        assert (out / name).stat().st_size > 0, name
    doc = json.loads((out / "metrics.json").read_text())
    assert doc == rep.document
    assert SkillReportDir(out).read() == rep and SkillReportDir(out).read().document == doc
    assert rep.metrics == doc["metrics"] and rep.verdict.to_json() == doc["verdict"]
    assert rep.files.to_json() == doc["files"] and rep.files.rerun == "rollouts.rrd"
    for name in rep.files.figures:
        assert SkillReportDir(out).figure(name).read_bytes()[:8] == PNG, name
    for k in NAMES:
        assert k in doc and k in doc["metrics"], k
        assert doc[k] is not None, k
    assert len(doc["per_demo"]) == 4
    assert {r["split"] for r in doc["per_demo"]} == {"train", "val"}
    assert doc["settings"]["n_random"] == 48 and doc["settings"]["tol_pos_m"] > 0
    assert 0 <= doc["convergence_rate"] <= 1 and doc["epochs"] == 3
    # rmse_pos_m's reference: the demos' own index-aligned RMSE to their nearest other demo
    from lieskill.fidelity.metrics import rmse_spread

    demo_pos = [skill_data.poses[sl][:, :3] for sl in skill_data.demo_slices()]  # the target is the identity
    assert doc["demo_rmse_pos_m"] == pytest.approx(float(np.mean(rmse_spread(demo_pos))))
    # and the least RMSE one rollout per start could have (these demos start apart: 0 unless shared)
    from lieskill.fidelity.floor import START_TOL_FRACTION, rmse_floor
    from lieskill.fidelity.judge import motion_extent

    tol = START_TOL_FRACTION * motion_extent(demo_pos)
    assert doc["rmse_floor_pos_m"] == pytest.approx(float(np.mean(rmse_floor(demo_pos, tol))), abs=1e-12)


def test_the_verdict_judges_stable_and_faithful_separately_with_evidence(
    good_report: tuple[Path, SkillReport],
) -> None:
    out, report = good_report
    rep = report.document
    v = rep["verdict"]
    assert v == report.verdict.to_json()
    assert v["stable"] is True and v["faithful"] in ("good", "warn", "fail")
    assert v["status"] == ("FAIL" if v["failures"] else ("WARN" if v["faithful"] == "warn" else "PASS"))
    assert v["ok"] == (not v["failures"])
    assert "Stable: yes" in v["text"] and "Faithful:" in v["text"]
    fid = rep["fidelity"]
    assert isinstance(fid, dict)
    names = [f["name"] for f in fid["figures"]]
    assert names == ["dtw", "dtw_worst", "frechet", "end", "duration", "end_rot"]
    for f in fid["figures"]:  # every figure next to the demos' own, with its status
        assert f["reference"] is not None and f["reference"] > 0 and f["status"] in ("good", "warn", "fail")
        assert len(f["per_demo"]) == 4 and len(f["demo_spread"]) == 4
    assert rep["thresholds"] == {
        "faithful": 1.0,
        "fail": 2.0,
        "period_good": 0.05,
        "period_fail": 0.1,
        "fallback_fraction": 0.05,
        "tilt_floor_rad": 0.035,
        "spread_floor_fraction": 0.0,
    }
    for f in fid["figures"]:  # failed figures are named in the failures, with what to try
        if f["status"] == "fail":
            assert any(x.startswith("Not faithful: " + f["label"]) and "Try:" in x for x in v["failures"])
    html = (out / "index.html").read_text()
    assert "id='verdict'" in html and f"Verdict: {v['status']}" in html
    assert html.index("id='verdict'") < html.index("id='warnings'") < html.index("id='faithful'")
    assert html.index("id='faithful'") < html.index("id='stable'") < html.index("<h2>Figures")
    assert "demos&#x27; own" in html and "fidelity.png" in html
    imgs = _images(html)
    assert len(imgs) >= 8
    for src in imgs:  # self-contained: every image is an embedded PNG
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == PNG
    assert "http://" not in html and "https://" not in html
    assert "id='tolerances'" in html and "N = 48" in html


def test_a_skill_trained_on_one_shape_fails_on_another(
    tmp_path: Path, train_dir: Path, skill_data: SkillData, small: EvalSettings
) -> None:
    # the reach skill (straight exponential approaches) judged against curved demos to the same target
    import dataclasses

    from lieskill.fidelity.judge import Thresholds

    n, k = 30, len(skill_data.demo_names)
    t = np.arange(n) * skill_data.dt
    states = skill_data.states.copy()
    y0 = states[0]
    side = np.cross(y0[:3], [0.0, 0.0, 1.0])
    side = side / max(float(np.linalg.norm(side)), 1e-9)
    arc = 0.3 * np.sin(np.pi * t / t[-1])[:, None] * side[None, :]  # an arc 30 cm wide, not a line
    for d in range(k):  # four alike demos (3 % apart) of the arc from demo 0's start
        states[d * n : (d + 1) * n] = states[:n]
        states[d * n : (d + 1) * n, :3] += (1 + 0.03 * d) * arc
    other = dataclasses.replace(skill_data, states=states)
    rep = report_skill(train_dir, other, tmp_path / "other", settings=small)
    v = rep.verdict
    assert v.stable and not v.ok and v.status == "FAIL" and v.faithful == "fail"
    dtw = next(f for f in rep.document["fidelity"]["figures"] if f["name"] == "dtw")
    assert dtw["status"] == "fail" and dtw["ratio"] > 2.0
    assert any(f.startswith("Not faithful: DTW per sample") and "more demos" in f for f in v.failures)
    # the same skill on its own demos is closer to them than on the other shape
    own = report_skill(train_dir, skill_data, tmp_path / "own", settings=small, thresholds=Thresholds())
    own_dtw = next(f for f in own.document["fidelity"]["figures"] if f["name"] == "dtw")
    assert own_dtw["status"] == "good" and own_dtw["value"] < dtw["value"]


def test_rerun_recording_verifies_with_the_pinned_cli(good_report: tuple[Path, SkillReport]) -> None:
    out, _ = good_report
    rrd = out / "rollouts.rrd"
    assert rrd.read_bytes()[:4] in (b"RRF2", b"RRF0", b"RRF1")
    cli = Path(sys.executable).parent / "rerun"
    if not cli.exists():
        pytest.skip(f"no rerun CLI at {cli} to verify the recording")
    res = subprocess.run([str(cli), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr


def test_a_flow_with_a_fold_fails_with_the_det_j_warning(
    tmp_path: Path, train_dir: Path, skill_data: SkillData, small: EvalSettings
) -> None:
    _, model = load_trained(train_dir)
    psi = model.flow.psi
    psi.lipschitz *= 40.0  # far above the certified per-step budget: steps can fold
    psi._cache_key = None
    rep = report_skill(train_dir, skill_data, tmp_path / "fold", settings=small, model=model)
    v = rep.verdict
    assert not v.ok and v.stable is False
    det = rep.metrics["min_det_jacobian"]
    assert isinstance(det, float) and det <= 0
    assert any(f.startswith("det J ≤ 0") for f in v.failures), v.failures
    html = (tmp_path / "fold" / "index.html").read_text()
    assert "Verdict: FAIL" in html and "det J ≤ 0" in html


def test_a_primitive_with_the_sign_flipped_fails_the_stability_check(
    tmp_path: Path,
    train_dir: Path,
    skill_data: SkillData,
    small: EvalSettings,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # no weights make the primitive unstable (that is the point of it), so the test patches its
    # Python forward; the native evaluator packs the real primitive, so use the torch one here
    monkeypatch.setenv("LIESKILL_NATIVE", "0")
    _, model = load_trained(train_dir)
    prim = model.primitive
    orig = prim.forward
    prim.forward = lambda z: -orig(z)  # type: ignore[method-assign]
    rep = report_skill(train_dir, skill_data, tmp_path / "flip", settings=small, model=model)
    v, m = rep.verdict, rep.metrics
    assert not v.ok
    assert isinstance(m["convergence_rate"], float) and m["convergence_rate"] < 1.0
    assert any(f.startswith("Stability check failed") for f in v.failures)
    assert any("Lyapunov" in f for f in v.failures)
    assert not any(f.startswith("det J") for f in v.failures)  # the flow is still fine
    assert isinstance(m["min_det_jacobian"], float) and m["min_det_jacobian"] > 0


def test_changed_data_since_training_is_a_provenance_warning(
    tmp_path: Path, train_dir: Path, skill_data: SkillData, small: EvalSettings
) -> None:
    import dataclasses

    changed = dataclasses.replace(skill_data, states=skill_data.states + 1e-4)
    rep = report_skill(train_dir, changed, tmp_path / "r", settings=small)
    assert any(w.startswith("Provenance: the skill data differs") for w in rep.verdict.warnings)


def test_warnings_for_conflicts_few_demos_and_overfitting() -> None:
    settings = EvalSettings().__dict__
    checks = {"n_random": 10, "n_converged": 10, "lyapunov_decrease_rate": 1.0, "rollouts_finite": True}
    metrics = {"convergence_rate": 1.0, "min_det_jacobian": 0.5, "train_loss": 0.1, "val_loss": 0.5}
    v = assess(metrics, checks, settings, {"n_demos": 2, "conflicts": 3, "is_cycle": False})
    assert v.ok and v.stable and v.status == "PASS"
    text = " ".join(v.warnings)
    assert "Velocity conflicts" in text and "Too few demonstrations: 2" in text
    assert "Validation loss far above training loss" in text and "5.0×" in text
    v = assess({**metrics, "val_loss": 0.2}, checks, settings, {"n_demos": 5, "conflicts": 0})
    assert v.ok and v.warnings == []


def test_fidelity_decides_faithful_and_the_failure_says_what_to_try() -> None:
    from lieskill.fidelity import judge as FI

    settings = EvalSettings().__dict__
    checks = {"n_random": 10, "n_converged": 10, "lyapunov_decrease_rate": 1.0, "rollouts_finite": True}
    metrics = {"convergence_rate": 1.0, "min_det_jacobian": 0.5}
    t = np.linspace(0, 2 * np.pi, 100)
    demos = [np.stack([np.cos(t), np.sin(t), np.full_like(t, 0.01 * k)], 1) for k in range(3)]
    for off, status, ok, faithful in (
        (0.005, "PASS", True, "good"),
        (0.015, "WARN", True, "warn"),
        (0.05, "FAIL", False, "fail"),
    ):
        rolls = [d + np.array([0.0, 0.0, off]) for d in demos]
        figs = (FI.path_figure(demos, rolls, "dtw"), FI.path_figure(demos, rolls, "frechet"))
        fid = FI.Fidelity(figs, FI.motion_extent(demos), 3)
        v = assess(metrics, checks, settings, {"n_demos": 3}, fid)
        assert (v.status, v.ok, v.stable, v.faithful) == (status, ok, True, faithful), v.text
        assert "Stable: yes" in v.text
    assert any(f.startswith("Not faithful: DTW per sample") and "Try:" in f for f in v.failures)
    assert "Faithful: NO" in v.text
    unstable = assess({**metrics, "convergence_rate": 0.5}, {**checks, "n_converged": 5}, settings, {}, fid)
    assert not unstable.stable and unstable.status == "FAIL" and "Stable: NO" in unstable.text


def test_task_index_links_its_skills_with_a_timeline(
    tmp_path: Path, good_report: tuple[Path, SkillReport], skill_data: SkillData
) -> None:
    out, _ = good_report
    second = tmp_path / "skills" / "other"
    shutil.copytree(out, second)
    idx = report_task(
        "task", {"reach": out, "other": second}, tmp_path / "task", skills_data={"reach": skill_data}
    )
    html = idx.read_text()
    assert "reach" in html and "other" in html and "id='verdict'" in html
    for href in re.findall(r"<a href='([^']*)'", html):
        assert (idx.parent / href).is_file(), href
    assert (tmp_path / "task" / "timeline.png").read_bytes()[:8] == PNG


def test_cli_report_command(tmp_path: Path, train_dir: Path, skill_data: SkillData) -> None:
    from typer.testing import CliRunner

    from lieskill.cli import app

    skill_data.save(tmp_path / "data")
    res = CliRunner().invoke(
        app,
        [
            "report",
            str(train_dir),
            "--data",
            str(tmp_path / "data"),
            "--out",
            str(tmp_path / "r"),
            "--n-random",
            "8",
        ],
    )
    assert res.exit_code == 0, res.output
    assert "wrote" in res.output and (tmp_path / "r" / "metrics.json").is_file()


CHROMIUM = Path("/usr/bin/chromium")


def test_html_renders_in_headless_chromium(good_report: tuple[Path, SkillReport], tmp_path: Path) -> None:
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} not installed (Debian package `chromium`; .ci/run installs it)")
    out, _ = good_report
    cmd = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=10000",
        "--dump-dom",
        (out / "index.html").resolve().as_uri(),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    dom = res.stdout
    total = re.search(r'data-images-total="(\d+)"', dom)
    loaded = re.search(r'data-images-loaded="(\d+)"', dom)
    assert total and loaded, dom[:2000]
    assert int(total.group(1)) >= 8
    assert loaded.group(1) == total.group(1)
    assert 'id="verdict"' in dom and "Verdict: " in dom and 'id="fidelity"' in dom


def test_a_task_index_reads_an_earlier_report_and_shows_a_broken_one_as_missing(tmp_path: Path) -> None:
    earlier = {  # as the first report version wrote it: a verdict without status, stable, faithful
        "skill": "a",
        "group": "se3",
        "chart": "decoupled",
        "primitive": "tanh",
        "n_demos": 3,
        "verdict": {
            "ok": False,
            "text": "The skill failed 1 check(s).",
            "failures": ["x"],
            "warnings": ["y"],
        },
        "metrics": {"convergence_rate": 0.5},
        "files": {"html": "index.html", "metrics": "metrics.json", "rerun": None, "figures": []},
    }
    for name, text in (("a", json.dumps(earlier)), ("b", "{")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text(text)
    assert SkillReportDir(tmp_path / "a").read().verdict.status == "FAIL"
    idx = report_task("t", {k: tmp_path / k for k in "abc"}, tmp_path / "task")
    rows = re.findall(
        r"<tr><td class='l'><a href='[^']*'>(\w)</a></td><td class='l'>(\w+)</td><td>(\d+)</td>"
        r"<td class='l'>([^<]*)</td></tr>",
        idx.read_text(),
    )
    assert rows == [
        ("a", "FAIL", "2", "The skill failed 1 check(s)."),
        ("b", "FAIL", "0", "no report (run `lieskill report`)"),
        ("c", "FAIL", "0", "no report (run `lieskill report`)"),
    ]


def test_progress_goes_to_a_callable_or_a_rich_progress(
    tmp_path: Path, train_dir: Path, skill_data: SkillData, small: EvalSettings
) -> None:
    """The report says each phase: to a callable, or as the description of one rich task."""
    from rich.console import Console
    from rich.progress import Progress

    said: list[str] = []
    report_skill(train_dir, skill_data, tmp_path / "a", settings=small, progress=said.append)
    assert any("figures" in m for m in said) and said[-1].startswith(f"report {skill_data.name}: ")
    with Progress(console=Console(file=open(tmp_path / "bar.txt", "w"), force_terminal=False)) as bar:
        report_skill(train_dir, skill_data, tmp_path / "b", settings=small, progress=bar)
        (task,) = bar.tasks
    assert task.description == said[-1].replace(str(tmp_path / "a"), str(tmp_path / "b"))


def test_the_report_shows_model_selection_with_every_candidates_figures(
    tmp_path: Path, skill_data: SkillData
) -> None:
    """A skill trained with candidates: the page lists each, its figures, and the one kept."""
    train = train_tiny(skill_data, tmp_path / "train", epochs=2, candidates=[{"trajectory_weight": 1.0}])
    s = EvalSettings(n_random=16, grid_points=200, slice_res=9, n_perturbed=1, n_demos_perturbed=1)
    rep = report_skill(train, skill_data, tmp_path / "rep", settings=s)
    summary = rep.document["config"]["train_summary"]
    kept = summary["selected_candidate"]
    assert kept in (0, 1) and len(summary["candidates"]) == 2
    html = (tmp_path / "rep" / "index.html").read_text()
    section = html[html.index("id='selection'") :]
    assert "the base configuration" in section and "trajectory_weight=1.0" in section
    assert section.count("kept") >= 2  # the prose and the kept candidate's row
    for c in summary["candidates"]:
        assert set(c["figures"]["pos"]) == {"dtw", "dtw_worst", "frechet", "end", "duration"}
        assert f"{c['figures']['pos']['dtw']:.2f}×" in section
        # the share of workspace starts that converged, rounded down (99.6 % is not 100 %)
        assert f"<td class=''>{math.floor(1000 * c['converged']) / 10:g} %</td>" in section
