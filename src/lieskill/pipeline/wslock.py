"""The workspace lock: one lieskill process writes a workspace at a time.

Every command that writes a workspace (``run``, the single-stage commands,
``init``, ``demo``) holds an exclusive ``flock(2)`` on ``WORKSPACE/.lieskill.busy``
for its whole duration. The holder writes who it is into the file (PID, host,
command, since when), so a second process can say who holds it; by default the
second exits (:class:`~lieskill.errors.WorkspaceBusyError`, exit 75), with
``wait=True`` it waits. The kernel releases a ``flock`` when its process dies,
so the lock of a killed run is simply taken over (and said so).

Holding the lock, the holder is the workspace's only writer, so it then removes
the temporaries that killed runs left behind (:func:`clean_workspace_temps`).

A read-only workspace (``EROFS``/``EACCES`` on the lock file) is opened without
the lock: nothing can write it, and a stage that needs to run then fails with a
:class:`~lieskill.errors.StorageError` naming the path.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lieskill.atomic import CleanupReport, clean_stale_temps, pid_alive
from lieskill.errors import WorkspaceBusyError
from lieskill.pipeline.storage import storage_error

__all__ = ["BUSY_FILE", "LockHolder", "WorkspaceLock", "clean_workspace_temps", "workspace_lock"]

#: The lock file (hidden: content hashes and artifacts ignore it).
BUSY_FILE = ".lieskill.busy"

Echo = Callable[[str], None]


@dataclass(frozen=True)
class LockHolder:
    """Who holds (or held) a workspace lock.

    Attributes:
        pid: Process id.
        host: Host name.
        command: The command line.
        since: When it took the lock (ISO 8601, local time).
    """

    pid: int
    host: str
    command: str
    since: str

    def describe(self) -> str:
        """``PID 123 on host (`lieskill run ws`) since 2025-01-01T10:00:00``."""
        return f"PID {self.pid} on {self.host} (`{self.command}`) since {self.since}"


@dataclass(frozen=True)
class WorkspaceLock:
    """A held workspace lock.

    Attributes:
        path: The lock file.
        read_only: The workspace cannot be written (no lock was taken).
        cleanup: What the stale-temporary cleanup did (empty when read-only).
    """

    path: Path
    read_only: bool
    cleanup: CleanupReport


def _me(command: str) -> LockHolder:
    return LockHolder(
        pid=os.getpid(),
        host=socket.gethostname(),
        command=command,
        since=time.strftime("%Y-%m-%dT%H:%M:%S"),
    )


def _read_holder(fd: int) -> LockHolder | None:
    try:
        raw = os.pread(fd, 4096, 0)
        data: Any = json.loads(raw.decode("utf-8")) if raw.strip() else None
        if not isinstance(data, dict):
            return None
        return LockHolder(int(data["pid"]), str(data["host"]), str(data["command"]), str(data["since"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _write_holder(fd: int, holder: LockHolder) -> None:
    blob = json.dumps(holder.__dict__, sort_keys=True).encode() + b"\n"
    os.ftruncate(fd, 0)
    os.pwrite(fd, blob, 0)


def clean_workspace_temps(root: Path) -> CleanupReport:
    """Remove the temporaries of dead writers in a workspace's output folders.

    Looks in the root (``store``, ``prepared``, ``segments``, ``skills``, …, the
    lock record), ``skills/``, ``skills/<name>/`` (checkpoints), ``reports/``,
    ``reports/<name>/``, ``artifacts/``, ``artifacts/<name>/``, ``sweeps/`` and ``sweeps/<name>/``;
    never in ``sources/``.
    Call it holding the workspace lock.
    """
    total = CleanupReport()
    dirs = [root]
    for sub in ("skills", "reports", "artifacts", "sweeps"):
        d = root / sub
        if d.is_dir() and not d.is_symlink():
            dirs.append(d)
            dirs.extend(
                p
                for p in sorted(d.iterdir())
                if p.is_dir() and not p.is_symlink() and not p.name.startswith(".")
            )
    for d in dirs:
        rep = clean_stale_temps(d)
        total.removed += rep.removed
        total.restored += rep.restored
        total.bytes_freed += rep.bytes_freed
    return total


@contextlib.contextmanager
def workspace_lock(
    root: Path,
    *,
    wait: bool = False,
    command: str | None = None,
    echo: Echo = print,
) -> Iterator[WorkspaceLock]:
    """Hold the workspace's exclusive lock for the duration of the block.

    Args:
        root: The workspace folder.
        wait: Wait for another holder to finish instead of failing.
        command: What to record as the holder's command (default: this process's argv).
        echo: Where the "waiting for …", "took over …" and cleanup lines go.

    Yields:
        The held lock (and what the stale-temporary cleanup did).

    Raises:
        WorkspaceBusyError: Another process holds the lock and ``wait`` is false.
        StorageError: The lock file cannot be created for another reason than a
            read-only workspace (e.g. the disk is full).
    """
    root = Path(root)
    path = root / BUSY_FILE
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            yield WorkspaceLock(path, True, CleanupReport())
            return
        err = storage_error(exc, root, "workspace lock")
        if err is None:
            raise
        raise err from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            who = holder.describe() if holder else "another lieskill process"
            if not wait:
                raise WorkspaceBusyError(
                    f"{root}: the workspace is in use by {who}; wait for it to finish "
                    "(or pass --wait to wait for it)"
                ) from None
            echo(f"waiting for the workspace lock held by {who} ...")
            fcntl.flock(fd, fcntl.LOCK_EX)
        previous = _read_holder(fd)
        host = socket.gethostname()
        if previous is not None and previous.host == host and not pid_alive(previous.pid):
            echo(f"took over the workspace lock of {previous.describe()}: that process is gone")
        try:
            _write_holder(fd, _me(command or " ".join(sys.argv)[:300]))
            cleanup = clean_workspace_temps(root)
        except OSError as exc:
            if exc.filename is None:
                exc.filename = str(path)
            err = storage_error(exc, root, "workspace lock")
            if err is None:
                raise
            raise err from None
        if cleanup.restored:
            names = ", ".join(p.relative_to(root).as_posix() for p in cleanup.restored)
            echo(f"restored {names} from a killed run's previous copy")
        if cleanup.removed:
            echo(
                f"removed {len(cleanup.removed)} temporary folder(s)/file(s) of killed runs "
                f"({cleanup.bytes_freed / 1e6:.1f} MB)"
            )
        try:
            yield WorkspaceLock(path, False, cleanup)
        finally:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # releases the flock
