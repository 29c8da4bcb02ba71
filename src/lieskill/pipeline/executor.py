"""Where the pipeline's stages run: here (:class:`LocalExecutor`) or on a Ray cluster (:class:`RayExecutor`).

``lieskill run WS --executor local|ray`` (or ``run.executor`` in ``lieskill.yaml``)
picks one. Only *where* the work runs changes: the runner
(:func:`~lieskill.pipeline.runner.run_stages`) keeps the stage keys, the reasons it
prints, the lock file and — through the CLI — the workspace lock, whichever executor
it is given.

With Ray, every skill's train and report stage is a Ray task that declares its CPUs
(a train stage its ``train.threads``, a report stage ``run.ray.report_cpus``) and
runs with that many torch threads; stages whose dependencies are done run at the
same time (the skills of a workspace train in parallel), ingest, prepare, segment and
package run in the driver. The task is :func:`lieskill.pipeline.remote.execute`,
which writes into the workspace through the same atomic writers as a local run: the
contract is a shared file system (the workspace at the same path on every node;
:mod:`lieskill.pipeline.remote` checks it). Training is seeded and bit-deterministic
for a given thread count, so epoch-bounded training gives the same weights as the
local executor on machines of the same kind.

A task whose worker or node dies (killed, out of memory, a lost node) is resubmitted
up to ``run.ray.max_retries`` times and the driver says so; training then resumes its
checkpoint, as a local run does after a kill. A stage's own error is never retried.
The address: ``--ray-address``, else ``RAY_ADDRESS``, else ``run.ray.address``; with
none, a local Ray instance starts with the first remote stage and stops with the run.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

from lieskill import __version__
from lieskill.errors import ConfigError, PipelineError
from lieskill.pipeline.remote import RemoteResult, RemoteWork, execute, threaded
from lieskill.pipeline.runner import Stage
from lieskill.schemas.config import RunConfig

__all__ = [
    "EXECUTORS",
    "Executor",
    "Job",
    "LocalExecutor",
    "RayExecutor",
    "connect_ray",
    "disconnect_ray",
    "make_executor",
    "max_node_cpus",
    "ray_address",
    "require_ray",
]

Echo = Callable[[str], None]
_T = TypeVar("_T")
_R = TypeVar("_R")

#: The executor names of ``--executor`` and ``run.executor``.
EXECUTORS = ("local", "ray")

#: How to get Ray, for the one-line error when it is missing.
INSTALL_HINT = "pip install 'lieskill[ray]'"


def require_ray(what: str) -> None:
    """Fail in one line when Ray is not installed.

    Args:
        what: What needs it (``--executor ray``, ``lieskill sweep``), for the message.

    Raises:
        ConfigError: Ray (or Ray Tune) cannot be imported.
    """
    if importlib.util.find_spec("ray") is None:
        raise ConfigError(f"{what} needs Ray, which is not installed; install it with `{INSTALL_HINT}`")


def ray_address(cli: str | None, run: RunConfig) -> str | None:
    """The cluster to join: ``--ray-address``, else ``RAY_ADDRESS``, else ``run.ray.address``.

    Returns:
        The address, or ``None`` for a local Ray instance of this run's own.
    """
    for value in (cli, os.environ.get("RAY_ADDRESS"), run.ray.address):
        if value is not None and value.strip():
            return value.strip()
    return None


def connect_ray(address: str | None, num_cpus: int | None, echo: Echo = print) -> bool:
    """Join the Ray cluster at ``address``, or start a local instance; say which.

    A program that already called ``ray.init`` keeps its session. A local instance
    (``address`` ``None``) listens on 127.0.0.1 only and has no dashboard.

    Args:
        address: The cluster (:func:`ray_address`); ``None``: a local instance of ``num_cpus``.
        num_cpus: CPUs of the local instance (``None``: every CPU of this machine).
        echo: Where the one line (started / joined, with the CPUs) goes.

    Returns:
        Whether this call connected (then :func:`disconnect_ray` shuts down or leaves).

    Raises:
        PipelineError: The cluster cannot be joined or the instance cannot start.
    """
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # nothing leaves this machine unasked
    owns = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {
            "logging_level": logging.WARNING,
            "log_to_driver": True,
            "namespace": "lieskill",
        }
        if address is None:
            kwargs |= {
                "address": "local",
                "num_cpus": num_cpus,
                "include_dashboard": False,
                "_node_ip_address": "127.0.0.1",
            }
        else:
            kwargs["address"] = address
        try:
            ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError, TimeoutError) as exc:
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            raise PipelineError(
                f"cannot start or join {where}: {_first_line(exc)}; check the address (--ray-address, "
                "RAY_ADDRESS, run.ray.address) or start a cluster with `ray start --head`"
            ) from None
        owns = True
    nodes = _alive_nodes()
    total = sum(float(n.get("Resources", {}).get("CPU", 0.0)) for n in nodes)
    if address is None and owns:
        echo(f"ray: started a local Ray instance ({total:.0f} CPUs)")
    else:
        echo(f"ray: joined {address or 'the running Ray session'} ({len(nodes)} node(s), {total:.0f} CPUs)")
    return owns


def disconnect_ray(owns: bool) -> None:
    """Undo :func:`connect_ray`: a local instance stops, a joined cluster keeps running."""
    if owns:
        import ray

        ray.shutdown()


def _alive_nodes() -> list[dict[str, Any]]:
    import ray

    return [n for n in ray.nodes() if n.get("Alive")]  # type: ignore[no-untyped-call]


def max_node_cpus() -> float:
    """The most CPUs one live node of the connected cluster has (what one task can declare)."""
    return max((float(n.get("Resources", {}).get("CPU", 0.0)) for n in _alive_nodes()), default=0.0)


class Job:
    """A stage handed to an executor: finished once :meth:`result` returns or raises."""

    name: str

    def result(self) -> RemoteResult:
        """The stage's result (raises its error)."""
        raise NotImplementedError

    def describe(self) -> str:
        """How it ran, in a few words (``1 CPU``, ``2 CPUs, attempt 2``)."""
        raise NotImplementedError


