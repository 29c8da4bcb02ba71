"""Atomic creation of an output directory: build next to the target, then rename."""

from __future__ import annotations

import contextlib
import os
import shutil
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

from lieskill.errors import InputError

__all__ = ["atomic_directory"]


@contextlib.contextmanager
def atomic_directory(
    target: Path, *, replaceable: Callable[[Path], bool] | None = None
) -> Iterator[Path]:
    """Yield a fresh temporary directory that becomes ``target`` when the block succeeds.

    The temporary directory is a hidden sibling of ``target`` (same file system,
    so the final rename is atomic). If the block raises, the temporary directory
    is removed and ``target`` is left untouched. An existing ``target`` is
    replaced only if it is empty or ``replaceable(target)`` is true.

    Args:
        target: The directory to create or replace.
        replaceable: Predicate deciding whether an existing non-empty ``target``
            may be replaced (e.g. "it is a demo store").

    Raises:
        InputError: ``target`` exists and may not be replaced, or is a file.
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
    target.parent.mkdir(parents=True, exist_ok=True)
    tag = uuid.uuid4().hex[:8]
    tmp = target.parent / f".{target.name}.tmp-{tag}"
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = target.parent / f".{target.name}.old-{tag}"
    try:
        if target.exists():
            os.replace(target, old)
        os.replace(tmp, target)
    except OSError:
        if old.exists() and not target.exists():
            os.replace(old, target)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    shutil.rmtree(old, ignore_errors=True)
