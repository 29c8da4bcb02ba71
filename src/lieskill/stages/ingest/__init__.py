"""The ``ingest`` stage: demonstration sources → the workspace's demo store.

Sources: ROS1 bags, ROS2 bags (sqlite3 or mcap, folder or bare file), foxglove
JSON MCAP, OptiTrack Motive CSV, ``rostopic echo -p`` CSV, generic CSV/Parquet
with a column mapping and existing LeRobot v3 datasets. One reader module per
family produces raw tracks; :mod:`~lieskill.stages.ingest.normalize` cleans and
resamples them; :func:`ingest_sources` writes the store
(:mod:`lieskill.datasets.store`).
"""

from __future__ import annotations

from lieskill.stages.ingest.detect import check_format, detect_format
from lieskill.stages.ingest.ingest import (
    DemoReport,
    IngestReport,
    ingest_sources,
    inspect_source,
    load_demos,
)
from lieskill.stages.ingest.summary import SourceSummary, SummaryTable

__all__ = [
    "DemoReport",
    "IngestReport",
    "SourceSummary",
    "SummaryTable",
    "check_format",
    "detect_format",
    "ingest_sources",
    "inspect_source",
    "load_demos",
]
