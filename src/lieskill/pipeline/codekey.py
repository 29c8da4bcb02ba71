"""The stage's own code as part of its key, in a development checkout.

An installed release is identified by its version: a stage's key holds
``lieskill.__version__`` and the code cannot change under it. In a development
checkout (the package imported from ``<repo>/src/lieskill`` next to the repo's
``pyproject.toml``) the version stays the same while the code changes, so a
changed ``stages/prepare.py`` would leave ``prepared/`` "up to date". There each
stage also records the sha256 of every source file it runs (:data:`STAGE_CODE`),
and the runner names the changed files when that is why a stage reruns.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from pathlib import Path

from lieskill.digest import file_sha256

__all__ = ["STAGE_CODE", "code_changes", "stage_code"]

_PACKAGE = Path(__file__).resolve().parents[1]

#: Per stage kind (the part of a stage's name before ``:``), the package folders and
#: files whose code it runs: its own stage code and the maths below it. The CLI,
#: the pipeline and the other stages are left out, so editing them reruns nothing.
STAGE_CODE: Mapping[str, tuple[str, ...]] = {
    "ingest": ("stages/ingest", "datasets", "lie", "schemas/ingest.py"),
    "prepare": ("stages/prepare.py", "datasets", "lie"),
    "segment": ("stages/segment.py", "stages/segment_proposals.py", "stages/skilldata.py", "lie"),
    "train": ("stages/train", "stages/skilldata.py", "skill", "lie"),
    "report": ("reports", "skill", "lie", "runtime", "sim"),
    "package": ("stages/package.py", "schemas/manifest.py", "runtime", "skill", "lie"),
}
_SUFFIXES = (".py", ".c", ".h")


def development_checkout(package: Path = _PACKAGE) -> bool:
    """Whether ``package`` is imported from a source checkout (``<repo>/src/lieskill``)."""
    return package.parent.name == "src" and (package.parents[1] / "pyproject.toml").is_file()


@functools.cache
def _digests(package: Path, parts: tuple[str, ...]) -> dict[str, str]:
    out: dict[str, str] = {}
    for part in parts:
        root = package / part
        files = [root] if root.is_file() else sorted(root.rglob("*")) if root.is_dir() else []
        for f in files:
            rel = f.relative_to(package)
            if f.suffix in _SUFFIXES and f.is_file() and "__pycache__" not in rel.parts:
                out[rel.as_posix()] = file_sha256(f)
    return dict(sorted(out.items()))


def stage_code(stage_name: str, package: Path = _PACKAGE) -> dict[str, str] | None:
    """``{package-relative path: sha256}`` of the code a stage runs; ``None`` in an installed release.

    Args:
        stage_name: ``ingest``, ``train:<skill>``, ``report:task:<task>``, ...
        package: The ``lieskill`` package folder (this one by default).

    Returns:
        The digests (read once per process), or ``None`` where the version alone
        identifies the code (not a development checkout, or a stage kind not listed).
    """
    parts = STAGE_CODE.get(stage_name.split(":", 1)[0])
    if parts is None or not development_checkout(package):
        return None
    return _digests(package, parts)


def code_changes(old: Mapping[str, str] | None, new: Mapping[str, str] | None) -> list[str]:
    """Package-relative paths whose code differs between two records (added, removed or changed)."""
    if new is None:
        return []
    old = old or {}
    return sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
