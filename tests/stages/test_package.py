"""The package stage: layout, manifest content, zip = folder, determinism, atomicity, tasks."""

from __future__ import annotations

import hashlib
import json
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "runtime"))

from artifact_factory import quat_z, se3_skill_data, trained

from lieskill.errors import ArtifactError, InputError
from lieskill.schemas.config import WorkspaceConfig, parse_config
from lieskill.schemas.manifest import ArtifactManifest, manifest_digest
from lieskill.stages.package import package_skill, package_task

#: the workspace configuration the fixture's skill is packaged with
CONFIG = {"skills": [{"name": "reach", "model": {"group": "se3"}, "train": {"seed": 0}}]}


def old_report(ok: bool = True, **metrics: object) -> dict[str, object]:
    """A ``metrics.json`` as the first report version wrote it (no status, stable, faithful)."""
    return {
        "skill": "reach",
        "group": "se3",
        "chart": "decoupled",
        "primitive": "tanh",
        "n_demos": 4,
        "verdict": {"ok": ok, "text": "The skill passed every check.", "failures": [], "warnings": []},
        **metrics,
        "metrics": metrics,
        "files": {"html": "index.html", "metrics": "metrics.json", "rerun": None, "figures": []},
    }


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("pkg")
    data = se3_skill_data("reach")
    train_dir = trained(tmp, data)
    src = tmp / "sources" / "demo.csv"
    src.parent.mkdir()
    src.write_text("t,x\n0,1\n")
    report = tmp / "reports" / "reach"
    (report / "img").mkdir(parents=True)
    (report / "index.html").write_text("<html>report</html>")
    (report / "img" / "a.png").write_bytes(b"\x89PNG fake")
    (report / ".hidden").write_text("skip me")
    (report / "metrics.json").write_text(
        json.dumps(old_report(convergence_rate=0.99, rmse=0.004, stable=True, note="text", gone=None))
    )
    folder = package_skill(
        train_dir,
        data,
        tmp / "artifacts",
        report_dir=report,
        sources={"sources/demo.csv": src},
        config=parse_config(CONFIG),
        frame_id="base_link",
        child_frame_id="gripper_link",
    )
    return tmp, folder


def test_layout_and_zip_hold_the_same_files(built: tuple[Path, Path]) -> None:
    tmp, folder = built
    assert folder == tmp / "artifacts" / "reach"
    names = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
    assert names == [
        "config.json",
        "manifest.json",
        "model.safetensors",
        "report/img/a.png",
        "report/index.html",
        "report/metrics.json",
    ]
    with zipfile.ZipFile(tmp / "artifacts" / "reach.lieskill") as zf:
        assert sorted(zf.namelist()) == names
        for n in names:
            assert zf.read(n) == (folder / n).read_bytes()
    # no temporary leftovers, no pickle anywhere
    assert sorted(p.name for p in (tmp / "artifacts").iterdir()) == ["reach", "reach.lieskill"]
    for n in names:
        assert not (folder / n).read_bytes().startswith(b"\x80")


