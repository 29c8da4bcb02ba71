"""Shared model factories for the skill tests: every primitive × constraint × group."""

from __future__ import annotations

import math
from typing import TypeVar

import pytest
import torch

from lieskill.lie import SE3, SO3, Rn, se3_rk
from lieskill.skill import FieldSpec, fit_cycle_plane, layout_for_group

M = TypeVar("M", bound=torch.nn.Module)

GROUPS = {
    "se3": lambda: SE3(),
    "se3_true": lambda: SE3(chart="se3"),
    "se3xr1": lambda: se3_rk(1),
    "so3": lambda: SO3(),
    "r2": lambda: Rn(2),
}
CONSTRAINTS = ["poly", "lieflows"]
PRIMITIVES = ["linear", "tanh", "limit_cycle"]


def circle_plane(group_name: str) -> dict[str, object]:
    """A cycle plane fitted from an ellipse of semi-axes (1.0, 0.6) in the xy plane."""
    t = torch.linspace(0, 2 * math.pi, 200, dtype=torch.float64)[:-1]
    pts = torch.stack([1.0 * torch.cos(t), 0.6 * torch.sin(t), torch.zeros_like(t)], -1)
    vel = torch.stack([-1.0 * torch.sin(t), 0.6 * torch.cos(t), torch.zeros_like(t)], -1)
    return fit_cycle_plane(pts, vel).to_dict()


# the rest of a test spec (the thesis' values; a FieldSpec has no defaults of its own)
SPEC_REST: dict[str, object] = {
    "activation": "relu",
    "steps": 5,
    "kappa": 0.95,
    "lipschitz_share": 0.8,
    "prim_activation": "relu",
    "eps": 0.05,
    "rate": 1.0,
    "speed_bound": 3.0,
    "start_ramp": 0.0,
}


def make_spec(
    group_name: str, constraint: str, primitive: str, hidden: tuple[int, ...] = (32, 32), **kw: object
) -> FieldSpec:
    group = GROUPS[group_name]()
    layout = layout_for_group(group)
    scale = []
    for b in layout.blocks:
        scale += [{"pos": 0.3, "rot": 1.0, "lin": 0.05}[b.kind]] * b.size
    plane = circle_plane(group_name) if primitive == "limit_cycle" else None
    d: dict[str, object] = {
        **SPEC_REST,
        "layout": layout.to_list(),
        "scale": scale,
        "constraint": {"kind": constraint, "delta": 3, "box": None},
        "hidden": list(hidden),
        "primitive": primitive,
        "prim_hidden": [16, 16],
        "omega_hidden": [16],
        "plane": plane,
        "rotation": primitive == "tanh",  # the default tanh primitive turns
        **kw,
    }
    return FieldSpec(**d)  # type: ignore[arg-type]


def variants() -> list[tuple[str, str, str]]:
    out = []
    for g in GROUPS:
        for c in CONSTRAINTS:
            for p in PRIMITIVES:
                if p == "limit_cycle" and g == "so3":
                    continue  # a cycle lives in a position block
                out.append((g, c, p))
    return out


def perturb(model: M, seed: int, scale: float = 5.0) -> M:
    """Push every weight far from its init: full Lipschitz budget, random gains, big biases."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            noise = torch.randn(p.shape, generator=gen, dtype=p.dtype)
            if "gain_scale_logit" in name:
                p.fill_(20.0)  # σ(c) → 1: the whole budget
            else:
                p.add_(scale * noise * (p.abs().mean() + 1.0))
    return model


@pytest.fixture(params=variants(), ids=lambda v: "-".join(v))
def variant(request: pytest.FixtureRequest) -> tuple[str, str, str]:
    return request.param  # type: ignore[no-any-return]
