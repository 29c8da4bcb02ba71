"""``load_skill`` / ``load_task``: verify an artifact, then build its skills.

Everything is checked before anything is built (:func:`read_artifact`): the
schema and its version, the manifest's self-hash and every file's sha256. The
network's sizes are then bounded from the manifest (:mod:`lieskill.runtime.limits`),
the safetensors header must describe exactly the tensors the manifest records,
the module built from the spec must have exactly those shapes, and the weights
must be finite — all before a weight is loaded.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_safetensors

from lieskill.errors import ArtifactError, ModelError
from lieskill.runtime import limits as _limits
from lieskill.runtime.artifact import ArtifactFiles, read_artifact
from lieskill.runtime.limits import check_depth, check_field_spec, check_tensors
from lieskill.runtime.skill import Skill
from lieskill.runtime.task import Task
from lieskill.skill import FieldSpec, StableVectorField

__all__ = ["load", "load_skill", "load_task"]

MODEL_FILE = "model.safetensors"


def _get(d: dict[str, Any], path: str, typ: type | tuple[type, ...], where: Path) -> Any:
    cur: Any = d
    for key in path.split("."):
        if not isinstance(cur, dict) or key not in cur:
            raise ArtifactError(f"{where}: manifest.json has no {path!r}; the artifact is malformed")
        cur = cur[key]
    if not isinstance(cur, typ):
        raise ArtifactError(f"{where}: manifest.json {path!r} has the wrong type ({type(cur).__name__})")
    return cur


def _safetensors_shapes(raw: bytes, where: Path) -> dict[str, list[int]]:
    """Tensor name → shape from a safetensors header, checked against the file before anything is read.

    The header is 8 bytes of little-endian length and that much JSON; every tensor
    must be float32 with its byte range inside the file and matching its shape.
    """
    bad = f"{where}: {MODEL_FILE} is not a readable safetensors file"
    if len(raw) < 8:
        raise ArtifactError(f"{bad} (only {len(raw)} bytes)")
    n = int.from_bytes(raw[:8], "little")
    if n > min(len(raw) - 8, _limits.LIMITS.manifest_bytes):
        raise ArtifactError(f"{bad} (its header claims {n} bytes of a {len(raw)}-byte file)")
    try:
        header = json.loads(raw[8 : 8 + n].decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ArtifactError(f"{bad} (header: {exc})") from None
    if not isinstance(header, dict):
        raise ArtifactError(f"{bad} (its header is not a table)")
    check_depth(header, where, MODEL_FILE)
    out: dict[str, list[int]] = {}
    body = len(raw) - 8 - n
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        if not isinstance(entry, dict):
            raise ArtifactError(f"{bad} (tensor {name!r} has no description)")
        shape: Any = entry.get("shape")
        offs: Any = entry.get("data_offsets")
        ok_shape = isinstance(shape, list) and all(isinstance(d, int) and d >= 0 for d in shape)
        ok_offs = isinstance(offs, list) and len(offs) == 2 and all(isinstance(o, int) for o in offs)
        if entry.get("dtype") != "F32" or not ok_shape or not ok_offs:
            raise ArtifactError(f"{bad} (tensor {name!r}: dtype {entry.get('dtype')!r}, expected float32)")
        if not 0 <= offs[0] <= offs[1] <= body or offs[1] - offs[0] != 4 * math.prod(shape):
            raise ArtifactError(f"{bad} (tensor {name!r}: byte range {offs} does not fit the file)")
        out[str(name)] = [int(d) for d in shape]
    return out


def _numbers(values: list[Any], where: Path, key: str) -> list[float]:
    out = [float(v) for v in values]
    if not all(math.isfinite(v) for v in out):
        raise ArtifactError(f"{where}: manifest.json {key!r} holds non-finite numbers")
    return out


def _build_skill(art: ArtifactFiles, dtype: torch.dtype) -> Skill:
    """Build the skill of a verified artifact; every size is bounded before it is allocated."""
    m, where = art.manifest, art.source
    if m.get("kind") != "skill":
        raise ArtifactError(
            f"{where}: this artifact is a {m.get('kind')!r}, not a skill; use load_task / load"
        )
    name = _get(m, "name", str, where)
    _get(m, "group", str, where)
    spec_d = _get(m, "network.field_spec", dict, where)
    check_field_spec(spec_d, where)
    want = check_tensors(_get(m, "network.tensors", dict, where), where)
    pose = _numbers(_get(m, "target.pose", list, where), where, "target.pose")
    grip = _numbers(m["target"].get("gripper", []), where, "target.gripper")
    if MODEL_FILE not in art.files:
        raise ArtifactError(f"{where}: no {MODEL_FILE}; the artifact is incomplete")
    raw = art.files[MODEL_FILE]
    got = _safetensors_shapes(raw, where)
    if got != want:
        diff = sorted(set(got) ^ set(want)) or sorted(k for k in got if got[k] != want.get(k))
        raise ArtifactError(
            f"{where}: {MODEL_FILE} does not match the manifest's tensors (first: {diff[:3]})"
        )
    try:
        spec = FieldSpec.from_dict(dict(spec_d))
        prev = torch.get_default_dtype()
        torch.set_default_dtype(torch.float32)
        try:
            model = StableVectorField(spec)
        finally:
            torch.set_default_dtype(prev)
    except (ModelError, TypeError, ValueError, KeyError, AttributeError, RuntimeError) as exc:
        raise ArtifactError(f"{where}: the network spec in manifest.json is invalid ({exc})") from None
    built = {k: list(v.shape) for k, v in model.state_dict().items()}
    if built != want:
        diff = sorted(set(built) ^ set(want)) or sorted(k for k in built if built[k] != want.get(k))
        raise ArtifactError(
            f"{where}: {MODEL_FILE}: weights do not fit the network spec (first: {diff[:3]})"
        )
    try:
        weights = load_safetensors(raw)
    except (SafetensorError, ValueError, RuntimeError) as exc:
        raise ArtifactError(f"{where}: {MODEL_FILE} is not a readable safetensors file ({exc})") from None
    params = {k for k, _ in model.named_parameters()}  # buffers may hold inf (an unbounded output)
    bad = sorted(
        k
        for k, v in weights.items()
        if bool(torch.isnan(v).any()) or (k in params and not bool(torch.isfinite(v).all()))
    )
    if bad:
        raise ArtifactError(
            f"{where}: {MODEL_FILE} holds non-finite weights (NaN or inf in {bad[:3]}); the model is "
            "unusable; re-train and re-package the skill"
        )
    try:
        model.load_state_dict(weights, strict=True)
    except RuntimeError as exc:
        raise ArtifactError(f"{where}: weights do not fit the network spec ({exc})") from None
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    try:
        return Skill(name, m, model, pose + grip, dtype=dtype)
    except (ModelError, ValueError, RuntimeError, ArithmeticError, KeyError, TypeError, IndexError) as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise ArtifactError(f"{where}: the network cannot be evaluated ({why})") from None


def load_skill(
    path: str | Path, dtype: torch.dtype = torch.float32, trusted_keys: Iterable[Any] | None = None
) -> Skill:
    """Load a skill artifact (its ``artifacts/<name>/`` folder or ``<name>.lieskill`` zip).

    Args:
        path: the folder or the zip.
        dtype: evaluation dtype (float32 for control; float64 for analysis).
        trusted_keys: Ed25519 public keys (``.pub`` files of ``lieskill keygen``, PEM or
            raw bytes): when given, only an artifact signed by one of them loads.

    Returns:
        The :class:`Skill`.

    Raises:
        ArtifactError: a missing, foreign, truncated or tampered artifact, an
            unsupported schema version, or a zip entry escaping its folder;
            nothing is loaded then.
    """
    return _build_skill(read_artifact(path, trusted_keys), dtype)


def _build_task(art: ArtifactFiles, dtype: torch.dtype) -> Task:
    m, where = art.manifest, art.source
    if m.get("kind") != "task":
        raise ArtifactError(
            f"{where}: this artifact is a {m.get('kind')!r}, not a task; use load_skill / load"
        )
    entries = _get(m, "skills", list, where)
    if not entries:
        raise ArtifactError(f"{where}: the task lists no skills")
    skills, tols = [], []
    for e in entries:
        if not isinstance(e, dict) or not isinstance(e.get("name"), str):
            raise ArtifactError(f"{where}: malformed task skill entry {e!r}")
        tol = e.get("switch_tolerance")
        if not isinstance(tol, (int, float)) or not tol > 0:
            raise ArtifactError(f"{where}: skill {e['name']!r} has no positive switch_tolerance")
        skills.append(_build_skill(art.sub(f"skills/{e['name']}"), dtype))
        tols.append(float(tol))
    return Task(str(m.get("name")), skills, tols)


def load_task(
    path: str | Path, dtype: torch.dtype = torch.float32, trusted_keys: Iterable[Any] | None = None
) -> Task:
    """Load a task artifact: its skills in order, each verified on its own too.

    ``trusted_keys`` as for :func:`load_skill` (the task's signature covers its skills).

    Raises:
        ArtifactError: as :func:`load_skill`.
    """
    return _build_task(read_artifact(path, trusted_keys), dtype)


def load(
    path: str | Path, dtype: torch.dtype = torch.float32, trusted_keys: Iterable[Any] | None = None
) -> Skill | Task:
    """Load a skill or a task artifact, whichever it is (``trusted_keys`` as for :func:`load_skill`)."""
    art = read_artifact(path, trusted_keys)
    if art.manifest.get("kind") == "task":
        return _build_task(art, dtype)
    return _build_skill(art, dtype)