def test_manifest_content(built: tuple[Path, Path]) -> None:
    tmp, folder = built
    doc = json.loads((folder / "manifest.json").read_text())
    m = ArtifactManifest.model_validate(doc)
    assert doc["manifest_sha256"] == manifest_digest(doc)
    assert (m.schema_, m.schema_version, m.kind, m.name) == ("lieskill.artifact", 1, "skill", "reach")
    assert (m.group, m.chart, m.primitive) == ("se3", "decoupled", "tanh")
    assert (
        m.constraint is not None and m.constraint["kind"] in ("poly", "lieflows") and "delta" in m.constraint
    )
    assert m.network is not None and m.network.field_spec["hidden"] == [16, 16]
    assert m.network.tensors["flow.psi.weights_raw.0"] == [16, 6]
    assert (
        m.target is not None
        and m.target.frame_id == "base_link"
        and m.target.child_frame_id == "gripper_link"
    )
    np.testing.assert_allclose(m.target.pose, [0.5, 0.1, 0.3, 0, 0, 0, 1])
    assert m.normalisation is not None and len(m.normalisation["scale"]) == 6
    cfg: WorkspaceConfig = parse_config(CONFIG)
    assert m.training is not None and m.training.seed == 0
    assert m.training.model == cfg.skills[0].model.model_dump(mode="json")
    assert m.training.model["group"] == "se3"
    assert m.training.train == cfg.skills[0].train.model_dump(mode="json")
    assert m.dataset is not None and m.dataset.n_demos == 4 and m.dataset.n_samples == 160
    src = tmp / "sources" / "demo.csv"
    assert [(s.path, s.sha256) for s in m.dataset.sources] == [
        ("sources/demo.csv", hashlib.sha256(src.read_bytes()).hexdigest())
    ]
    assert {"best_val_loss", "best_train_loss", "epochs_run"} <= set(m.metrics)
    assert m.metrics["report.convergence_rate"] == 0.99 and m.metrics["report.verdict_ok"] == 1
    # numbers only (booleans as 0/1): no text, no null
    assert m.metrics["report.stable"] == 1
    assert "report.note" not in m.metrics and "report.gone" not in m.metrics
    assert m.tolerances["best_val_loss"] > 0
    for rel, digest in m.files.items():
        assert hashlib.sha256((folder / rel).read_bytes()).hexdigest() == digest
    assert (folder / "model.safetensors").read_bytes() == (
        tmp / "skills" / "reach" / "model.safetensors"
    ).read_bytes()
    recorded = json.loads((folder / "config.json").read_text())
    assert recorded["skill"] == "reach" and recorded["workspace"] == cfg.model_dump(mode="json")


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (None, r"metrics\.json: no such file; run `lieskill report` or drop --report"),
        ("{", r"metrics\.json: cannot read the report \(Expecting .*\); re-run `lieskill report`"),
        ('{"metrics": {}, "verdict": {"ok": true}}', r"cannot read the report \(skill: Field required"),
    ],
    ids=["missing", "not-json", "not-a-report"],
)
def test_a_report_folder_without_a_readable_report_is_refused_by_name(
    built: tuple[Path, Path], tmp_path: Path, content: str | None, why: str
) -> None:
    tmp, _ = built
    report = tmp_path / "report"
    report.mkdir()
    (report / "index.html").write_text("<html>report</html>")
    if content is not None:
        (report / "metrics.json").write_text(content)
    with pytest.raises(InputError, match=str(report / "metrics.json") + ": ") as exc:
        package_skill(tmp / "skills" / "reach", se3_skill_data("reach"), tmp_path / "out", report_dir=report)
    assert len(str(exc.value).splitlines()) == 1
    assert exc.match(why)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())  # nothing written


