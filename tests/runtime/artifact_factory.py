"""Tiny trained and packaged skills for the runtime, package and artifact CLI tests.

Imported by name (like ``train_data``); tests outside ``tests/runtime`` put this
folder on ``sys.path`` first.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from lieskill.lie import group_from_spec
from lieskill.schemas.skill import FlowConfig, ModelConfig, PrimitiveConfig, TrainConfig
from lieskill.stages.package import package_skill
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import train_skill

TARGET = np.array([0.5, 0.1, 0.3, 0.0, 0.0, 0.0, 1.0])


def quat_z(angle: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)])


def se3_skill_data(
    name: str = "reach",
    target: np.ndarray = TARGET,
    gripper: float | None = None,
    n_demos: int = 4,
    n: int = 40,
    seed: int = 0,
) -> SkillData:
    """Demos decaying exponentially to ``target`` in the decoupled chart (SE3 or SE3×R)."""
    rng = np.random.default_rng(seed)
    k = 0 if gripper is None else 1
    group = group_from_spec("se3xr1" if k else "se3", chart="decoupled")
    x_h = np.concatenate([target, [gripper]]) if k else np.asarray(target, dtype=np.float64)
    t = np.linspace(0.0, 4.0, n)
    states, vels = [], []
    for _ in range(n_demos):
        y0 = np.concatenate(
            [rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.03, 0.03, k)]
        )
        ys = np.exp(-t)[:, None] * y0[None, :]
        states.append(ys)
        vels.append(-ys)
    # one exp_at over all samples (as before), then split back into the equal-length demos
    xs = group.exp_at(torch.from_numpy(np.concatenate(states)), torch.from_numpy(x_h)).numpy()
    per_demo = np.split(xs, n_demos)
    return SkillData.from_demos(
        name,
        group.name,
        x_h,
        states,
        vels,
        float(t[1] - t[0]),
        poses=[x[:, :7] for x in per_demo],
        gripper=[x[:, 7:] for x in per_demo] if k else None,
    )


def tiny_configs(group: str = "se3", primitive: str = "tanh") -> tuple[ModelConfig, TrainConfig]:
    model = ModelConfig(
        group=group,  # type: ignore[arg-type]
        flow=FlowConfig(hidden=[16, 16], steps=2),
        primitive=PrimitiveConfig(kind=primitive, hidden=[8]),  # type: ignore[arg-type]
    )
    train = TrainConfig(
        epochs=3, batch_size=64, lr=1e-2, threads=1, checkpoint_every=10, epoch_samples=None, candidates=[]
    )
    return model, train


def trained(tmp: Path, data: SkillData, primitive: str = "tanh") -> Path:
    """Train ``data`` with tiny settings into ``tmp/skills/<name>``."""
    model, train = tiny_configs("se3xr" if data.group.startswith("se3xr") else data.group, primitive)
    out = tmp / "skills" / data.name
    train_skill(data, model, train, out)
    return out


def packaged(tmp: Path, data: SkillData, primitive: str = "tanh", **kw: object) -> Path:
    """Train and package ``data``; returns the artifact folder ``tmp/artifacts/<name>``."""
    train_dir = trained(tmp, data, primitive)
    return package_skill(train_dir, data, tmp / "artifacts", **kw)  # type: ignore[arg-type]


def r2_skill_data(n_demos: int = 4, n: int = 40, seed: int = 0) -> SkillData:
    """Demos on R² spiralling into the target (2, -1)."""
    rng = np.random.default_rng(seed)
    A = np.array([[-1.0, -2.0], [2.0, -1.0]])
    t = np.linspace(0.0, 3.0, n)
    states, vels = [], []
    for _ in range(n_demos):
        y = rng.uniform(-0.5, 0.5, 2)
        ys = [y]
        for _ in range(n - 1):
            y = y + (t[1] - t[0]) * (A @ y)
            ys.append(y)
        arr = np.stack(ys)
        states.append(arr)
        vels.append(arr @ A.T)
    return SkillData.from_demos("plane", "r2", np.array([2.0, -1.0]), states, vels, float(t[1] - t[0]))
