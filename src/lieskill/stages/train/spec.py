"""From a skill's data and its model configuration to a :class:`~lieskill.skill.FieldSpec`.

The field works on normalised chart coordinates û = ŷ / scale (DESIGN "The method" 1–3,
thesis Algorithm 1 normalises the data the same way), blockwise:

- positions (``pos``): ``length_scale`` metres, or *auto*: a quarter of the 90th percentile of
  the samples' L1 distance ‖ŷ_pos‖₁ from the target (a percentile, not the maximum, so that
  one far start does not shrink everything else). A quarter, because the flow's Lipschitz
  budget acts on normalised coordinates: the data then span a few units, so the flow can
  bend a path on a quarter of its extent, and the tanh primitive saturates beyond one
  unit, so the untrained field moves at a constant pace far out and closes in near the
  target, as demonstrators do. (The LASA benchmark found 10 mm, about a fifth, best among
  5–35 mm with a hand-set ε; here, at equal settings otherwise, a quarter of the 90th
  percentile gave GShape / Sshape DTW 12.2 / 7.7 mm per sample where the whole gave
  17.6 / 11.0 mm.) The poly constraint's pin (thesis eq. 4.4) ramps within that unit.
- rotations (``rot``): 1 — the constraint's π boundary needs radians.
- extra dims (``lin``, gripper): ``gripper_scale``, or *auto*: each dim's range
  (max − min over the samples; 1 when the dim is constant).

Limit cycles: the plane, semi-axes and direction come from
:func:`~lieskill.skill.fit_cycle_plane` on the normalised positions of the last
``primitive.plane_fit_tail`` share (default half) of every demonstration: there the
demonstrations run on the cycle, while their approaches would tilt the principal axes
towards the approach directions. A :class:`~lieskill.schemas.skill.PlaneConfig`
overrides the fit (its radii in metres, centred at the target).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from lieskill.errors import ConfigError, ModelError, TrainingError
from lieskill.lie import LieGroup, group_from_spec
from lieskill.schemas.skill import ModelConfig, PlaneConfig
from lieskill.skill import ChartLayout, CyclePlane, FieldSpec, fit_cycle_plane, layout_for_group
from lieskill.skill.cycles import loop_period
from lieskill.skill.flow import LIPSCHITZ_SHARE
from lieskill.stages.skilldata import SkillData

__all__ = ["build_field_spec", "check_data", "field_spec", "resolve_group", "turns"]

AUTO_POSITION_PERCENTILE = 90.0
AUTO_POSITION_FRACTION = 0.25
"""*auto* length scale: this share of the 90th percentile of ‖ŷ_pos‖₁ (see the module docstring)."""
_MIN_LENGTH = 1e-4  # m: below this the demos do not move


def resolve_group(data: SkillData, model: ModelConfig) -> LieGroup:
    """The data's group, checked against the model configuration.

    Raises:
        ConfigError: if the group name is unknown or disagrees with ``model.group``/``model.chart``.
    """
    name = data.group.strip().lower()
    se3_based = name.startswith("se3")
    try:
        group = group_from_spec(name, chart=data.chart) if se3_based else group_from_spec(name)
    except ValueError as exc:
        raise ConfigError(f"skill {data.name!r}: unknown group {data.group!r} ({exc})") from exc
    want = model.group
    ok = name == want or (want == "se3xr" and name.startswith("se3xr"))
    if not ok:
        raise ConfigError(
            f"skill {data.name!r}: model.group is {want!r} but the skill data is on "
            f"{data.group!r}; "
            "set model.group to the segment stage's group"
        )
    if se3_based and data.chart != model.chart:
        raise ConfigError(
            f"skill {data.name!r}: model.chart is {model.chart!r} but the skill data uses chart "
            f"{data.chart!r}; set model.chart accordingly"
        )
    return group


def check_data(data: SkillData, layout: ChartLayout) -> None:
    """Reject data that cannot be trained on (empty, wrong shapes, non-finite values).

    Raises:
        TrainingError: naming the bad array, its first bad sample and demo.
    """
    m = layout.dim
    n = int(data.states.shape[0]) if data.states.ndim == 2 else 0
    if n == 0 or data.states.size == 0:
        raise TrainingError(f"skill {data.name!r} has no training samples; check its segments")
    for key in ("states", "velocities"):
        arr = getattr(data, key)
        if arr.ndim != 2 or arr.shape != (n, m):
            raise TrainingError(
                f"skill {data.name!r}: {key} must have shape ({n}, {m}) for group {data.group!r}, "
                f"got {tuple(arr.shape)}"
            )
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            demo = _demo_name(data, i)
            raise TrainingError(
                f"skill {data.name!r}: {int(bad.sum())} samples have non-finite {key} "
                f"(first: sample {i}, demo {demo!r}, value {arr[i].tolist()}); "
                "re-run prepare/segment"
            )
    if data.demo_index.shape != (n,):
        raise TrainingError(
            f"skill {data.name!r}: demo_index must have shape ({n},), got {data.demo_index.shape}"
        )
    if n and (int(data.demo_index.min()) < 0 or int(data.demo_index.max()) >= len(data.demo_names)):
        raise TrainingError(
            f"skill {data.name!r}: demo_index outside 0..{len(data.demo_names) - 1} "
            f"(values {int(data.demo_index.min())}..{int(data.demo_index.max())})"
        )


def _demo_name(data: SkillData, i: int) -> str:
    try:
        return data.demo_names[int(data.demo_index[i])]
    except (IndexError, ValueError):
        return "?"


def _position_scale(y: NDArray[np.float64], model: ModelConfig, name: str) -> float:
    if model.length_scale != "auto":
        return float(model.length_scale)
    s = AUTO_POSITION_FRACTION * float(np.percentile(np.abs(y).sum(axis=1), AUTO_POSITION_PERCENTILE))
    if not math.isfinite(s) or s < _MIN_LENGTH:
        raise TrainingError(
            f"skill {name!r}: the demos stay within {s:.3g} m of the target, too little to learn a "
            "field from; set model.length_scale or check the segments"
        )
    return s


def _lin_scales(y: NDArray[np.float64], model: ModelConfig) -> list[float]:
    if model.gripper_scale != "auto":
        return [float(model.gripper_scale)] * y.shape[1]
    ptp = np.ptp(y, axis=0)
    return [float(v) if v > 1e-9 else 1.0 for v in ptp]


def compute_scale(data: SkillData, layout: ChartLayout, model: ModelConfig) -> list[float]:
    """Per chart dim, the unit of the normalised coordinates (see the module docstring)."""
    scale: list[float] = []
    for b in layout.blocks:
        y = np.asarray(data.states[:, b.slice], dtype=np.float64)
        if b.kind == "pos":
            scale += [_position_scale(y, model, data.name)] * b.size
        elif b.kind == "rot":
            scale += [1.0] * b.size
        else:
            scale += _lin_scales(y, model)
    return scale


def _plane_from_config(cfg: PlaneConfig, length: float) -> CyclePlane:
    e1 = np.asarray(cfg.major_axis, dtype=np.float64)
    e2 = np.asarray(cfg.minor_axis, dtype=np.float64)
    n1 = float(np.linalg.norm(e1))
    if n1 < 1e-12:
        raise ConfigError(
            f"model.primitive.plane.major_axis must be non-zero, got {cfg.major_axis}"
        )
    e1 = e1 / n1
    e2 = e2 - e1 * float(e1 @ e2)  # orthogonalise
    n2 = float(np.linalg.norm(e2))
    if n2 < 1e-9:
        raise ConfigError(
            f"model.primitive.plane.minor_axis {cfg.minor_axis} is parallel to "
            f"major_axis {cfg.major_axis}"
        )
    e2 = e2 / n2
    n = np.cross(e1, e2)
    if min(cfg.radii) <= 0:
        raise ConfigError(f"model.primitive.plane.radii must be > 0, got {cfg.radii}")
    rows = tuple((float(r[0]), float(r[1]), float(r[2])) for r in (e1, e2, n))
    return CyclePlane(
        rows, (cfg.radii[0] / length, cfg.radii[1] / length), (0.0, 0.0, 0.0), int(cfg.direction)
    )


def fit_plane(data: SkillData, layout: ChartLayout, scale: list[float], tail: float) -> CyclePlane:
    """Fit the cycle plane on the normalised positions of each demo's last ``tail`` share."""
    pos = layout.first("pos")
    if pos is None:
        raise ConfigError(
            f"skill {data.name!r}: a limit_cycle primitive needs a position block "
            f"(group {data.group!r})"
        )
    s = np.asarray(scale[pos.slice], dtype=np.float64)
    idx = [sl[math.floor(len(sl) * (1.0 - tail)) :] for sl in data.demo_slices() if len(sl)]
    sel = np.concatenate(idx) if idx else np.zeros(0, dtype=np.int64)
    p = data.states[sel, pos.slice] / s
    v = data.velocities[sel, pos.slice] / s
    if pos.size == 2:
        p = np.concatenate([p, np.zeros((len(p), 1))], 1)
        v = np.concatenate([v, np.zeros((len(v), 1))], 1)
    try:
        return fit_cycle_plane(torch.from_numpy(p[:, :3].copy()), torch.from_numpy(v[:, :3].copy()))
    except ModelError as exc:  # too few points, collinear
        raise TrainingError(
            f"skill {data.name!r}: cannot fit the cycle plane ({exc}); give model.primitive.plane"
        ) from exc


