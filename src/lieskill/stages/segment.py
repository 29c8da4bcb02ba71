"""The ``segment`` stage: cut filtered demos into skills and write their training pairs.

Cuts per demo come from the manual segments file (YAML: ``{demo: [{t: s} | {frame: i}, …]}``;
a listed demo uses only its manual cuts) or from the automatic proposals whose
kinds ``segment.apply`` names (see :mod:`lieskill.stages.segment_proposals`).
With ``trim_start_dwell`` a demo's initial rest is dropped (zero velocity away
from the target contradicts any stable field). The cuts split every demo into
segments 0, 1, …; skill ``s`` takes segment ``s.segment`` of every demo that has it.

Target x_H (``skills[].target``): ``end_mean`` is the Karcher mean on the
skill's group of the segments' last poses; ``cycle_mean`` (limit cycles) the
Karcher mean of the last ``tail_fraction`` of every segment — the samples on
the cycle — with its position moved to the centre of the demonstrated loops (inside
every loop, see :func:`~lieskill.skill.cycles.loop_centre_3d`); ``given`` is fixed.

Training pairs: the filtered poses are re-expressed in the skill's chart at x_H,
ŷ = Log_{x_H}(x) (``group.log_at``), and the chart-independent body twists of
``prepare`` are converted into chart velocities ẏ̂ = ``group.body_to_chart(ŷ, ξ)``
(exact for both SE3 charts; the gripper dims are Rᵏ, ẏ = ṙ). This is the
derivative of the SG-filtered trajectory seen in the new chart, without
filtering twice.

Outputs (``segments/``): ``proposals.yaml`` (events, dwells, conflicts and a
``suggested_segments`` mapping in the segments-file format), ``cuts.json`` (the
cuts applied), ``tasks.json`` and ``skills/<name>/`` (:class:`SkillData`).
"""

from __future__ import annotations

import itertools
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from numpy.typing import NDArray

from lieskill.errors import ConfigError, DataError, InputError
from lieskill.lie import LieGroup, group_from_spec, quat_rotate
from lieskill.schemas.config import SegmentConfig, SkillConfig, WorkspaceConfig
from lieskill.skill.cycles import loop_centre_3d
from lieskill.stages.prepare import PreparedDemo, PreparedSet
from lieskill.stages.segment_proposals import (
    Conflict,
    Dwell,
    GripperEvent,
    dwell_phases,
    find_conflicts,
    gripper_events,
)
from lieskill.stages.skilldata import SkillData

__all__ = [
    "DemoCuts",
    "SegmentResult",
    "chart_scale",
    "load_segments_file",
    "propose",
    "segment_demos",
    "skill_group",
    "write_segments",
]


@dataclass
class DemoCuts:
    """Proposals and applied cuts of one demo.

    Attributes:
        name: Demo name.
        start: First frame used (after trimming the initial rest).
        cuts: Applied cut frames (segment k is ``[cuts[k-1], cuts[k])``).
        source: ``"manual"``, ``"auto"`` or ``"none"``.
        events: Gripper events found.
        dwells: Dwell phases found.
    """

    name: str
    start: int
    cuts: list[int]
    source: str
    events: list[GripperEvent]
    dwells: list[Dwell]

    def bounds(self, n: int) -> list[tuple[int, int]]:
        """(start, end-exclusive) frames of each segment of a demo of ``n`` frames."""
        edges = [self.start, *[c for c in self.cuts if self.start < c < n], n]
        return [(a, b) for a, b in itertools.pairwise(edges) if b > a]


@dataclass
class SegmentResult:
    """What the segment stage produced.

    Attributes:
        cuts: Per demo, its cuts.
        skills: Per skill, its training data.
        conflicts: Per skill, the velocity conflicts left in its data.
        fps: Sample rate.
    """

    cuts: list[DemoCuts]
    skills: dict[str, SkillData]
    conflicts: dict[str, list[Conflict]]
    fps: int


