"""File-system refusals (read-only, full, no permission, symlink loops) as one clear line.

An ``OSError`` whose ``errno`` says the *environment* refused (not lieskill, not
the input's content) becomes a :class:`~lieskill.errors.StorageError` that names
the output the user knows (``store/``, not the writer's ``.store.tmp-…``) and
what to do; the atomic writers (:mod:`lieskill.atomic`) have already removed
their temporaries by then. Other ``OSError`` s are left alone (they are bugs, or
handled where they happen).
"""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path

from lieskill.atomic import target_of
from lieskill.errors import StorageError

__all__ = ["USER_ERRNOS", "storage_error"]

_ADVICE: dict[int, tuple[str, str]] = {
    errno.EROFS: (
        "cannot write: the file system is read-only",
        "copy the workspace to a writable place or remount it read-write",
    ),
    errno.ENOSPC: ("cannot write: no space left on the device", "free some space and run again"),
    errno.EDQUOT: ("cannot write: the disk quota is exceeded", "free some space and run again"),
    errno.EFBIG: ("cannot write: the file is too large for this file system", "write to another one"),
    errno.EACCES: ("permission denied", "make it writable and readable for this user"),
    errno.EPERM: ("operation not permitted", "make it writable for this user"),
    errno.ELOOP: ("too many levels of symbolic links (a symlink loop)", "fix or remove the link"),
    errno.ENAMETOOLONG: ("the file name is too long for this file system", "use a shorter path"),
    errno.EIO: ("the disk or file system reported an input/output error", "check the disk"),
    errno.EMFILE: ("too many open files", "raise the limit (`ulimit -n`)"),
    errno.ENFILE: ("too many open files on the system", "close some programs and run again"),
}

_WRITES = {errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EACCES, errno.EPERM}

#: The errnos that are the environment's refusal, not a lieskill bug.
USER_ERRNOS = frozenset(_ADVICE)


def storage_error(exc: OSError, root: Path | None = None, doing: str | None = None) -> StorageError | None:
    """The one-line :class:`StorageError` for ``exc``, or ``None`` if it is not the environment's.

    Args:
        exc: The error.
        root: A workspace root: paths inside it are shown relative to it.
        doing: What was being done (``"stage ingest"``), put in front.

    Returns:
        The error to raise (``raise storage_error(exc) from None``), or ``None``.
    """
    if exc.errno not in USER_ERRNOS:
        return None
    where = ""
    if exc.filename is not None:
        path = target_of(Path(os.fsdecode(exc.filename)))
        if root is not None:
            with contextlib.suppress(ValueError):
                path = path.relative_to(root)
        where = f"{path}: "
    head = f"{doing}: " if doing else ""
    what, fix = _ADVICE[exc.errno]
    intact = " (nothing was half-written; the previous outputs are intact)" if exc.errno in _WRITES else ""
    return StorageError(f"{head}{where}{what}; {fix}{intact}")
