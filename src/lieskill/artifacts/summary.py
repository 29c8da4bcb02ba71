"""What ``lieskill info`` shows of an artifact: its manifest as labelled rows of text.

:func:`summarize` turns a verified artifact (:func:`lieskill.runtime.read_artifact`)
into an :class:`ArtifactSummary`; the CLI only renders it (and makes its text inert
for the terminal). Every field read here has had its type checked when the
artifact was read.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lieskill.runtime import ArtifactFiles

__all__ = ["ArtifactSummary", "evaluator", "fmt", "summarize"]

Row = tuple[str, str]


@dataclass
class ArtifactSummary:
    """The title and rows of ``lieskill info``.

    Attributes:
        title: ``lieskill <kind> '<name>'``.
        rows: ``(label, value)`` pairs, in display order.
    """

    title: str
    rows: list[Row] = field(default_factory=list)


def fmt(v: Any, digits: int = 4) -> str:
    """A manifest value as short text: floats to ``digits`` significant digits, lists element-wise."""
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    if isinstance(v, list):
        return "[" + ", ".join(fmt(x, digits) for x in v) + "]"
    return str(v)


def evaluator() -> str:
    """Which velocity evaluator a loaded skill uses on this machine."""
    import torch

    from lieskill.skill.native import kernel

    k = kernel(torch.float32)
    if k is None:
        return "torch (native kernel unavailable: no C compiler, or LIESKILL_NATIVE=0)"
    return f"native kernel ({'PyTorch BLAS' if k.gemm else 'own loops'}), {k.path}"


def summarize(art: ArtifactFiles, shown_as: Path, trusted: bool) -> ArtifactSummary:
    """The summary of a verified artifact.

    Args:
        art: The artifact, as :func:`lieskill.runtime.read_artifact` returned it.
        shown_as: The path the user gave (shown in the first row).
        trusted: Whether its signature was checked against keys the user trusts.

    Returns:
        The :class:`ArtifactSummary`.
    """
    m = art.manifest
    rows = _header_rows(m, art.signer, shown_as, trusted)
    rows += _skill_rows(m) if m["kind"] == "skill" else _task_rows(m)
    rows += [(f"metric {k}", fmt(v)) for k, v in (m.get("metrics") or {}).items()]
    rows.append(_files_row(m, art))
    return ArtifactSummary(f"lieskill {m['kind']} {m['name']!r}", rows)


def _header_rows(m: dict[str, Any], signer: str | None, shown_as: Path, trusted: bool) -> list[Row]:
    rows = [
        ("artifact", f"{shown_as}  (schema v{m['schema_version']}, lieskill {m.get('lieskill_version')})"),
        ("integrity", f"ok: manifest and {len(m['files'])} files match their sha256"),
    ]
    if signer is None:
        rows.append(
            ("signature", "unsigned (anyone could have written it; sign with `lieskill package --sign KEY`)")
        )
    else:
        trust = "a key given with --key" if trusted else "not checked against a trusted key (give --key PUB)"
        rows.append(("signature", f"valid, ed25519 key {signer[:16]}…; signer: {trust}"))
    rows.append(("group / chart", f"{m['group']} / {m.get('chart')}"))
    return rows


def _task_rows(m: dict[str, Any]) -> list[Row]:
    return [
        (f"skill {i}", f"{s['name']}  (switch at ‖Log‖ ≤ {s['switch_tolerance']})")
        for i, s in enumerate(m["skills"], start=1)
    ]


def _skill_rows(m: dict[str, Any]) -> list[Row]:
    c = m.get("constraint") or {}
    rows = [
        ("primitive", str(m.get("primitive"))),
        ("constraint", f"{c.get('kind')} (δ {c.get('delta')}, box {c.get('box')})"),
        ("network", _network(m["network"])),
        ("start ramp", _ramp(m["network"]["field_spec"].get("start_ramp", 0.0))),
        *_target_rows(m),
        _limits_row(m.get("limits")),
        ("evaluator here", evaluator()),
    ]
    tr = m.get("training") or {}
    rows.append(("training", f"seed {tr.get('seed')}; train config {json.dumps(tr.get('train'))}"))
    return rows + _dataset_rows(m.get("dataset"))


def _network(net: dict[str, Any]) -> str:
    fs = net["field_spec"]
    hidden = fs.get("hidden")
    hid = "×".join(map(str, hidden)) if isinstance(hidden, list) else hidden
    return (
        f"ψ {hid} {fs.get('activation')}, K = {fs.get('steps')} Euler steps, "
        f"κ {fs.get('kappa')}; primitive net {fs.get('prim_hidden')}; "
        f"{net.get('param_count')} parameters"
    )


def _ramp(tau: object) -> str:
    if not isinstance(tau, (int, float)) or not tau > 0:
        return "none (full speed from the start)"
    return f"τ = {tau:.3g} s: velocity × (1 − exp(−(t/τ)²)) of the time since the skill started"


def _target_rows(m: dict[str, Any]) -> list[Row]:
    tg = m["target"]
    frames = f"in {tg.get('frame_id', 'world')} → {tg.get('child_frame_id', 'end_effector')}"
    rows = [("target x_H", f"{fmt(tg['pose'])}  {frames}")]
    if tg.get("gripper"):
        rows.append(("target gripper", fmt(tg["gripper"])))
    if isinstance(m.get("normalisation"), dict):
        rows.append(("normalisation", f"scale {fmt(m['normalisation'].get('scale'), 3)}"))
    return rows


def _limits_row(lim: object) -> Row:
    if not isinstance(lim, dict):
        return ("velocity limits", "not recorded (an older artifact): the runtime's defaults")
    parts = [f"{k} {fmt(lim.get(k))}" for k in ("linear", "angular", "gripper") if lim.get(k)]
    how = f"{fmt(lim.get('margin'))} × the demos' peaks"
    if lim.get("configured"):
        how += f"; configured: {', '.join(map(str, lim['configured']))}"
    return ("velocity limits", f"{', '.join(parts) or 'none'} (m/s, rad/s, units/s; {how})")


def _dataset_rows(ds: object) -> list[Row]:
    if not isinstance(ds, dict):
        return []
    fp = ds.get("fingerprint")
    rows = [
        (
            "dataset",
            f"fingerprint {str(fp)[:16]}…, {ds.get('n_samples')} samples, "
            f"{ds.get('n_demos')} demos, dt {fmt(ds.get('dt'))} s",
        )
    ]
    rows += [
        (f"  {s.get('role', 'source')}", f"{s['path']}  sha256 {s['sha256'][:16]}…")
        for s in ds.get("sources", [])
    ]
    return rows


def _files_row(m: dict[str, Any], art: ArtifactFiles) -> Row:
    files = [k for k in m["files"] if not k.startswith("report/")]
    n_rep = len(m["files"]) - len(files)
    size = sum(len(b) for b in art.files.values())
    return ("files", ", ".join(files) + (f", report/ ({n_rep} files)" if n_rep else "") + f"; {size} bytes")