def test_lieskill_package_refuses_a_broken_report_in_one_line_with_its_exit_code(
    built: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from lieskill.cli import main

    tmp, _ = built
    se3_skill_data("reach").save(tmp_path / "data")
    report = tmp_path / "report"
    report.mkdir()
    (report / "metrics.json").write_text('{"skill": "reach"}')
    args = ["package", str(tmp / "skills" / "reach"), "--data", str(tmp_path / "data")]
    with pytest.raises(SystemExit) as exc:
        main([*args, "--out", str(tmp_path / "out"), "--report", str(report)])
    err = capsys.readouterr().err
    assert exc.value.code == InputError.exit_code and exc.value.code != 70
    assert err.splitlines() == [
        f"lieskill: error: {report / 'metrics.json'}: cannot read the report (group: Field required); "
        "re-run `lieskill report`"
    ]


def test_packaging_is_deterministic(built: tuple[Path, Path], tmp_path: Path) -> None:
    tmp, _ = built
    data = se3_skill_data("reach")
    again = package_skill(tmp / "skills" / "reach", data, tmp_path)
    first = package_skill(tmp / "skills" / "reach", data, tmp_path / "b")
    assert (again.parent / "reach.lieskill").read_bytes() == (first.parent / "reach.lieskill").read_bytes()
    # re-packaging in place replaces the old outputs atomically
    package_skill(tmp / "skills" / "reach", data, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b", "reach", "reach.lieskill"]


def test_wrong_data_refused(built: tuple[Path, Path], tmp_path: Path) -> None:
    tmp, _ = built
    other = se3_skill_data("reach", seed=7)
    with pytest.raises(ArtifactError, match="trained on other data"):
        package_skill(tmp / "skills" / "reach", other, tmp_path)
    assert not any(tmp_path.iterdir())
    with pytest.raises(InputError, match="does not exist"):
        package_skill(
            tmp / "skills" / "reach", se3_skill_data("reach"), tmp_path, sources={"x": tmp_path / "nope"}
        )
    with pytest.raises(ArtifactError, match="cannot read the trained model"):
        package_skill(tmp_path / "missing", se3_skill_data("reach"), tmp_path)


def test_package_task(tmp_path: Path) -> None:
    a = se3_skill_data("approach", np.array([0.5, 0.0, 0.3, *quat_z(0.0)]), gripper=0.08, seed=1)
    b = se3_skill_data("pull", np.array([0.3, 0.2, 0.3, *quat_z(0.6)]), gripper=0.0, seed=2)
    fa = package_skill(trained(tmp_path, a, "linear"), a, tmp_path / "artifacts")
    fb = package_skill(trained(tmp_path, b, "linear"), b, tmp_path / "artifacts")
    task = package_task("open", [fa, fb], tmp_path / "artifacts", tolerances=[0.02, 0.01])
    doc = json.loads((task / "manifest.json").read_text())
    m = ArtifactManifest.model_validate(doc)
    assert m.kind == "task" and [(s.name, s.switch_tolerance) for s in m.skills] == [
        ("approach", 0.02),
        ("pull", 0.01),
    ]
    assert "skills/pull/model.safetensors" in m.files and "skills/approach/manifest.json" in m.files
    assert (task / "skills" / "pull" / "model.safetensors").read_bytes() == (
        fb / "model.safetensors"
    ).read_bytes()
    # a damaged skill artifact is not packaged into a task
    (fb / "config.json").write_text("{}")
    with pytest.raises(ArtifactError, match="modified"):
        package_task("open2", [fa, fb], tmp_path / "artifacts")
    with pytest.raises(ArtifactError, match="one tolerance per skill"):
        package_task("open3", [fa], tmp_path / "artifacts", tolerances=[0.1, 0.2])


# ---------------------------------------------------------------------- kills (issue 11.5)
def _manifest_sha(folder: Path) -> tuple[str, str]:
    """(the folder's, the zip's) manifest self-hash."""
    zpath = folder.with_name(folder.name + ".lieskill")
    with zipfile.ZipFile(zpath) as zf:
        z = json.loads(zf.read("manifest.json"))["manifest_sha256"]
    return json.loads((folder / "manifest.json").read_text())["manifest_sha256"], z


def test_a_kill_while_writing_leaves_the_previous_outputs(
    built: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from lieskill.runtime import load_skill

    tmp, _ = built
    data = se3_skill_data("reach")
    old = package_skill(tmp / "skills" / "reach", data, tmp_path)
    before = _manifest_sha(old)
    real = Path.write_bytes
    calls = {"n": 0}

    def killed(self: Path, data: bytes) -> int:
        calls["n"] += 1
        if calls["n"] == 3:  # in the middle of the new folder
            raise KeyboardInterrupt
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", killed)
    with pytest.raises(KeyboardInterrupt):
        package_skill(tmp / "skills" / "reach", data, tmp_path, frame_id="elsewhere")
    monkeypatch.undo()
    assert _manifest_sha(old) == before  # both old, both intact
    assert load_skill(old).manifest["target"]["frame_id"] == "world"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["reach", "reach.lieskill"], "temporaries left"


def test_a_kill_between_the_two_renames_heals_on_the_next_run(
    built: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The one window: the folder exchanged, the zip not yet renamed. Both stay verifiable,
    and the next package run (what the stage does when its outputs differ from the lock) agrees."""
    from lieskill import atomic
    from lieskill.runtime import load_skill

    tmp, _ = built
    data = se3_skill_data("reach")
    folder = package_skill(tmp / "skills" / "reach", data, tmp_path)

    def killed(*_: object, **__: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic, "commit_file", killed)
    with pytest.raises(KeyboardInterrupt):
        package_skill(tmp / "skills" / "reach", data, tmp_path, frame_id="elsewhere")
    monkeypatch.undo()
    new, old = _manifest_sha(folder)
    assert new != old
    assert load_skill(folder).manifest["target"]["frame_id"] == "elsewhere"
    assert load_skill(folder.with_name("reach.lieskill")).manifest["target"]["frame_id"] == "world"
    package_skill(tmp / "skills" / "reach", data, tmp_path, frame_id="elsewhere")
    a, b = _manifest_sha(folder)
    assert a == b == new
    assert sorted(p.name for p in tmp_path.iterdir()) == ["reach", "reach.lieskill"]


def test_stale_temporaries_of_a_killed_run_are_removed(built: tuple[Path, Path], tmp_path: Path) -> None:
    tmp, _ = built
    stale = tmp_path / ".reach.tmp-999999999-abcd"  # a dead PID: SIGKILL left it
    (stale / "report").mkdir(parents=True)
    (stale / "model.safetensors").write_bytes(b"x" * 1000)
    (tmp_path / ".reach.lieskill.tmp-999999999-abcd").write_bytes(b"partial zip")
    package_skill(tmp / "skills" / "reach", se3_skill_data("reach"), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["reach", "reach.lieskill"]
