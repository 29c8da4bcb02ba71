"""The LeRobotDataset v3.0 on-disk layout: paths, ``info.json``, statistics, reading.

This module knows the format, not lieskill's demos (see :mod:`lieskill.datasets.store`).
The layout, as LeRobot v3.0 writes it::

    meta/info.json                          codebase_version "v3.0", fps, features, totals, …
    meta/stats.json                         {feature: {min, max, mean, std, count, q01…q99}}
    meta/tasks.parquet                      index "task" (str), column task_index (int64)
    meta/episodes/chunk-000/file-000.parquet  one row per episode (ranges, file indices, stats/…)
    data/chunk-000/file-000.parquet         one row per frame

Episodes never straddle data files; a new data file starts when the current one
would exceed ``data_files_size_in_mb`` and a new chunk every ``chunks_size`` files.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from lieskill.errors import InputError

__all__ = [
    "CHUNKS_SIZE",
    "CODEBASE_VERSION",
    "DATA_FILES_SIZE_IN_MB",
    "DATA_PATH",
    "DEFAULT_FEATURES",
    "EPISODES_PATH",
    "INFO_PATH",
    "QUANTILES",
    "STATS_PATH",
    "TASKS_PATH",
    "VIDEO_FILES_SIZE_IN_MB",
    "V3Dataset",
    "feature_stats",
    "open_v3",
    "write_json",
]

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 200
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
#: Quantiles LeRobot records in its statistics, as ``q01`` … ``q99``.
QUANTILES: tuple[float, ...] = (0.01, 0.10, 0.50, 0.90, 0.99)
#: The bookkeeping features every LeRobot v3.0 dataset has.
DEFAULT_FEATURES: dict[str, dict[str, Any]] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}


def feature_stats(values: NDArray[Any]) -> dict[str, list[float] | list[int]]:
    """Statistics of one feature over frames, as LeRobot's ``stats.json`` holds them.

    Args:
        values: ``(N,)`` or ``(N, d)`` numeric array, one row per frame (``N ≥ 1``).

    Returns:
        ``min``, ``max``, ``mean``, ``std`` (population), quantiles ``q01`` … ``q99``
        (each a list of ``d`` floats, ``d = 1`` for scalars) and ``count`` (``[N]``).
    """
    a = np.asarray(values, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    out: dict[str, list[float] | list[int]] = {
        "min": a.min(axis=0).tolist(),
        "max": a.max(axis=0).tolist(),
        "mean": a.mean(axis=0).tolist(),
        "std": a.std(axis=0).tolist(),
        "count": [int(a.shape[0])],
    }
    qs = np.quantile(a, QUANTILES, axis=0)
    for q, row in zip(QUANTILES, qs, strict=True):
        out[f"q{round(q * 100):02d}"] = row.tolist()
    return out


def write_json(obj: Mapping[str, Any], path: Path) -> None:
    """Write ``obj`` as indented JSON (UTF-8, trailing newline), creating parents."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=4, ensure_ascii=False) + "\n", encoding="utf-8")


@dataclass(frozen=True)
class V3Dataset:
    """An opened LeRobot v3.0 folder: its metadata, with frame data read on demand.

    Attributes:
        root: The dataset folder.
        info: Parsed ``meta/info.json``.
        episodes: One row per episode, sorted by ``episode_index`` (``stats/…``
            columns dropped).
        tasks: ``task_index`` → task text.
    """

    root: Path
    info: dict[str, Any]
    episodes: pd.DataFrame
    tasks: dict[int, str]

    @property
    def fps(self) -> int:
        """Frames per second of the dataset."""
        return int(self.info["fps"])

    @property
    def features(self) -> dict[str, dict[str, Any]]:
        """The ``features`` block of ``info.json``."""
        feats: dict[str, dict[str, Any]] = self.info["features"]
        return feats

    def data_file(self, chunk_index: int, file_index: int) -> Path:
        """Absolute path of a data file, from the ``data_path`` template."""
        template = str(self.info.get("data_path", DATA_PATH))
        return self.root / template.format(chunk_index=chunk_index, file_index=file_index)

    def iter_episodes(
        self, columns: Sequence[str]
    ) -> Iterator[tuple[pd.Series[Any], dict[str, NDArray[Any]]]]:
        """Yield ``(episode row, {column: array})`` per episode, one data file at a time.

        Vector columns come back as ``(length, d)`` arrays, scalars as ``(length,)``.

        Args:
            columns: Data columns to read (they must all exist).

        Raises:
            InputError: A data file is missing, unreadable, lacks a column or its
                rows disagree with the episode's index range.
        """
        eps = self.episodes
        keys = ["data/chunk_index", "data/file_index"]
        for _key, group in eps.groupby(keys, sort=True):
            first = group.iloc[0]
            path = self.data_file(int(first[keys[0]]), int(first[keys[1]]))
            table = _read_parquet(path, [*columns, "index", "episode_index"])
            index = table.column("index").to_numpy()
            ep_col = table.column("episode_index").to_numpy()
            for _, row in group.iterrows():
                start, stop = int(row["dataset_from_index"]), int(row["dataset_to_index"])
                lo = int(np.searchsorted(index, start))
                hi = int(np.searchsorted(index, stop))
                ep = int(row["episode_index"])
                if hi - lo != stop - start or hi - lo < 1 or (ep_col[lo:hi] != ep).any():
                    raise InputError(
                        f"{path}: rows of episode {ep} (index {start}:{stop}) are missing or "
                        f"belong to another episode; the dataset is corrupted, re-create it"
                    )
                yield row, {c: _column_array(table.column(c).slice(lo, hi - lo)) for c in columns}


