"""The part of a stage that can run on another machine: what is sent, what runs, what comes back.

A train or report stage (:mod:`lieskill.pipeline.stages`) carries a :class:`RemoteWork`:
the stage's kind, its skill, the workspace configuration (as JSON), whether training
may resume a checkpoint and the CPUs it needs. An executor that runs stages elsewhere
(:class:`~lieskill.pipeline.executor.RayExecutor`) sends it with the workspace root and
the input hashes the driver computed to :func:`execute` on a worker.

The contract is a **shared file system**: the worker reads the stage's inputs from
and writes its outputs to the workspace at the *same absolute path* as the driver
(an NFS or other network mount on a cluster; the one local disk for a local Ray
instance). The outputs are written as the local executor writes them — built in a
hidden temporary sibling, fsynced, then swapped into place in one step
(:mod:`lieskill.atomic`) — so a worker killed at any moment leaves the previous
output or the new one. :func:`execute` checks the contract instead of trusting it:
the workspace must be there, every input must hash to what the driver hashed (a stale
copy on a node is refused, not trained on) and the outputs' hashes go back to the
driver, which refuses to record outputs it does not see the same way. Everything
else — the stage keys, the lock file, the workspace lock and the "why it runs"
messages — stays with the driver (:func:`~lieskill.pipeline.runner.run_stages`).
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

from lieskill import __version__
from lieskill.errors import PipelineError

__all__ = ["RemoteResult", "RemoteWork", "check_workspace", "execute", "threaded"]

_T = TypeVar("_T")
_R = TypeVar("_R")

WorkKind = Literal["train", "report"]


@dataclass(frozen=True)
class RemoteWork:
    """What a worker needs to run one train or report stage.

    Attributes:
        kind: ``train`` or ``report``.
        skill: The skill's name.
        config: The workspace configuration (``WorkspaceConfig.model_dump(mode="json")``);
            the worker validates it again, so both sides run the same configuration.
        resume: Training may resume an interrupted run's checkpoint (``False`` for ``--force``).
        cpus: CPUs the task declares and the torch threads it runs with (a train stage's
            ``train.threads``; a report stage's ``run.ray.report_cpus``).
    """

    kind: WorkKind
    skill: str
    config: dict[str, Any] = field(repr=False)
    resume: bool = True
    cpus: int = 1


@dataclass(frozen=True)
class RemoteResult:
    """What comes back from a worker.

    Attributes:
        lines: The stage's progress lines, in order (the driver prints them).
        host: The worker's host name.
        seconds: Wall time of the stage on the worker.
        outputs: Content hash of every output as the worker sees it after writing.
    """

    lines: tuple[str, ...]
    host: str
    seconds: float
    outputs: dict[str, str]


def _not_shared(root: Path, host: str, what: str) -> PipelineError:
    return PipelineError(
        f"{what} on the Ray node {host}: the Ray executor needs the workspace {root} on a file "
        "system that every node mounts at the same path (e.g. NFS); mount it there, or run "
        "with --executor local"
    )


def _ray_candidates(cpus: int, max_retries: int) -> Any:
    """On a Ray worker: a map that trains model selection's candidates as nested Ray tasks.

    Each candidate declares ``cpus`` (its ``train.threads``) and is retried like a stage
    when its worker dies; while the stage's task waits for them Ray lends its CPU to
    them. Outside Ray (``ray`` not initialised here): ``None``, one after another.
    """
    try:
        import ray
    except ImportError:  # pragma: no cover - execute() runs on Ray workers
        return None
    if not ray.is_initialized():
        return None

    def run(fn: Any, jobs: list[Any]) -> list[Any]:
        task: Any = ray.remote(num_cpus=cpus, max_retries=max_retries, retry_exceptions=False)(threaded)
        return list(ray.get([task.remote(fn, job, cpus) for job in jobs]))

    return run


def threaded(fn: Callable[[_T], _R], item: _T, threads: int) -> _R:
    """Run ``fn(item)`` on a Ray worker with ``threads`` torch threads (the CPUs its task declared).

    Train sets its own ``train.threads`` as well; this covers everything before it.
    """
    import torch

    torch.set_num_threads(threads)
    return fn(item)


def check_workspace(root: Path, inputs: dict[str, str], what: str, version: str) -> None:
    """Refuse to work where the driver's workspace is not: another version, path or content.

    Args:
        root: The workspace's absolute path, as the driver sent it.
        inputs: Relative input path → content hash, as the driver computed them.
        what: What runs (``stage train:door``, ``sweep trial 3``), for messages.
        version: The driver's lieskill version.

    Raises:
        PipelineError: Another lieskill version here, no workspace at ``root`` on this
            node, or an input that hashes differently (no shared file system).
    """
    from lieskill.pipeline.cache import content_hash
    from lieskill.pipeline.workspace import CONFIG_FILE

    host = socket.gethostname()
    if version != __version__:
        raise PipelineError(
            f"{what}: the Ray node {host} has lieskill {__version__}, the driver {version}; "
            "install the same version on every node"
        )
    if not (root / CONFIG_FILE).is_file():
        raise _not_shared(root, host, f"{what}: {root / CONFIG_FILE} does not exist")
    for rel, digest in sorted(inputs.items()):
        if content_hash(root / rel) != digest:
            raise _not_shared(root, host, f"{what}: the input {rel} differs from the driver's")


def execute(
    work: RemoteWork, root: str, inputs: dict[str, str], outputs: list[str], version: str
) -> RemoteResult:
    """Run one stage's work in this process (on a worker), writing into the shared workspace.

    Args:
        work: The stage's work.
        root: The workspace's absolute path (the same on every node).
        inputs: Relative input path → content hash, as the driver computed them.
        outputs: The stage's outputs, relative to ``root``.
        version: The driver's lieskill version (stage keys include it).

    Returns:
        The stage's lines, where and how long it ran and its outputs' hashes.

    Raises:
        PipelineError: Another lieskill version on this node, or the workspace or an input
            is not what the driver sees (no shared file system at the same path).
        LieskillError: The stage's own error, unchanged.
    """
    import torch

    from lieskill.pipeline.cache import content_hash
    from lieskill.pipeline.stages import run_report, run_train
    from lieskill.pipeline.workspace import CONFIG_FILE, Workspace
    from lieskill.schemas.config import parse_config

    host = socket.gethostname()
    name = f"{work.kind}:{work.skill}"
    ws_root = Path(root)
    check_workspace(ws_root, inputs, f"stage {name}", version)
    cfg = parse_config(work.config, f"{ws_root / CONFIG_FILE} (as the driver read it)")
    ws = Workspace(ws_root)
    lines: list[str] = []
    torch.set_num_threads(work.cpus)  # the declared CPUs (train sets its own train.threads too)
    t0 = time.perf_counter()
    if work.kind == "train":
        cands = _ray_candidates(cfg.skill(work.skill).train.threads, cfg.run.ray.max_retries)
        run_train(ws, cfg, work.skill, lines.append, resume=work.resume, progress=False, map_candidates=cands)
    elif work.kind == "report":
        run_report(ws, cfg, work.skill, lines.append)
    else:  # pragma: no cover - WorkKind is a closed set
        raise PipelineError(f"stage {name}: unknown kind of remote work {work.kind!r}")
    took = time.perf_counter() - t0
    outs = {rel: content_hash(ws_root / rel) for rel in outputs}
    return RemoteResult(tuple(lines), host, took, outs)
