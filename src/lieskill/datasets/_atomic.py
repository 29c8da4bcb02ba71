"""Atomic creation of an output directory that may replace only what it owns.

A thin layer over :mod:`lieskill.atomic` (the project's one atomic writer) that
adds the refusal to overwrite a foreign directory, for writers whose target the
user chooses (``lieskill ingest --out DIR``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path

from lieskill import atomic
from lieskill.errors import InputError

__all__ = ["atomic_directory"]


@contextlib.contextmanager
def atomic_directory(
    target: Path, *, replaceable: Callable[[Path], bool] | None = None
) -> Iterator[Path]:
    """Yield a fresh temporary directory that becomes ``target`` when the block succeeds.

    The temporary directory is a hidden sibling of ``target``; it replaces an
    existing ``target`` in one atomic exchange (:func:`lieskill.atomic.commit_directory`).
    If the block raises, the temporary directory is removed and ``target`` is left
    untouched. An existing ``target`` is replaced only if it is empty or
    ``replaceable(target)`` is true.

    Args:
        target: The directory to create or replace.
        replaceable: Predicate deciding whether an existing non-empty ``target``
            may be replaced (e.g. "it is a demo store").

    Raises:
        InputError: ``target`` exists and may not be replaced, or is a file.
        OSError: Writing failed (see :func:`lieskill.atomic.atomic_directory`).
    """
    target = Path(target)
    if target.exists():
        if not target.is_dir():
            raise InputError(f"{target}: exists and is not a directory; choose another --out")
        empty = not any(target.iterdir())
        if not empty and not (replaceable is not None and replaceable(target)):
            raise InputError(
                f"{target}: exists and is not a demo store; refusing to overwrite it, "
                "choose another --out or remove it"
            )
    with atomic.atomic_directory(target) as tmp:
        yield tmp
