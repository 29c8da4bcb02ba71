"""The defaults an artifact's report gives a simulation: its push and perturbation sizes and push time.

An artifact with a report (``report/metrics.json``; a task's, its first skill's) says how
far its evaluation pushed the skill (a fraction of the demos' extent, and a rotation) and
when; ``lieskill sim`` pushes and perturbs by the same amounts unless told otherwise.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from typing import Any

from lieskill.sim.options import SimOptions

__all__ = ["report_defaults", "with_report_defaults"]


def _report_json(files: dict[str, bytes], prefix: str) -> dict[str, Any] | None:
    raw = files.get(f"{prefix}report/metrics.json")
    if raw is None:
        return None
    try:
        rep = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    return rep if isinstance(rep, dict) else None


def _num(d: Any, *path: str) -> float | None:
    for k in path:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d):
        return None
    return float(d)


def _report_prefix(manifest: dict[str, Any]) -> str | None:
    """Where the report is in the artifact's files: ``""``, a task's first skill's folder, or None."""
    if manifest.get("kind") != "task":
        return ""
    skills = manifest.get("skills")
    first = skills[0] if isinstance(skills, list) and skills else None
    name = first.get("name") if isinstance(first, dict) else None
    return f"skills/{name}/" if isinstance(name, str) else None


def report_defaults(files: dict[str, bytes], manifest: dict[str, Any]) -> dict[str, float]:
    """The push and perturbation sizes and the push time of an artifact's report (those it has).

    For a task, its first skill's report. Keys: ``push_m``, ``push_rad``, ``push_s``,
    ``perturb_m``, ``perturb_rad``.

    Args:
        files: the artifact's files (:attr:`lieskill.runtime.ArtifactFiles.files`).
        manifest: its manifest.

    Returns:
        The figures the report has (an artifact without a report: none).
    """
    prefix = _report_prefix(manifest)
    rep = None if prefix is None else _report_json(files, prefix)
    if rep is None:
        return {}
    out: dict[str, float] = {}
    extent = _num(rep, "checks", "pos_extent_m")
    for key, frac in (("push_m", "push_pos_frac"), ("perturb_m", "perturb_pos_frac")):
        f = _num(rep, "settings", frac)
        if extent is not None and f is not None and extent * f > 0:
            out[key] = extent * f
    for key, name in (("push_rad", "push_rot_rad"), ("perturb_rad", "perturb_rot_rad")):
        v = _num(rep, "settings", name)
        if v is not None and v > 0:
            out[key] = v
    step, dt = _num(rep, "checks", "push_step"), _num(rep, "provenance", "dt")
    if step is not None and dt is not None and step * dt > 0:
        out["push_s"] = step * dt
    return out


def with_report_defaults(options: SimOptions, defaults: dict[str, float]) -> SimOptions:
    """``options`` with the report's figures (:func:`report_defaults`) where it has them.

    The report gives the default push time (``PushSpec.default_s``), the default push's
    size (``push_m``, ``push_rad``) and the perturbed start's (``perturb_m``, ``perturb_rad``);
    a figure the report lacks keeps the option's own value.
    """
    spec = replace(
        options.pushes,
        default_s=defaults.get("push_s", options.pushes.default_s),
        push_m=defaults.get("push_m", options.pushes.push_m),
        push_rad=defaults.get("push_rad", options.pushes.push_rad),
    )
    return replace(
        options,
        pushes=spec,
        perturb_m=defaults.get("perturb_m", options.perturb_m),
        perturb_rad=defaults.get("perturb_rad", options.perturb_rad),
    )
