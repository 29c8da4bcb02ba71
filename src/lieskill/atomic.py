"""Atomic writes for every layer of lieskill: an output appears whole or not at all.

A writer builds its output in a hidden temporary sibling of the target
(``.NAME.tmp-PID-TOKEN``: same directory, hence same file system), flushes it to
disk (``fsync`` of every file and directory) and then puts it in place in one
step:

* a file: ``rename(2)`` over the old one, atomic on POSIX;
* a directory: ``renameat2(RENAME_EXCHANGE)`` on Linux (``renamex_np(RENAME_SWAP)``
  on macOS) swaps the new and the old directory in one system call; the old one,
  now under the temporary name, is removed afterwards. Where the file system
  cannot exchange (``EINVAL``/``ENOTSUP``: NFS, some FUSE file systems), the old
  directory is first renamed aside to ``.NAME.old-PID-TOKEN`` and the new one
  renamed into place: two renames, of which a kill between leaves the target
  missing and the old output intact under the ``.old`` name, and
  :func:`clean_stale_temps` puts it back (a rollback to the previous output).
  The fallback deliberately does not turn outputs into symlinks to versioned
  folders: code that resolves paths would then see the versioned names.

A kill at any moment therefore leaves at the target the old output or the new
one, never a mixture. What it leaves besides are temporaries named by the
writer's PID; :func:`clean_stale_temps` removes those whose process is dead (or
that are older than ``max_age``, for PIDs another process may have reused).

This module imports nothing of lieskill, so every layer may use it. It raises
``OSError`` unchanged (after removing its temporaries), with ``filename`` set
to the target when the operating system named no file (``ENOSPC`` from
``write``); :func:`target_of` maps a temporary path back to the output it was
building, for error messages.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import secrets
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "DEFAULT_MAX_AGE_S",
    "CleanupReport",
    "TempName",
    "atomic_directory",
    "atomic_file",
    "clean_stale_temps",
    "commit_directory",
    "commit_file",
    "exchange",
    "fsync_dir",
    "fsync_tree",
    "parse_temp_name",
    "pid_alive",
    "remove_path",
    "target_of",
    "temp_path",
    "write_bytes",
    "write_text",
]

#: Temporaries of a live PID older than this are stale too (the PID may have been reused).
DEFAULT_MAX_AGE_S = 24 * 3600.0

#: ``.NAME.KIND-PID-TOKEN`` (and the older ``.NAME.KIND-PID`` / ``.NAME.KIND-HEX8`` forms).
_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<kind>tmp|old)-(?P<tag>[0-9a-f]+(?:-[0-9a-f]+)?)$")

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2  # linux/fs.h
_RENAME_SWAP = 2  # macOS stdio.h
# renameat2 by system call number where libc lacks the wrapper (glibc < 2.28)
_SYS_RENAMEAT2 = {"x86_64": 316, "aarch64": 276, "riscv64": 276, "i686": 353, "armv7l": 382}
_UNSUPPORTED = {errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP}

_Exchange = Callable[[bytes, bytes], int]


def _load_exchange() -> _Exchange | None:
    """The platform's atomic exchange of two paths, or ``None``."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
    except OSError:  # pragma: no cover - no C library to load (exotic platforms)
        return None
    if sys.platform.startswith("linux"):
        fn = getattr(libc, "renameat2", None)
        if fn is not None:
            fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
            fn.restype = ctypes.c_int

            def via_libc(a: bytes, b: bytes) -> int:
                return int(fn(_AT_FDCWD, a, _AT_FDCWD, b, _RENAME_EXCHANGE))

            return via_libc
        nr = _SYS_RENAMEAT2.get(os.uname().machine)
        if nr is None:  # pragma: no cover - unknown architecture
            return None
        syscall = libc.syscall
        syscall.restype = ctypes.c_long

        def via_syscall(a: bytes, b: bytes) -> int:  # pragma: no cover - old glibc only
            return int(
                syscall(
                    ctypes.c_long(nr),
                    ctypes.c_int(_AT_FDCWD),
                    ctypes.c_char_p(a),
                    ctypes.c_int(_AT_FDCWD),
                    ctypes.c_char_p(b),
                    ctypes.c_uint(_RENAME_EXCHANGE),
                )
            )

        return via_syscall
    if sys.platform == "darwin":  # pragma: no cover - not the CI platform
        fn = getattr(libc, "renamex_np", None)
        if fn is None:
            return None
        fn.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_uint]
        fn.restype = ctypes.c_int

        def via_renamex(a: bytes, b: bytes) -> int:
            return int(fn(a, b, _RENAME_SWAP))

        return via_renamex
    return None  # pragma: no cover


