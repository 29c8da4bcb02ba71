"""Generic CSV or Parquet tables with a column mapping (:class:`TableMapping`)."""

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
    cols = [m.time_column, *m.position_columns]
    cols += list(m.euler_columns or m.quat_columns or ())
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
            f"{', '.join(have)} (map them with the table column options)"
        )


def _numeric(path: Path, df: pd.DataFrame, col: str, offset: int) -> np.ndarray:
    values = pd.to_numeric(df[col], errors="coerce").to_numpy(dtype=np.float64)
    raw_missing = df[col].isna().to_numpy()
    bad = np.flatnonzero(np.isnan(values) & ~raw_missing)
    if bad.size:
        raise IngestError(
            f"{path}: row {int(bad[0]) + offset}: column {col!r} holds {df[col].iloc[bad[0]]!r}, "
            "not a number"
        )
    return values


def read_table(
    path: Path, opts: IngestOptions, progress: ProgressFn | None = None
) -> list[RawTrack]:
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
    pos = np.stack([_numeric(path, df, c, offset) for c in m.position_columns], axis=1) * scale
    if m.euler_columns is not None:
        ang = np.stack([_numeric(path, df, c, offset) for c in m.euler_columns], axis=1)
        quat = np.full((len(df), 4), np.nan)
        ok = np.isfinite(ang).all(axis=1)
        if ok.any():
            rot = Rotation.from_euler(m.euler_convention, ang[ok], degrees=m.euler_unit == "deg")
            quat[ok] = rot.as_quat()
        selector = f"columns {', '.join(m.position_columns)} + euler {m.euler_convention}"
    else:
        qcols = m.quat_columns or ()
        quat = np.stack([_numeric(path, df, c, offset) for c in qcols], axis=1)
        if m.quaternion_order == "wxyz":
            quat = quat[:, [1, 2, 3, 0]]
        selector = f"columns {', '.join(m.position_columns)} + {', '.join(qcols)}"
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
