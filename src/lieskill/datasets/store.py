"""The demo store: a workspace's demos as one dataset in the LeRobotDataset v3.0 layout.

:func:`write_store` writes a list of :class:`~lieskill.datasets.demo.Demo` (all at
one ``fps``, with the same gripper columns) atomically; :func:`read_store` reads
them back. Each demo is one episode. The data files hold, per frame:

* ``observation.state`` — float32 ``[x, y, z, qx, qy, qz, qw, gripper…]`` (names
  in ``info.json``), what LeRobot consumers read;
* ``observation.state_f64`` — the same vector in float64, declared as a feature
  too. lieskill reads this column, so the store round trip is exact. float32
  alone would round positions to about ``6e-8·|x|`` (≤ 1e-6 only within 16 m)
  and leave quaternions off unit by ~1e-7; a foreign store without the column is
  read from float32 and its quaternions renormalised;
* ``timestamp`` = ``frame_index / fps`` (float32), ``frame_index``,
  ``episode_index``, ``index``, ``task_index``.

Provenance is kept per episode as extra columns of
``meta/episodes/chunk-000/file-000.parquet``, prefixed ``lieskill/``:
``name``, ``source_path``, ``source_sha256``, ``source_format``, ``selector``,
``original_rate_hz``, ``start_time_s``, ``segment``, ``gripper_source`` and
``fixes`` (a list of strings). LeRobot ignores them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from lieskill.datasets._atomic import atomic_directory
from lieskill.datasets.demo import POSE_NAMES, Demo, DemoProvenance
from lieskill.datasets.lerobot_v3 import (
    CHUNKS_SIZE,
    CODEBASE_VERSION,
    DATA_FILES_SIZE_IN_MB,
    DATA_PATH,
    DEFAULT_FEATURES,
    EPISODES_PATH,
    INFO_PATH,
    STATS_PATH,
    TASKS_PATH,
    VIDEO_FILES_SIZE_IN_MB,
    feature_stats,
    open_v3,
    write_json,
)
from lieskill.errors import DataError, InputError

__all__ = ["STATE_F64_KEY", "STATE_KEY", "is_store", "read_store", "write_store"]

#: The LeRobot state feature (float32).
STATE_KEY = "observation.state"
#: lieskill's lossless float64 copy of the state.
STATE_F64_KEY = "observation.state_f64"
_PROV = "lieskill/"


def is_store(root: Path) -> bool:
    """Whether ``root`` looks like a LeRobot dataset folder (has ``meta/info.json``)."""
    return (Path(root) / INFO_PATH).is_file()


def _check_demos(demos: Sequence[Demo]) -> None:
    if not demos:
        raise DataError("no demonstrations to write")
    first = demos[0]
    names: set[str] = set()
    for d in demos:
        if d.name in names:
            raise DataError(f"two demos are named {d.name!r}; demo names must be unique")
        names.add(d.name)
        if d.fps != first.fps:
            raise DataError(
                f"demo {d.name!r} is at {d.fps} fps but {first.name!r} at {first.fps} fps; "
                "one store has one rate (resample with --fps)"
            )
        if d.gripper_names != first.gripper_names:
            raise DataError(
                f"demo {d.name!r} has gripper columns {list(d.gripper_names)} but "
                f"{first.name!r} has {list(first.gripper_names)}; they must match"
            )


def _vector(values: NDArray[Any], pa_type: pa.DataType) -> pa.FixedSizeListArray:
    d = values.shape[1]
    flat = pa.array(np.ascontiguousarray(values).reshape(-1), type=pa_type)
    return pa.FixedSizeListArray.from_arrays(flat, d)


def _episode_columns(demo: Demo, episode: int, start: int, task_index: int) -> dict[str, Any]:
    n = len(demo)
    frame_index = np.arange(n, dtype=np.int64)
    state64 = demo.state
    return {
        STATE_KEY: state64.astype(np.float32),
        STATE_F64_KEY: state64,
        "timestamp": (frame_index / float(demo.fps)).astype(np.float32),
        "frame_index": frame_index,
        "episode_index": np.full(n, episode, dtype=np.int64),
        "index": np.arange(start, start + n, dtype=np.int64),
        "task_index": np.full(n, task_index, dtype=np.int64),
    }


def _to_table(cols: dict[str, Any]) -> pa.Table:
    arrays = {
        STATE_KEY: _vector(cols[STATE_KEY], pa.float32()),
        STATE_F64_KEY: _vector(cols[STATE_F64_KEY], pa.float64()),
        "timestamp": pa.array(cols["timestamp"], type=pa.float32()),
    }
    for key in ("frame_index", "episode_index", "index", "task_index"):
        arrays[key] = pa.array(cols[key], type=pa.int64())
    return pa.table(arrays)


def _features(dim: int, names: list[str]) -> dict[str, Any]:
    feats: dict[str, Any] = {
        STATE_KEY: {"dtype": "float32", "shape": [dim], "names": names},
        STATE_F64_KEY: {"dtype": "float64", "shape": [dim], "names": names},
    }
    feats.update({k: dict(v) for k, v in DEFAULT_FEATURES.items()})
    return feats


def write_store(demos: Sequence[Demo], root: Path) -> Path:
    """Write demos as one LeRobotDataset v3.0 folder, atomically.

    The store is built in a hidden sibling directory and renamed onto ``root``;
    on any error nothing is left behind and an existing store is untouched. An
    existing ``root`` is replaced only if it is empty or already a store.

    Args:
        demos: The demos (one episode each), all at the same ``fps`` and with the
            same gripper columns; names must be unique.
        root: The store folder to create or replace.

    Returns:
        ``root``.

    Raises:
        DataError: The demos are inconsistent (empty list, several rates, …).
        InputError: ``root`` exists and is not a store.
    """
    _check_demos(demos)
    root = Path(root)
    task_of: dict[str, int] = {}
    for d in demos:
        task_of.setdefault(d.task, len(task_of))
    with atomic_directory(root, replaceable=is_store) as tmp:
        episode_rows, all_cols = _write_data(demos, tmp, task_of)
        _write_meta(demos, tmp, task_of, episode_rows, all_cols)
    return root


class _DataFiles:
    """The ``data/`` parquet files being written, one row group per episode.

    A new file starts when the next episode would take the current one past
    ``DATA_FILES_SIZE_IN_MB``, and a new chunk after ``CHUNKS_SIZE`` files.
    """

    def __init__(self, root: Path) -> None:
        self.root = root
        self.limit = DATA_FILES_SIZE_IN_MB * 1024 * 1024
        self.chunk, self.file, self.size = 0, 0, 0
        self.writer: pq.ParquetWriter | None = None

    def write(self, table: pa.Table, n_bytes: int) -> tuple[int, int]:
        """Append one episode's table (estimated ``n_bytes``); return its ``(chunk, file)``."""
        if self.writer is not None and self.size + n_bytes > self.limit:
            self.close()
            self.file, self.size = self.file + 1, 0
            if self.file == CHUNKS_SIZE:
                self.chunk, self.file = self.chunk + 1, 0
        if self.writer is None:
            path = self.root / DATA_PATH.format(chunk_index=self.chunk, file_index=self.file)
            path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = pq.ParquetWriter(path, table.schema, compression="snappy")
        self.writer.write_table(table)
        self.size += n_bytes
        return self.chunk, self.file

    def close(self) -> None:
        """Close the current file, if any."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def _write_data(
    demos: Sequence[Demo], tmp: Path, task_of: dict[str, int]
) -> tuple[list[dict[str, Any]], dict[str, list[NDArray[Any]]]]:
    """Write the episodes' frames; return their ``meta/episodes`` rows and every column's values."""
    bytes_per_frame = 12 * len(demos[0].state_names) + 4 + 4 * 8
    files = _DataFiles(tmp)
    episode_rows: list[dict[str, Any]] = []
    all_cols: dict[str, list[NDArray[Any]]] = {}
    start = 0
    try:
        for ep, demo in enumerate(demos):
            cols = _episode_columns(demo, ep, start, task_of[demo.task])
            chunk, file = files.write(_to_table(cols), bytes_per_frame * len(demo))
            episode_rows.append(_episode_row(demo, ep, start, chunk, file, cols))
            for key, value in cols.items():
                all_cols.setdefault(key, []).append(value)
            start += len(demo)
    finally:
        files.close()
    return episode_rows, all_cols


def _write_meta(
    demos: Sequence[Demo],
    tmp: Path,
    task_of: dict[str, int],
    episode_rows: list[dict[str, Any]],
    all_cols: dict[str, list[NDArray[Any]]],
) -> None:
    """Write ``meta/``: the episodes, the tasks, the feature statistics and ``info.json``."""
    episodes = pd.DataFrame(episode_rows)
    ep_path = tmp / EPISODES_PATH.format(chunk_index=0, file_index=0)
    ep_path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pandas(episodes, preserve_index=False), ep_path)
    tasks = pd.DataFrame(
        {"task_index": np.arange(len(task_of), dtype=np.int64)},
        index=pd.Index(list(task_of), name="task"),
    )
    tasks.to_parquet(tmp / TASKS_PATH)
    stats = {k: feature_stats(np.concatenate(v)) for k, v in all_cols.items()}
    write_json(stats, tmp / STATS_PATH)
    write_json(_info(demos, len(task_of)), tmp / INFO_PATH)


def _info(demos: Sequence[Demo], n_tasks: int) -> dict[str, Any]:
    """``meta/info.json`` of a store of ``demos``."""
    names = list(demos[0].state_names)
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": None,
        "total_episodes": len(demos),
        "total_frames": sum(len(d) for d in demos),
        "total_tasks": n_tasks,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "fps": demos[0].fps,
        "splits": {"train": f"0:{len(demos)}"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": _features(len(names), names),
    }


def _episode_row(
    demo: Demo, ep: int, start: int, chunk: int, file: int, cols: dict[str, Any]
) -> dict[str, Any]:
    p = demo.provenance
    row: dict[str, Any] = {
        "episode_index": ep,
        "tasks": [demo.task],
        "length": len(demo),
        "data/chunk_index": chunk,
        "data/file_index": file,
        "dataset_from_index": start,
        "dataset_to_index": start + len(demo),
        "meta/episodes/chunk_index": 0,
        "meta/episodes/file_index": 0,
    }
    for key, value in cols.items():
        for stat, v in feature_stats(value).items():
            row[f"stats/{key}/{stat}"] = v
    row.update(
        {
            _PROV + "name": demo.name,
            _PROV + "source_path": p.source_path,
            _PROV + "source_sha256": p.source_sha256,
            _PROV + "source_format": p.source_format,
            _PROV + "selector": p.selector,
            _PROV + "original_rate_hz": float(p.original_rate_hz),
            _PROV + "start_time_s": float(p.start_time_s),
            _PROV + "segment": int(p.segment),
            _PROV + "gripper_source": p.gripper_source,
            _PROV + "fixes": list(p.fixes),
        }
    )
    return row


def _provenance(row: pd.Series[Any], root: Path) -> tuple[str | None, DemoProvenance]:
    def get(key: str, default: Any) -> Any:
        value = row.get(_PROV + key, default)
        return default if value is None else value

    fixes = get("fixes", [])
    prov = DemoProvenance(
        source_path=str(get("source_path", str(root))),
        source_sha256=str(get("source_sha256", "")),
        source_format=str(get("source_format", "lerobot")),
        selector=str(get("selector", STATE_KEY)),
        original_rate_hz=float(get("original_rate_hz", 0.0)),
        start_time_s=float(get("start_time_s", 0.0)),
        segment=int(get("segment", 0)),
        gripper_source=str(get("gripper_source", "")),
        fixes=tuple(str(f) for f in fixes),
    )
    name = row.get(_PROV + "name")
    return (None if name is None else str(name)), prov


def read_store(root: Path) -> list[Demo]:
    """Read a demo store written by :func:`write_store` back into demos.

    Reads ``observation.state_f64`` when present (exact round trip), otherwise
    ``observation.state`` (float32; quaternions renormalised and made continuous).

    Args:
        root: The store folder.

    Returns:
        The demos in episode order.

    Raises:
        InputError: ``root`` is not a v3 store, is incomplete or corrupted, or its
            state is not ``[x, y, z, qx, qy, qz, qw, gripper…]``.
    """
    root = Path(root)
    ds = open_v3(root)
    feats = ds.features
    if STATE_KEY not in feats:
        raise InputError(f"{root / INFO_PATH}: no {STATE_KEY!r} feature; not a demo store")
    names = [str(n) for n in (feats[STATE_KEY].get("names") or [])]
    if tuple(names[:7]) != POSE_NAMES:
        raise InputError(
            f"{root / INFO_PATH}: {STATE_KEY} names {names[:7]} are not {list(POSE_NAMES)}; "
            "not a lieskill demo store (ingest it with --format lerobot)"
        )
    key = STATE_F64_KEY if STATE_F64_KEY in feats else STATE_KEY
    demos: list[Demo] = []
    for row, cols in ds.iter_episodes([key, "task_index"]):
        state = np.asarray(cols[key], dtype=np.float64)
        ep = int(row["episode_index"])
        if state.ndim != 2 or state.shape[1] != len(names):
            raise InputError(
                f"{root}: episode {ep}: state has shape {state.shape}, expected (T, {len(names)})"
            )
        poses = state[:, :7].copy()
        if key == STATE_KEY:
            poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
            signs = np.where((poses[1:, 3:] * poses[:-1, 3:]).sum(1) < 0, -1.0, 1.0)
            poses[1:, 3:] *= np.cumprod(signs)[:, None]
        task_index = int(cols["task_index"][0])
        name, prov = _provenance(row, root)
        demos.append(
            Demo(
                name=name or f"episode_{ep:06d}",
                fps=ds.fps,
                poses=poses,
                gripper=state[:, 7:],
                gripper_names=tuple(names[7:]),
                task=ds.tasks.get(task_index, ""),
                provenance=prov,
            )
        )
    return demos
