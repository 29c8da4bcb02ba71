"""The stage graph and its runner: run stale stages in order, skip fresh ones, say why.

A :class:`Stage` declares its inputs (files/folders whose content hashes it
depends on), its outputs and the config key paths it reads (with their values).
Its key is ``sha256(stage name, lieskill version, config subset, input hashes)``
(:func:`~lieskill.pipeline.cache.stage_key`), in a development checkout also the
digests of the stage's own source files (:mod:`lieskill.pipeline.codekey`). A
stage is up to date when the lock file records the same key and its outputs
still have the recorded hashes; otherwise the runner says why it runs (never run,
version, which code files, which config keys, which inputs, which outputs
changed) and runs it. The lock file is rewritten after every successful stage,
so an interrupted run keeps what finished.

Where a stage runs is the executor's business (:mod:`lieskill.pipeline.executor`):
here, one after another, or — for the train and report stages — as tasks on a Ray
cluster, several at once; the runner keeps the keys, the reasons and the lock file.

The file system's refusals while a stage runs (read-only, full, no permission:
:data:`~lieskill.pipeline.storage.USER_ERRNOS`) become one
:class:`~lieskill.errors.StorageError` line naming the stage and the output.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lieskill import __version__
from lieskill.errors import PipelineError
from lieskill.pipeline.cache import content_hash, read_lock, stage_key, write_lock
from lieskill.pipeline.codekey import code_changes, stage_code
from lieskill.pipeline.remote import RemoteWork
from lieskill.pipeline.storage import storage_error

if TYPE_CHECKING:
    from lieskill.pipeline.executor import Executor, Job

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
        deps: Names of the stages whose outputs it reads.
        remote: Its work in a form another machine can run (train and report stages),
            for an executor that runs stages elsewhere; ``None``: it always runs here.
    """

    name: str
    inputs: Callable[[], Sequence[Path]]
    outputs: Sequence[Path]
    config: dict[str, Any]
    action: Callable[[], None]
    root: Path
    deps: list[str] = field(default_factory=list)
    remote: RemoteWork | None = None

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
    code = stage_code(stage.name)
    if record.get("version") != __version__:
        reasons.append(f"lieskill version changed ({record.get('version')} → {__version__})")
    elif code is not None:
        reasons += _code_reasons(record, code)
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
    if not reasons and record.get("key") != stage_key(stage.name, __version__, stage.config, inputs, code):
        reasons.append("stage key changed")
    return reasons


def _code_reasons(record: dict[str, Any], code: dict[str, str]) -> list[str]:
    """In a development checkout: which of the stage's source files changed since its record."""
    if "code" not in record:
        return ["its code was not recorded by the last run (an older lieskill)"]
    changed = code_changes(record["code"], code)
    if not changed:
        return []
    more = f" and {len(changed) - 3} more" if len(changed) > 3 else ""
    return [f"code changed: {', '.join(changed[:3])}{more}"]


def run_stages(
    stages: Sequence[Stage],
    lock_path: Path,
    echo: Echo = print,
    force: bool = False,
    only: set[str] | None = None,
    executor: Executor | None = None,
) -> list[StageOutcome]:
    """Run the stale stages in dependency order and update the lock file after each.

    A stage is considered when every stage it depends on (:attr:`Stage.deps`, among the
    considered ones) has finished; its inputs are hashed then, and it is up to date or
    runs with its reasons said. Without an ``executor`` (or with the local one) every
    stage runs here, one after another, in the graph's order. An executor that runs
    stages elsewhere (:class:`~lieskill.pipeline.executor.RayExecutor`) gets the stages
    that carry :attr:`Stage.remote` work, and the ones whose dependencies are done run
    at the same time; everything else — the keys, the reasons, the lock file, which is
    rewritten here after each finished stage — is the same. When a stage fails, no
    further stage starts; the ones already running finish and are recorded, then the
    first error is raised.

    Args:
        stages: The graph, in dependency order.
        lock_path: ``lieskill.lock``.
        echo: Where progress lines go.
        force: Run every selected stage even if up to date.
        only: Stage names to consider (others are neither checked nor run).
        executor: Where stages with remote work run (``None``: here).

    Returns:
        One outcome per considered stage, in the graph's order.

    Raises:
        PipelineError: The lock file is unreadable, an input is missing, or a remote
            stage's worker failed beyond its retries.
        StorageError: The file system refused a read or write (read-only, full, …).
        LieskillError: A stage's own error, unchanged.
    """
    try:
        return _Run(stages, lock_path, echo, force, only, executor).run()
    except OSError as exc:
        err = storage_error(exc, Path(lock_path).parent)
        if err is None:
            raise
        raise err from None


def _stage_error(st: Stage, exc: BaseException) -> BaseException:
    """The error to raise for a stage's failure (a file-system refusal as one line)."""
    if isinstance(exc, OSError):
        err = storage_error(exc, st.root, f"stage {st.name}")
        if err is not None:
            return err
    return exc


