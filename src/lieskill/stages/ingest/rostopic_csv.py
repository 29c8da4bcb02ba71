"""CSV written by ``rostopic echo -p`` (columns ``%time``, ``field.header.stamp``, …).

Times are integer nanoseconds. The pose columns are found by their suffixes:
``PREFIX.position.{x,y,z}`` with ``PREFIX.orientation.{x,y,z,w}`` (PoseStamped,
PoseWithCovarianceStamped, Odometry) or ``PREFIX.translation`` with
``PREFIX.rotation`` (TransformStamped).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, NamedTuple

from lieskill.errors import IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest.reading import open_text, single_track, tick
from lieskill.stages.ingest.summary import SourceSummary, SummaryTable
from lieskill.stages.ingest.track import PoseBuffer, ProgressFn, RawTrack

__all__ = ["inspect_rostopic_csv", "is_rostopic_csv", "pose_columns", "read_rostopic_csv"]

_PAIRS = (("position", "orientation"), ("translation", "rotation"))


def is_rostopic_csv(first_line: str) -> bool:
    """Whether a CSV's first line is a ``rostopic echo -p`` header."""
    return first_line.lstrip("\ufeff").startswith("%time")


def pose_columns(header: list[str]) -> tuple[str, list[int]] | None:
    """The pose column prefix and indices ``[x, y, z, qx, qy, qz, qw]``, if any."""
    index = {h: i for i, h in enumerate(header)}
    prefixes = []
    for h in header:
        for pos, rot in _PAIRS:
            suffix = f".{pos}.x"
            if h.endswith(suffix):
                prefix = h[: -len(suffix)]
                names = [f"{prefix}.{pos}.{a}" for a in "xyz"]
                names += [f"{prefix}.{rot}.{a}" for a in "xyzw"]
                if all(n in index for n in names):
                    prefixes.append((len(prefix), prefix, [index[n] for n in names]))
    if not prefixes:
        return None
    _, prefix, cols = min(prefixes)
    return prefix, cols


def _time_ns(cell: str) -> int:
    cell = cell.strip()
    if "." in cell or "e" in cell.lower():
        return round(float(cell) * 1e9)
    return int(cell)


class _Columns(NamedTuple):
    """Where a ``rostopic echo -p`` CSV holds what is read."""

    prefix: str
    pose: list[int]
    log: int | None  # %time
    stamp: int | None  # field.header.stamp, unless the log time is asked for


def _columns(path: Path, header: list[str], opts: IngestOptions) -> _Columns:
    found = pose_columns(header)
    if found is None:
        raise IngestError(
            f"{path}: no pose columns (…position.x … orientation.w or …translation.x … "
            f"rotation.w); columns: {', '.join(header)}"
        )
    tcol = header.index("%time") if "%time" in header else None
    scol = header.index("field.header.stamp") if "field.header.stamp" in header else None
    if opts.time_source == "log" or scol is None:
        scol = None
    if tcol is None and scol is None:
        raise IngestError(f"{path}: no %time or field.header.stamp column")
    return _Columns(found[0], found[1], tcol, scol)


def _read_rows(
    path: Path, reader: Any, columns: _Columns, scale: float, progress: ProgressFn | None
) -> PoseBuffer:
    """The pose samples of the data rows (positions times ``scale``)."""
    prefix, cols, tcol, scol = columns
    buf = PoseBuffer()
    for row in reader:
        if not row:
            continue
        line = reader.line_num
        try:
            values = [float(row[c]) for c in cols]
            t = _time_ns(row[scol]) if scol is not None else 0
            if t == 0 and tcol is not None:
                t = _time_ns(row[tcol])
        except (ValueError, IndexError):
            raise IngestError(
                f"{path}: line {line}: a time or {prefix} cell is missing or not a "
                "number; the file is truncated or corrupted"
            ) from None
        for k in range(3):
            values[k] *= scale
        buf.append(t, values, line)
        tick(progress, path, len(buf), None)
    return buf


def read_rostopic_csv(path: Path, opts: IngestOptions, progress: ProgressFn | None = None) -> list[RawTrack]:
    """Read the pose columns of a ``rostopic echo -p`` CSV.

    Args:
        path: The CSV file.
        opts: ``time_source`` (``header`` uses ``field.header.stamp``), ``length_unit``.
        progress: Optional progress callback (rows).

    Returns:
        One raw track.

    Raises:
        IngestError: No pose columns (the message lists the columns) or a malformed
            cell (naming the line and column).
    """
    scale = 1e-3 if opts.length_unit == "mm" else 1.0
    fh = open_text(path)
    try:
        with fh:
            reader = csv.reader(fh)
            header = [h.strip() for h in next(reader, [])]
            if not header:
                raise IngestError(f"{path}: empty file")
            columns = _columns(path, header, opts)
            buf = _read_rows(path, reader, columns, scale, progress)
    except csv.Error as exc:
        raise IngestError(f"{path}: malformed CSV ({exc})") from None
    except UnicodeDecodeError:
        raise IngestError(f"{path}: not a UTF-8 text file") from None
    return single_track(path, "rostopic-csv", columns.prefix, buf.arrays(), "line", name=path.stem)


def inspect_rostopic_csv(path: Path) -> SourceSummary:
    """Columns, row count and detected pose prefix of a ``rostopic echo -p`` CSV.

    Args:
        path: The CSV file.

    Returns:
        The summary.

    Raises:
        IngestError: The file cannot be read.
    """
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = [h.strip() for h in next(reader, [])]
            n = sum(1 for r in reader if r)
    except (OSError, csv.Error, UnicodeDecodeError) as exc:
        raise IngestError(f"{path}: cannot read ({exc})") from None
    summary = SourceSummary(path=path, fmt="rostopic-csv")
    found = pose_columns(header)
    summary.facts += [("rows", str(n)), ("pose columns", found[0] if found else "none")]
    summary.tables.append(SummaryTable("columns", ("column",), [(h,) for h in header]))
    return summary
