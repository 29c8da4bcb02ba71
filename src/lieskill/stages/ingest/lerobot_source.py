"""An existing LeRobotDataset v3 folder whose state feature holds the end-effector pose."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lieskill.datasets.lerobot_v3 import open_v3
from lieskill.errors import IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest.summary import SourceSummary, SummaryTable
from lieskill.stages.ingest.track import ProgressFn, RawTrack, Signal

__all__ = ["inspect_lerobot", "read_lerobot"]


#: LeRobot's own tolerance between ``timestamp`` and ``frame_index / fps``.
_SYNC_TOLERANCE_S = 1e-4


def _times_ns(timestamp: NDArray[Any], frame_index: NDArray[Any], fps: int) -> NDArray[np.int64]:
    """Sample times; ``frame_index / fps`` exactly when the float32 timestamps agree with it."""
    ts = np.asarray(timestamp, dtype=np.float64)
    ideal = np.asarray(frame_index, dtype=np.float64) / fps
    use = ideal if np.abs(ts - ideal).max(initial=0.0) < _SYNC_TOLERANCE_S else ts
    return np.round(use * 1e9).astype(np.int64)


def read_lerobot(path: Path, opts: IngestOptions, progress: ProgressFn | None = None) -> list[RawTrack]:
    """Read every episode of a LeRobot v3 dataset as one raw track.

    Args:
        path: The dataset folder.
        opts: ``lerobot`` layout (feature, pose offset, quaternion order, gripper
            indices), ``length_unit``.
        progress: Optional progress callback (episodes).

    Returns:
        One track per episode, carrying the episode's task.

    Raises:
        IngestError: Not a v3 dataset, missing feature or a layout that does not fit.
    """
    m = opts.lerobot
    ds = open_v3(path)
    feats = ds.features
    if m.state_feature not in feats:
        raise IngestError(f"{path}: no feature {m.state_feature!r}; features: {', '.join(feats)}")
    shape = feats[m.state_feature].get("shape") or [1]
    dim = int(shape[0])
    need = max([m.pose_offset + 7, *(i + 1 for i in m.gripper_indices)])
    if dim < need:
        raise IngestError(
            f"{path}: feature {m.state_feature!r} has {dim} values; the pose layout (offset "
            f"{m.pose_offset}, gripper {list(m.gripper_indices)}) needs {need}"
        )
    names = [str(n) for n in (feats[m.state_feature].get("names") or [])]
    grip_names = tuple(names[i] if i < len(names) else f"{m.state_feature}[{i}]" for i in m.gripper_indices)
    scale = 1e-3 if opts.length_unit == "mm" else 1.0
    tracks: list[RawTrack] = []
    total = len(ds.episodes)
    for k, (row, cols) in enumerate(
        ds.iter_episodes([m.state_feature, "timestamp", "frame_index", "task_index"])
    ):
        state = np.asarray(cols[m.state_feature], dtype=np.float64).reshape(-1, dim)
        ep = int(row["episode_index"])
        t_ns = _times_ns(cols["timestamp"], cols["frame_index"], ds.fps)
        o = m.pose_offset
        pos = state[:, o : o + 3] * scale
        quat = state[:, o + 3 : o + 7]
        if m.quaternion_order == "wxyz":
            quat = quat[:, [1, 2, 3, 0]]
        gripper = None
        if m.gripper_indices:
            g = state[:, list(m.gripper_indices)]
            gripper = Signal(grip_names, t_ns, g, f"{m.state_feature}{list(m.gripper_indices)}")
        task_index = int(cols["task_index"][0])
        tracks.append(
            RawTrack(
                source=path,
                fmt="lerobot",
                selector=f"{m.state_feature} episode {ep}",
                t_ns=t_ns,
                poses=np.concatenate([pos, quat], axis=1),
                rows=np.arange(state.shape[0], dtype=np.int64),
                row_label="frame",
                gripper=gripper,
                name=f"{path.name}#ep{ep}",
                segment=ep,
                task=ds.tasks.get(task_index),
            )
        )
        if progress is not None:
            progress(str(path), k + 1, total)
    return tracks


def inspect_lerobot(path: Path) -> SourceSummary:
    """fps, episodes and features of a LeRobot v3 dataset.

    Args:
        path: The dataset folder.

    Returns:
        The summary.

    Raises:
        IngestError: Not a v3 dataset.
    """
    ds = open_v3(path)
    summary = SourceSummary(path=path, fmt="lerobot")
    summary.facts += [
        ("codebase_version", str(ds.info.get("codebase_version"))),
        ("fps", str(ds.fps)),
        ("episodes", str(len(ds.episodes))),
        ("frames", str(ds.info.get("total_frames", "?"))),
        ("tasks", "; ".join(ds.tasks.values())),
    ]
    table = SummaryTable("features", ("feature", "dtype", "shape", "names"))
    for key, ft in ds.features.items():
        names = ft.get("names")
        table.rows.append(
            (key, str(ft.get("dtype")), str(ft.get("shape")), "" if names is None else str(names))
        )
    summary.tables.append(table)
    return summary
