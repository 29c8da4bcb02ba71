"""The workspace's stage graph: ingest → prepare → segment → train:<skill> (one per skill).

Config keys each stage reads (recorded in ``lieskill.lock``):

* ``ingest``: ``sources.*``; inputs: the source files;
* ``prepare``: ``prepare.*``; input ``store/``;
* ``segment``: ``segment.*`` and, per skill, ``skills.<name>.{segment,target,stride,model.group,
  model.chart}``, ``tasks``; inputs ``prepared/`` and the segments file;
* ``train:<name>``: ``skills.<name>.{model,train}``; input ``segments/skills/<name>/``;
* ``report:<name>``: ``report.*``; inputs ``skills/<name>/`` and its skill data;
* ``package:<name>``: ``package.*`` and the whole config (recorded in the artifact);
  inputs the trained skill, its data, its report and the sources;
* ``report:task:<t>`` / ``package:task:<t>``: a task's index page / artifact from its skills'.

The train and report stages of a skill also carry their work as a
:class:`~lieskill.pipeline.remote.RemoteWork`, so that an executor may run them on
another machine (``run.executor: ray``); the ``run`` section itself is read by no stage
(it is not in the configuration's dump).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from lieskill.errors import ConfigError, PipelineError
from lieskill.pipeline.cache import atomic_dir, flatten
from lieskill.pipeline.remote import RemoteWork
from lieskill.pipeline.runner import Stage
from lieskill.pipeline.workspace import Workspace
from lieskill.schemas.config import WorkspaceConfig

__all__ = [
    "STAGE_NAMES",
    "build_stages",
    "run_ingest",
    "run_package",
    "run_prepare",
    "run_report",
    "run_segment",
    "run_train",
    "select_stages",
]

#: Stage names in order (``train``, ``report``, ``package`` expand to one stage per skill).
STAGE_NAMES = ("ingest", "prepare", "segment", "train", "report", "package")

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
    from lieskill.stages.prepare import prepare_demos

    demos = read_store(ws.store)
    prep = prepare_demos(demos, cfg.prepare)
    with atomic_dir(ws.prepared) as tmp:
        prep.save(tmp)
    echo(
        f"  prepare: {len(prep.demos)} demos filtered "
        f"(SG window {cfg.prepare.window}, order {cfg.prepare.order})"
    )


def run_segment(ws: Workspace, cfg: WorkspaceConfig, echo: Echo = print) -> None:
    """Cut the prepared demos and write proposals and skill data into ``segments/`` (atomically)."""
    from lieskill.stages.prepare import PreparedSet
    from lieskill.stages.segment import segment_demos, write_segments

    prep = PreparedSet.load(ws.prepared)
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


def run_train(
    ws: Workspace,
    cfg: WorkspaceConfig,
    skill: str,
    echo: Echo = print,
    resume: bool = True,
    progress: bool = True,
    out: Path | None = None,
    map_candidates: Any = None,
) -> None:
    """Train one skill from ``segments/skills/<skill>/`` into ``skills/<skill>/``.

    Shows a progress bar with the train/validation loss (``progress``; off on a Ray worker,
    whose terminal nobody sees); the checkpoint of an interrupted run of the same
    configuration in ``skills/<skill>/checkpoint/`` is resumed by the train stage unless
    ``resume`` is false (``--force``: start fresh). ``out`` trains into another folder
    (a sweep's trial) instead of ``skills/<skill>/``. ``map_candidates`` trains model
    selection's candidates elsewhere (a Ray worker's nested tasks,
    :data:`~lieskill.stages.train.CandidateMap`; ``None``: one after another here).
    """
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from lieskill.stages.skilldata import SkillData

    train = _load_train()
    sc = cfg.skill(skill)
    data = SkillData.load(ws.skill_data(skill))
    target = ws.skill(skill) if out is None else out
    target.parent.mkdir(parents=True, exist_ok=True)
    if progress:
        columns = (
            TextColumn("  {task.description}"),
            BarColumn(),
            TextColumn("{task.completed:.0f}/{task.total:.0f}"),
            TimeElapsedColumn(),
        )
        with Progress(*columns, transient=False) as bar:
            result = train.train_skill(data, sc.model, sc.train, target, progress=bar, resume=resume)
    else:
        elsewhere = {} if map_candidates is None else {"map_candidates": map_candidates}
        result = train.train_skill(
            data, sc.model, sc.train, target, progress=None, resume=resume, **elsewhere
        )
        if elsewhere and sc.train.candidates:
            echo(f"  train: skill {skill}: {1 + len(sc.train.candidates)} candidates as Ray tasks")
    keys = ("epochs_run", "best_epoch", "best_val_loss", "stop_reason", "train_seconds")
    summary = result.summary.headline(keys)
    shown = ", ".join(
        f"{k} {summary[k]:.4g}" if isinstance(summary[k], float) else f"{k} {summary[k]}" for k in summary
    )
    echo(f"  train: skill {skill} done" + (f" ({shown})" if shown else ""))
    for msg in result.warnings:
        echo(f"  train: warning: {msg}")


def run_report(
    ws: Workspace,
    cfg: WorkspaceConfig,
    skill: str,
    echo: Echo = print,
    train_dir: Path | None = None,
    out: Path | None = None,
) -> None:
    """Write ``reports/<skill>/`` (index.html, figures, metrics.json, rollouts.rrd) from the trained run.

    ``train_dir`` and ``out`` report another trained run into another folder (a sweep's
    trial) instead of ``skills/<skill>/`` into ``reports/<skill>/``.
    """
    from lieskill.fidelity.judge import Thresholds
    from lieskill.pipeline.cache import content_hash
    from lieskill.reports.report import report_skill
    from lieskill.runtime import VelocityLimits
    from lieskill.stages.package import velocity_limits
    from lieskill.stages.reported import SkillReportDir
    from lieskill.stages.skilldata import SkillData

    data = SkillData.load(ws.skill_data(skill))
    sources = {k: content_hash(p) for k, p in _source_map(ws, cfg).items()}
    lim = velocity_limits(data, cfg.package.velocity_limits)  # what the artifact records
    trained = ws.skill(skill) if train_dir is None else train_dir
    where = ws.reports / skill if out is None else out
    rep = report_skill(
        trained,
        data,
        where,
        n_random=cfg.report.n_random,
        seed=cfg.report.seed,
        progress=lambda m: echo(f"  report: {skill}: {m}"),
        provenance={"workspace": str(ws.root), "sources": sources},
        thresholds=Thresholds(**cfg.report.thresholds.model_dump()),
        velocity_limits=VelocityLimits(linear=lim.linear, angular=lim.angular, gripper=lim.gripper),
        sim=cfg.report.sim,
    )
    v = rep.verdict
    echo(f"  report: {skill}: {v.status}: {v.text} ({SkillReportDir(where).html})")


def _source_map(ws: Workspace, cfg: WorkspaceConfig) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for p in ws.source_paths(cfg):
        try:
            key = p.resolve().relative_to(ws.root.resolve()).as_posix()
        except ValueError:
            key = str(p)
        out[key] = p
    if cfg.segment.segments_file:
        out[cfg.segment.segments_file] = ws.resolve(cfg.segment.segments_file)
    return out


def run_package(ws: Workspace, cfg: WorkspaceConfig, skill: str, echo: Echo = print) -> None:
    """Write ``artifacts/<skill>/`` and ``artifacts/<skill>.lieskill`` (manifest, weights, config, report)."""
    from lieskill.stages.package import package_skill
    from lieskill.stages.skilldata import SkillData

    data = SkillData.load(ws.skill_data(skill))
    report = ws.reports / skill
    folder = package_skill(
        ws.skill(skill),
        data,
        ws.artifacts,
        report_dir=report if report.is_dir() else None,
        sources=_source_map(ws, cfg),
        config=cfg,
        segments_key=cfg.segment.segments_file,
        frame_id=cfg.package.frame_id,
        child_frame_id=cfg.package.child_frame_id,
        limits=cfg.package.velocity_limits,
        sign_key=ws.resolve(cfg.package.sign_key) if cfg.package.sign_key else None,
    )
    echo(f"  package: {skill}: {folder} and {folder.with_suffix('.lieskill')}")


def run_task_outputs(ws: Workspace, cfg: WorkspaceConfig, task: str, kind: str, echo: Echo = print) -> None:
    """A task's report index (``kind='report'``) or task artifact (``kind='package'``)."""
    t = next(t for t in cfg.tasks if t.name == task)
    if kind == "report":
        from lieskill.reports.report import report_task
        from lieskill.stages.skilldata import SkillData

        data = {s: SkillData.load(ws.skill_data(s)) for s in t.skills}
        page = report_task(
            task,
            {s: ws.reports / s for s in t.skills},
            ws.reports / f"task-{task}",
            segments_dir=ws.segments,
            skills_data=data,
            sim=_runtime_task(ws, cfg, task, data) if cfg.report.sim else None,
            seed=cfg.report.seed,
        )
        echo(f"  report: task {task}: {page}")
    else:
        from lieskill.stages.package import package_task

        folder = package_task(
            task,
            [ws.artifacts / s for s in t.skills],
            ws.artifacts,
            tolerances=[cfg.package.tolerance(s) for s in t.skills],
            sign_key=ws.resolve(cfg.package.sign_key) if cfg.package.sign_key else None,
        )
        echo(f"  package: task {task}: {folder}")