_EXCHANGE: _Exchange | None = _load_exchange()


def exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths (files, directories or symlinks) in one atomic step.

    Returns:
        ``True`` if swapped; ``False`` if the platform or the file system cannot
        exchange (nothing was changed then).

    Raises:
        OSError: Any other failure (a path missing, permissions, a read-only file system).
    """
    if _EXCHANGE is None:
        return False
    a_b, b_b = os.fsencode(a), os.fsencode(b)
    if _EXCHANGE(a_b, b_b) == 0:
        return True
    err = ctypes.get_errno()
    if err in _UNSUPPORTED:
        return False
    raise OSError(err, os.strerror(err), str(a), None, str(b))


def temp_path(target: Path, kind: str = "tmp") -> Path:
    """A fresh hidden sibling of ``target`` named ``.NAME.KIND-PID-TOKEN``.

    Args:
        target: The output the temporary belongs to.
        kind: ``"tmp"`` (being built) or ``"old"`` (the previous output, moved aside).
    """
    if kind not in ("tmp", "old"):
        raise ValueError(f"kind must be 'tmp' or 'old', not {kind!r}")
    target = Path(target)
    return target.with_name(f".{target.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}")


@dataclass(frozen=True)
class TempName:
    """A parsed temporary name.

    Attributes:
        name: The name of the output it belongs to (a sibling).
        kind: ``"tmp"`` or ``"old"``.
        pid: The writer's PID, or ``None`` for the older random-tag names.
    """

    name: str
    kind: str
    pid: int | None


def parse_temp_name(name: str) -> TempName | None:
    """Parse ``.NAME.tmp-PID-TOKEN`` / ``.NAME.old-PID-TOKEN`` (``None``: not a temporary).

    The older forms are recognised too: ``.NAME.tmp-PID`` (a PID only) and
    ``.NAME.tmp-HEX8`` (a random tag, no PID: ``pid`` is ``None``).
    """
    m = _TEMP_RE.match(name)
    if m is None:
        return None
    tag = m["tag"]
    head = tag.split("-", 1)[0]
    pid = int(head) if head.isdigit() and ("-" in tag or len(tag) != 8) else None
    return TempName(m["name"], m["kind"], pid)


def target_of(path: Path) -> Path:
    """The output a path inside a temporary belongs to (``path`` itself otherwise).

    ``ws/.store.tmp-12-ab/data/x.parquet`` → ``ws/store``: error messages name
    the output the user knows, not the writer's temporary.
    """
    path = Path(path)
    parts = path.parts
    for i, part in enumerate(parts):
        parsed = parse_temp_name(part)
        if parsed is not None:
            return Path(*parts[:i], parsed.name)
    return path


def pid_alive(pid: int) -> bool:
    """Whether a process with this PID exists on this machine."""
    if pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, another user's
        return True
    except OSError:  # pragma: no cover - e.g. a PID out of range
        return False
    return True


def fsync_dir(path: Path) -> None:
    """``fsync`` a directory (its entries: creations and renames reach the disk)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError as exc:  # pragma: no cover - e.g. no permission to read the directory
        if exc.errno in (errno.EACCES, errno.EPERM):
            return
        raise
    try:
        os.fsync(fd)
    except OSError as exc:  # some file systems refuse fsync on a directory
        if exc.errno not in (errno.EINVAL, errno.EBADF, errno.ENOTSUP):
            raise
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_tree(root: Path) -> None:
    """``fsync`` every regular file and directory under ``root`` (symlinks are not followed)."""
    root = Path(root)
    if root.is_symlink() or not root.is_dir():
        if root.is_file() and not root.is_symlink():
            _fsync_file(root)
        return
    for dirpath, _dirnames, filenames in os.walk(root, topdown=False):
        d = Path(dirpath)
        for f in filenames:
            p = d / f
            if not p.is_symlink() and p.is_file():
                _fsync_file(p)
        fsync_dir(d)


