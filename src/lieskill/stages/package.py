"""The package stage: a trained skill (or a task) as a self-describing, tamper-evident artifact.

Layout (:mod:`lieskill.schemas.manifest`), written twice with the same content::

    OUT/<name>/               OUT/<name>.lieskill   (zip of the same files, flat)
      manifest.json           schema + version, group/chart, primitive, constraint,
                              network spec + tensor shapes, target x_H + frame ids,
                              normalisation, seed + configs, data fingerprint +
                              sha256 of every input, headline metrics, sha256 of
                              every other file, sha256 of itself
      model.safetensors       the trained weights, byte for byte (no pickle)
      config.json             the recorded pipeline configuration (what `verify` re-runs)
      report/...              the skill's report (optional)

A task artifact holds complete skill artifacts in ``skills/<name>/`` and lists
them in order with their switching tolerances. Both outputs are written with
:mod:`lieskill.atomic` (see :func:`_write_outputs`); the zip has fixed timestamps
and sorted entries, so the same inputs give the same bytes.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lieskill import __version__
from lieskill.atomic import atomic_directory, atomic_file, clean_stale_temps
from lieskill.digest import sha256_hex, tree_sha256
from lieskill.errors import ArtifactError, InputError
from lieskill.schemas.config import SkillConfig, VelocityLimitsConfig, WorkspaceConfig
from lieskill.schemas.manifest import (
    MANIFEST_FILE,
    ArtifactManifest,
    DatasetInfo,
    NetworkInfo,
    SourceFile,
    TargetInfo,
    TaskSkill,
    TrainingInfo,
    VelocityLimitsInfo,
    manifest_digest,
)
from lieskill.skill import FieldSpec, StableVectorField
from lieskill.stages.reported import SkillReport, SkillReportDir, parse_report
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import load_trained
from lieskill.stages.trained import TrainedSkillDir, TrainSummary

__all__ = [
    "ARTIFACT_SUFFIX",
    "CONFIG_FILE",
    "DEFAULT_LIMIT_MARGIN",
    "DEFAULT_TOLERANCES",
    "LIMIT_FLOORS",
    "MODEL_FILE",
    "demo_peak_speeds",
    "package_skill",
    "package_task",
    "velocity_limits",
]

ARTIFACT_SUFFIX = ".lieskill"
MODEL_FILE = TrainedSkillDir.MODEL  # the artifact keeps the train stage's name for the weights
CONFIG_FILE = "config.json"
REPORT_DIR = "report"
#: Relative tolerances of the headline metrics for ``lieskill verify --tolerant`` (another machine).
DEFAULT_TOLERANCES = {"best_val_loss": 0.10, "best_train_loss": 0.10, "initial_val_loss": 0.02}
_METRIC_KEYS = (
    "best_val_loss",
    "best_train_loss",
    "initial_val_loss",
    "best_epoch",
    "epochs_run",
    "stop_reason",
    "train_seconds",
)
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
#: Command limits = this × the demos' peak speeds, unless configured
#: (``package.velocity_limits.margin``'s default).
DEFAULT_LIMIT_MARGIN = VelocityLimitsConfig().margin
#: Smallest derived limits of SE(3)/SO(3) skills (m/s, rad/s, gripper units/s): demos
#: that barely rotate still leave the skill room to correct an orientation.
LIMIT_FLOORS = {"linear": 0.05, "angular": 0.25, "gripper": 0.02}


def demo_peak_speeds(data: SkillData) -> dict[str, float]:
    """The demos' peak ``linear`` ‖v‖, ``angular`` ‖ω‖ and ``gripper`` max |ṙ| (present parts only).

    The training velocities ẏ̂ at the training states ŷ, converted to body twists
    by the group's chart (what the runtime commands), thesis eq. 3.9's left side.
    """
    import torch

    from lieskill.lie import group_from_spec

    if data.states.shape[0] == 0:
        return {}
    g = group_from_spec(data.group, chart=data.chart) if data.group.startswith("se3") else None
    g = g or group_from_spec(data.group)
    with torch.no_grad():
        xi = g.chart_to_body(torch.from_numpy(data.states), torch.from_numpy(data.velocities)).numpy()
    if data.group.startswith("se3"):
        parts = {"linear": xi[:, :3], "angular": xi[:, 3:6], "gripper": xi[:, 6:]}
    elif data.group == "so3":
        parts = {"angular": xi[:, :3]}
    else:
        parts = {"linear": xi}
    out: dict[str, float] = {}
    for key, block in parts.items():
        if block.shape[1] == 0:
            continue
        size = np.abs(block).max(axis=1) if key == "gripper" else np.linalg.norm(block, axis=1)
        out[key] = float(np.nanmax(size))
    return out


def velocity_limits(data: SkillData, config: VelocityLimitsConfig | None = None) -> VelocityLimitsInfo:
    """The command limits recorded in a skill's manifest.

    Each part is ``margin × the demos' peak speed`` (:func:`demo_peak_speeds`; SE(3)
    and SO(3) parts at least :data:`LIMIT_FLOORS`), unless ``config``
    (``package.velocity_limits``, validated: positive, finite numbers) sets it: a
    number there replaces the derived limit. A part the demos never move and that has
    no floor (an Rⁿ skill at rest) gets no limit.
    """
    cfg = config if config is not None else VelocityLimitsConfig()
    fixed = {"linear": cfg.linear, "angular": cfg.angular, "gripper": cfg.gripper}
    peaks = demo_peak_speeds(data)
    physical = data.group.startswith("se3") or data.group == "so3"
    limits: dict[str, float | None] = {}
    configured = []
    for key, peak in peaks.items():
        given = fixed[key]
        if given is not None:
            limits[key] = float(given)
            configured.append(key)
            continue
        floor = LIMIT_FLOORS[key] if physical else 0.0
        derived = max(cfg.margin * peak, floor) if math.isfinite(peak) else floor
        limits[key] = derived if derived > 0 else None
    return VelocityLimitsInfo(
        **limits,
        margin=float(cfg.margin),
        demo_peak={k: v for k, v in peaks.items() if math.isfinite(v)},
        configured=configured,
    )


def _json_bytes(value: Any) -> bytes:
    return (json.dumps(value, indent=2, sort_keys=True, allow_nan=False) + "\n").encode()


def _read_tree(folder: Path, prefix: str) -> dict[str, bytes]:
    """Regular, non-hidden files below ``folder`` keyed ``prefix/relpath``."""
    out: dict[str, bytes] = {}
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder)
        if any(part.startswith(".") for part in rel.parts) or p.is_symlink() or not p.is_file():
            continue
        out[f"{prefix}/{rel.as_posix()}"] = p.read_bytes()
    return out


def _artifact_files(
    weights: bytes, skill: str, config: WorkspaceConfig | None, report_dir: Path | None
) -> tuple[dict[str, bytes], SkillReport | None]:
    """The weights, ``config.json`` and the bundled report's files by path, and that report.

    Raises:
        InputError: the report folder is missing, or its ``metrics.json`` is missing or not a report.
    """
    cfg_doc = {
        "skill": skill,
        "workspace": config.model_dump(mode="json") if config is not None else None,
        "lieskill_version": __version__,
    }
    files = {MODEL_FILE: weights, CONFIG_FILE: _json_bytes(cfg_doc)}
    if report_dir is None:
        return files, None
    bundled, report = _bundled_report(SkillReportDir(Path(report_dir)))
    return {**files, **bundled}, report


def _bundled_report(folder: SkillReportDir) -> tuple[dict[str, bytes], SkillReport]:
    """A report folder's files as ``report/<relpath>`` and the report its bundled ``metrics.json`` holds.

    Raises:
        InputError: no such folder, no ``metrics.json`` in it, or one that is not a report.
    """
    if not folder.root.is_dir():
        raise InputError(f"{folder.root}: no such report folder; run `lieskill report` or drop --report")
    bundled = _read_tree(folder.root, REPORT_DIR)
    text = bundled.get(f"{REPORT_DIR}/{folder.METRICS}")
    if text is None:
        raise InputError(f"{folder.metrics}: no such file; run `lieskill report` or drop --report")
    return bundled, parse_report(text, folder.metrics)


def _report_metrics(report: SkillReport) -> dict[str, float | int | str | None]:
    """A bundled report's numeric headline metrics as ``report.<name>`` (booleans 0/1) and its verdict."""
    out: dict[str, float | int | str | None] = {}
    for k, v in report.metrics.items():
        if isinstance(v, bool):
            out[f"report.{k}"] = int(v)
        elif isinstance(v, (int, float)) and math.isfinite(v):
            out[f"report.{k}"] = v
    out["report.verdict_ok"] = int(report.verdict.ok)
    return out