def _runtime_task(ws: Workspace, cfg: WorkspaceConfig, task: str, data: dict[str, Any]) -> Any:
    """The task as its artifact will run it: the trained skills with their limits and tolerances."""
    from lieskill.runtime import Skill, Task, VelocityLimits
    from lieskill.stages.package import velocity_limits
    from lieskill.stages.train import load_trained

    t = next(t for t in cfg.tasks if t.name == task)
    skills = []
    for name in t.skills:
        d = data[name]
        _, model = load_trained(ws.skill(name))
        model.eval()
        lim = velocity_limits(d, cfg.package.velocity_limits)
        manifest = {"kind": "skill", "name": name, "group": d.group, "chart": d.chart}
        skills.append(
            Skill(
                name,
                manifest,
                model,
                d.target,
                dtype=next(model.parameters()).dtype,
                velocity_limits=VelocityLimits(linear=lim.linear, angular=lim.angular, gripper=lim.gripper),
            )
        )
    return Task(task, skills, [cfg.package.tolerance(s) for s in t.skills])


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


def build_stages(
    ws: Workspace, cfg: WorkspaceConfig, echo: Echo = print, resume: bool = True
) -> list[Stage]:
    """The workspace's stages in order (see the module docstring).

    Args:
        ws: The workspace.
        cfg: Its configuration.
        echo: Where progress lines go.
        resume: Whether a train stage resumes an interrupted run's checkpoint
            (``False`` for ``--force``: every train stage that runs starts fresh).
    """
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
        stages.append(_train_stage(ws, cfg, s.name, dump, echo, resume))
    if cfg.report.enabled:
        # the report runs the skill with the limits the artifact will record
        rep_keys = {
            **flatten(dump["report"], "report"),
            **flatten(dump["package"]["velocity_limits"], "package.velocity_limits"),
        }
        for s in cfg.skills:
            stages.append(_report_stage(ws, cfg, s.name, rep_keys, dump, echo))
        for t in cfg.tasks:
            stages.append(_task_stage(ws, cfg, t.name, t.skills, "report", rep_keys, echo))
    if cfg.package.enabled:
        # the artifact records the whole config, so every key is an input of packaging
        pkg_keys = flatten(dump, "")
        for s in cfg.skills:
            stages.append(_package_stage(ws, cfg, s.name, pkg_keys, echo))
        for t in cfg.tasks:
            stages.append(_task_stage(ws, cfg, t.name, t.skills, "package", pkg_keys, echo))
    return stages


