"""OptiTrack Motive CSV exports (format versions 1.2x), one rigid body at a time.

Layout, read by position as every Motive version writes it: the first row holds
``key,value`` pairs (``Format Version``, ``Export Frame Rate``, ``Rotation Type``,
``Length Units`` …); after an empty row come the column description rows —
``Type`` (``Rigid Body``, ``Rigid Body Marker``, ``Marker`` …), ``Name``, ``ID``
(and, in some later versions, further rows such as ``Parent``) — then the
component row (``Rotation`` / ``Position`` / ``Mean Marker Error``) and the axis
row, found by its ``Frame,`` prefix; data rows follow. Motive 2.x and 3.x label
the description rows in their second cell (``,Type,Rigid Body,…``); Motive 1.x
(format 1.2 and 1.21) leaves those label cells empty (``,,Rigid Body,…``), so a
row is taken by its label when it has one and by its position otherwise: the
first description row is ``Type``, the second ``Name``, the row before the axis
row the component. A rigid body has ``Rotation X, Y, Z, W`` and ``Position X,
Y, Z`` columns; occluded samples are empty cells and are dropped (the gap is
then bridged by resampling, or split / refused by the gap rule).
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

from lieskill.errors import IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest.reading import open_text, single_track, tick
from lieskill.stages.ingest.summary import SourceSummary, SummaryTable
from lieskill.stages.ingest.track import PoseBuffer, ProgressFn, RawTrack

__all__ = ["inspect_motive", "is_motive", "read_motive"]

_UNITS = {"meters": 1.0, "millimeters": 1e-3, "centimeters": 1e-2}
_HEADER_ROWS_MAX = 64
_AXES: tuple[tuple[str, str], ...] = (
    ("Position", "X"),
    ("Position", "Y"),
    ("Position", "Z"),
    ("Rotation", "X"),
    ("Rotation", "Y"),
    ("Rotation", "Z"),
    ("Rotation", "W"),
)


def is_motive(first_line: str) -> bool:
    """Whether a CSV's first line is a Motive export header."""
    return first_line.lstrip("\ufeff").startswith("Format Version,")


class _Header:
    def __init__(self, path: Path, rows: Iterator[list[str]]) -> None:
        self.path = path
        try:
            first = next(rows)
        except StopIteration:
            raise IngestError(f"{path}: empty file") from None
        first = [c.strip() for c in first]
        if first:
            first[0] = first[0].lstrip("\ufeff")
        self.meta = {first[i]: first[i + 1] for i in range(0, len(first) - 1, 2) if first[i]}
        described: list[list[str]] = []  # the non-empty rows between the first and the axis row
        for _ in range(_HEADER_ROWS_MAX):
            try:
                row = next(rows)
            except StopIteration:
                raise IngestError(
                    f"{path}: no axis row starting with 'Frame,'; the Motive export is truncated"
                ) from None
            cells = [c.strip() for c in row]
            if cells and cells[0] == "Frame":
                self.axis = cells
                break
            if any(cells):
                described.append(cells)
        else:
            raise IngestError(f"{path}: no axis row starting with 'Frame,' in the first rows")
        if len(described) < 3:
            raise IngestError(
                f"{path}: {len(described)} header rows before the 'Frame,' row; a Motive export "
                "has Type, Name, ID and component rows (export with header information on)"
            )
        labelled = {r[1]: r for r in described if len(r) > 1 and r[1]}
        self.types = labelled.get("Type", described[0])
        self.names = labelled.get("Name", described[1])
        self.component = described[-1]

    def bodies(self) -> list[str]:
        out: list[str] = []
        for i, typ in enumerate(self.types):
            if typ == "Rigid Body" and i < len(self.names) and self.names[i] not in out:
                out.append(self.names[i])
        return out

    def column(self, body: str, component: str, axis: str) -> int | None:
        for i, typ in enumerate(self.types):
            if (
                typ == "Rigid Body"
                and i < len(self.names)
                and self.names[i] == body
                and i < len(self.component)
                and self.component[i] == component
                and i < len(self.axis)
                and self.axis[i] == axis
            ):
                return i
        return None

    def time_column(self) -> int:
        for i, a in enumerate(self.axis):
            if a.startswith("Time"):
                return i
        raise IngestError(f"{self.path}: the axis row has no 'Time (Seconds)' column")


class _Body(NamedTuple):
    """The rigid body read and where its values are."""

    name: str
    columns: list[int]  # x, y, z, qx, qy, qz, qw
    time: int
    scale: float  # to metres


def _position_scale(path: Path, header: _Header, opts: IngestOptions) -> float:
    """Metres per position unit (``--length-unit`` overrides the header); quaternions only."""
    rot = header.meta.get("Rotation Type", "Quaternion")
    if rot.lower() != "quaternion":
        raise IngestError(
            f"{path}: Rotation Type {rot!r} (Euler angles) is not supported; re-export from "
            "Motive with Rotation Type = Quaternion"
        )
    if opts.length_unit is not None:
        return 1.0 if opts.length_unit == "m" else 1e-3
    unit = header.meta.get("Length Units", "Meters")
    if unit.lower() not in _UNITS:
        raise IngestError(f"{path}: Length Units {unit!r} not understood; pass --length-unit m|mm")
    return _UNITS[unit.lower()]


