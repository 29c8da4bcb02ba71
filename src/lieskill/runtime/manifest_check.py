"""The types of a manifest's fields, checked once when an artifact is read (plain Python, no pydantic).

Everything that reads a manifest afterwards (the loader, ``lieskill info``,
``lieskill verify``) may rely on these fields having these types, so a
crafted or damaged manifest fails here with one
:class:`~lieskill.errors.ArtifactError` naming the key, never later with a
``KeyError`` or ``TypeError``. The writer's schema is
:class:`lieskill.schemas.manifest.ArtifactManifest`; this is the reader's.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lieskill.errors import ArtifactError

__all__ = ["check_structure"]

_SHA = re.compile(r"^[0-9a-f]{64}$")
_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
_MAX_TEXT = 4096

Check = Callable[[Any], bool]


def _str(v: Any) -> bool:
    return isinstance(v, str) and len(v) <= _MAX_TEXT


def _name(v: Any) -> bool:
    return isinstance(v, str) and 0 < len(v) <= 200 and bool(_NAME.match(v))


def _int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _nums(v: Any) -> bool:
    return isinstance(v, list) and all(_num(x) for x in v)


def _sha(v: Any) -> bool:
    return isinstance(v, str) and bool(_SHA.match(v))


def _dict(v: Any) -> bool:
    return isinstance(v, dict)


def _opt(check: Check) -> Check:
    return lambda v: v is None or check(v)


def _scalar(v: Any) -> bool:
    return v is None or _str(v) or _num(v)


class _Checker:
    def __init__(self, source: Path | str) -> None:
        self.source = source

    def fail(self, key: str, value: Any, want: str) -> ArtifactError:
        shown = type(value).__name__ if isinstance(value, (dict, list)) else repr(value)[:80]
        return ArtifactError(
            f"{self.source}: manifest.json {key!r} is {shown}, expected {want}; the artifact is "
            "malformed; re-create it with `lieskill package`"
        )

    def need(self, d: dict[str, Any], key: str, check: Check, want: str, prefix: str = "") -> Any:
        if key not in d:
            raise ArtifactError(
                f"{self.source}: manifest.json has no {prefix + key!r}; the artifact is malformed; "
                "re-create it with `lieskill package`"
            )
        return self.may(d, key, check, want, prefix)

    def may(self, d: dict[str, Any], key: str, check: Check, want: str, prefix: str = "") -> Any:
        v = d.get(key)
        if key in d and not check(v):
            raise self.fail(prefix + key, v, want)
        return v


def _check_skill(c: _Checker, m: dict[str, Any]) -> None:
    if "model.safetensors" not in m["files"]:
        raise ArtifactError(
            f"{c.source}: manifest.json lists no model.safetensors; a skill artifact holds its "
            "weights; re-create it with `lieskill package`"
        )
    net = c.need(m, "network", _dict, "an object")
    c.need(net, "field_spec", _dict, "an object", "network.")
    c.need(net, "tensors", _dict, "an object", "network.")
    c.may(net, "param_count", _int, "a non-negative integer", "network.")
    target = c.need(m, "target", _dict, "an object")
    c.need(target, "pose", lambda v: _nums(v) and 0 < len(v) <= 64, "a list of numbers", "target.")
    c.may(target, "gripper", lambda v: _nums(v) and len(v) <= 16, "a list of numbers", "target.")
    for key in ("frame_id", "child_frame_id"):
        c.may(target, key, _str, "a string", "target.")
    c.may(m, "primitive", _opt(_str), "a string")
    c.may(m, "constraint", _opt(_dict), "an object")
    norm = c.may(m, "normalisation", _opt(_dict), "an object")
    if norm:
        c.may(norm, "scale", _nums, "a list of numbers", "normalisation.")
    tr = c.may(m, "training", _opt(_dict), "an object")
    if tr:
        seed = _opt(lambda v: isinstance(v, int) and not isinstance(v, bool))
        c.may(tr, "seed", seed, "an integer", "training.")
        c.may(tr, "train", _opt(_dict), "an object", "training.")
    ds = c.may(m, "dataset", _opt(_dict), "an object")
    if ds:
        c.may(ds, "fingerprint", _str, "a string", "dataset.")
        c.may(ds, "n_samples", _int, "a non-negative integer", "dataset.")
        c.may(ds, "n_demos", _int, "a non-negative integer", "dataset.")
        c.may(ds, "dt", _num, "a number", "dataset.")
        sources = c.may(ds, "sources", lambda v: isinstance(v, list), "a list", "dataset.")
        for i, s in enumerate(sources or []):
            where = f"dataset.sources[{i}]."
            if not isinstance(s, dict):
                raise c.fail(where[:-1], s, "an object")
            c.need(s, "path", _str, "a string", where)
            c.need(s, "sha256", _sha, "a sha256 hex digest", where)
            c.may(s, "role", _str, "a string", where)
    c.may(m, "limits", _opt(_dict), "an object")


def _check_task(c: _Checker, m: dict[str, Any]) -> None:
    skills = c.need(m, "skills", lambda v: isinstance(v, list) and 0 < len(v) <= 256, "a list of skills")
    for i, e in enumerate(skills):
        where = f"skills[{i}]."
        if not isinstance(e, dict):
            raise c.fail(where[:-1], e, "an object")
        c.need(e, "name", _name, "a skill name (letters, digits, _ and -)", where)
        c.need(e, "switch_tolerance", lambda v: _num(v) and v > 0, "a positive number", where)


def check_structure(manifest: dict[str, Any], source: Path | str) -> None:
    """Check the types of the fields the runtime and the CLI read.

    Args:
        manifest: a parsed manifest whose schema, version and self-hash are checked.
        source: the artifact (for the message).

    Raises:
        ArtifactError: a missing field or one of the wrong type, naming its key path.
    """
    c = _Checker(source)
    kind = c.need(manifest, "kind", lambda v: v in ("skill", "task"), "'skill' or 'task'")
    c.need(manifest, "name", lambda v: isinstance(v, str) and 0 < len(v) <= 200, "a name")
    c.need(manifest, "group", _str, "a group name")
    c.may(manifest, "chart", _str, "a chart name")
    c.may(manifest, "lieskill_version", _str, "a version string")
    files = c.need(manifest, "files", _dict, "a table of file sha256")
    for name, digest in files.items():
        if not _sha(digest):
            raise c.fail(f"files.{name}", digest, "a sha256 hex digest")
    metrics = c.may(manifest, "metrics", _dict, "an object")
    for k, v in (metrics or {}).items():
        if not _scalar(v):
            raise c.fail(f"metrics.{k}", v, "a number, a string or null")
    tols = c.may(manifest, "tolerances", _dict, "an object")
    for k, v in (tols or {}).items():
        if not (_num(v) and v >= 0):
            raise c.fail(f"tolerances.{k}", v, "a non-negative number")
    if kind == "skill":
        _check_skill(c, manifest)
    else:
        _check_task(c, manifest)
