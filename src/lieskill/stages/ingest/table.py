"""Generic CSV or Parquet tables with a column mapping (:class:`TableMapping`).

The orientation comes from quaternion, Euler-angle or rotation-vector columns
(axis × angle in radians, scipy's ``Rotation.from_rotvec``); the position columns
may be left out (``position_columns: null``) for orientation-only data, whose
positions are then stored as 0 for SO(3) skills.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from scipy.spatial.transform import Rotation

from lieskill.errors import IngestError
from lieskill.schemas.ingest import IngestOptions, TableMapping
from lieskill.stages.ingest.summary import SourceSummary, SummaryTable
from lieskill.stages.ingest.track import ProgressFn, RawTrack, Signal

__all__ = ["inspect_table", "read_table"]

_TIME_SCALE = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}


def _columns(m: TableMapping) -> list[str]:
    cols = [m.time_column, *(m.position_columns or ())]
    cols += list(m.euler_columns or m.rotvec_columns or m.quat_columns or ())
    return [*cols, *m.gripper_columns]


def _load(path: Path, columns: list[str] | None) -> pd.DataFrame:
    try:
        if path.suffix.lower() == ".parquet":
            if columns is not None:
                have = pq.read_schema(path).names
                _check(path, columns, have)
            frame: pd.DataFrame = pq.read_table(path, columns=columns).to_pandas()
            return frame
        df = pd.read_csv(path, skipinitialspace=True)
    except (OSError, ValueError, pa.ArrowException, pd.errors.ParserError) as exc:
        raise IngestError(f"{path}: cannot read the table ({exc})") from None
    df.columns = [str(c).strip() for c in df.columns]
    if columns is not None:
        _check(path, columns, list(df.columns))
    return df


def _check(path: Path, wanted: list[str], have: list[str]) -> None:
    missing = [c for c in wanted if c not in have]
    if missing:
        raise IngestError(
            f"{path}: no column(s) {', '.join(repr(c) for c in missing)}; columns: "
            f"{', '.join(have)} (map them with the table column options; orientation-only "
            "data: position_columns: null, --position-columns none)"
        )


def _numeric(path: Path, df: pd.DataFrame, col: str, offset: int) -> np.ndarray:
    values = pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=np.float64)
    raw_missing = df[col].isna().to_numpy()
    bad = np.flatnonzero(np.isnan(values) & ~raw_missing)
    if bad.size:
        raise IngestError(
            f"{path}: row {int(bad[0]) + offset}: column {col!r} holds {df[col].iloc[bad[0]]!r}, not a number"
        )
    return values


def read_table(path: Path, opts: IngestOptions, progress: ProgressFn | None = None) -> list[RawTrack]:
    """Read a CSV or Parquet table through the options' column mapping.

    Args:
        path: ``.csv`` or ``.parquet`` file.
        opts: ``table`` mapping, ``length_unit``.
        progress: Unused (tables are read at once).

    Returns:
        One raw track; rows are 1-based file lines for CSV (header is line 1) and
        0-based row numbers for Parquet.

    Raises:
        IngestError: Missing columns (listing those present) or non-numeric cells.
    """
    m = opts.table
    df = _load(path, _columns(m))
    offset = 0 if path.suffix.lower() == ".parquet" else 2
    t = _numeric(path, df, m.time_column, offset)
    if np.isnan(t).any():
        i = int(np.flatnonzero(np.isnan(t))[0])
        raise IngestError(f"{path}: row {i + offset}: empty time cell in {m.time_column!r}")
    scale = 1e-3 if opts.length_unit == "mm" else 1.0
    fixes: list[str] = []
    if m.position_columns is not None:
        pos = np.stack([_numeric(path, df, c, offset) for c in m.position_columns], axis=1)
        pos *= scale
        where = f"columns {', '.join(m.position_columns)}"
    else:
        pos = np.zeros((len(df), 3))
        where = "no position columns"
        fixes.append("no position columns: positions stored as 0 (orientation-only data)")
    if m.euler_columns is not None or m.rotvec_columns is not None:
        cols3 = m.euler_columns or m.rotvec_columns or ()
        ang = np.stack([_numeric(path, df, c, offset) for c in cols3], axis=1)
        quat = np.full((len(df), 4), np.nan)
        ok = np.isfinite(ang).all(axis=1)
        if m.euler_columns is not None:
            if ok.any():
                deg = m.euler_unit == "deg"
                quat[ok] = Rotation.from_euler(m.euler_convention, ang[ok], degrees=deg).as_quat()
            selector = f"{where} + euler {m.euler_convention}"
        else:
            if ok.any():
                quat[ok] = Rotation.from_rotvec(ang[ok]).as_quat()
            selector = f"{where} + rotation vector {', '.join(cols3)}"
    else:
        qcols = m.quat_columns or ()
        quat = np.stack([_numeric(path, df, c, offset) for c in qcols], axis=1)
        if m.quaternion_order == "wxyz":
            quat = quat[:, [1, 2, 3, 0]]
        selector = f"{where} + {', '.join(qcols)}"
    t_ns = np.round(t * _TIME_SCALE[m.time_unit]).astype(np.int64)
    gripper = None
    if m.gripper_columns:
        g = np.stack([_numeric(path, df, c, offset) for c in m.gripper_columns], axis=1)
        gripper = Signal(tuple(m.gripper_columns), t_ns, g, ", ".join(m.gripper_columns))
    rows = np.arange(len(df), dtype=np.int64) + offset
    return [
        RawTrack(
            source=path,
            fmt="table",
            selector=selector,
            t_ns=t_ns,
            poses=np.concatenate([pos, quat], axis=1),
            rows=rows,
            row_label="row",
            gripper=gripper,
            fixes=fixes,
            name=path.stem,
        )
    ]


def inspect_table(path: Path) -> SourceSummary:
    """Columns (with dtypes) and row count of a CSV or Parquet table.

    Args:
        path: The table.

    Returns:
        The summary.

    Raises:
        IngestError: The table cannot be read.
    """
    df = _load(path, None)
    summary = SourceSummary(path=path, fmt="table", facts=[("rows", str(len(df)))])
    table = SummaryTable("columns", ("column", "dtype", "first value"))
    for c in df.columns:
        first = str(df[c].iloc[0]) if len(df) else ""
        table.rows.append((str(c), str(df[c].dtype), first))
    summary.tables.append(table)
    return summary