def _rigid_body(path: Path, header: _Header, opts: IngestOptions) -> str:
    bodies = header.bodies()
    if not bodies:
        kinds = sorted({t for t in header.types[2:] if t})
        raise IngestError(
            f"{path}: the export holds no rigid bodies (Type 'Rigid Body'; its columns are "
            f"{', '.join(kinds) or 'none'}); export rigid bodies from Motive"
        )
    body = opts.rigid_body
    if body is None:
        if len(bodies) > 1:
            raise IngestError(
                f"{path}: several rigid bodies; choose one with --rigid-body: {', '.join(bodies)}"
            )
        return bodies[0]
    if body not in bodies:
        raise IngestError(f"{path}: no rigid body {body!r}; rigid bodies: {', '.join(bodies)}")
    return body


def _select(path: Path, header: _Header, opts: IngestOptions) -> _Body:
    scale = _position_scale(path, header, opts)
    body = _rigid_body(path, header, opts)
    cols = []
    for comp, axis in _AXES:
        c = header.column(body, comp, axis)
        if c is None:
            raise IngestError(
                f"{path}: rigid body {body!r} has no {comp} {axis} column; export "
                "rigid bodies with quaternion rotations"
            )
        cols.append(c)
    return _Body(body, cols, header.time_column(), scale)


def _read_rows(path: Path, reader: Any, body: _Body, progress: ProgressFn | None) -> tuple[PoseBuffer, int]:
    """The body's samples in the data rows, and the number of occluded rows dropped."""
    cols, tcol = body.columns, body.time
    buf = PoseBuffer()
    occluded = 0
    need = max([*cols, tcol]) + 1
    for row in reader:
        line = reader.line_num
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) < need:
            row = row + [""] * (need - len(row))
        cells = [row[c].strip() for c in cols]
        if any(not c for c in cells):
            occluded += 1
            continue
        try:
            values = [float(c) for c in cells]
            t = float(row[tcol])
        except ValueError:
            raise IngestError(
                f"{path}: line {line}: a cell of rigid body {body.name!r} or the time is not a "
                "number; the file is corrupted"
            ) from None
        for k in range(3):
            values[k] *= body.scale
        buf.append(round(t * 1e9), values, line)
        tick(progress, path, len(buf), None)
    return buf, occluded


def read_motive(path: Path, opts: IngestOptions, progress: ProgressFn | None = None) -> list[RawTrack]:
    """Read one rigid body of a Motive CSV export.

    Args:
        path: The CSV file.
        opts: ``rigid_body``, ``length_unit`` (overrides the header's ``Length Units``).
        progress: Optional progress callback (rows).

    Returns:
        One raw track (occluded frames dropped).

    Raises:
        IngestError: Not a quaternion export, unknown units, missing rigid body (the
            message lists those present) or a malformed cell (naming the line).
    """
    fh = open_text(path)
    reader = csv.reader(fh)
    try:
        body = _select(path, _Header(path, reader), opts)
        buf, occluded = _read_rows(path, reader, body, progress)
    except csv.Error as exc:
        raise IngestError(f"{path}: line {reader.line_num}: malformed CSV ({exc})") from None
    except UnicodeDecodeError:
        raise IngestError(f"{path}: not a UTF-8 text file; is it really a Motive CSV?") from None
    finally:
        fh.close()
    fixes = [f"dropped {occluded} occluded frames"] if occluded else []
    selector = f"rigid body {body.name!r}"
    return single_track(path, "motive", selector, buf.arrays(), "line", fixes=fixes, name=path.stem)


def inspect_motive(path: Path) -> SourceSummary:
    """Header facts and rigid bodies of a Motive CSV export.

    Args:
        path: The CSV file.

    Returns:
        The summary.

    Raises:
        IngestError: The header cannot be parsed.
    """
    fh = open_text(path)
    reader = csv.reader(fh)
    try:
        header = _Header(path, reader)
        n = sum(1 for r in reader if r)
    except (csv.Error, UnicodeDecodeError) as exc:
        raise IngestError(f"{path}: malformed CSV ({exc})") from None
    finally:
        fh.close()
    summary = SourceSummary(path=path, fmt="motive")
    for key in (
        "Format Version",
        "Take Name",
        "Capture Frame Rate",
        "Export Frame Rate",
        "Rotation Type",
        "Length Units",
    ):
        if key in header.meta:
            summary.facts.append((key, header.meta[key]))
    summary.facts.append(("data rows", str(n)))
    table = SummaryTable("rigid bodies", ("name", "columns"))
    for body in header.bodies():
        k = sum(
            1
            for i, typ in enumerate(header.types)
            if typ == "Rigid Body" and i < len(header.names) and header.names[i] == body
        )
        table.rows.append((body, str(k)))
    summary.tables.append(table)
    return summary