def load_segments_file(path: Path, prep: PreparedSet) -> dict[str, list[int]]:
    """Read a manual segments file into cut frames per demo.

    Format: ``{demo_name: [{t: seconds} | {frame: index}, …]}``.

    Raises:
        ConfigError: Unreadable file, unknown demo or malformed cut (named).
    """
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"segment.segments_file: cannot read {path} ({exc})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must map demo names to lists of cuts, got {type(data).__name__}")
    names = {d.name: len(d) for d in prep.demos}
    out: dict[str, list[int]] = {}
    for demo, cuts in data.items():
        if demo not in names:
            raise ConfigError(f"{path}: unknown demo {demo!r}; demos: {sorted(names)[:5]}…")
        if not isinstance(cuts, list):
            raise ConfigError(f"{path}: {demo}: expected a list of cuts like [{{t: 1.5}}]")
        frames: list[int] = []
        for k, c in enumerate(cuts):
            if isinstance(c, dict) and set(c) == {"t"} and isinstance(c["t"], (int, float)):
                f = round(float(c["t"]) * prep.fps)
            elif isinstance(c, dict) and set(c) == {"frame"} and isinstance(c["frame"], int):
                f = int(c["frame"])
            else:
                raise ConfigError(
                    f"{path}: {demo}[{k}]: got {c!r}; allowed: {{t: seconds}} or {{frame: index}}"
                )
            if not 0 < f < names[demo]:
                raise ConfigError(f"{path}: {demo}[{k}]: cut at frame {f} is outside 1..{names[demo] - 1}")
            frames.append(f)
        out[str(demo)] = sorted(frames)
    return out


def propose(prep: PreparedSet, cfg: SegmentConfig) -> list[DemoCuts]:
    """Gripper events and dwell phases of every demo, and the auto cuts from ``cfg.apply``.

    Args:
        prep: Filtered demos.
        cfg: Segment options.

    Returns:
        One :class:`DemoCuts` per demo (``source`` "auto" or "none").
    """
    k = len(prep.gripper_names)
    if k:
        allg = np.concatenate([d.gripper for d in prep.demos])
        rng = allg.max(0) - allg.min(0)
    else:
        rng = np.zeros(0)
    out: list[DemoCuts] = []
    for d in prep.demos:
        dw = dwell_phases(d.twists, prep.fps, cfg.auto)
        ev = gripper_events(d.gripper_rate, rng, prep.fps, cfg.auto, dw, d.poses[:, :3])
        start = dw[0].end if (cfg.trim_start_dwell and dw and dw[0].start <= round(0.15 * prep.fps)) else 0
        cuts: set[int] = set()
        for e in ev:
            if e.kind in cfg.apply:
                cuts.add(e.cut)
        if "dwell" in cfg.apply:
            cuts.update(w.start for w in dw if w.start > 0 and w.end < len(d) - 1)
        cut_list = sorted(c for c in cuts if start < c < len(d))
        out.append(DemoCuts(d.name, start, cut_list, "auto" if cut_list else "none", ev, dw))
    return out


def skill_group(skill: SkillConfig, k: int) -> LieGroup:
    """The skill's group (``model.group``/``model.chart``), with ``k`` gripper dims for ``se3xr``.

    Raises:
        ConfigError: ``se3xr`` without gripper data, or a group the segment stage cannot fill.
    """
    g = skill.model.group
    where = f"skills.{skill.name}.model.group"
    if g == "se3xr":
        if k == 0:
            raise ConfigError(f"{where}: 'se3xr' needs gripper values but the demos have none; use 'se3'")
        return group_from_spec("se3xr", k=k, chart=skill.model.chart)
    if g == "se3":
        return group_from_spec("se3", chart=skill.model.chart)
    if g in ("so3", "r3"):
        return group_from_spec(g)
    raise ConfigError(f"{where}: got {g!r}; the segment stage supports 'se3', 'se3xr', 'so3', 'r3'")


def _group_state(group: LieGroup, poses: NDArray[np.float64], gripper: NDArray[np.float64]) -> torch.Tensor:
    if group.name == "so3":
        return torch.from_numpy(poses[:, 3:].copy())
    if group.name == "r3":
        return torch.from_numpy(poses[:, :3].copy())
    if group.name.startswith("se3xr"):
        return torch.from_numpy(np.concatenate([poses, gripper], 1))
    return torch.from_numpy(poses.copy())


