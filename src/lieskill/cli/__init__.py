"""The ``lieskill`` command line: one module of commands per area.

Each module registers its commands on :data:`lieskill.cli.app.app`; importing
them here is what makes them part of the CLI.
"""

from __future__ import annotations

from lieskill.cli import (  # noqa: F401  (registers commands)
    artifact,
    ingest,
    pipeline,
    report,
    ros,
    sim,
)
from lieskill.cli.app import app, main

__all__ = ["app", "main"]
