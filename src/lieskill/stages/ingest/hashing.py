"""Content hashes of source files and folders (:mod:`lieskill.digest`, the project's one hasher)."""

from __future__ import annotations

from pathlib import Path

from lieskill.digest import tree_sha256

__all__ = ["sha256_of"]


def sha256_of(path: Path) -> str:
    r"""SHA-256 of a file's bytes, or of a folder's sorted ``relpath\0digest`` lines.

    Hidden entries are left out, as in the pipeline's stage keys
    (:func:`lieskill.digest.tree_sha256`).

    Args:
        path: A file or a folder (ROS2 bag, LeRobot dataset).

    Returns:
        The hex digest.
    """
    return tree_sha256(path)
