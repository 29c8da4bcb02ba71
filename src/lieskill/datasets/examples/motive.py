"""Write rigid-body tracks as OptiTrack Motive CSV exports (format version 1.23).

The layout follows what Motive 2.x writes with "Header information", "Rigid
Bodies" and "Markers" enabled, quaternion rotations, metres and global
coordinates::

    Format Version,1.23,Take Name,<take>,Take Notes,,Capture Frame Rate,100.000000,...
    <empty row>
    ,Type,Rigid Body,...,Rigid Body,Marker,Marker,Marker,...
    ,Name,gripper,...,gripper,gripper:Marker1,...
    ,ID,1,...,1,1:1,...
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,Position,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,X,Y,Z,...
    0,0.000000,...

Frames the rigid body was lost in have empty cells for all its columns (and
its markers'); an occluded single marker has empty cells for that marker only.
Motive's global frame is Y-up; see :class:`MotiveFrame`.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._motion import FloatArray

__all__ = ["MotiveTake", "write_motive_csv"]

_NUM = "{:.6f}"


@dataclass(frozen=True, eq=False)
class MotiveTake:
    """One take of one rigid body, in Motive's global frame.

    Attributes:
        take_name: Take name written in the header.
        start_time: Capture start (wall-clock, naive local time, as Motive writes it).
        rate_hz: Capture and export frame rate.
        body_name: Rigid body name.
        body_id: Rigid body streaming ID.
        position: Rigid body pivot positions ``(n, 3)``, m.
        quat: Rigid body orientations ``(n, 4)`` xyzw.
        mean_error: Mean marker error per frame ``(n,)``, m.
        markers: Marker positions ``(n, M, 3)``, m.
        body_lost: Frames without a rigid body solution ``(n,)`` (all its cells empty).
        marker_lost: Frames a marker was occluded in ``(n, M)``.
    """

    take_name: str
    start_time: dt.datetime
    rate_hz: int
    body_name: str
    body_id: int
    position: FloatArray
    quat: FloatArray
    mean_error: FloatArray
    markers: FloatArray
    body_lost: np.ndarray
    marker_lost: np.ndarray


def _motive_time(t: dt.datetime) -> str:
    """``2024-06-03 10.15.00.000 AM`` (Motive's take time format)."""
    return t.strftime("%Y-%m-%d %I.%M.%S.") + f"{t.microsecond // 1000:03d}" + t.strftime(" %p")


def write_motive_csv(path: Path, take: MotiveTake) -> None:
    """Write ``take`` as a Motive 1.23 CSV export (comma separated, LF line ends).

    Args:
        path: CSV file to create (overwritten if it exists).
        take: The rigid body track.
    """
    n, n_markers = take.markers.shape[0], take.markers.shape[1]
    rate = f"{take.rate_hz:.6f}"
    meta = [
        ("Format Version", "1.23"),
        ("Take Name", take.take_name),
        ("Take Notes", ""),
        ("Capture Frame Rate", rate),
        ("Export Frame Rate", rate),
        ("Capture Start Time", _motive_time(take.start_time)),
        ("Total Frames in Take", str(n)),
        ("Total Exported Frames", str(n)),
        ("Rotation Type", "Quaternion"),
        ("Length Units", "Meters"),
        ("Coordinate Space", "Global"),
    ]
    marker_names = [f"{take.body_name}:Marker{j + 1}" for j in range(n_markers)]
    marker_ids = [f"{take.body_id}:{j + 1}" for j in range(n_markers)]
    types = ["Rigid Body"] * 8 + [c for _ in marker_names for c in ["Marker"] * 3]
    names = [take.body_name] * 8 + [m for m in marker_names for _ in range(3)]
    ids = [str(take.body_id)] * 8 + [i for i in marker_ids for _ in range(3)]
    kinds = (
        ["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"] + ["Position"] * (3 * n_markers)
    )
    axes = ["X", "Y", "Z", "W", "X", "Y", "Z", ""] + ["X", "Y", "Z"] * n_markers
    lines = [
        ",".join(f"{k},{v}" for k, v in meta),
        "",
        ",".join(["", "Type", *types]),
        ",".join(["", "Name", *names]),
        ",".join(["", "ID", *ids]),
        ",".join(["", "", *kinds]),
        ",".join(["Frame", "Time (Seconds)", *axes]),
    ]
    blank_body = "," * 7
    blank_marker = ",,"
    for k in range(n):
        cells = [str(k), _NUM.format(k / take.rate_hz)]
        if take.body_lost[k]:
            cells.append(blank_body)
        else:
            q, p = take.quat[k], take.position[k]
            values = [*q, *p, take.mean_error[k]]
            cells.append(",".join(_NUM.format(float(v)) for v in values))
        for j in range(n_markers):
            if take.body_lost[k] or take.marker_lost[k, j]:
                cells.append(blank_marker)
            else:
                cells.append(",".join(_NUM.format(float(v)) for v in take.markers[k, j]))
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8", newline="")