def _report_stage(
    ws: Workspace, cfg: WorkspaceConfig, name: str, keys: dict[str, Any], dump: dict[str, Any], echo: Echo
) -> Stage:
    return Stage(
        f"report:{name}",
        lambda: [ws.skill(name), ws.skill_data(name)],
        [ws.reports / name],
        keys,
        lambda: run_report(ws, cfg, name, echo),
        ws.root,
        [f"train:{name}"],
        RemoteWork("report", name, dump, cpus=cfg.run.ray.report_cpus),
    )


def _package_stage(ws: Workspace, cfg: WorkspaceConfig, name: str, keys: dict[str, Any], echo: Echo) -> Stage:
    def inputs() -> list[Path]:
        out = [ws.skill(name), ws.skill_data(name), *ws.source_paths(cfg)]
        if (ws.reports / name).is_dir():
            out.append(ws.reports / name)
        return out

    deps = [f"train:{name}"] + ([f"report:{name}"] if cfg.report.enabled else [])
    return Stage(
        f"package:{name}",
        inputs,
        [ws.artifacts / name, ws.artifacts / f"{name}.lieskill"],
        keys,
        lambda: run_package(ws, cfg, name, echo),
        ws.root,
        deps,
    )


def _task_stage(
    ws: Workspace,
    cfg: WorkspaceConfig,
    task: str,
    skills: list[str],
    kind: str,
    keys: dict[str, Any],
    echo: Echo,
) -> Stage:
    if kind == "report":
        ins = [ws.reports / s for s in skills]
        outs = [ws.reports / f"task-{task}"]
        if cfg.report.sim:  # the simulated task runs the trained skills, switching at the tolerances
            ins = ins + [ws.skill(s) for s in skills]
            keys = keys | {
                f"package.tolerance.{s}": cfg.package.tolerance(s) for s in skills
            }
    else:
        ins = [ws.artifacts / s for s in skills]
        outs = [ws.artifacts / task, ws.artifacts / f"{task}.lieskill"]
    return Stage(
        f"{kind}:task:{task}",
        lambda: ins,
        outs,
        keys | {f"tasks.{task}": skills},
        lambda: run_task_outputs(ws, cfg, task, kind, echo),
        ws.root,
        [f"{kind}:{s}" for s in skills],
    )


