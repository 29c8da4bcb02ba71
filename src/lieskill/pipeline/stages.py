"""The workspace's stage graph: ingest → prepare → segment → train:<skill> (one per skill).

Config keys each stage reads (recorded in ``lieskill.lock``):

* ``ingest``: ``sources.*``; inputs: the source files;
* ``prepare``: ``prepare.*``; input ``store/``;
* ``segment``: ``segment.*`` and, per skill, ``skills.<name>.{segment,target,stride,model.group,
  model.chart}``, ``tasks``; inputs ``prepared/`` and the segments file;
* ``train:<name>``: ``skills.<name>.{model,train}``; input ``segments/skills/<name>/``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from lieskill.errors import PipelineError
from lieskill.pipeline.cache import atomic_dir, flatten
from lieskill.pipeline.runner import Stage
from lieskill.pipeline.workspace import Workspace
from lieskill.schemas.config import WorkspaceConfig

__all__ = ["STAGE_NAMES", "build_stages", "run_ingest", "run_prepare", "run_segment", "run_train"]

#: Stage names in order (``train`` expands to one ``train:<skill>`` per skill).
STAGE_NAMES = ("ingest", "prepare", "segment", "train")

Echo = Callable[[str], None]


def run_ingest(ws: Workspace, cfg: WorkspaceConfig, echo: Echo = print) -> None:
    """Ingest the configured sources into ``store/`` (atomically)."""
    from lieskill.stages.ingest import ingest_sources

    paths = ws.source_paths(cfg)
    report = ingest_sources(paths, cfg.sources.ingest, ws.store)
    echo(f"  ingest: {len(report.demos)} demos at {report.fps} fps from {len(paths)} sources")


def run_prepare(ws: Workspace, cfg: WorkspaceConfig, echo: Echo = print) -> None:
    """Filter the store's demos into ``prepared/`` (atomically)."""
    from lieskill.datasets.store import read_store
    from lieskill.stages.prepare import prepare_demos, save_prepared

    demos = read_store(ws.store)
    prep = prepare_demos(demos, cfg.prepare)
    with atomic_dir(ws.prepared) as tmp:
        save_prepared(prep, tmp)
    echo(
        f"  prepare: {len(prep.demos)} demos filtered "
        f"(SG window {cfg.prepare.window}, order {cfg.prepare.order})"
    )


def run_segment(ws: Workspace, cfg: WorkspaceConfig, echo: Echo = print) -> None:
    """Cut the prepared demos and write proposals and skill data into ``segments/`` (atomically)."""
    from lieskill.stages.prepare import load_prepared
    from lieskill.stages.segment import segment_demos, write_segments

    prep = load_prepared(ws.prepared)
    seg_file = ws.resolve(cfg.segment.segments_file) if cfg.segment.segments_file else None
    result = segment_demos(prep, cfg, seg_file)
    with atomic_dir(ws.segments) as tmp:
        write_segments(result, cfg, tmp)
    for name, data in result.skills.items():
        n_conf = len(result.conflicts[name])
        echo(
            f"  segment: skill {name}: {len(data.demo_names)} segments, "
            f"{data.states.shape[0]} samples"
            + (f", {n_conf} velocity conflicts (see segments/proposals.yaml)" if n_conf else "")
        )


def _load_train() -> Any:
    import importlib

    try:
        train = importlib.import_module("lieskill.stages.train")
    except ImportError as exc:
        raise PipelineError(f"the train stage is not available in this installation ({exc})") from None
    return train


def run_train(ws: Workspace, cfg: WorkspaceConfig, skill: str, echo: Echo = print) -> None:
    """Train one skill from ``segments/skills/<skill>/`` into ``skills/<skill>/``.

    Shows a progress bar with the train/validation loss; a compatible checkpoint in
    ``skills/<skill>/checkpoint/`` is resumed by the train stage.
    """
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from lieskill.stages.skilldata import SkillData

    train = _load_train()
    sc = cfg.skill(skill)
    data = SkillData.load(ws.skill_data(skill))
    ws.skill(skill).parent.mkdir(parents=True, exist_ok=True)
    columns = (
        TextColumn("  {task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, transient=False) as progress:
        result = train.train_skill(data, sc.model, sc.train, ws.skill(skill), progress=progress)
    summary: dict[str, Any] = dict(getattr(result, "summary", {}) or {})
    keys = ("epochs_run", "best_epoch", "best_val_loss", "stop_reason", "train_seconds")
    shown = ", ".join(
        f"{k} {summary[k]:.4g}" if isinstance(summary[k], float) else f"{k} {summary[k]}"
        for k in keys
        if k in summary
    )
    echo(f"  train: skill {skill} done" + (f" ({shown})" if shown else ""))
    for msg in getattr(result, "warnings", []) or []:
        echo(f"  train: warning: {msg}")


def _skill_seg_keys(cfg: WorkspaceConfig) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for s in cfg.skills:
        sub = {
            "segment": s.segment,
            "target": s.target.model_dump(mode="json"),
            "stride": s.stride,
            "model": {"group": s.model.group, "chart": s.model.chart},
        }
        out.update(flatten(sub, f"skills.{s.name}"))
    return out


def build_stages(ws: Workspace, cfg: WorkspaceConfig, echo: Echo = print) -> list[Stage]:
    """The workspace's stages in order (see the module docstring)."""
    root = ws.root
    dump = cfg.model_dump(mode="json")
    stages = [
        Stage(
            "ingest",
            lambda: ws.source_paths(cfg),
            [ws.store],
            flatten(dump["sources"], "sources"),
            lambda: run_ingest(ws, cfg, echo),
            root,
        ),
        Stage(
            "prepare",
            lambda: [ws.store],
            [ws.prepared],
            flatten(dump["prepare"], "prepare"),
            lambda: run_prepare(ws, cfg, echo),
            root,
            ["ingest"],
        ),
    ]
    seg_cfg = flatten(dump["segment"], "segment") | _skill_seg_keys(cfg)
    seg_cfg["tasks"] = dump["tasks"]
    seg_inputs: list[Path] = [ws.prepared]
    if cfg.segment.segments_file:
        seg_inputs.append(ws.resolve(cfg.segment.segments_file))
    stages.append(
        Stage(
            "segment",
            lambda: seg_inputs,
            [ws.segments],
            seg_cfg,
            lambda: run_segment(ws, cfg, echo),
            root,
            ["prepare"],
        )
    )
    for s in cfg.skills:
        stages.append(_train_stage(ws, cfg, s.name, echo))
    return stages


def _train_stage(ws: Workspace, cfg: WorkspaceConfig, name: str, echo: Echo) -> Stage:
    sk = dump_skill(cfg, name)
    keys = flatten({"model": sk["model"], "train": sk["train"]}, f"skills.{name}")
    return Stage(
        f"train:{name}",
        lambda: [ws.skill_data(name)],
        [ws.skill(name)],
        keys,
        lambda: run_train(ws, cfg, name, echo),
        ws.root,
        ["segment"],
    )


def dump_skill(cfg: WorkspaceConfig, name: str) -> dict[str, Any]:
    """JSON form of one skill's config."""
    out: dict[str, Any] = cfg.skill(name).model_dump(mode="json")
    return out