class Executor:
    """Runs stages: the base of :class:`LocalExecutor` and :class:`RayExecutor`.

    Attributes:
        remote: Whether stages with :attr:`~lieskill.pipeline.runner.Stage.remote` work
            go to :meth:`submit` (``False``: the runner runs every stage itself).
    """

    remote: bool = False
    name: str = "local"

    def submit(self, stage: Stage, inputs: dict[str, str]) -> Job:
        """Start a stage's remote work; ``inputs``: its input hashes as the runner computed them."""
        raise NotImplementedError

    def wait_any(self, jobs: Sequence[Job]) -> Job:
        """Block until one of ``jobs`` has finished (succeeded or failed for good); return it."""
        raise NotImplementedError

    def map(
        self,
        fn: Callable[[_T], _R],
        items: Sequence[_T],
        cpus: int = 1,
        env: dict[str, str] | None = None,
    ) -> Iterator[_R]:
        """``fn`` over ``items``, each call a task of ``cpus`` CPUs; the results in the items' order.

        For work that is no pipeline stage (the benchmarks' shapes): here, one call after
        another; with Ray, every call is submitted at once and runs where CPUs are free.

        Args:
            fn: A module-level function (Ray pickles it by reference, or by value from ``__main__``).
            items: Its arguments, one call each.
            cpus: CPUs each call declares (and the torch threads it gets).
            env: Environment variables of the workers (e.g. a ``PYTHONPATH`` with the script's folder).
        """
        for item in items:
            yield fn(item)

    def cancel(self, jobs: Sequence[Job]) -> None:
        """Stop running jobs (the run was interrupted)."""

    def close(self) -> None:
        """Release what the executor holds (a local Ray instance stops here)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class LocalExecutor(Executor):
    """Every stage runs in this process, one after another (the runner does it itself)."""


_RETRIED = (
    "WorkerCrashedError",
    "NodeDiedError",
    "LocalRayletDiedError",
    "OutOfMemoryError",
    "ObjectLostError",
    "OwnerDiedError",
    "ObjectReconstructionFailedError",
)


@dataclass
class _RayJob(Job):
    name: str
    stage: Stage
    inputs: dict[str, str]
    ref: Any
    attempt: int = 1
    value: RemoteResult | None = None
    error: BaseException | None = field(default=None, repr=False)

    def result(self) -> RemoteResult:
        if self.error is not None:
            raise self.error
        assert self.value is not None
        return self.value

    def describe(self) -> str:
        cpus = self.stage.remote.cpus if self.stage.remote is not None else 1
        text = f"{cpus} CPU" + ("s" if cpus != 1 else "")
        return text + (f", attempt {self.attempt}" if self.attempt > 1 else "")


class RayExecutor(Executor):
    """Train and report stages as Ray tasks, on a cluster or on a local instance of the run's own.

    Ray is started (or joined) with the first stage submitted, so a run whose stages are
    all up to date starts nothing.

    Args:
        address: The cluster to join; ``None``: a local instance (:func:`ray_address`).
        num_cpus: CPUs of the local instance (``None``: all of this machine's).
        max_retries: Resubmissions of a stage whose worker or node died.
        echo: Where the executor's own lines go (started, joined, retried).
    """

    remote = True
    name = "ray"

    def __init__(
        self, address: str | None, num_cpus: int | None = None, max_retries: int = 3, echo: Echo = print
    ) -> None:
        require_ray("--executor ray")
        self.address = address
        self.num_cpus = num_cpus
        self.max_retries = max_retries
        self.echo = echo
        self._started = False
        self._owns = False
        self._fn: Any = None
        self._max_node_cpus = 0.0
        self._lost_workers = False
        self._roots: set[Path] = set()

    # ------------------------------------------------------------------ life cycle
    def _start(self) -> None:
        import ray

        if self._started:
            return
        self._owns = connect_ray(self.address, self.num_cpus, self.echo)
        self._started = True
        self._max_node_cpus = max_node_cpus()
        self._fn = ray.remote(execute)

    def close(self) -> None:
        """Stop the local instance (a joined cluster keeps running); clean what lost workers left."""
        if not self._started:
            return
        disconnect_ray(self._owns)
        self._started = False
        if self._lost_workers:
            from lieskill.pipeline.wslock import clean_workspace_temps

            for root in sorted(self._roots):
                rep = clean_workspace_temps(root)
                if rep.removed:
                    self.echo(
                        f"ray: removed {len(rep.removed)} temporary folder(s)/file(s) that lost "
                        f"workers left ({rep.bytes_freed / 1e6:.1f} MB)"
                    )

    # ------------------------------------------------------------------ jobs
    def submit(self, stage: Stage, inputs: dict[str, str]) -> Job:
        """Send a stage's :class:`RemoteWork` to the cluster as a task named after the stage."""
        work = stage.remote
        if work is None:
            raise PipelineError(f"stage {stage.name}: it has no remote work to submit")
        self._start()
        if work.cpus > self._max_node_cpus:
            key = f"skills.{work.skill}.train.threads" if work.kind == "train" else "run.ray.report_cpus"
            if self._owns and self.address is None:
                raise PipelineError(
                    f"stage {stage.name}: it declares {work.cpus} CPUs ({key}) but the local Ray "
                    f"instance has {self._max_node_cpus:.0f}; lower {key} or raise run.ray.num_cpus"
                )
            self.echo(
                f"ray: no node has {work.cpus} CPUs now ({key}); stage {stage.name} waits until one joins"
            )
        self._roots.add(stage.root)
        return _RayJob(stage.name, stage, inputs, self._send(stage, work, inputs))

    def _send(self, stage: Stage, work: RemoteWork, inputs: dict[str, str]) -> Any:
        outputs = [stage.rel(p) for p in stage.outputs]
        return self._fn.options(
            num_cpus=work.cpus, max_retries=0, retry_exceptions=False, name=stage.name
        ).remote(work, str(stage.root), inputs, outputs, __version__)

    def wait_any(self, jobs: Sequence[Job]) -> Job:
        """Wait for a job; resubmit it when its worker was lost and retries are left."""
        import ray

        by_ref = {j.ref: j for j in jobs if isinstance(j, _RayJob)}
        while True:
            ready, _ = ray.wait(list(by_ref), num_returns=1)
            job = by_ref.pop(ready[0])
            try:
                job.value = ray.get(ready[0])
                return job
            except ray.exceptions.RayTaskError as exc:
                job.error = _task_cause(exc)
                return job
            except ray.exceptions.RayError as exc:
                reason = _first_line(exc)
                if type(exc).__name__ in _RETRIED and job.attempt <= self.max_retries:
                    self._lost_workers = True
                    job.attempt += 1
                    self.echo(
                        f"{job.name}: its Ray worker was lost ({type(exc).__name__}: {reason}); "
                        f"running it again (attempt {job.attempt} of {self.max_retries + 1})"
                    )
                    assert job.stage.remote is not None
                    job.ref = self._send(job.stage, job.stage.remote, job.inputs)
                    by_ref[job.ref] = job
                    continue
                self._lost_workers = self._lost_workers or type(exc).__name__ in _RETRIED
                job.error = PipelineError(
                    f"stage {job.name}: its Ray task failed after {job.attempt} attempt(s) "
                    f"({type(exc).__name__}: {reason}); see the Ray logs, or raise run.ray.max_retries"
                )
                return job

    def map(
        self,
        fn: Callable[[_T], _R],
        items: Sequence[_T],
        cpus: int = 1,
        env: dict[str, str] | None = None,
    ) -> Iterator[_R]:
        """Every call a Ray task (retried up to ``max_retries`` times if its worker dies)."""
        import ray

        if not items:
            return
        self._start()
        if cpus > self._max_node_cpus:
            raise PipelineError(
                f"a task declares {cpus} CPUs but no Ray node has more than {self._max_node_cpus:.0f}"
            )
        opts: dict[str, Any] = {"num_cpus": cpus, "max_retries": self.max_retries, "retry_exceptions": False}
        if env:
            opts["runtime_env"] = {"env_vars": env}
        remote: Any = ray.remote(threaded).options(**opts)
        refs = [remote.remote(fn, item, cpus) for item in items]
        finished = 0  # refs[:finished] have returned (a value or an error)
        try:
            for k, ref in enumerate(refs):
                try:
                    value = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    finished = k + 1
                    raise _task_cause(exc) from None
                except ray.exceptions.RayError as exc:
                    finished = k + 1
                    raise PipelineError(
                        f"a Ray task failed after {self.max_retries + 1} attempt(s) "
                        f"({type(exc).__name__}: {_first_line(exc)}); see the Ray logs"
                    ) from None
                finished = k + 1
                yield value
        finally:
            _cancel_unfinished(refs[finished:])

    def cancel(self, jobs: Sequence[Job]) -> None:
        """Cancel running tasks (their workers are killed; the next run cleans their temporaries)."""
        _cancel_unfinished([job.ref for job in jobs if isinstance(job, _RayJob)])


def _cancel_unfinished(refs: Sequence[Any]) -> None:
    """Force-cancel the tasks of ``refs`` that have not finished; leave the finished ones alone.

    Ray 2.61 aborts the driver process (``task_manager.cc``: "Tried to complete task that was
    not pending") when a task is force-cancelled while its reply is arriving: a task whose
    result this process already has must not be cancelled. One that finishes between the
    check and the cancel can still meet that race; only the error and interrupt paths cancel.
    """
    if not refs:
        return
    import ray

    with contextlib.suppress(Exception):
        done, _ = ray.wait(list(refs), num_returns=len(refs), timeout=0, fetch_local=False)
        ready = set(done)
        for ref in refs:
            if ref not in ready:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:300] if text else type(exc).__name__