def _group_twist(
    group: LieGroup,
    poses: NDArray[np.float64],
    twists: NDArray[np.float64],
    rate: NDArray[np.float64],
) -> torch.Tensor:
    if group.name == "so3":
        return torch.from_numpy(twists[:, 3:].copy())
    if group.name == "r3":  # world-frame linear velocity
        return quat_rotate(torch.from_numpy(poses[:, 3:].copy()), torch.from_numpy(twists[:, :3].copy()))
    if group.name.startswith("se3xr"):
        return torch.from_numpy(np.concatenate([twists, rate], 1))
    return torch.from_numpy(twists.copy())


def chart_scale(group: LieGroup, states: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-dimension normalisation of chart states: the RMS of each block (floored).

    Blocks: position, rotation, gripper.
    """
    m = states.shape[1]
    scale = np.ones(m)
    blocks: list[tuple[int, int, float]]
    if group.name == "so3":
        blocks = [(0, 3, 0.05)]
    elif group.name == "r3":
        blocks = [(0, 3, 0.005)]
    else:
        blocks = [(0, 3, 0.005), (3, 6, 0.05)] + ([(6, m, 1e-3)] if m > 6 else [])
    for a, b, floor in blocks:
        rms = float(np.sqrt(np.mean(states[:, a:b] ** 2))) if states.size else floor
        scale[a:b] = max(rms, floor)
    return scale


def _target(skill: SkillConfig, group: LieGroup, pieces: list[tuple[PreparedDemo, int, int]]) -> torch.Tensor:
    tc = skill.target
    if tc.kind == "given":
        assert tc.pose is not None  # validated by TargetConfig
        pose = np.asarray(tc.pose, dtype=np.float64)
        pose[3:] /= np.linalg.norm(pose[3:])
        g = np.asarray(tc.gripper, dtype=np.float64)
        return _group_state(group, pose[None], g[None] if g.size else np.zeros((1, 0)))[0]
    if tc.kind == "end_mean":
        x = torch.stack(
            [_group_state(group, d.poses[b - 1 : b], d.gripper[b - 1 : b])[0] for d, _, b in pieces]
        )
    else:
        rows = []
        for d, a, b in pieces:
            lo = b - max(1, round(tc.tail_fraction * (b - a)))
            rows.append(_group_state(group, d.poses[lo:b], d.gripper[lo:b]))
        x = torch.cat(rows)
        step = max(1, x.shape[0] // 5000)
        mean = group.karcher_mean(x[::step].unsqueeze(0), iters=100)[0]
        return _centre_in_loops(group, mean, rows)
    return group.karcher_mean(x.unsqueeze(0), iters=100)[0]


def _centre_in_loops(group: LieGroup, mean: torch.Tensor, rows: list[torch.Tensor]) -> torch.Tensor:
    """``cycle_mean``'s target: the Karcher mean with its position moved to the loops' centre.

    The latent cycle circles the target, and the flow maps a loop's inside onto the
    inside of its image, so the target must lie inside every demonstrated loop: the
    samples' mean does not (it leans towards where the demonstrator slowed down, and
    lies outside a bent loop). :func:`~lieskill.skill.cycles.loop_centre_3d` picks the
    loops' area centroid, or the deepest point inside all of them.
    """
    if group.name == "so3":
        return mean
    paths = [r[:, :3].double().numpy() for r in rows if r.shape[0] >= 3]
    if not paths:
        return mean
    try:
        centre, _ = loop_centre_3d(paths)
    except ValueError:
        return mean
    out = mean.clone()
    out[:3] = torch.from_numpy(centre).to(out.dtype)
    return out


def _skill_pieces(
    skill: SkillConfig, prep: PreparedSet, cuts: list[DemoCuts]
) -> list[tuple[PreparedDemo, int, int]]:
    """Each demo's frame range of the skill's segment (demos without that segment left out).

    Raises:
        DataError: no demo has the segment.
    """
    pieces: list[tuple[PreparedDemo, int, int]] = []
    for d, c in zip(prep.demos, cuts, strict=True):
        b = c.bounds(len(d))
        idx = skill.segment
        if -len(b) <= idx < len(b):
            pieces.append((d, *b[idx]))
    if not pieces:
        counts = sorted({len(c.bounds(len(d))) for d, c in zip(prep.demos, cuts, strict=True)})
        raise DataError(
            f"skills.{skill.name}.segment: no demo has a segment {skill.segment} "
            f"(segments per demo: {counts}); "
            "check segment.apply or the segments file"
        )
    return pieces


@dataclass
class _Piece:
    """One demo's part of a skill: chart states and velocities at the target, and what they came from."""

    states: NDArray[np.float64]
    velocities: NDArray[np.float64]
    poses: NDArray[np.float64]
    gripper: NDArray[np.float64]
    frames: NDArray[np.int64]
    linear_speed: NDArray[np.float64]
    angular_speed: NDArray[np.float64]


