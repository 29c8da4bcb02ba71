"""``load_skill`` / ``load_task``: verify an artifact, then build its skills.

Everything is checked before anything is built (:func:`read_artifact`): the
schema and its version, the manifest's self-hash and every file's sha256. The
manifest fields the runtime needs are then checked by type, and the weights
must have exactly the names and shapes the manifest records.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_safetensors

from lieskill.errors import ArtifactError, ModelError
from lieskill.runtime.artifact import ArtifactFiles, read_artifact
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


def _build_skill(art: ArtifactFiles, dtype: torch.dtype) -> Skill:
    m, where = art.manifest, art.source
    if m.get("kind") != "skill":
        raise ArtifactError(
            f"{where}: this artifact is a {m.get('kind')!r}, not a skill; use load_task / load"
        )
    name = _get(m, "name", str, where)
    _get(m, "group", str, where)
    spec_d = _get(m, "network.field_spec", dict, where)
    shapes = _get(m, "network.tensors", dict, where)
    pose = [float(v) for v in _get(m, "target.pose", list, where)]
    grip = [float(v) for v in m.get("target", {}).get("gripper", [])]
    try:
        spec = FieldSpec.from_dict(dict(spec_d))
        prev = torch.get_default_dtype()
        torch.set_default_dtype(torch.float32)
        try:
            model = StableVectorField(spec)
        finally:
            torch.set_default_dtype(prev)
    except (ModelError, TypeError, ValueError, KeyError) as exc:
        raise ArtifactError(f"{where}: the network spec in manifest.json is invalid ({exc})") from None
    try:
        weights = load_safetensors(art.files[MODEL_FILE])
    except (KeyError, SafetensorError, ValueError, RuntimeError) as exc:
        raise ArtifactError(f"{where}: {MODEL_FILE} is not a readable safetensors file ({exc})") from None
    got = {k: list(v.shape) for k, v in weights.items()}
    want = {k: [int(n) for n in v] for k, v in shapes.items()}
    if got != want:
        diff = sorted(set(got) ^ set(want)) or sorted(k for k in got if got[k] != want.get(k))
        raise ArtifactError(
            f"{where}: {MODEL_FILE} does not match the manifest's tensors (first: {diff[:3]})"
        )
    try:
        model.load_state_dict(weights, strict=True)
    except RuntimeError as exc:
        raise ArtifactError(f"{where}: weights do not fit the network spec ({exc})") from None
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return Skill(name, m, model, pose + grip, dtype=dtype)


def load_skill(path: str | Path, dtype: torch.dtype = torch.float32) -> Skill:
    """Load a skill artifact (its ``artifacts/<name>/`` folder or ``<name>.lieskill`` zip).

    Args:
        path: the folder or the zip.
        dtype: evaluation dtype (float32 for control; float64 for analysis).

    Returns:
        The :class:`Skill`.

    Raises:
        ArtifactError: a missing, foreign, truncated or tampered artifact, an
            unsupported schema version, or a zip entry escaping its folder;
            nothing is loaded then.
    """
    return _build_skill(read_artifact(path), dtype)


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


def load_task(path: str | Path, dtype: torch.dtype = torch.float32) -> Task:
    """Load a task artifact: its skills in order, each verified on its own too.

    Raises:
        ArtifactError: as :func:`load_skill`.
    """
    return _build_task(read_artifact(path), dtype)


def load(path: str | Path, dtype: torch.dtype = torch.float32) -> Skill | Task:
    """Load a skill or a task artifact, whichever it is."""
    art = read_artifact(path)
    if art.manifest.get("kind") == "task":
        return _build_task(art, dtype)
    return _build_skill(art, dtype)
