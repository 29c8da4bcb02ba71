"""Content hashes of source files and folders."""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["sha256_of"]


def _file_digest(path: Path) -> str:
    with path.open("rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def sha256_of(path: Path) -> str:
    r"""SHA-256 of a file's bytes, or of a folder's sorted ``relpath\0digest`` lines.

    Args:
        path: A file or a folder (ROS2 bag, LeRobot dataset).

    Returns:
        The hex digest.
    """
    if path.is_file():
        return _file_digest(path)
    h = hashlib.sha256()
    for p in sorted(q for q in path.rglob("*") if q.is_file()):
        h.update(f"{p.relative_to(path).as_posix()}\0{_file_digest(p)}\n".encode())
    return h.hexdigest()