def _plane_coords(
    data: SkillData, layout: ChartLayout, scale: list[float], cp: CyclePlane, tail: float
) -> list[NDArray[np.float64]]:
    """Each demo's last ``tail`` share in the cycle plane's (u, v) coordinates about the target."""
    pos = layout.first("pos")
    assert pos is not None
    s = np.asarray(scale[pos.slice], dtype=np.float64)
    axes = np.asarray(cp.axes, dtype=np.float64)[:2, : pos.size]
    out = []
    for sl in data.demo_slices():
        if len(sl) < 3:
            continue
        tail_idx = sl[math.floor(len(sl) * (1.0 - tail)) :]
        p = data.states[tail_idx, pos.slice] / s
        out.append(p[:, : axes.shape[1]] @ axes.T)
    return out


def time_scale(
    data: SkillData,
    model: ModelConfig,
    scale: list[float],
    plane_loops: list[NDArray[np.float64]] | None,
) -> float:
    """The primitive's time unit (s): ``model.time_scale``, or from the demos.

    Point attractors: the inverse of the rate at which the demos close in on the
    target, the median over the samples of ``‖û̇‖ / ‖tanh(û)‖`` (normalised chart
    coordinates, samples within 5 % of a length scale of the target left out): the
    untrained tanh primitive, ż = −rate·tanh(z) with β ≈ 1, then moves at the demos' own
    pace, and the speed networks' range e^{±b} is centred on it. (The demos' duration is
    not that unit: humans close in 2–8× faster than one over the duration.) The median
    duration when no sample qualifies. Limit cycles: the demos' median period (time per
    turn about the target in the cycle plane, :func:`loop_period`) over 2π, so that the
    untrained angular speed is one turn per demonstrated period; the median duration
    over 2π when no demo turns half a revolution.
    """
    if model.time_scale != "auto":
        return float(model.time_scale)
    lengths = [len(sl) for sl in data.demo_slices() if len(sl)]
    duration = max(float(np.median(lengths)) * data.dt, data.dt) if lengths else 1.0
    if plane_loops is None:
        s = np.asarray(scale, dtype=np.float64)
        u = data.states / s
        near = np.linalg.norm(u, axis=1)
        keep = near > 0.05
        if not keep.any():
            return duration
        speed = np.linalg.norm(data.velocities[keep] / s, axis=1)
        rate = float(np.median(speed / np.linalg.norm(np.tanh(u[keep]), axis=1)))
        if not math.isfinite(rate) or rate <= 0:
            return duration
        return 1.0 / rate
    periods = [p for p in (loop_period(lp, (0.0, 0.0), data.dt) for lp in plane_loops) if p is not None]
    period = float(np.median(periods)) if periods else duration
    return period / (2 * math.pi)


