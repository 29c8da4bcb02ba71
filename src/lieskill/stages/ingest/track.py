"""Raw sample tracks as the source readers produce them, before normalisation."""

from __future__ import annotations

import array
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["PoseBuffer", "ProgressFn", "RawTrack", "Signal", "SignalBuffer"]

#: Progress callback: ``(source label, items done, items total or None)``.
ProgressFn = Callable[[str, int, int | None], None]


@dataclass
class Signal:
    """A gripper signal: ``k`` values per sample at its own times.

    Attributes:
        names: Names of the ``k`` columns.
        t_ns: ``(N,)`` int64 sample times in nanoseconds (source clock).
        values: ``(N, k)`` float64 values.
        source: Topic or columns the values came from.
    """

    names: tuple[str, ...]
    t_ns: NDArray[np.int64]
    values: NDArray[np.float64]
    source: str


@dataclass
class RawTrack:
    """Pose samples of one source as read, in metres, not yet cleaned.

    Attributes:
        source: The source file or folder.
        fmt: Source format name.
        selector: Topic, ``PARENT->CHILD``, rigid body or columns the poses came from.
        t_ns: ``(N,)`` int64 sample times in nanoseconds (source clock).
        poses: ``(N, 7)`` float64 ``[x, y, z, qx, qy, qz, qw]``, positions in metres.
        rows: ``(N,)`` int64 row (line, message or frame number) of each sample,
            used to name the offending row in errors.
        row_label: What ``rows`` counts, e.g. ``"line"`` or ``"message"``.
        gripper: Optional gripper signal.
        fixes: Repairs already applied by the reader (e.g. dropped occluded frames).
        name: Base name of the demos made from this track.
        segment: Index of this track among the source's tracks (LeRobot episodes).
        task: Task text carried by the source (LeRobot), else ``None``.
    """

    source: Path
    fmt: str
    selector: str
    t_ns: NDArray[np.int64]
    poses: NDArray[np.float64]
    rows: NDArray[np.int64]
    row_label: str
    gripper: Signal | None = None
    fixes: list[str] = field(default_factory=list)
    name: str = ""
    segment: int = 0
    task: str | None = None

    @property
    def where(self) -> str:
        """``"FILE: SELECTOR"`` prefix for messages."""
        return f"{self.source}: {self.selector}"


class PoseBuffer:
    """Append-only, compact buffer of pose samples (8 + 56 + 8 bytes per sample)."""

    def __init__(self) -> None:
        self._t = array.array("q")
        self._v = array.array("d")
        self._r = array.array("q")

    def __len__(self) -> int:
        return len(self._t)

    def append(self, t_ns: int, values: tuple[float, ...] | list[float], row: int) -> None:
        """Add one sample: time, the seven pose values and its row number."""
        self._t.append(t_ns)
        self._v.extend(values)
        self._r.append(row)

    def arrays(self) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
        """Return ``(t_ns (N,), poses (N, 7), rows (N,))`` as numpy arrays (copies)."""
        t = np.array(self._t, dtype=np.int64)
        v = np.array(self._v, dtype=np.float64).reshape(-1, 7)
        r = np.array(self._r, dtype=np.int64)
        return t, v, r


class SignalBuffer:
    """Append-only buffer of ``k``-valued samples."""

    def __init__(self, k: int) -> None:
        self.k = k
        self._t = array.array("q")
        self._v = array.array("d")

    def __len__(self) -> int:
        return len(self._t)

    def append(self, t_ns: int, values: list[float]) -> None:
        """Add one sample of ``k`` values."""
        self._t.append(t_ns)
        self._v.extend(values)

    def signal(self, names: tuple[str, ...], source: str) -> Signal:
        """Freeze the buffer into a :class:`Signal`."""
        t = np.array(self._t, dtype=np.int64)
        v = np.array(self._v, dtype=np.float64).reshape(-1, self.k)
        return Signal(names=names, t_ns=t, values=v, source=source)
