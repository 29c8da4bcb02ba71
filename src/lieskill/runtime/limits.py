"""Resource limits on what an artifact may ask for, checked before anything is read or built.

An artifact is untrusted input: its manifest names sizes (files, layers, widths,
Euler steps, tensors) that the runtime would otherwise allocate or loop over
blindly. Every such number is bounded here, from the manifest and the archive's
own directory, before a byte is decompressed or a tensor allocated; a violation
is an :class:`~lieskill.errors.ArtifactError` naming the key, its value and the
limit. The limits are generous for real skills (the thesis used ψ 2×512, K = 5;
a packaged skill is a few MB) and small against the machine.

:data:`LIMITS` holds the numbers in force; tests replace it (``dataclasses.replace``)
to exercise a refusal without allocating anything large.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lieskill.errors import ArtifactError
from lieskill.skill.ramp import MAX_START_RAMP_S

__all__ = [
    "LIMITS",
    "Limits",
    "check_depth",
    "check_field_spec",
    "check_tensors",
    "estimated_params",
]

_MIB = 1 << 20


@dataclass(frozen=True)
class Limits:
    """The bounds an artifact must respect.

    Attributes:
        artifact_bytes: all files together, unpacked.
        file_bytes: one file, unpacked.
        manifest_bytes: ``manifest.json`` (and a safetensors header).
        entries: files and folders in an artifact.
        compression_ratio: unpacked / packed size of one zip entry larger than
            ``ratio_floor_bytes`` (DEFLATE of real files stays far below; a zero-filled
            bomb reaches ~1000).
        ratio_floor_bytes: entries up to this size are not ratio-checked.
        json_depth: nesting of objects and arrays in a manifest.
        width: one hidden layer.
        layers: hidden layers of one network.
        steps: Euler steps K of the flow (each query runs all of them).
        chart_dim: the chart's dimension m.
        params: parameters of the whole field (float32: 4 bytes each).
    """

    artifact_bytes: int = 1024 * _MIB
    file_bytes: int = 512 * _MIB
    manifest_bytes: int = 16 * _MIB
    entries: int = 10_000
    compression_ratio: float = 200.0
    ratio_floor_bytes: int = _MIB
    json_depth: int = 64
    width: int = 8192
    layers: int = 16
    steps: int = 64
    chart_dim: int = 64
    params: int = 32_000_000


#: The limits in force.
LIMITS = Limits()


def _refuse(where: Path | str, key: str, value: object, why: str) -> ArtifactError:
    return ArtifactError(
        f"{where}: manifest.json {key} = {value!r} {why}; refusing the artifact before allocating anything"
    )


def _int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_depth(value: Any, where: Path | str, what: str = "manifest.json") -> None:
    """Refuse JSON nested deeper than ``LIMITS.json_depth`` (walked iteratively, no recursion).

    Raises:
        ArtifactError: too deep.
    """
    limit = LIMITS.json_depth
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list)):
            if d > limit:
                raise ArtifactError(
                    f"{where}: {what} is nested deeper than {limit} levels; this is not a lieskill "
                    "manifest; refusing it"
                )
            stack.extend((c, d + 1) for c in (v.values() if isinstance(v, dict) else v))


def _widths(spec: dict[str, Any], key: str, where: Path | str, min_len: int = 0) -> list[int]:
    ws = spec.get(key, [])
    if not isinstance(ws, list) or not all(_int(w) for w in ws):
        raise _refuse(where, f"network.field_spec.{key}", ws, "is not a list of integers")
    if not min_len <= len(ws) <= LIMITS.layers:
        raise _refuse(where, f"network.field_spec.{key}", ws, f"needs {min_len}–{LIMITS.layers} layers")
    for w in ws:
        if not 1 <= w <= LIMITS.width:
            raise _refuse(where, f"network.field_spec.{key}", ws, f"has a width outside 1–{LIMITS.width}")
    return [int(w) for w in ws]


def _mlp_params(dims: list[int]) -> int:
    return sum((a + 1) * b for a, b in itertools.pairwise(dims))


def estimated_params(
    m: int, hidden: list[int], prim_hidden: list[int], omega_hidden: list[int], rotation: bool = False
) -> int:
    """Parameters of ψ (m → hidden → m) and of the primitive's nets (m → widths → m), an upper bound.

    ``rotation``: the tanh primitive's turn network too, counted with m(m−1)/2 outputs (one
    block of all m coordinates): a block-diagonal turn has fewer, so the bound still holds.
    """
    out = _mlp_params([m, *hidden, m])
    if prim_hidden:
        out += 2 * _mlp_params([m, *prim_hidden, m])
        if rotation:
            out += _mlp_params([m, *prim_hidden, m * (m - 1) // 2])
    if omega_hidden:
        out += _mlp_params([m, *omega_hidden, m])
    return out


def _check_constraint(c: Any, m: int, where: Path | str) -> None:
    key = "network.field_spec.constraint"
    if not isinstance(c, dict) or not isinstance(c.get("kind", "poly"), str):
        raise _refuse(where, key, c, "is not a constraint object {kind, delta, box}")
    delta = c.get("delta", 5)
    if not _int(delta) or not 0 <= delta <= 64:
        raise _refuse(where, f"{key}.delta", delta, "is not an integer in 0–64")
    box = c.get("box")
    if box is None:
        return
    ok = isinstance(box, dict) and all(
        isinstance(box.get(k), list) and len(box[k]) <= m and all(_number(v) for v in box[k])
        for k in ("center", "half_width")
    )
    if not ok:
        raise _refuse(where, f"{key}.box", box, "is not {center, half_width} lists of numbers")


def check_field_spec(spec: Any, where: Path | str) -> None:
    """Bound a manifest's ``network.field_spec`` before the network is built.

    Checks types (layout blocks, integer widths and steps, finite numbers) and the
    sizes: chart dimension, layers, widths, Euler steps and the parameter count they
    imply (:func:`estimated_params`), each against :data:`LIMITS`.

    Raises:
        ArtifactError: naming the key, its value and the bound.
    """
    if not isinstance(spec, dict):
        raise _refuse(where, "network.field_spec", type(spec).__name__, "is not an object")
    layout = spec.get("layout")
    ok = isinstance(layout, list) and all(
        isinstance(b, list) and len(b) == 2 and b[0] in ("pos", "rot", "lin") and _int(b[1]) and b[1] >= 1
        for b in layout
    )
    if not ok or not layout:
        raise _refuse(where, "network.field_spec.layout", layout, "is not a list of [kind, size] blocks")
    m = sum(int(b[1]) for b in layout)
    if m > LIMITS.chart_dim:
        why = f"has {m} dims (at most {LIMITS.chart_dim})"
        raise _refuse(where, "network.field_spec.layout", layout, why)
    scale = spec.get("scale")
    if not isinstance(scale, list) or len(scale) != m or not all(_number(s) and s > 0 for s in scale):
        raise _refuse(where, "network.field_spec.scale", scale, f"is not {m} positive finite numbers")
    steps: Any = spec.get("steps")
    if not _int(steps) or not 1 <= steps <= LIMITS.steps:
        raise _refuse(where, "network.field_spec.steps", steps, f"is not an integer in 1–{LIMITS.steps}")
    hidden = _widths(spec, "hidden", where, min_len=1)
    prim = _widths(spec, "prim_hidden", where)
    omega = _widths(spec, "omega_hidden", where)
    for key in ("kappa", "lipschitz_share", "eps"):
        if key in spec and not _number(spec[key]):
            raise _refuse(where, f"network.field_spec.{key}", spec[key], "is not a finite number")
    for key in ("rate", "speed_bound"):
        if key in spec and not (_number(spec[key]) and spec[key] > 0):
            raise _refuse(where, f"network.field_spec.{key}", spec[key], "is not a positive finite number")
    ramp = spec.get("start_ramp", 0.0)
    if not (_number(ramp) and 0.0 <= ramp <= MAX_START_RAMP_S):
        why = f"is not a start ramp time in 0–{MAX_START_RAMP_S:g} s"
        raise _refuse(where, "network.field_spec.start_ramp", ramp, why)
    for key in ("activation", "primitive", "prim_activation"):
        if key in spec and not isinstance(spec[key], str):
            raise _refuse(where, f"network.field_spec.{key}", spec[key], "is not a name")
    rotation = spec.get("rotation", False)
    if not isinstance(rotation, bool):
        raise _refuse(where, "network.field_spec.rotation", rotation, "is not true or false")
    if "plane" in spec and not (spec["plane"] is None or isinstance(spec["plane"], dict)):
        raise _refuse(where, "network.field_spec.plane", spec["plane"], "is not an object")
    _check_constraint(spec.get("constraint", {"kind": "poly", "delta": 5, "box": None}), m, where)
    n = estimated_params(m, hidden, prim if spec.get("primitive") != "linear" else [], omega, rotation)
    if n > LIMITS.params:
        why = f"implies {n} parameters (at most {LIMITS.params})"
        raise _refuse(where, "network.field_spec", f"hidden {hidden}", why)


def check_tensors(tensors: Any, where: Path | str) -> dict[str, list[int]]:
    """Bound a manifest's ``network.tensors`` (name → shape); the checked table.

    Raises:
        ArtifactError: not a table of integer shapes, or more than ``LIMITS.params`` numbers.
    """
    if not isinstance(tensors, dict) or not tensors:
        raise _refuse(where, "network.tensors", type(tensors).__name__, "is not a table of tensor shapes")
    total = 0
    out: dict[str, list[int]] = {}
    for name, shape in tensors.items():
        if not isinstance(shape, list) or len(shape) > 8 or not all(_int(d) and d >= 0 for d in shape):
            raise _refuse(where, f"network.tensors.{name}", shape, "is not a shape (non-negative integers)")
        total += math.prod(shape)
        if total > LIMITS.params:
            raise _refuse(where, "network.tensors", f"{name} {shape}", f"exceeds {LIMITS.params} parameters")
        out[str(name)] = [int(d) for d in shape]
    return out
