"""CLI of the pipeline: init, schema, run, bad configs (one line, exit 2), demo end to end."""

from __future__ import annotations

import hashlib
import importlib
import json
import shutil
from pathlib import Path

import pytest
import yaml
from cli_helpers import run_cli as _cli
from cli_helpers import small_examples

from lieskill.pipeline.examples import init_workspace


@pytest.fixture(scope="module")
def door_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("door_cli")
    init_workspace(root, "door", n_demos=2)
    return root


@pytest.fixture
def door_ws(door_template: Path, tmp_path: Path) -> Path:
    root = tmp_path / "ws"
    shutil.copytree(door_template, root)
    return root


def test_schema_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _cli(["schema"], capsys)
    assert code == 0
    assert json.loads(out)["title"] == "WorkspaceConfig"


def test_init_template_and_refuse_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, _ = _cli(["init", str(tmp_path / "w")], capsys)
    assert code == 0 and (tmp_path / "w" / "lieskill.yaml").is_file()
    code, _, err = _cli(["init", str(tmp_path / "w")], capsys)
    assert code == 3 and "--force" in err


def test_bad_config_is_one_line_with_key_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _cli(["init", str(tmp_path / "w")], capsys)
    cfg = tmp_path / "w" / "lieskill.yaml"
    data = yaml.safe_load(cfg.read_text())
    data["skills"][0]["model"]["constraint"]["kind"] = "box"
    cfg.write_text(yaml.safe_dump(data))
    code, _, err = _cli(["run", str(tmp_path / "w")], capsys)
    assert code == 2
    assert err.count("\n") == 1
    assert "skills[0].model.constraint.kind" in err and '"box"' in err and "'poly'" in err