def _write_outputs(out_dir: Path, name: str, files: Mapping[str, bytes]) -> Path:
    """Write ``out_dir/<name>/`` and ``out_dir/<name>.lieskill`` atomically; return the folder.

    Both are built completely (and fsynced) in temporaries first (:mod:`lieskill.atomic`);
    then the folder is exchanged with the old one in one step and the zip renamed over
    the old one right after. A kill at any moment leaves each of them old or new, never
    partial, and both verifiable; between the two steps (one rename) they may hold
    different versions, which the package stage sees (its outputs differ from the lock
    file) and rewrites on the next run. Stale temporaries of killed runs are removed first.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    clean_stale_temps(out_dir)
    folder = out_dir / name
    zpath = out_dir / f"{name}{ARTIFACT_SUFFIX}"
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for rel in sorted(files):
            info = zipfile.ZipInfo(rel, date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, files[rel])
    with atomic_file(zpath) as ztmp:
        ztmp.write_bytes(buf.getvalue())
        with atomic_directory(folder) as tmp:
            for rel, data in files.items():
                p = tmp / rel
                p.parent.mkdir(parents=True, exist_ok=True)
                p.write_bytes(data)
    return folder


def _finish(
    manifest: ArtifactManifest, files: dict[str, bytes], sign_key: Path | None = None
) -> dict[str, bytes]:
    doc = manifest.to_json_dict()
    if sign_key is not None:
        from lieskill.runtime.signing import load_private_key, sign_manifest

        doc = sign_manifest(doc, load_private_key(sign_key))
    out = dict(files)
    out[MANIFEST_FILE] = _json_bytes(doc)
    return out


def _source_entries(sources: Mapping[str, Path] | None, segments_key: str | None) -> list[SourceFile]:
    out: list[SourceFile] = []
    for rel, path in sorted((sources or {}).items()):
        p = Path(path)
        if not p.exists():
            raise InputError(f"{p}: recorded input {rel!r} does not exist; cannot fingerprint it")
        role = "segments" if rel == segments_key else "source"
        out.append(SourceFile(path=rel, sha256=tree_sha256(p), role=role))
    return out


def package_skill(
    train_dir: Path,
    data: SkillData,
    out_dir: Path,
    *,
    report_dir: Path | None = None,
    sources: Mapping[str, Path] | None = None,
    config: WorkspaceConfig | None = None,
    name: str | None = None,
    segments_key: str | None = None,
    frame_id: str = "world",
    child_frame_id: str = "end_effector",
    tolerances: Mapping[str, float] | None = None,
    limits: VelocityLimitsConfig | None = None,
    sign_key: Path | None = None,
) -> Path:
    """Package a trained skill as ``out_dir/<name>/`` and ``out_dir/<name>.lieskill``.

    Args:
        train_dir: the train stage's output (``model.safetensors``, ``field_spec.json``,
            ``metrics.jsonl``, ``train_summary.json``).
        data: the skill's training data (target, group, chart, fingerprint).
        out_dir: the artifacts folder (``WORKSPACE/artifacts``).
        report_dir: a report folder to bundle as ``report/`` (hidden files skipped); its
            ``metrics.json`` (:class:`~lieskill.stages.reported.SkillReportDir`) gives the
            ``report.<name>`` headline metrics.
        sources: recorded input path (relative to the workspace) → file or folder;
            each gets its sha256 in the manifest (``lieskill verify`` finds them by it).
        config: the workspace configuration that produced the skill; its JSON dump is
            written to ``config.json`` for ``lieskill verify``, its ``skills:`` entry of the
            skill recorded in the manifest's training section.
        name: artifact name (default: the skill's name).
        segments_key: the key of ``sources`` that is the manual segments file.
        frame_id: the frame the target pose is expressed in.
        child_frame_id: the frame whose pose the skill moves (the end effector).
        tolerances: relative metric tolerances for ``verify --tolerant``
            (default :data:`DEFAULT_TOLERANCES`).
        limits: ``package.velocity_limits`` (margin and fixed limits,
            :func:`velocity_limits`); default: :class:`VelocityLimitsConfig`'s (twice the
            demos' peak speeds).
        sign_key: an Ed25519 private key file (``lieskill keygen``) to sign the manifest with.

    Returns:
        The artifact folder (the zip is its sibling ``<name>.lieskill``).

    Raises:
        ArtifactError: the train output is unreadable or does not belong to ``data``.
        InputError: a recorded input does not exist, or the report folder is missing or
            its ``metrics.json`` is not a report.
    """
    spec, net, weights, summary, fingerprint = _read_train_outputs(Path(train_dir), data)
    art_name = name or data.name
    files, report = _artifact_files(weights, data.name, config, report_dir)
    headline = summary.headline(_METRIC_KEYS)
    if report is not None:
        headline.update(_report_metrics(report))
    fs = spec.to_dict()
    manifest = ArtifactManifest(
        lieskill_version=__version__,
        kind="skill",
        name=art_name,
        group=data.group,
        chart=data.chart,
        primitive=spec.primitive,
        constraint=dict(spec.constraint),
        network=_network_info(fs, net),
        target=_target_info(data, frame_id, child_frame_id),
        normalisation={"layout": fs["layout"], "scale": fs["scale"]},
        training=_training_info(summary, _skill_config(config, data.name)),
        dataset=_dataset_info(data, fingerprint, _source_entries(sources, segments_key)),
        metrics=headline,
        tolerances=dict(DEFAULT_TOLERANCES if tolerances is None else tolerances),
        limits=velocity_limits(data, limits),
        files={k: sha256_hex(v) for k, v in sorted(files.items())},
    )
    return _write_outputs(Path(out_dir), art_name, _finish(manifest, files, sign_key))


def _read_train_outputs(
    train_dir: Path, data: SkillData
) -> tuple[FieldSpec, StableVectorField, bytes, TrainSummary, str]:
    """The trained field, its weight bytes, its summary and the fingerprint of ``data``.

    Raises:
        ArtifactError: the outputs are unreadable, or were trained on other data.
    """
    spec, net = load_trained(train_dir)
    try:
        weights = TrainedSkillDir(train_dir).model.read_bytes()
    except OSError as exc:
        raise ArtifactError(
            f"{train_dir}: cannot read the train outputs ({exc}); re-run `lieskill train`"
        ) from None
    summary = TrainedSkillDir(train_dir).read_summary()
    fingerprint = data.fingerprint()
    recorded = summary.data_sha256
    if recorded is not None and recorded != fingerprint:
        raise ArtifactError(
            f"{train_dir}: was trained on other data (sha256 {recorded[:12]}…) than the given "
            f"skill data ({fingerprint[:12]}…); re-run `lieskill train` or pass the matching --data"
        )
    return spec, net, weights, summary, fingerprint


def _skill_config(config: WorkspaceConfig | None, skill: str) -> SkillConfig | None:
    """The ``skills:`` entry of ``skill`` in a workspace configuration (``None``: no such entry)."""
    return next((s for s in (config.skills if config is not None else []) if s.name == skill), None)


def _network_info(field_spec: dict[str, Any], net: StableVectorField) -> NetworkInfo:
    """The field spec and the shapes and count of the network's tensors."""
    return NetworkInfo(
        field_spec=field_spec,
        tensors={k: list(v.shape) for k, v in sorted(net.state_dict().items())},
        param_count=int(sum(p.numel() for p in net.parameters())),
    )


def _training_info(summary: TrainSummary, skill_cfg: SkillConfig | None) -> TrainingInfo:
    """The seed, the skill's model and train configuration (JSON dumps) and the train summary."""
    return TrainingInfo(
        seed=summary.seed,
        model=skill_cfg.model.model_dump(mode="json") if skill_cfg else None,
        train=skill_cfg.train.model_dump(mode="json") if skill_cfg else None,
        summary=summary.to_json(),
    )


def _dataset_info(data: SkillData, fingerprint: str, sources: list[SourceFile]) -> DatasetInfo:
    """What the skill was trained on: its fingerprint, sizes, Δt and recorded sources."""
    return DatasetInfo(
        fingerprint=fingerprint,
        n_samples=int(data.states.shape[0]),
        n_demos=len(data.demo_names),
        dt=float(data.dt),
        sources=sources,
    )


def _target_info(data: SkillData, frame_id: str, child_frame_id: str) -> TargetInfo:
    """The target x_H as a pose (xyz + xyzw quaternion on SE(3) groups) and gripper values."""
    target = [float(v) for v in data.target.reshape(-1)]
    n_pose = 7 if data.group.startswith("se3") else len(target)
    return TargetInfo(
        pose=target[:n_pose], gripper=target[n_pose:], frame_id=frame_id, child_frame_id=child_frame_id
    )


def _read_skill_artifact(folder: Path) -> tuple[dict[str, Any], dict[str, bytes]]:
    """A skill artifact folder's manifest and files, with its hashes checked."""
    folder = Path(folder)
    try:
        manifest: dict[str, Any] = json.loads((folder / MANIFEST_FILE).read_text())
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"{folder}: not a skill artifact ({exc}); package the skill first") from None
    if manifest.get("kind") != "skill" or manifest.get("manifest_sha256") != manifest_digest(manifest):
        raise ArtifactError(f"{folder}: not an intact skill artifact; re-package it with `lieskill package`")
    files = {MANIFEST_FILE: (folder / MANIFEST_FILE).read_bytes()}
    for rel, digest in manifest.get("files", {}).items():
        p = folder / rel
        data = p.read_bytes() if p.is_file() else b""
        if sha256_hex(data) != digest:
            raise ArtifactError(f"{folder}: {rel} is missing or modified; re-package the skill")
        files[rel] = data
    return manifest, files