def remove_path(path: Path) -> None:
    """Remove a file, symlink or directory tree; a missing path is no error, nor are leftovers."""
    path = Path(path)
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        return
    shutil.rmtree(path, ignore_errors=True)


def _name_target(exc: BaseException, target: Path) -> None:
    """Give an ``OSError`` without a file name the target's (``ENOSPC`` from ``write``)."""
    if isinstance(exc, OSError) and exc.filename is None:
        exc.filename = str(target)


def commit_file(tmp: Path, target: Path, *, durable: bool = True) -> None:
    """Put the finished file ``tmp`` at ``target`` in one atomic rename.

    Args:
        tmp: A complete file next to ``target`` (same directory).
        target: The file to create or replace.
        durable: ``fsync`` the file before and its directory after the rename.
    """
    if durable:
        _fsync_file(tmp)
    os.replace(tmp, target)
    if durable:
        fsync_dir(Path(target).parent)


def commit_directory(tmp: Path, target: Path, *, durable: bool = True) -> None:
    """Put the finished directory ``tmp`` at ``target`` atomically and remove the old one.

    A missing ``target`` is created by one rename; an existing one (a directory,
    or a symlink, which is replaced, not followed) is exchanged with ``tmp`` in
    one step where the file system can (see the module docstring for the
    fallback), then the old content — now at ``tmp`` — is removed.

    Args:
        tmp: A complete directory next to ``target`` (same parent).
        target: The directory to create or replace.
        durable: ``fsync`` the new tree before and the parent after the swap.

    Raises:
        OSError: The swap failed; ``target`` is then unchanged and ``tmp`` still
            holds the new content (the caller removes it).
    """
    tmp, target = Path(tmp), Path(target)
    if durable:
        fsync_tree(tmp)
    parent = target.parent
    if not os.path.lexists(target):
        os.rename(tmp, target)
    elif exchange(tmp, target):
        remove_path(tmp)  # the previous output; a kill here leaves a stale temp, no loss
    else:
        old = temp_path(target, "old")
        os.rename(target, old)
        try:
            os.rename(tmp, target)
        except BaseException:
            os.rename(old, target)
            raise
        remove_path(old)
    if durable:
        fsync_dir(parent)


@contextlib.contextmanager
def atomic_directory(target: Path, *, durable: bool = True) -> Iterator[Path]:
    """Yield a fresh temporary directory that becomes ``target`` when the block succeeds.

    The temporary is a hidden sibling of ``target`` (``.NAME.tmp-PID-TOKEN``).
    When the block raises (or is interrupted), the temporary is removed and
    ``target`` is left as it was. Whether an existing ``target`` may be replaced
    is the caller's decision (check before entering).

    Args:
        target: The directory to create or replace.
        durable: ``fsync`` the new tree before it replaces the old one.

    Raises:
        OSError: Writing or swapping failed (``filename`` names ``target`` when
            the OS named no file); nothing is left behind.
    """
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = temp_path(target)
        tmp.mkdir()
    except OSError as exc:
        _name_target(exc, target)
        raise
    try:
        yield tmp
        commit_directory(tmp, target, durable=durable)
    except BaseException as exc:
        remove_path(tmp)
        _name_target(exc, target)
        raise


