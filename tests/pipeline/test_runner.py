"""Pipeline caching: a second run does nothing, a changed key reruns its readers; atomicity."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from lieskill.errors import PipelineError
from lieskill.pipeline import Workspace, atomic_dir, build_stages, content_hash, run_stages
from lieskill.pipeline.runner import StageOutcome


def _run(root: Path, lines: list[str] | None = None) -> dict[str, StageOutcome]:
    ws = Workspace.open(root)
    out = lines if lines is not None else []
    stages = build_stages(ws, ws.config(), out.append)
    return {o.name: o for o in run_stages(stages, ws.lock_path, out.append)}


def _edit(root: Path, *path: str | int, value: object) -> None:
    cfg_path = root / "lieskill.yaml"
    data = yaml.safe_load(cfg_path.read_text())
    node = data
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    cfg_path.write_text(yaml.safe_dump(data))


ALL = {"ingest", "prepare", "segment", "train:approach", "train:grasp_twist_pull"}


def test_second_run_does_nothing(door_ws: Path, fake_train: list[str]) -> None:
    first = _run(door_ws)
    assert set(first) == ALL and all(o.ran for o in first.values())
    assert all(o.reasons == ("never run",) for o in first.values())
    lines: list[str] = []
    second = _run(door_ws, lines)
    assert not any(o.ran for o in second.values())
    assert lines == [f"{n}: up to date" for n in first]
    lock = json.loads((door_ws / "lieskill.lock").read_text())
    assert set(lock["stages"]) == ALL
    assert lock["stages"]["prepare"]["config"]["prepare.window"] == 25
    assert fake_train == ["approach", "grasp_twist_pull"]


def test_changed_train_key_reruns_only_that_skill(door_ws: Path, fake_train: list[str]) -> None:
    _run(door_ws)
    _edit(door_ws, "skills", 0, "train", "lr", value=0.01)
    lines: list[str] = []
    out = _run(door_ws, lines)
    assert [n for n, o in out.items() if o.ran] == ["train:approach"]
    assert "config key skills.approach.train.lr changed (0.001 → 0.01)" in out["train:approach"].reasons
    assert any(
        line.startswith("train:approach: running (config key skills.approach.train.lr") for line in lines
    )


def test_changed_prepare_key_reruns_prepare_and_downstream(door_ws: Path, fake_train: list[str]) -> None:
    _run(door_ws)
    _edit(door_ws, "prepare", "window", value=31)
    out = _run(door_ws)
    assert not out["ingest"].ran
    assert out["prepare"].reasons == ("config key prepare.window changed (25 → 31)",)
    assert out["segment"].reasons == ("input prepared changed",)


def test_changed_segment_key_leaves_ingest_and_prepare(door_ws: Path, fake_train: list[str]) -> None:
    _run(door_ws)
    _edit(door_ws, "segment", "auto", "dwell_min_s", value=0.3)
    out = _run(door_ws)
    assert not out["ingest"].ran and not out["prepare"].ran
    assert out["segment"].reasons == ("config key segment.auto.dwell_min_s changed (0.2 → 0.3)",)


def test_missing_output_reruns(door_ws: Path, fake_train: list[str]) -> None:
    _run(door_ws)
    import shutil

    shutil.rmtree(door_ws / "prepared")
    out = _run(door_ws)
    assert out["prepare"].reasons == ("output prepared missing",)
    assert not out["segment"].ran  # same content again


def test_interrupted_stage_keeps_previous_outputs(
    door_ws: Path, fake_train: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    _run(door_ws)
    before = content_hash(door_ws / "segments")
    lock_before = (door_ws / "lieskill.lock").read_text()
    import lieskill.stages.segment as seg

    def broken(result: object, cfg: object, folder: Path) -> None:
        (folder / "proposals.yaml").write_text("half written")
        raise KeyboardInterrupt

    monkeypatch.setattr(seg, "write_segments", broken)
    _edit(door_ws, "segment", "auto", "dwell_min_s", value=0.3)
    with pytest.raises(KeyboardInterrupt):
        _run(door_ws)
    assert content_hash(door_ws / "segments") == before
    assert (door_ws / "lieskill.lock").read_text() == lock_before
    assert not [p for p in door_ws.iterdir() if p.name.startswith(".")]


def test_missing_train_stage_is_a_pipeline_error(door_ws: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "lieskill.stages.train", None)
    with pytest.raises(PipelineError, match="train stage is not available"):
        _run(door_ws)


def test_atomic_dir_replaces_only_on_success(tmp_path: Path) -> None:
    target = tmp_path / "out"
    with atomic_dir(target) as tmp:
        (tmp / "a").write_text("1")
    with pytest.raises(RuntimeError), atomic_dir(target) as tmp:
        (tmp / "a").write_text("2")
        raise RuntimeError
    assert (target / "a").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_file_system_without_atomic_exchange_still_replaces_outputs(
    door_ws: Path, fake_train: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The fallback of lieskill.atomic (two renames, rolled back by the next run's cleanup)."""
    import lieskill.atomic

    monkeypatch.setattr(lieskill.atomic, "_EXCHANGE", None)
    _run(door_ws)
    before = content_hash(door_ws / "prepared")
    _edit(door_ws, "prepare", "window", value=21)
    out = _run(door_ws)
    assert out["prepare"].ran and content_hash(door_ws / "prepared") != before
    assert not [p for p in door_ws.iterdir() if p.name.startswith(".")]


def test_stage_selection_by_name_and_group(door_ws: Path) -> None:
    from lieskill.errors import ConfigError
    from lieskill.pipeline.stages import select_stages

    ws = Workspace.open(door_ws)
    cfg = ws.config()
    stages = build_stages(ws, cfg, print)
    assert select_stages(stages, ["train"], cfg) == {"train:approach", "train:grasp_twist_pull"}
    assert select_stages(stages, ["train:approach", "ingest"], cfg) == {"train:approach", "ingest"}
    with pytest.raises(ConfigError, match=r"no stage 'train:appr'.*train:approach"):
        select_stages(stages, ["train:appr"], cfg)
    with pytest.raises(ConfigError, match=r"package stages are off \(package.enabled: false"):
        select_stages(stages, ["package"], cfg)