def _piece(
    skill: SkillConfig, group: LieGroup, x_h: torch.Tensor, d: PreparedDemo, lo: int, hi: int
) -> _Piece:
    """The chart coordinates ŷ = Log_{x_H}(x) of frames ``lo:hi`` (every ``stride``-th) and their ẏ̂.

    Raises:
        DataError: a frame rotates by π or more from the target (outside the chart).
    """
    fr = np.arange(lo, hi, skill.stride)
    x = _group_state(group, d.poses[fr], d.gripper[fr])
    v = group.log_at(x, x_h.expand_as(x))
    if not bool(group.chart_radius_ok(v).all()):
        raise DataError(
            f"skill {skill.name!r}: demo {d.name!r} rotates by π or more from the target; "
            "cut the demo or give the skill another target"
        )
    tw = _group_twist(group, d.poses[fr], d.twists[fr], d.gripper_rate[fr])
    return _Piece(
        states=v.numpy(),
        velocities=group.body_to_chart(v, tw).numpy(),
        poses=d.poses[fr],
        gripper=d.gripper[fr] if group.name.startswith("se3xr") else np.zeros((fr.size, 0)),
        frames=fr.astype(np.int64),
        linear_speed=np.linalg.norm(d.twists[fr, :3], axis=1),
        angular_speed=np.linalg.norm(d.twists[fr, 3:], axis=1),
    )


