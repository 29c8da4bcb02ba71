r"""Content digests for every layer of lieskill: one file hash, one folder hash, one canonical JSON.

The pipeline's stage keys, the ingest stage's source hashes, the report's
provenance, the artifact manifest and its tensor table all hash through here, so
that one file or folder has one digest wherever it is recorded.

* a file: sha256 of its bytes, read in 1 MiB blocks;
* a folder: sha256 of its sorted ``relpath\0filedigest\n`` lines over its regular
  files, hidden entries (any path part starting with ``.``: a writer's
  temporaries, ``.git``, a dataset's ``.cache``) left out;
* JSON: sorted keys, no spaces, ASCII, NaN refused (what manifests are hashed as).

This module imports nothing of lieskill, so every layer (the runtime included) may use it.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

__all__ = ["canonical_json", "file_sha256", "json_sha256", "sha256_hex", "tree_sha256"]

_BLOCK = 1 << 20


def sha256_hex(data: bytes) -> str:
    """The hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: Path) -> str:
    """The hex sha256 of a file's bytes (read in blocks, so any size fits in memory).

    Raises:
        OSError: the file cannot be read.
    """
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        while block := f.read(_BLOCK):
            h.update(block)
    return h.hexdigest()


def tree_sha256(path: Path) -> str:
    r"""The hex sha256 of a file, or of a folder's sorted ``relpath\0filedigest\n`` lines.

    Hidden entries (a path part starting with ``.``) and anything that is not a
    regular file are left out of a folder's digest.

    Raises:
        FileNotFoundError: ``path`` is neither a file nor a folder.
    """
    path = Path(path)
    if path.is_file():
        return file_sha256(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such file or folder")
    h = hashlib.sha256()
    for p in sorted(path.rglob("*")):
        rel = p.relative_to(path)
        if any(part.startswith(".") for part in rel.parts) or not p.is_file():
            continue
        h.update(f"{rel.as_posix()}\0{file_sha256(p)}\n".encode())
    return h.hexdigest()


def canonical_json(value: Any) -> str:
    """The canonical JSON text that is hashed: sorted keys, no spaces, ASCII, no NaN.

    Raises:
        ValueError: ``value`` holds NaN or an infinity.
        TypeError: ``value`` holds something JSON cannot encode.
    """
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def json_sha256(value: Any) -> str:
    """The hex sha256 of :func:`canonical_json` of ``value``."""
    return sha256_hex(canonical_json(value).encode())
