"""What the streaming source readers share: sample times, progress, errors, the result.

The bag, MCAP, Motive and ``rostopic echo -p`` readers each turn their messages
or rows into one pose track; the rules they have in common are written here once:
which clock a sample's time comes from, how often progress is reported, how a
low-level read error is named in the one-line message, how a text file is
opened, and how the samples become the reader's result.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from lieskill.errors import IngestError
from lieskill.stages.ingest.track import ProgressFn, RawTrack, Signal

__all__ = [
    "PROGRESS_EVERY",
    "Samples",
    "error_detail",
    "open_text",
    "sample_time",
    "single_track",
    "tick",
]

#: Items (messages or rows) between two progress reports.
PROGRESS_EVERY = 8192

#: ``(t_ns (N,), poses (N, 7), rows (N,))`` as :meth:`PoseBuffer.arrays` returns them.
Samples = tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]


def sample_time(stamp_ns: int, log_ns: int, use_log: bool) -> int:
    """The time of one sample: its header stamp, else the time it was logged.

    Args:
        stamp_ns: The message's header stamp in nanoseconds, ``0`` if it has none.
        log_ns: The time the message was logged (recorded) in nanoseconds.
        use_log: ``time_source == "log"``: always use the log time.

    Returns:
        ``log_ns`` when asked for or when the stamp is zero, else ``stamp_ns``.
    """
    return log_ns if use_log or stamp_ns == 0 else stamp_ns


def tick(progress: ProgressFn | None, source: Path, done: int, total: int | None) -> None:
    """Report progress every :data:`PROGRESS_EVERY` items.

    Args:
        progress: The callback, or ``None`` for none.
        source: The source being read.
        done: Items read so far.
        total: Items expected, if known.
    """
    if progress is not None and done % PROGRESS_EVERY == 0:
        progress(str(source), done, total)


def error_detail(exc: BaseException) -> str:
    """The text of a low-level read error for a one-line message (its type if it has none)."""
    return str(exc).strip() or type(exc).__name__


def open_text(path: Path) -> IO[str]:
    """Open a CSV text file for :mod:`csv` (a UTF-8 byte-order mark is skipped).

    Args:
        path: The file.

    Returns:
        The open file; the caller closes it.

    Raises:
        IngestError: The file cannot be opened.
    """
    try:
        return path.open(newline="", encoding="utf-8-sig")
    except OSError as exc:
        raise IngestError(f"{path}: cannot open ({exc})") from None


def single_track(
    source: Path,
    fmt: str,
    selector: str,
    samples: Samples,
    row_label: str,
    *,
    name: str,
    fixes: list[str] | None = None,
    gripper: Signal | None = None,
) -> list[RawTrack]:
    """The result of a reader whose source holds one pose track.

    Args:
        source: The source file or folder.
        fmt: Source format name.
        selector: Topic, ``PARENT->CHILD``, rigid body or columns the poses came from.
        samples: The track's times, poses and source rows.
        row_label: What the rows count (``"message"``, ``"line"``).
        name: Base name of the demos made from the track.
        fixes: Repairs the reader applied.
        gripper: The gripper signal, if any.

    Returns:
        A one-element list, the readers' common return type.
    """
    t_ns, poses, rows = samples
    return [
        RawTrack(
            source=source,
            fmt=fmt,
            selector=selector,
            t_ns=t_ns,
            poses=poses,
            rows=rows,
            row_label=row_label,
            gripper=gripper,
            fixes=[] if fixes is None else fixes,
            name=name,
        )
    ]