def _skill_data(
    skill: SkillConfig, prep: PreparedSet, cuts: list[DemoCuts], cfg: WorkspaceConfig
) -> tuple[SkillData, list[Conflict]]:
    group = skill_group(skill, len(prep.gripper_names))
    pieces = _skill_pieces(skill, prep, cuts)
    x_h = _target(skill, group, pieces)
    parts = [_piece(skill, group, x_h, d, lo, hi) for d, lo, hi in pieces]
    st = np.concatenate([p.states for p in parts])
    di = np.concatenate([np.full(p.frames.size, i, dtype=np.int64) for i, p in enumerate(parts)])
    fi = np.concatenate([p.frames for p in parts])
    ve = np.concatenate([p.velocities for p in parts])
    # Only moving samples away from the target can conflict: in a dwell or near x_H the
    # velocity direction is sensor noise, and a stable field converges there anyway.
    scale = chart_scale(group, st)
    auto = cfg.segment.auto
    lin = np.concatenate([p.linear_speed for p in parts])
    ang = np.concatenate([p.angular_speed for p in parts])
    moving = (lin > 2 * auto.dwell_speed) | (ang > 2 * auto.dwell_angular_speed)
    moving &= np.linalg.norm(st / scale, axis=1) > 4 * auto.conflict_radius
    gap = max(50, prep.fps // 2)
    conflicts = find_conflicts(st, ve, di, fi, scale, auto, min_gap_frames=gap, mask=moving)
    data = SkillData(
        name=skill.name,
        group=group.name,
        chart=skill.model.chart,
        target=x_h.numpy().copy(),
        states=st,
        velocities=ve,
        poses=np.concatenate([p.poses for p in parts]),
        gripper=np.concatenate([p.gripper for p in parts]),
        demo_index=di,
        frame_index=fi,
        demo_names=[d.name for d, _, _ in pieces],
        dt=skill.stride / prep.fps,
        extra={
            "segment": skill.segment,
            "target": skill.target.model_dump(mode="json"),
            "stride": skill.stride,
            "bounds": {d.name: [lo, hi] for d, lo, hi in pieces},
            "conflicts": len(conflicts),
            "fps": prep.fps,
        },
    )
    return data, conflicts


def segment_demos(
    prep: PreparedSet, cfg: WorkspaceConfig, segments_file: Path | None = None
) -> SegmentResult:
    """Cut the demos and build every skill's training data.

    Args:
        prep: Filtered demos.
        cfg: Workspace config (``segment`` and ``skills`` sections).
        segments_file: Manual cuts (overrides the auto cuts of the demos it lists).

    Returns:
        Cuts, skill data and remaining conflicts.

    Raises:
        ConfigError: Bad segments file or skill group.
        DataError: A skill gets no samples.
    """
    cuts = propose(prep, cfg.segment)
    if segments_file is not None:
        manual = load_segments_file(segments_file, prep)
        for c in cuts:
            if c.name in manual:
                c.cuts, c.source = manual[c.name], "manual"
    skills: dict[str, SkillData] = {}
    conflicts: dict[str, list[Conflict]] = {}
    for s in cfg.skills:
        skills[s.name], conflicts[s.name] = _skill_data(s, prep, cuts, cfg)
    return SegmentResult(cuts, skills, conflicts, prep.fps)


def _conflict_dict(c: Conflict, data: SkillData, fps: int) -> dict[str, Any]:
    d = asdict(c)
    d["demo"] = data.demo_names[c.demo]
    d["other_demo"] = data.demo_names[c.other_demo]
    d["cut_demo"] = data.demo_names[c.cut_demo]
    d["t"] = round(c.frame / fps, 4)
    d["other_t"] = round(c.other_frame / fps, 4)
    d["cut_t"] = round(c.cut_frame / fps, 4)
    return d


def write_segments(result: SegmentResult, cfg: WorkspaceConfig, folder: Path) -> None:
    """Write ``proposals.yaml``, ``cuts.json``, ``tasks.json`` and ``skills/<name>/``."""
    folder.mkdir(parents=True, exist_ok=True)
    fps = result.fps
    suggested: dict[str, list[dict[str, float]]] = {}
    demos: dict[str, Any] = {}
    for c in result.cuts:
        demos[c.name] = {
            "gripper_events": [e.as_dict(fps) for e in c.events],
            "dwells": [w.as_dict(fps) for w in c.dwells],
        }
        props = sorted({e.cut for e in c.events})
        if props:
            suggested[c.name] = [{"t": round(f / fps, 4)} for f in props]
    conflicts = {
        name: [_conflict_dict(c, result.skills[name], fps) for c in cs]
        for name, cs in result.conflicts.items()
    }
    for found in conflicts.values():
        for cd in found:
            suggested.setdefault(cd["cut_demo"], []).append({"t": cd["cut_t"]})
    doc = {
        "note": "automatic proposals; copy entries of suggested_segments into the segments file "
        "(segment.segments_file) to accept or edit them",
        "fps": fps,
        "suggested_segments": suggested,
        "velocity_conflicts": conflicts,
        "demos": demos,
    }
    (folder / "proposals.yaml").write_text(yaml.safe_dump(doc, sort_keys=False, width=100))
    cuts = {c.name: {"start": c.start, "cuts": c.cuts, "source": c.source} for c in result.cuts}
    (folder / "cuts.json").write_text(json.dumps({"fps": fps, "demos": cuts}, indent=2))
    tasks = {t.name: t.skills for t in cfg.tasks}
    (folder / "tasks.json").write_text(json.dumps(tasks, indent=2))
    for name, data in result.skills.items():
        data.save(folder / "skills" / name)


def read_cuts(folder: Path) -> dict[str, Any]:
    """Read ``cuts.json`` of a segments folder.

    Raises:
        InputError: Missing or unreadable.
    """
    try:
        data: dict[str, Any] = json.loads((folder / "cuts.json").read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{folder}: no readable cuts.json ({exc}); run `lieskill segment`") from None
    return data
