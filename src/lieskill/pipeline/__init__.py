"""The staged, cached pipeline: workspace layout, stage graph, runner and lock file."""

from __future__ import annotations

from lieskill.pipeline.cache import atomic_dir, content_hash, read_lock, stage_key, write_lock
from lieskill.pipeline.runner import Stage, StageOutcome, explain, run_stages
from lieskill.pipeline.stages import build_stages
from lieskill.pipeline.workspace import CONFIG_FILE, LOCK_FILE, Workspace

__all__ = [
    "CONFIG_FILE",
    "LOCK_FILE",
    "Stage",
    "StageOutcome",
    "Workspace",
    "atomic_dir",
    "build_stages",
    "content_hash",
    "explain",
    "read_lock",
    "run_stages",
    "stage_key",
    "write_lock",
]
