"""Content hashes, stage keys, atomic output folders and the lock file."""

from __future__ import annotations

import contextlib
import hashlib
import json
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from lieskill import atomic
from lieskill.digest import tree_sha256
from lieskill.errors import PipelineError

__all__ = ["atomic_dir", "content_hash", "flatten", "read_lock", "stage_key", "write_lock"]


def content_hash(path: Path) -> str:
    """:func:`lieskill.digest.tree_sha256` of a file or folder; ``"missing"`` for a missing path.

    Hidden entries (names starting with ``.``) are ignored.
    """
    path = Path(path)
    if not path.is_file() and not path.is_dir():
        return "missing"
    return tree_sha256(path)


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """Flatten nested mappings into dotted key paths (lists stay values)."""
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for k in sorted(value):
            out.update(flatten(value[k], f"{prefix}.{k}" if prefix else str(k)))
        if not value and prefix:
            out[prefix] = {}
        return out
    return {prefix: value}


def stage_key(
    name: str,
    version: str,
    config: Mapping[str, Any],
    inputs: Mapping[str, str],
    code: Mapping[str, str] | None = None,
) -> str:
    """sha256 of (stage name, lieskill version, config subset, input content hashes[, code digests]).

    ``code`` (:func:`lieskill.pipeline.codekey.stage_code`) is given in a development
    checkout only, so an installed release's keys are the version's alone.
    """
    doc: dict[str, Any] = {"stage": name, "version": version, "config": dict(config), "inputs": dict(inputs)}
    if code is not None:
        doc["code"] = dict(code)
    blob = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


@contextlib.contextmanager
def atomic_dir(target: Path) -> Iterator[Path]:
    """Yield a hidden temporary sibling of ``target`` that replaces it when the block succeeds.

    On an exception (or interruption) the temporary folder is removed and the
    previous ``target`` stays as it was (a stage's outputs are always replaceable);
    the swap is one atomic exchange (:func:`lieskill.atomic.atomic_directory`).
    """
    with atomic.atomic_directory(target) as tmp:
        yield tmp


def read_lock(path: Path) -> dict[str, Any]:
    """Read ``lieskill.lock`` (an empty record if it does not exist).

    Raises:
        PipelineError: The file is not a lieskill lock file.
    """
    if not path.is_file():
        return {"version": 1, "stages": {}}
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise PipelineError(
            f"{path}: unreadable lock file ({exc}); delete it to rebuild everything"
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("stages"), dict):
        raise PipelineError(f"{path}: not a lieskill lock file; delete it to rebuild everything")
    return data


def write_lock(path: Path, data: Mapping[str, Any]) -> None:
    """Write the lock file atomically (temporary sibling, fsync, rename)."""
    atomic.write_text(path, json.dumps(dict(data), indent=2, sort_keys=True, default=str) + "\n")
