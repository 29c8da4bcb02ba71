"""The stage graph and its runner: run stale stages in order, skip fresh ones, say why.

A :class:`Stage` declares its inputs (files/folders whose content hashes it
depends on), its outputs and the config key paths it reads (with their values).
Its key is ``sha256(stage name, lieskill version, config subset, input hashes)``
(:func:`~lieskill.pipeline.cache.stage_key`). A stage is up to date when the
lock file records the same key and its outputs still have the recorded hashes;
otherwise the runner says why it runs (never run, version, which config keys,
which inputs, which outputs changed) and runs it. The lock file is rewritten
after every successful stage, so an interrupted run keeps what finished.

The file system's refusals while a stage runs (read-only, full, no permission:
:data:`~lieskill.pipeline.storage.USER_ERRNOS`) become one
:class:`~lieskill.errors.StorageError` line naming the stage and the output.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lieskill import __version__
from lieskill.errors import PipelineError
from lieskill.pipeline.cache import content_hash, read_lock, stage_key, write_lock
from lieskill.pipeline.storage import storage_error

__all__ = ["Stage", "StageOutcome", "explain", "run_stages"]

Echo = Callable[[str], None]


@dataclass
class Stage:
    """One node of the stage graph (stages are listed in dependency order).

    Attributes:
        name: Stage name (``ingest``, ``prepare``, ``segment``, ``train:<skill>``).
        inputs: Callable returning the input paths (evaluated when the stage is
            considered, i.e. after the stages before it ran).
        outputs: Output paths.
        config: Config key path → value of every key the stage reads.
        action: Runs the stage (writing its outputs atomically).
        root: Workspace root (paths are recorded relative to it).
    """

    name: str
    inputs: Callable[[], Sequence[Path]]
    outputs: Sequence[Path]
    config: dict[str, Any]
    action: Callable[[], None]
    root: Path
    deps: list[str] = field(default_factory=list)

    def rel(self, p: Path) -> str:
        """Path relative to the workspace root when inside it (symlinks are not followed)."""
        try:
            return Path(os.path.abspath(p)).relative_to(self.root).as_posix()
        except ValueError:
            return str(p)


@dataclass(frozen=True)
class StageOutcome:
    """What the runner did with a stage.

    Attributes:
        name: Stage name.
        ran: Whether it ran.
        reasons: Why it ran (empty when up to date).
    """

    name: str
    ran: bool
    reasons: tuple[str, ...]


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 40 else s[:37] + "..."


def explain(stage: Stage, record: dict[str, Any] | None, inputs: dict[str, str]) -> list[str]:
    """Reasons why ``stage`` is stale against its lock ``record`` (empty: up to date)."""
    if record is None:
        return ["never run"]
    reasons: list[str] = []
    if record.get("version") != __version__:
        reasons.append(f"lieskill version changed ({record.get('version')} → {__version__})")
    old_cfg: dict[str, Any] = record.get("config", {})
    for k in sorted(set(old_cfg) | set(stage.config)):
        if k not in stage.config:
            reasons.append(f"config key {k} removed")
        elif k not in old_cfg:
            reasons.append(f"config key {k} added ({_short(stage.config[k])})")
        elif old_cfg[k] != stage.config[k]:
            reasons.append(f"config key {k} changed ({_short(old_cfg[k])} → {_short(stage.config[k])})")
    old_in: dict[str, str] = record.get("inputs", {})
    for k in sorted(set(old_in) | set(inputs)):
        if old_in.get(k) != inputs.get(k):
            what = "added" if k not in old_in else "removed" if k not in inputs else "changed"
            reasons.append(f"input {k} {what}")
    for k, h in record.get("outputs", {}).items():
        now = content_hash(stage.root / k)
        if now == "missing":
            reasons.append(f"output {k} missing")
        elif now != h:
            reasons.append(f"output {k} modified since the last run")
    if not reasons and record.get("key") != stage_key(stage.name, __version__, stage.config, inputs):
        reasons.append("stage key changed")
    return reasons


def run_stages(
    stages: Sequence[Stage],
    lock_path: Path,
    echo: Echo = print,
    force: bool = False,
    only: set[str] | None = None,
) -> list[StageOutcome]:
    """Run the stale stages in order and update the lock file after each.

    Args:
        stages: The graph, in dependency order.
        lock_path: ``lieskill.lock``.
        echo: Where progress lines go.
        force: Run every selected stage even if up to date.
        only: Stage names to consider (others are neither checked nor run).

    Returns:
        One outcome per considered stage.

    Raises:
        PipelineError: The lock file is unreadable.
        StorageError: The file system refused a read or write (read-only, full, …).
        LieskillError: A stage's own error, unchanged.
    """
    try:
        return _run_stages(stages, lock_path, echo, force, only)
    except OSError as exc:
        err = storage_error(exc, Path(lock_path).parent)
        if err is None:
            raise
        raise err from None


def _run_stages(
    stages: Sequence[Stage], lock_path: Path, echo: Echo, force: bool, only: set[str] | None
) -> list[StageOutcome]:
    lock = read_lock(lock_path)
    records: dict[str, Any] = lock["stages"]
    outcomes: list[StageOutcome] = []
    for st in stages:
        if only is not None and st.name not in only:
            continue
        inputs = {st.rel(p): content_hash(p) for p in st.inputs()}
        missing = [k for k, h in inputs.items() if h == "missing"]
        if missing:
            raise PipelineError(
                f"stage {st.name}: input {missing[0]} does not exist; run the stage that makes it "
                "(`lieskill run`) first"
            )
        reasons = ["forced"] if force else explain(st, records.get(st.name), inputs)
        if not reasons:
            echo(f"{st.name}: up to date")
            outcomes.append(StageOutcome(st.name, False, ()))
            continue
        echo(f"{st.name}: running ({'; '.join(reasons)})")
        try:
            st.action()
            records[st.name] = {
                "key": stage_key(st.name, __version__, st.config, inputs),
                "version": __version__,
                "config": st.config,
                "inputs": inputs,
                "outputs": {st.rel(p): content_hash(p) for p in st.outputs},
            }
            lock["version"] = 1
            write_lock(lock_path, lock)
        except OSError as exc:
            err = storage_error(exc, st.root, f"stage {st.name}")
            if err is None:
                raise
            raise err from None
        outcomes.append(StageOutcome(st.name, True, tuple(reasons)))
    return outcomes