def package_task(
    name: str,
    skills: Sequence[Path],
    out_dir: Path,
    *,
    tolerances: float | Sequence[float] = 0.01,
    sign_key: Path | None = None,
) -> Path:
    """Package skills (their artifact folders, in execution order) as one task artifact.

    Args:
        name: task name.
        skills: skill artifact folders (``artifacts/<skill>/``) in order.
        out_dir: the artifacts folder.
        tolerances: each skill's switching tolerance on ‖Log_{x_H}(x)‖ (one for all, or one each).
        sign_key: an Ed25519 private key file to sign the task manifest with (it covers the skills).

    Returns:
        The task artifact folder (the zip is its sibling).

    Raises:
        ArtifactError: a skill artifact is damaged, or the skills' groups differ.
    """
    tols = [float(tolerances)] * len(skills) if isinstance(tolerances, (int, float)) else list(tolerances)
    if not skills or len(tols) != len(skills):
        raise ArtifactError(f"task {name!r}: give at least one skill and one tolerance per skill")
    files: dict[str, bytes] = {}
    entries: list[TaskSkill] = []
    groups: set[tuple[str, str]] = set()
    metrics: dict[str, float | int | str | None] = {}
    for folder, tol in zip(skills, tols, strict=True):
        m, sf = _read_skill_artifact(Path(folder))
        sname = str(m["name"])
        if any(e.name == sname for e in entries):
            raise ArtifactError(f"task {name!r}: skill {sname!r} is listed twice")
        groups.add((str(m["group"]), str(m["chart"])))
        entries.append(TaskSkill(name=sname, switch_tolerance=tol))
        files.update({f"skills/{sname}/{rel}": data for rel, data in sf.items()})
        for k, v in m.get("metrics", {}).items():
            if k in ("best_val_loss", "best_train_loss"):
                metrics[f"{sname}.{k}"] = v
    if len(groups) != 1:
        raise ArtifactError(f"task {name!r}: its skills live on different groups/charts {sorted(groups)}")
    group, chart = groups.pop()
    manifest = ArtifactManifest(
        lieskill_version=__version__,
        kind="task",
        name=name,
        group=group,
        chart=chart,
        skills=entries,
        metrics=metrics,
        files={k: sha256_hex(v) for k, v in sorted(files.items())},
    )
    return _write_outputs(Path(out_dir), name, _finish(manifest, files, sign_key))