def turns(model: ModelConfig, layout: ChartLayout) -> bool:
    """Whether the tanh primitive gets its latent turn (:class:`~lieskill.skill.primitives.TanhPrimitive`).

    ``primitive.rotation: auto`` (the default) turns where the chart is one block (Rⁿ, SO(3)):
    there it took LASA's GShape from 3.45× to 0.98× the demos' spread and SO(3)'s means from
    0.21 / 0.12 / 0.24 to 0.15 / 0.07 / 0.15 rad. On SE(3) and SE(3)×R charts (a position and
    a rotation block, a gripper) the measured runs were mixed (the door's grasp path better,
    its arrival and approach end worse; pouring's held-out DTW 0.068 m against 0.054 m), so
    ``auto`` leaves them without; ``true`` / ``false`` decide it for any chart.
    """
    prim = model.primitive
    if prim.kind != "tanh":
        return False
    if prim.rotation == "auto":
        return len(layout.blocks) == 1
    return bool(prim.rotation)


def field_spec(
    model: ModelConfig,
    layout: ChartLayout,
    scale: list[float],
    *,
    rate: float = 1.0,
    plane: dict[str, Any] | None = None,
    box: dict[str, Any] | None = None,
) -> FieldSpec:
    """The one translation of the model configuration into a :class:`~lieskill.skill.FieldSpec`.

    Every model choice (constraint, ψ, the primitive's networks, ε, the speed bound, a
    fixed start ramp) is read from ``model``, so the configuration's defaults are the
    only ones; what comes from the data is passed in: the chart ``layout``, the
    normalisation ``scale``, the primitive ``rate`` (1/time scale), the cycle ``plane``
    and the constraint's ``box`` in normalised units. ``start_ramp: auto`` gives 0 here:
    training fits it afterwards (:func:`~lieskill.stages.train.ramp.fit_start_ramp`).
    """
    prim = model.primitive
    return FieldSpec(
        layout=layout.to_list(),
        scale=list(scale),
        constraint={"kind": model.constraint.kind, "delta": model.constraint.delta, "box": box},
        hidden=list(model.flow.hidden),
        activation=model.flow.activation,
        steps=model.flow.steps,
        kappa=model.flow.kappa,
        lipschitz_share=LIPSCHITZ_SHARE,
        primitive=prim.kind,
        prim_hidden=list(prim.hidden),
        prim_activation=prim.activation,
        omega_hidden=list(prim.omega_hidden),
        eps=prim.eps,
        plane=plane,
        rate=rate,
        speed_bound=prim.speed_bound,
        start_ramp=0.0 if model.start_ramp == "auto" else float(model.start_ramp),
        rotation=turns(model, layout),
    )