def _task_cause(exc: Any) -> BaseException:
    """The stage's own exception from a :class:`ray.exceptions.RayTaskError` (remote traceback as a note)."""
    cause = getattr(exc, "cause", None)
    if not isinstance(cause, BaseException):
        return PipelineError(f"a Ray task failed: {_first_line(exc)}")
    from lieskill.errors import LieskillError

    if not isinstance(cause, (LieskillError, OSError)):  # a bug: keep the worker's traceback
        cause.add_note(f"raised on a Ray worker:\n{getattr(exc, 'traceback_str', '')}")
    return cause


def make_executor(choice: str | None, address: str | None, run: RunConfig, echo: Echo = print) -> Executor:
    """The executor of a run: ``--executor`` (else ``run.executor``) with its address.

    Args:
        choice: ``--executor`` (``None``: ``run.executor`` of ``lieskill.yaml``).
        address: ``--ray-address``.
        run: The ``run`` section.
        echo: Where the executor's lines go.

    Raises:
        ConfigError: An unknown executor, ``--ray-address`` without the Ray executor, or
            Ray not installed.
    """
    name = choice if choice is not None else run.executor
    if name not in EXECUTORS:
        raise ConfigError(f"--executor: got {name!r}; allowed: {', '.join(EXECUTORS)}")
    if name == "local":
        if address is not None:
            raise ConfigError("--ray-address: only with the Ray executor; add --executor ray")
        return LocalExecutor()
    return RayExecutor(ray_address(address, run), run.ray.num_cpus, run.ray.max_retries, echo)
