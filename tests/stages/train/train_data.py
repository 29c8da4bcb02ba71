"""Small synthetic skills for the train stage tests (imported by name, like ingest_writers)."""

from __future__ import annotations

import numpy as np
import torch

from lieskill.skill import FieldSpec, StableVectorField
from lieskill.stages.skilldata import SkillData


def r2_skill(n_demos: int = 6, n: int = 60, seed: int = 0) -> SkillData:
    """Point-to-point demos on R² spiralling into the origin (analytic velocities)."""
    rng = np.random.default_rng(seed)
    states, vels = [], []
    t = np.linspace(0.0, 4.0, n)
    A = np.array([[-1.0, -2.0], [2.0, -1.0]])
    for d in range(n_demos):
        y0 = rng.uniform(-0.3, 0.3, 2) + np.array([0.3, 0.0]) * (1 if d % 2 else -1)
        # y(t) = exp(A t) y0 for the rotating, contracting linear system
        ys = np.stack([_expm(A * ti) @ y0 for ti in t])
        states.append(ys)
        vels.append(ys @ A.T)
    return SkillData.from_demos("reach", "r2", np.zeros(2), states, vels, float(t[1] - t[0]))


def _expm(M: np.ndarray) -> np.ndarray:
    from scipy.linalg import expm

    return np.asarray(expm(M))


def r2_field(primitive: str = "tanh", rate: float = 1.0, seed: int = 0) -> StableVectorField:
    """A small R² field with non-trivial weights (init plus noise), in eval mode."""
    torch.manual_seed(seed)
    spec = FieldSpec(
        layout=[["pos", 2]],
        scale=[0.5, 0.5],
        constraint={"kind": "lieflows", "delta": 5, "box": None},
        hidden=[16, 16],
        activation="tanh",
        steps=3,
        kappa=0.95,
        lipschitz_share=0.8,
        primitive=primitive,
        prim_hidden=[8],
        prim_activation="relu",
        omega_hidden=[8],
        eps=0.05,
        plane=None,
        rate=rate,
        speed_bound=3.0,
        start_ramp=0.0,
        rotation=True,
    )
    net = StableVectorField(spec)
    with torch.no_grad():  # a non-trivial flow and speed field
        for p in net.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return net.eval()
