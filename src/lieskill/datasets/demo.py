"""The in-memory demonstration: a uniformly sampled end-effector pose trajectory.

A :class:`Demo` is what every stage after ``ingest`` consumes. It is immutable
and validated on construction:

* ``poses`` is ``(T, 7)`` float64 ``[x, y, z, qx, qy, qz, qw]``: positions in
  metres, unit quaternions in xyzw order (Hamilton, active), sign-continuous
  along time (``q_t · q_{t-1} ≥ 0``);
* ``gripper`` is ``(T, k)`` float64 (``k`` may be 0), one column per name in
  ``gripper_names``;
* frame ``i`` is at time ``i / fps`` seconds (:attr:`Demo.times`); the absolute
  source time of frame 0 is kept in the provenance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from lieskill.errors import DataError

__all__ = ["POSE_NAMES", "Demo", "DemoProvenance"]

#: Names of the seven pose columns of :attr:`Demo.poses` (and of the store's state vector).
POSE_NAMES: tuple[str, ...] = ("x", "y", "z", "qx", "qy", "qz", "qw")

_UNIT_TOLERANCE = 1e-6


@dataclass(frozen=True)
class DemoProvenance:
    """Where a demonstration came from and what ingest did to it.

    Attributes:
        source_path: Path of the source file or folder, as given to ``ingest``.
        source_sha256: SHA-256 of the source (a folder hashes its files' relative
            paths and digests, sorted).
        source_format: Detected or forced source format (e.g. ``"rosbag"``, ``"motive"``).
        selector: What was read: a topic, ``"PARENT->CHILD"`` for a TF frame pair,
            a rigid body or a column mapping.
        original_rate_hz: Median sample rate of the source samples used.
        start_time_s: Source clock time of frame 0, in seconds (epoch seconds for bags).
        segment: Index of this demo among the pieces its source was split into (gaps,
            LeRobot episodes); 0 when the source gave one demo.
        gripper_source: Topic or columns the gripper values came from, ``""`` if none.
        fixes: Human-readable list of the repairs applied, e.g.
            ``"renormalised 3 quaternions"`` or ``"dropped 2 duplicate stamps"``.
    """

    source_path: str
    source_sha256: str
    source_format: str
    selector: str
    original_rate_hz: float
    start_time_s: float = 0.0
    segment: int = 0
    gripper_source: str = ""
    fixes: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class Demo:
    """One demonstration, uniformly sampled at ``fps``.

    Attributes:
        name: Unique, human-readable name (source stem, ``#k`` suffix for pieces).
        fps: Integer sample rate in frames per second.
        poses: ``(T, 7)`` float64 ``[x, y, z, qx, qy, qz, qw]`` (metres, unit,
            hemisphere-continuous xyzw quaternions).
        gripper: ``(T, k)`` float64 gripper values (``k`` may be 0).
        gripper_names: ``k`` names of the gripper columns.
        task: Natural-language task label (LeRobot ``task``).
        provenance: Where the demo came from and which fixes were applied.

    Raises:
        DataError: On construction, if the arrays have the wrong shape, are not
            finite, the quaternions are not unit or not sign-continuous, or ``fps``
            is not positive.
    """

    name: str
    fps: int
    poses: NDArray[np.float64]
    gripper: NDArray[np.float64]
    gripper_names: tuple[str, ...]
    task: str
    provenance: DemoProvenance = field(default_factory=lambda: DemoProvenance("", "", "", "", 0.0))

    def __post_init__(self) -> None:
        poses = np.ascontiguousarray(self.poses, dtype=np.float64)
        gripper = np.ascontiguousarray(self.gripper, dtype=np.float64)
        if gripper.ndim == 1 and gripper.size == 0:
            gripper = gripper.reshape(poses.shape[0] if poses.ndim == 2 else 0, 0)
        where = f"demo {self.name!r}"
        if int(self.fps) != self.fps or self.fps <= 0:
            raise DataError(f"{where}: fps must be a positive integer, got {self.fps}")
        if poses.ndim != 2 or poses.shape[1] != 7 or poses.shape[0] < 1:
            raise DataError(f"{where}: poses must have shape (T>=1, 7), got {poses.shape}")
        if gripper.ndim != 2 or gripper.shape[0] != poses.shape[0]:
            raise DataError(
                f"{where}: gripper must have shape ({poses.shape[0]}, k), got {gripper.shape}"
            )
        if gripper.shape[1] != len(self.gripper_names):
            raise DataError(
                f"{where}: {gripper.shape[1]} gripper columns but "
                f"{len(self.gripper_names)} gripper names"
            )
        if not np.isfinite(poses).all() or not np.isfinite(gripper).all():
            raise DataError(f"{where}: poses and gripper values must be finite")
        q = poses[:, 3:]
        norms = np.linalg.norm(q, axis=1)
        if np.abs(norms - 1.0).max() > _UNIT_TOLERANCE:
            bad = int(np.argmax(np.abs(norms - 1.0)))
            raise DataError(f"{where}: frame {bad}: quaternion norm {norms[bad]:.9f} is not 1")
        if q.shape[0] > 1:
            dots = (q[1:] * q[:-1]).sum(axis=1)
            if (dots < 0).any():
                bad = int(np.argmax(dots < 0)) + 1
                raise DataError(
                    f"{where}: frame {bad}: quaternion sign flips (not hemisphere-continuous)"
                )
        poses.setflags(write=False)
        gripper.setflags(write=False)
        object.__setattr__(self, "fps", int(self.fps))
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "gripper", gripper)
        object.__setattr__(self, "gripper_names", tuple(self.gripper_names))

    def __len__(self) -> int:
        """Number of frames ``T``."""
        return int(self.poses.shape[0])

    @property
    def times(self) -> NDArray[np.float64]:
        """Frame times ``frame_index / fps`` in seconds, shape ``(T,)``."""
        return np.arange(len(self), dtype=np.float64) / float(self.fps)

    @property
    def duration(self) -> float:
        """Time of the last frame, ``(T - 1) / fps`` seconds."""
        return (len(self) - 1) / float(self.fps)

    @property
    def positions(self) -> NDArray[np.float64]:
        """``(T, 3)`` positions in metres (a read-only view)."""
        return self.poses[:, :3]

    @property
    def quaternions(self) -> NDArray[np.float64]:
        """``(T, 4)`` unit xyzw quaternions (a read-only view)."""
        return self.poses[:, 3:]

    @property
    def state(self) -> NDArray[np.float64]:
        """``(T, 7 + k)`` state ``[x, y, z, qx, qy, qz, qw, gripper…]`` as stored."""
        return np.concatenate([self.poses, self.gripper], axis=1)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the :attr:`state` columns."""
        return POSE_NAMES + self.gripper_names