def test_run_without_workspace(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _cli(["run", str(tmp_path)], capsys)
    assert code == 2 and "lieskill init" in err


def test_bad_executor_options_are_one_line(door_ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _cli(["run", str(door_ws), "--executor", "dask"], capsys)
    assert code == 2 and err.strip().endswith("--executor: got 'dask'; allowed: local, ray")
    assert len(err.strip().splitlines()) == 1 and "running" not in out
    code, _, err = _cli(["train", str(door_ws), "--ray-address", "127.0.0.1:6379"], capsys)
    assert code == 2 and "only with the Ray executor; add --executor ray" in err
    assert not (door_ws / "lieskill.lock").exists()


def test_sweep_refuses_an_unnamed_or_unknown_skill(
    door_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid = tmp_path / "sweep.yaml"
    grid.write_text("params:\n  train.lr: [0.001]\n")
    code, _, err = _cli(["sweep", str(door_ws), "--grid", str(grid)], capsys)
    assert code == 2 and "skill: the workspace has 2 skills (approach, grasp_twist_pull); name one" in err
    code, _, err = _cli(["sweep", str(door_ws), "--grid", str(grid), "--skill", "door"], capsys)
    assert code == 2 and "--skill: 'door' is no skill of the workspace" in err
    grid.write_text("skill: approach\nparams:\n  train.lr: [7.0]\n")
    code, _, err = _cli(["sweep", str(door_ws), "--grid", str(grid)], capsys)
    assert code == 2 and "trial 0 (train.lr=7)" in err and len(err.strip().splitlines()) == 1
    assert not (door_ws / "sweeps").exists() and not (door_ws / "lieskill.lock").exists()


def test_stage_commands_with_cache(door_ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _cli(["segment", str(door_ws)], capsys)
    assert code == 7 and "input prepared does not exist" in err
    code, out, _ = _cli(["run", str(door_ws), "--stage", "ingest", "--stage", "prepare"], capsys)
    assert code == 0 and "ingest: running (never run)" in out and "prepare: running" in out
    code, out, _ = _cli(["segment", str(door_ws)], capsys)
    assert code == 0 and "segment: running (never run)" in out
    code, out, _ = _cli(["prepare", str(door_ws)], capsys)
    assert code == 0 and "prepare: up to date" in out
    assert (door_ws / "segments" / "proposals.yaml").is_file()


def _has_train() -> bool:
    try:
        mod = importlib.import_module("lieskill.stages.train")
    except ImportError:
        return False
    return hasattr(mod, "train_skill")


HAS_TRAIN = _has_train()


def _weights(root: Path) -> dict[str, str]:
    return {
        p.parent.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted((root / "skills").glob("*/model.safetensors"))
    }


@pytest.mark.slow
@pytest.mark.skipif(not HAS_TRAIN, reason="lieskill.stages.train has not landed yet")
def test_demo_end_to_end_cached_and_deterministic(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    small_examples(monkeypatch, epoch_samples=1024)  # model selection kept: two models per skill
    args = ["demo", "--example", "door", "--demos", "3", "--epochs", "3", "--budget", "30"]
    args += ["--random-starts", "20"]
    code, out, err = _cli([*args, "--out", str(tmp_path / "a")], capsys)
    assert code == 0, err
    assert "train:approach: running (never run)" in out and "demo: done" in out
    for name in ("approach", "grasp_twist_pull"):
        assert (tmp_path / "a" / "skills" / name / "model.safetensors").is_file()
        sel = json.loads((tmp_path / "a" / "skills" / name / "selection.json").read_text())
        assert len(sel["candidates"]) == 2 and sel["selected"] in (0, 1)
        assert (tmp_path / "a" / "reports" / name / "index.html").is_file()
        assert (tmp_path / "a" / "artifacts" / f"{name}.lieskill").is_file()
    assert (tmp_path / "a" / "reports" / "task-open_door" / "index.html").is_file()
    assert (tmp_path / "a" / "artifacts" / "open_door.lieskill").is_file()
    code, out, _ = _cli([*args, "--out", str(tmp_path / "a")], capsys)
    assert code == 0 and "0 of 11 stages ran" in out
    # the same configuration in a new workspace trains the same weights (its reports and
    # artifacts would only repeat a's: trained up to the train stage)
    c = tmp_path / "c"
    code, _, err = _cli(["init", str(c), "--example", "door", "--demos", "3"], capsys)
    assert code == 0, err
    (c / "lieskill.yaml").write_bytes((tmp_path / "a" / "lieskill.yaml").read_bytes())
    stages = [x for st in ("ingest", "prepare", "segment", "train") for x in ("--stage", st)]
    code, out, err = _cli(["run", str(c), *stages], capsys)
    assert code == 0 and "report:" not in out, err
    assert _weights(tmp_path / "a") == _weights(c) and len(_weights(c)) == 2


@pytest.mark.slow
@pytest.mark.skipif(not HAS_TRAIN, reason="lieskill.stages.train has not landed yet")
def test_killed_training_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    train = importlib.import_module("lieskill.stages.train")
    real = train.train_skill
    args = ["demo", "--example", "door", "--demos", "3", "--epochs", "6", "--out", str(tmp_path)]
    small_examples(monkeypatch, epoch_samples=1024, candidates=[])

    def killed(*a: object, **kw: object) -> object:
        def cb(m: dict[str, float]) -> None:
            if m["epoch"] == 5:  # just after the epoch-5 checkpoint
                raise KeyboardInterrupt

        return real(*a, callback=cb, **kw)

    monkeypatch.setattr(train, "train_skill", killed)
    code, _, err = _cli(args, capsys)
    assert code == 130
    assert not (tmp_path / "skills" / "approach" / "model.safetensors").exists()
    monkeypatch.setattr(train, "train_skill", real)
    code, out, err = _cli(args, capsys)
    assert code == 0, err
    assert "train:approach: running (never run)" in out
    summary = json.loads((tmp_path / "skills" / "approach" / "train_summary.json").read_text())
    assert summary["resumed_from_epoch"] == 5 and summary["epochs_run"] == 6