def _train_stage(
    ws: Workspace, cfg: WorkspaceConfig, name: str, dump: dict[str, Any], echo: Echo, resume: bool
) -> Stage:
    sk = dump_skill(cfg, name)
    keys = flatten({"model": sk["model"], "train": sk["train"]}, f"skills.{name}")
    return Stage(
        f"train:{name}",
        lambda: [ws.skill_data(name)],
        [ws.skill(name)],
        keys,
        lambda: run_train(ws, cfg, name, echo, resume),
        ws.root,
        ["segment"],
        RemoteWork("train", name, dump, resume=resume, cpus=cfg.skill(name).train.threads),
    )


def dump_skill(cfg: WorkspaceConfig, name: str) -> dict[str, Any]:
    """JSON form of one skill's config."""
    out: dict[str, Any] = cfg.skill(name).model_dump(mode="json")
    return out


def select_stages(stages: Sequence[Stage], requested: Iterable[str], cfg: WorkspaceConfig) -> set[str]:
    """The stage names that ``--stage`` values select.

    A value selects the stage of that exact name (``train:swipe``, ``report:task:open_door``)
    or every stage of its group (``train``, ``report``, ``package``, ``report:task``).

    Raises:
        ConfigError: A value selects no stage; the message lists the workspace's stages
            (and says when report or package is disabled in ``lieskill.yaml``).
    """
    names = [s.name for s in stages]
    out: set[str] = set()
    for want in requested:
        hit = {n for n in names if n == want or n.startswith(want + ":")}
        if not hit:
            kind = want.split(":", 1)[0]
            off = ""
            if kind == "report" and not cfg.report.enabled:
                off = "; the report stages are off (report.enabled: false in lieskill.yaml)"
            elif kind == "package" and not cfg.package.enabled:
                off = "; the package stages are off (package.enabled: false in lieskill.yaml)"
            raise ConfigError(
                f"--stage: no stage {want!r} in this workspace{off}; its stages: {', '.join(names)} "
                f"(or a group: {', '.join(dict.fromkeys(n.split(':', 1)[0] for n in names))})"
            )
        out |= hit
    return out
