"""What ``lieskill inspect`` reports about a source, as plain data (rendered by the CLI)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["SourceSummary", "SummaryTable"]


@dataclass
class SummaryTable:
    """A titled table of strings.

    Attributes:
        title: Table title, e.g. ``"topics"``.
        columns: Column headers.
        rows: Rows of cells.
    """

    title: str
    columns: tuple[str, ...]
    rows: list[tuple[str, ...]] = field(default_factory=list)


@dataclass
class SourceSummary:
    """Contents of one source, so a user can choose topics, frames or bodies.

    Attributes:
        path: The source.
        fmt: Detected format.
        facts: ``(key, value)`` facts (duration, rate, units, …).
        tables: Topics, rigid bodies, columns, features, ….
        tree: Lines of a rendered TF tree (empty if none).
    """

    path: Path
    fmt: str
    facts: list[tuple[str, str]] = field(default_factory=list)
    tables: list[SummaryTable] = field(default_factory=list)
    tree: list[str] = field(default_factory=list)
