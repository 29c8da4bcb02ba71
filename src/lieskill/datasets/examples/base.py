"""Common types of the example generators: the returned set, trajectories, ground truth I/O."""

from __future__ import annotations

import dataclasses
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._motion import FloatArray, IntArray

__all__ = ["GROUND_TRUTH_FILE", "DemoTrajectory", "ExampleSet", "prepare_target", "write_json"]

GROUND_TRUTH_FILE = "ground_truth.json"


@dataclass(frozen=True, eq=False)
class DemoTrajectory:
    """One generated demonstration, in memory, exactly as written and before noise.

    Attributes:
        name: Demo name (the file or bag stem).
        stamps_ns: Sample stamps (header stamps in bags, frame times in CSV), ns.
        position: Recorded end-effector positions ``(n, 3)`` in ``frame_id`` (noisy).
        quat: Recorded orientations ``(n, 4)`` xyzw, unit, hemisphere-continuous (noisy).
        true_position: The same without sensor noise ``(n, 3)``.
        true_quat: The same without sensor noise ``(n, 4)``.
        gripper: Recorded gripper opening in metres ``(n,)`` or ``None``.
        true_gripper: Gripper opening without encoder noise, or ``None``.
        frame_id: Frame the poses are expressed in.
        log_ns: Receive (bag log) times of the pose messages, ns, or ``None``.
    """

    name: str
    stamps_ns: IntArray
    position: FloatArray
    quat: FloatArray
    true_position: FloatArray
    true_quat: FloatArray
    gripper: FloatArray | None = None
    true_gripper: FloatArray | None = None
    frame_id: str = "base_link"
    log_ns: IntArray | None = None

    @property
    def t(self) -> FloatArray:
        """Seconds since the first sample."""
        return np.asarray((self.stamps_ns - self.stamps_ns[0]) * 1e-9, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class ExampleSet:
    """The result of an example generator.

    Attributes:
        name: Example name (``"swipe"``, ``"door"``).
        files: The written demonstrations, one path per demo (a rosbag2
            directory, a ROS1 ``.bag`` file or a Motive ``.csv``), in demo order.
        ground_truth: The parameters the generator used (a ``SwipeTruth`` or
            ``DoorTruth`` dataclass), also written as ``ground_truth_path``.
        ground_truth_path: ``ground_truth.json`` next to the files.
        trajectories: The generated motions in memory, one per file.
    """

    name: str
    files: list[Path]
    ground_truth: Any
    ground_truth_path: Path
    trajectories: list[DemoTrajectory]


def _jsonable(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float):
        return round(obj, 12) + 0.0  # also turns -0.0 into 0.0
    return obj


def write_json(path: Path, obj: Any) -> None:
    """Write a dataclass (or plain data) as deterministic, sorted, indented JSON."""
    text = json.dumps(_jsonable(obj), indent=2, sort_keys=True, allow_nan=False)
    path.write_text(text + "\n", encoding="utf-8")


def prepare_target(path: Path, overwrite: bool) -> None:
    """Make sure ``path`` can be written: remove an old copy if allowed, else refuse.

    Raises:
        FileExistsError: ``path`` exists and ``overwrite`` is false.
    """
    if not path.exists():
        return
    if not overwrite:
        msg = f"{path} exists already; pass overwrite=True or choose an empty out_dir"
        raise FileExistsError(msg)
    if path.is_dir():
        shutil.rmtree(path)
    else:
        path.unlink()
