"""Stability for any weights: untrained and perturbed models converge from 1000 random starts.

Point primitives reach x_H (position < 1e-3 m, rotation < 1e-3 rad, gripper < 1e-3);
limit cycles reach the cycle (latent orbital distance < 1e-3), within the stated
number of fixed steps.
"""

from __future__ import annotations

import math

import pytest
import torch

from conftest import GROUPS, make_spec, perturb
from lieskill.skill import GroupField, StableVectorField, layout_for_group

DT = 0.05  # RK4 steps of the continuous field (the guarantee is about the field)
MAX_STEPS = 2400  # at most 120 s of motion
CHECK = 20


def random_starts(group_name: str, target: torch.Tensor, n: int, seed: int) -> torch.Tensor:
    """Starts around the target: positions within ±0.5 m, any rotation up to 0.98π, gripper ±0.1."""
    g = GROUPS[group_name]()
    gen = torch.Generator().manual_seed(seed)
    v = torch.empty(n, g.dim, dtype=torch.float64)
    for b in layout_for_group(g).blocks:
        if b.kind == "rot":
            d = torch.randn(n, 3, generator=gen, dtype=torch.float64)
            d = d / d.norm(dim=-1, keepdim=True)
            v[:, b.slice] = d * (0.98 * math.pi * torch.rand(n, 1, generator=gen, dtype=torch.float64))
        elif b.kind == "pos":
            v[:, b.slice] = torch.rand(n, b.size, generator=gen, dtype=torch.float64) - 0.5
        else:
            v[:, b.slice] = 0.2 * torch.rand(n, b.size, generator=gen, dtype=torch.float64) - 0.1
    return g.exp_at(v, target.expand(n, -1))


def make_target(group_name: str) -> torch.Tensor:
    gen = torch.Generator().manual_seed(11)
    return GROUPS[group_name]().random((), generator=gen)


def randomise_speed_nets(model: StableVectorField, seed: int) -> None:
    """Untrained but not trivial: give the β/ω/γ nets' zero-initialised last layers random weights."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for _name, p in model.primitive.named_parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=gen, dtype=p.dtype))


def errors(model: StableVectorField, y: torch.Tensor, cycle: bool) -> torch.Tensor:
    if cycle:
        return model.lyapunov(y)
    return torch.stack([y[:, b.slice].norm(dim=-1) for b in model.layout.blocks], -1).amax(-1)


CASES = [("se3xr1", c, p, False) for c in ["poly", "lieflows"] for p in ["linear", "tanh", "limit_cycle"]]
CASES += [("se3xr1", c, p, True) for c in ["poly", "lieflows"] for p in ["tanh", "limit_cycle"]]
CASES += [
    ("se3_true", "poly", "tanh", False),
    ("so3", "poly", "tanh", True),
    ("r2", "poly", "limit_cycle", True),
]


@pytest.mark.slow
@pytest.mark.parametrize(("group_name", "constraint", "primitive", "perturbed"), CASES)
def test_converges_from_random_starts(
    group_name: str, constraint: str, primitive: str, perturbed: bool
) -> None:
    torch.manual_seed(0)
    cycle = primitive == "limit_cycle"
    # A ReLU ψ makes the chart field only piecewise smooth: a fixed-step integrator then
    # has an O(Δt) bias on an orbit that crosses kinks forever (≈1e-3 here); the
    # guarantee is about the continuous field, so the cycles use a smooth activation.
    act = "elu" if cycle else "relu"
    model = StableVectorField(make_spec(group_name, constraint, primitive, hidden=(16, 16), activation=act))
    randomise_speed_nets(model, seed=4)
    if perturbed:  # the flow pushed far beyond where an unconstrained map folds
        perturb(model.flow, seed=21, scale=3.0)
    target = make_target(group_name)
    field = GroupField(GROUPS[group_name](), target.float(), model)
    starts = random_starts(group_name, target, 1000, seed=5).float()
    with torch.no_grad():
        y0 = field.chart(starts)
        x = starts
        for step in range(1, MAX_STEPS + 1):
            x = field.step(x, DT, integrator="rk4")
            if step % CHECK == 0 and errors(model, field.chart(x), cycle).max() < 1e-3:
                break
        y = field.chart(x)
        err = errors(model, y, cycle)
        assert err.max() < 1e-3, f"max error {err.max():.2e} after {MAX_STEPS} steps of {DT} s"
        if not cycle:
            assert torch.all(model.lyapunov(y) < model.lyapunov(y0))


@pytest.mark.parametrize("mode", ["open_loop", "reactive"])
def test_euler_control_law_converges(mode: str) -> None:
    """The thesis control law (Euler, eq. 3.20/3.21) at 50 Hz reaches the target too."""
    torch.manual_seed(0)
    model = StableVectorField(make_spec("se3xr1", "poly", "tanh", hidden=(32, 32))).double()
    target = make_target("se3xr1")
    field = GroupField(GROUPS["se3xr1"](), target, model)
    starts = random_starts("se3xr1", target, 200, seed=6)
    res = field.rollout(starts, dt=0.02, steps=1500, mode=mode)  # type: ignore[arg-type]
    assert res.desired.shape == (1501, 200, 8)
    assert errors(model, field.chart(res.desired[-1]), False).max() < 1e-3
