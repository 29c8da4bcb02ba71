"""Packaging a trained skill folder with what its workspace records (``lieskill package``).

Given a train folder (``skills/<name>/``) :func:`plan_package` finds its workspace
(or takes the one given), fills in the defaults from it (skill data, artifacts and
report folders) and collects what :func:`lieskill.stages.package.package_skill`
records for ``lieskill verify``: the configuration, the input files, the manual
segments file, the frames, the velocity limits and the signing key.
:func:`package_tasks_of` then packages the workspace's tasks whose skills are all
packaged; :func:`run_package_stages` runs a whole workspace's package stages with
a signing key given for this run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lieskill.errors import InputError
from lieskill.pipeline import Workspace
from lieskill.pipeline.workspace import CONFIG_FILE
from lieskill.runtime.artifact import MANIFEST_FILE
from lieskill.stages.reported import SkillReportDir
from lieskill.stages.trained import TrainedSkillDir

__all__ = ["PackageJob", "package_tasks_of", "plan_package", "run_package_stages", "workspace_of"]

Echo = Callable[[str], None]


@dataclass(frozen=True)
class PackageJob:
    """One trained skill folder to package, with everything resolved.

    Attributes:
        train_dir: The train stage's output folder.
        data: Its skill data folder (``segments/skills/<name>/``).
        out: The artifacts folder.
        report: A report folder to bundle, or ``None``.
        workspace: The workspace recorded in the artifact, or ``None`` (then
            ``lieskill verify`` cannot re-run it).
        options: The keyword arguments of :func:`~lieskill.stages.package.package_skill`
            (``sign_key``, and from a workspace ``config``, ``sources``, ``segments_key``,
            ``frame_id``, ``child_frame_id``, ``limits``).
    """

    train_dir: Path
    data: Path
    out: Path
    report: Path | None
    workspace: Workspace | None
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def sign_key(self) -> Path | None:
        """The key the artifact is signed with (given, or the workspace's ``package.sign_key``)."""
        key: Path | None = self.options["sign_key"]
        return key

    def run(self) -> Path:
        """Package the skill (:func:`~lieskill.stages.package.package_skill`); return its artifact folder."""
        from lieskill.stages.package import package_skill
        from lieskill.stages.skilldata import SkillData

        data = SkillData.load(self.data)
        return package_skill(self.train_dir, data, self.out, report_dir=self.report, **self.options)


def workspace_of(train_dir: Path) -> Path | None:
    """The workspace a ``skills/<name>/`` folder belongs to, if any."""
    root = train_dir.resolve().parent.parent
    return root if (root / CONFIG_FILE).is_file() and train_dir.resolve().parent.name == "skills" else None


def _rel(p: Path, root: Path) -> str:
    try:
        return Path(p).resolve().relative_to(root).as_posix()
    except ValueError:
        return str(p)


def _recorded(ws: Workspace, sign_key: Path | None) -> dict[str, Any]:
    """The :func:`package_skill` options a workspace records, as the package stage records them."""
    cfg = ws.config()
    sources = {_rel(p, ws.root): p for p in ws.source_paths(cfg)}
    seg_key = cfg.segment.segments_file
    if seg_key:
        sources[seg_key] = ws.resolve(seg_key)
    key = cfg.package.sign_key
    if sign_key is None and key:
        sign_key = Path(key) if Path(key).is_absolute() else ws.root / key
    return {
        "sign_key": sign_key,
        "config": cfg,
        "sources": sources,
        "segments_key": seg_key,
        "frame_id": cfg.package.frame_id,
        "child_frame_id": cfg.package.child_frame_id,
        "limits": cfg.package.velocity_limits,
    }


def plan_package(
    train_dir: Path,
    *,
    data: Path | None = None,
    out: Path | None = None,
    report: Path | None = None,
    workspace: Path | None = None,
    sign_key: Path | None = None,
) -> PackageJob:
    """Resolve what packaging ``train_dir`` needs (defaults from its workspace).

    Args:
        train_dir: A train output folder (:class:`~lieskill.stages.trained.TrainedSkillDir`).
        data: Its skill data (default: the workspace's ``segments/skills/<name>/``).
        out: The artifacts folder (default: the workspace's ``artifacts/``).
        report: A report folder to bundle (default: the workspace's report of the
            skill, when it has one).
        workspace: The workspace to record (default: the one ``train_dir`` lies in).
        sign_key: An Ed25519 private key (default: the workspace's ``package.sign_key``).

    Returns:
        The :class:`PackageJob`.

    Raises:
        InputError: ``train_dir`` is neither a train folder nor a workspace, or a
            default is needed and there is no workspace.
        ConfigError: The workspace's configuration is invalid.
    """
    if not TrainedSkillDir(train_dir).is_trained():
        raise InputError(
            f"{train_dir}: neither a workspace ({CONFIG_FILE}) nor a train output folder "
            f"({TrainedSkillDir.SPEC}); "
            "run `lieskill train` first"
        )
    root = workspace.resolve() if workspace is not None else workspace_of(train_dir)
    name = train_dir.resolve().name
    if data is None:
        if root is None:
            raise InputError(f"{train_dir}: not inside a workspace; pass --data SKILLDATA_DIR")
        data = Workspace(root).skill_data(name)
    if out is None:
        if root is None:
            raise InputError(f"{train_dir}: not inside a workspace; pass --out DIR")
        out = Workspace(root).artifacts
    if root is None:
        return PackageJob(train_dir, data, out, report, None, {"sign_key": sign_key})
    ws = Workspace.open(root)
    options = _recorded(ws, sign_key)
    if report is None and SkillReportDir(ws.reports / name).html.is_file():
        report = ws.reports / name
    return PackageJob(train_dir, data, out, report, ws, options)


def package_tasks_of(ws: Workspace, out: Path, skill: str, echo: Echo, sign_key: Path | None = None) -> None:
    """Package the workspace's tasks that use ``skill`` once all their skills are packaged.

    Switching tolerances come from ``package.switch_tolerance`` in ``lieskill.yaml``: one
    number for every skill, or a mapping skill → number (default 0.01).

    Args:
        ws: The workspace.
        out: The artifacts folder holding the packaged skills.
        skill: The skill just packaged.
        echo: Where the progress lines go.
        sign_key: Sign the tasks with this Ed25519 private key.
    """
    from lieskill.stages.package import package_task

    cfg = ws.config()
    for task in cfg.tasks:
        if skill not in task.skills:
            continue
        missing = [s for s in task.skills if not (out / s / MANIFEST_FILE).is_file()]
        if missing:
            echo(f"task {task.name}: waiting for {', '.join(missing)} to be packaged")
            continue
        tols = [cfg.package.tolerance(s) for s in task.skills]
        if task.name in {s.name for s in cfg.skills}:
            echo(f"task {task.name}: same name as a skill; not packaged (rename the task)")
            continue
        folder = package_task(
            task.name, [out / s for s in task.skills], out, tolerances=tols, sign_key=sign_key
        )
        echo(f"packaged task {folder} and {folder.with_name(folder.name + '.lieskill')}")


def run_package_stages(root: Path, force: bool, key: Path, echo: Echo) -> None:
    """The workspace's package stages with ``package.sign_key`` set to ``key`` for this run."""
    from lieskill.pipeline import build_stages, run_stages

    ws = Workspace.open(root)
    cfg = ws.config()
    cfg = cfg.model_copy(update={"package": cfg.package.model_copy(update={"sign_key": str(key)})})
    stages = build_stages(ws, cfg, echo)
    only = {s.name for s in stages if s.name == "package" or s.name.startswith("package:")}
    outcomes = run_stages(stages, ws.lock_path, echo, force=force, only=only)
    echo(f"{sum(o.ran for o in outcomes)} of {len(outcomes)} stages ran; signed with {key}")