class _Run:
    """One call of :func:`run_stages`: the lock record, what is left, what is running."""

    def __init__(
        self,
        stages: Sequence[Stage],
        lock_path: Path,
        echo: Echo,
        force: bool,
        only: set[str] | None,
        executor: Executor | None,
    ) -> None:
        self.stages = stages
        self.lock_path = lock_path
        self.echo = echo
        self.force = force
        self.executor = executor if executor is not None and executor.remote else None
        self.todo = [st for st in stages if only is None or st.name in only]
        self.lock = read_lock(lock_path)
        self.records: dict[str, Any] = self.lock["stages"]
        self.outcomes: dict[str, StageOutcome] = {}
        self.running: dict[str, tuple[Stage, dict[str, str], tuple[str, ...], Job]] = {}

    def run(self) -> list[StageOutcome]:
        failure: BaseException | None = None
        try:
            while (self.todo and failure is None) or self.running:
                st = self._next_ready() if failure is None else None
                if st is None:
                    failure = self._finish_one(failure)
                    continue
                self.todo.remove(st)
                try:
                    self._consider(st)
                except Exception as exc:
                    if not self.running:
                        raise
                    failure = exc
                    self._say_waiting(st.name)
        except BaseException:
            if self.running and self.executor is not None:
                self.executor.cancel([job for *_, job in self.running.values()])
            raise
        if failure is not None:
            raise failure
        return [self.outcomes[st.name] for st in self.stages if st.name in self.outcomes]

    def _next_ready(self) -> Stage | None:
        """The first stage left whose dependencies are all finished (or not considered)."""
        unfinished = {st.name for st in self.todo} | set(self.running)
        for st in self.todo:
            if not any(d in unfinished for d in st.deps):
                return st
        return None

    def _consider(self, st: Stage) -> None:
        """Hash a stage's inputs and run it here, send it to the executor, or say it is up to date."""
        inputs = {st.rel(p): content_hash(p) for p in st.inputs()}
        missing = [k for k, h in inputs.items() if h == "missing"]
        if missing:
            raise PipelineError(
                f"stage {st.name}: input {missing[0]} does not exist; run the stage that makes it "
                "(`lieskill run`) first"
            )
        reasons = ("forced",) if self.force else tuple(explain(st, self.records.get(st.name), inputs))
        if not reasons:
            self.echo(f"{st.name}: up to date")
            self.outcomes[st.name] = StageOutcome(st.name, False, ())
            return
        self.echo(f"{st.name}: running ({'; '.join(reasons)})")
        if self.executor is not None and st.remote is not None:
            job = self.executor.submit(st, inputs)
            self.running[st.name] = (st, inputs, reasons, job)
            return
        try:
            st.action()
            self._record(st, inputs, reasons)
        except OSError as exc:
            raise _stage_error(st, exc) from None

    def _finish_one(self, failure: BaseException | None) -> BaseException | None:
        """Wait for one running stage; record it, or keep its error (the first one is raised)."""
        assert self.executor is not None  # only remote stages are ever running
        job = self.executor.wait_any([job for *_, job in self.running.values()])
        st, inputs, reasons, _ = self.running.pop(job.name)
        try:
            result = job.result()
            for line in result.lines:
                self.echo(line)
            mine = {st.rel(p): content_hash(p) for p in st.outputs}
            if mine != result.outputs:
                raise PipelineError(
                    f"stage {st.name}: its outputs as written on {result.host} differ from what "
                    f"this machine sees in {st.root}; the executor needs the workspace on a file "
                    "system that every node mounts at the same path"
                )
            self.echo(f"  {st.name}: ran on {result.host} in {result.seconds:.1f} s ({job.describe()})")
            self._record(st, inputs, reasons, mine)
        except Exception as exc:
            err = _stage_error(st, exc)
            if failure is not None:
                self.echo(f"{st.name}: failed too: {err}")
                return failure
            if self.running:
                self._say_waiting(st.name)
            return err
        return failure

    def _say_waiting(self, failed: str) -> None:
        names = ", ".join(self.running)
        self.echo(f"{failed}: failed; waiting for the running stage(s) to finish: {names}")

    def _record(
        self,
        st: Stage,
        inputs: dict[str, str],
        reasons: tuple[str, ...],
        outputs: dict[str, str] | None = None,
    ) -> None:
        """Write a finished stage's record into the lock file (rewritten whole, atomically)."""
        try:
            if outputs is None:
                outputs = {st.rel(p): content_hash(p) for p in st.outputs}
            code = stage_code(st.name)
            self.records[st.name] = {
                "key": stage_key(st.name, __version__, st.config, inputs, code),
                "version": __version__,
                "config": st.config,
                "inputs": inputs,
                "outputs": outputs,
            } | ({} if code is None else {"code": code})
            self.lock["version"] = 1
            write_lock(self.lock_path, self.lock)
        except OSError as exc:
            raise _stage_error(st, exc) from None
        self.outcomes[st.name] = StageOutcome(st.name, True, reasons)