@contextlib.contextmanager
def atomic_file(target: Path, *, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write; it replaces ``target`` when the block succeeds.

    For writers that want a path (``pyarrow``, ``Path.write_text``). When the
    block raises, the temporary is removed and ``target`` is left as it was.

    Args:
        target: The file to create or replace.
        durable: ``fsync`` the file before and its directory after the rename.

    Raises:
        OSError: Writing or renaming failed; nothing is left behind.
    """
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _name_target(exc, target)
        raise
    tmp = temp_path(target)
    try:
        yield tmp
        commit_file(tmp, target, durable=durable)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        _name_target(exc, target)
        raise


def write_bytes(target: Path, data: bytes, *, durable: bool = True) -> None:
    """Write ``data`` to ``target`` atomically (temporary sibling, fsync, rename)."""
    with atomic_file(target, durable=durable) as tmp, tmp.open("xb") as fh:
        fh.write(data)
        fh.flush()


def write_text(target: Path, text: str, *, encoding: str = "utf-8", durable: bool = True) -> None:
    """Write ``text`` to ``target`` atomically (temporary sibling, fsync, rename)."""
    write_bytes(target, text.encode(encoding), durable=durable)


@dataclass
class CleanupReport:
    """What :func:`clean_stale_temps` did.

    Attributes:
        removed: Stale temporaries removed.
        restored: Outputs put back from their ``.old`` copy (a kill between the
            fallback's two renames).
        bytes_freed: Size of what was removed.
    """

    removed: list[Path] = field(default_factory=list)
    restored: list[Path] = field(default_factory=list)
    bytes_freed: int = 0


def _size(path: Path) -> int:
    if path.is_symlink() or not path.is_dir():
        try:
            return path.lstat().st_size
        except OSError:
            return 0
    total = 0
    for dirpath, _d, files in os.walk(path):
        for f in files:
            with contextlib.suppress(OSError):
                total += (Path(dirpath) / f).lstat().st_size
    return total


def _is_stale(path: Path, parsed: TempName, max_age: float, now: float) -> bool:
    if parsed.pid is not None and not pid_alive(parsed.pid):
        return True
    try:
        age = now - path.lstat().st_mtime
    except OSError:
        return False
    return age > max_age


def clean_stale_temps(
    directory: Path, *, max_age: float = DEFAULT_MAX_AGE_S, now: float | None = None
) -> CleanupReport:
    """Remove the stale temporaries in ``directory`` (not recursive); restore lost outputs.

    A temporary (``.NAME.tmp-…`` or ``.NAME.old-…``) is stale when its writer's
    PID is dead on this machine, or when it is older than ``max_age`` (a PID may
    be reused; names without a PID are judged by age only). A stale ``.NAME.old-…``
    whose ``NAME`` is missing is the previous output of a writer killed between
    the fallback's two renames: it is renamed back to ``NAME`` instead of removed.
    Temporaries of live writers are left alone.

    Args:
        directory: Where to look (a missing directory is no error).
        max_age: Seconds after which a temporary is stale whatever its PID.
        now: The current time (``time.time()``), for tests.

    Returns:
        What was removed and restored.
    """
    report = CleanupReport()
    directory = Path(directory)
    try:
        entries = sorted(directory.iterdir())
    except (FileNotFoundError, NotADirectoryError):
        return report
    t = time.time() if now is None else now
    stale: list[tuple[Path, TempName]] = []
    for p in entries:
        parsed = parse_temp_name(p.name)
        if parsed is not None and _is_stale(p, parsed, max_age, t):
            stale.append((p, parsed))
    # roll back first: the newest .old copy of a missing output becomes the output again
    olds = sorted(
        ((p, n) for p, n in stale if n.kind == "old"), key=lambda e: e[0].lstat().st_mtime, reverse=True
    )
    for p, parsed in olds:
        target = directory / parsed.name
        if not os.path.lexists(target):
            os.rename(p, target)
            report.restored.append(target)
    for p, _parsed in stale:
        if not os.path.lexists(p):
            continue
        report.bytes_freed += _size(p)
        remove_path(p)
        report.removed.append(p)
    return report