def _column_array(col: pa.ChunkedArray) -> NDArray[Any]:
    arr = col.combine_chunks()
    if pa.types.is_fixed_size_list(arr.type) or pa.types.is_list(arr.type):
        flat = arr.flatten().to_numpy(zero_copy_only=False)
        n = len(arr)
        return np.asarray(flat).reshape(n, -1) if n else np.zeros((0, 0))
    return np.asarray(arr.to_numpy(zero_copy_only=False))


def _read_parquet(path: Path, columns: Sequence[str] | None = None) -> pa.Table:
    if not path.is_file():
        raise InputError(f"{path}: missing; the LeRobot dataset is incomplete")
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise InputError(f"{path}: not a readable parquet file ({exc})") from None
    if columns is not None:
        missing = [c for c in columns if c not in table.column_names]
        if missing:
            raise InputError(f"{path}: missing column(s) {missing}; present: {table.column_names}")
        table = table.select(list(dict.fromkeys(columns)))
    return table


def open_v3(root: Path) -> V3Dataset:
    """Open a LeRobot v3.x dataset folder and read its metadata.

    Args:
        root: The dataset folder (holding ``meta/info.json``).

    Returns:
        The metadata; frame data is read by :meth:`V3Dataset.iter_episodes`.

    Raises:
        InputError: The folder is not a v3 dataset or its metadata is malformed.
    """
    info_path = root / INFO_PATH
    if not info_path.is_file():
        raise InputError(f"{root}: no {INFO_PATH}; not a LeRobot dataset")
    try:
        info = json.loads(info_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{info_path}: not valid JSON ({exc})") from None
    if not isinstance(info, dict):
        raise InputError(f"{info_path}: expected a JSON object")
    version = str(info.get("codebase_version", ""))
    if not version.startswith("v3."):
        raise InputError(
            f"{info_path}: codebase_version {version!r} is not v3.x; convert it with "
            "LeRobot's convert_dataset_v21_to_v30 first"
        )
    for key in ("fps", "features"):
        if key not in info:
            raise InputError(f"{info_path}: missing key {key!r}")
    ep_files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not ep_files:
        raise InputError(f"{root}: no meta/episodes/chunk-*/file-*.parquet; dataset incomplete")
    frames = []
    for path in ep_files:
        table = _read_parquet(path)
        keep = [c for c in table.column_names if not c.startswith("stats/")]
        frames.append(table.select(keep).to_pandas())
    episodes = pd.concat(frames, ignore_index=True)
    need = ["episode_index", "dataset_from_index", "dataset_to_index"]
    need += ["data/chunk_index", "data/file_index"]
    missing = [c for c in need if c not in episodes.columns]
    if missing:
        raise InputError(f"{ep_files[0]}: missing episode column(s) {missing}")
    episodes = episodes.sort_values("episode_index", kind="stable").reset_index(drop=True)
    tasks: dict[int, str] = {}
    tasks_path = root / TASKS_PATH
    if tasks_path.is_file():
        try:
            df = pd.read_parquet(tasks_path)
        except (OSError, ValueError, pa.ArrowException) as exc:
            raise InputError(f"{tasks_path}: not a readable parquet file ({exc})") from None
        if "task_index" not in df.columns:
            raise InputError(f"{tasks_path}: missing column 'task_index'")
        names = df["task"] if "task" in df.columns else df.index.to_series()
        tasks = {int(i): str(t) for i, t in zip(df["task_index"], names, strict=True)}
    return V3Dataset(root=root, info=info, episodes=episodes, tasks=tasks)