def build_field_spec_with_warnings(
    data: SkillData, model: ModelConfig
) -> tuple[FieldSpec, list[str]]:
    """:func:`build_field_spec` plus the warnings it found (e.g. target off the cycle centre)."""
    group = resolve_group(data, model)
    layout = layout_for_group(group)
    check_data(data, layout)
    scale = compute_scale(data, layout, model)
    warnings: list[str] = []
    pos = layout.first("pos")
    length = scale[pos.start] if pos is not None else 1.0
    box = None
    if model.constraint.box is not None:
        if pos is None or pos.size != 3:
            raise ConfigError(
                f"model.constraint.box needs a 3-d position block, group {data.group!r} has none"
            )
        box = {
            "center": [c / length for c in model.constraint.box.center],
            "half_width": [w / length for w in model.constraint.box.half_width],
        }
    plane = None
    prim = model.primitive
    if prim.kind == "limit_cycle":
        if isinstance(prim.plane, PlaneConfig):
            cp = _plane_from_config(prim.plane, length)
        else:
            cp = fit_plane(data, layout, scale, prim.plane_fit_tail)
            off = math.sqrt(sum(c * c for c in cp.center))
            if off > 0.25 * min(cp.radii):
                warnings.append(
                    f"skill {data.name!r}: the target is {off * length:.3g} m from the fitted "
                    f"cycle centre (semi-axes {cp.radii[0] * length:.3g}, "
                    f"{cp.radii[1] * length:.3g} m); the latent cycle "
                    "is centred at the target, so place the target at the cycle centre"
                )
        plane = cp.to_dict()
        tscale = time_scale(data, model, scale, _plane_coords(data, layout, scale, cp, prim.plane_fit_tail))
    else:
        tscale = time_scale(data, model, scale, None)
    spec = field_spec(model, layout, scale, rate=1.0 / tscale, plane=plane, box=box)
    return spec, warnings


def build_field_spec(data: SkillData, model: ModelConfig) -> FieldSpec:
    """The field spec of a skill: layout from its group, normalisation, constraint, plane.

    Args:
        data: the skill's training data (chart coordinates at its target).
        model: the model configuration.

    Returns:
        A :class:`~lieskill.skill.FieldSpec` (plain data).

    Raises:
        ConfigError: unknown group or a configuration that does not fit the data.
        TrainingError: empty or non-finite data, or a cycle plane that cannot be fitted.
    """
    return build_field_spec_with_warnings(data, model)[0]
