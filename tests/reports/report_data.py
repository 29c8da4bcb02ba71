"""Small synthetic skills and tiny trained runs for the report tests (imported by name)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lieskill.schemas.skill import FlowConfig, ModelConfig, PrimitiveConfig, TrainConfig
from lieskill.stages.skilldata import SkillData


def se3_skill(n_demos: int = 4, n: int = 30, seed: int = 0, name: str = "reach") -> SkillData:
    """Point-to-point SE3 demos decaying exponentially to the identity target (decoupled chart)."""
    rng = np.random.default_rng(seed)
    dt = 0.1
    t = np.arange(n) * dt
    states, vels, poses, idx, frames = [], [], [], [], []
    for d in range(n_demos):
        y0 = np.r_[rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.4, 0.4, 3)]
        decay = np.exp(-0.8 * t)[:, None]
        ys = decay * y0
        states.append(ys)
        vels.append(-0.8 * ys)
        q = Rotation.from_rotvec(ys[:, 3:]).as_quat()  # xyzw
        poses.append(np.concatenate([ys[:, :3], q], 1))
        idx.append(np.full(n, d))
        frames.append(np.arange(n))
    N = n * n_demos
    return SkillData(
        name=name,
        group="se3",
        chart="decoupled",
        target=np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
        states=np.concatenate(states),
        velocities=np.concatenate(vels),
        poses=np.concatenate(poses),
        gripper=np.zeros((N, 0)),
        demo_index=np.concatenate(idx).astype(np.int64),
        frame_index=np.concatenate(frames).astype(np.int64),
        demo_names=[f"demo_{d}" for d in range(n_demos)],
        dt=dt,
        extra={"conflicts": 0, "bounds": {f"demo_{d}": [5, 5 + n] for d in range(n_demos)}, "fps": 10},
    )


def train_tiny(
    data: SkillData, out: Path, epochs: int = 3, candidates: list[dict[str, float]] | None = None
) -> Path:
    """Train a tiny field on the data (a few seconds) and return its train folder.

    ``candidates``: model selection's overrides (default: none, one model).
    """
    from lieskill.stages.train import train_skill

    model = ModelConfig(
        group="se3",
        flow=FlowConfig(hidden=[16, 16], steps=2),
        primitive=PrimitiveConfig(kind="tanh", hidden=[8]),
    )
    train = TrainConfig(
        epochs=epochs, batch_size=64, lr=1e-2, patience=50, checkpoint_every=5, threads=1,
        epoch_samples=None, candidates=candidates or [],
    )
    train_skill(data, model, train, out)
    return out


def r2_cycle_skill(n_demos: int = 3, n: int = 120, seed: int = 0) -> SkillData:
    """Planar demos spiralling onto a 0.1 m circle about the target (period 2 s)."""
    rng = np.random.default_rng(seed)
    dt = 0.05
    t = np.arange(n) * dt
    w = np.pi
    states, vels = [], []
    for _ in range(n_demos):
        r0, ph0 = rng.uniform(0.03, 0.2), rng.uniform(0, 2 * np.pi)
        r = 0.1 + (r0 - 0.1) * np.exp(-2.0 * t)
        rd = -2.0 * (r0 - 0.1) * np.exp(-2.0 * t)
        ph = ph0 + w * t
        ys = np.stack([r * np.cos(ph), r * np.sin(ph)], 1)
        vs = np.stack([rd * np.cos(ph) - r * w * np.sin(ph), rd * np.sin(ph) + r * w * np.cos(ph)], 1)
        states.append(ys)
        vels.append(vs)
    return SkillData.from_demos("circle", "r2", np.zeros(2), states, vels, dt)


def train_tiny_cycle(data: SkillData, out: Path, epochs: int = 3) -> Path:
    """Train a tiny limit-cycle field on planar data."""
    from lieskill.stages.train import train_skill

    model = ModelConfig(
        group="r2",
        flow=FlowConfig(hidden=[16, 16], steps=2),
        primitive=PrimitiveConfig(kind="limit_cycle", hidden=[8], omega_hidden=[8]),
    )
    train = TrainConfig(
        epochs=epochs, batch_size=64, lr=1e-2, patience=50, checkpoint_every=5, threads=1,
        epoch_samples=None, candidates=[],
    )
    train_skill(data, model, train, out)
    return out


def group_skill(group: str, cycle: bool, n_demos: int = 3, n: int = 60, seed: int = 0) -> SkillData:
    """Demos on any group, in chart coordinates at the target: decaying to it, or spiralling onto a cycle.

    The position block (if any) spirals onto a 0.1 m circle about the target (period 2 s) for
    a limit cycle and decays to the target otherwise; rotation and gripper dims decay.
    """
    rng = np.random.default_rng(seed)
    dt = 0.05
    t = np.arange(n) * dt
    pos = {"se3": 3, "se3xr1": 3, "so3": 0, "r2": 2, "r3": 3}[group]
    rot = 3 if group in ("se3", "se3xr1", "so3") else 0
    grip = 1 if group == "se3xr1" else 0
    target = {"se3": [0, 0, 0, 0, 0, 0, 1.0], "se3xr1": [0, 0, 0, 0, 0, 0, 1.0, 0.04], "so3": [0, 0, 0, 1.0]}
    states, vels = [], []
    for _ in range(n_demos):
        cols = []
        if pos and cycle:
            r = 0.1 + (rng.uniform(0.03, 0.2) - 0.1) * np.exp(-2.0 * t)
            ph = rng.uniform(0, 2 * np.pi) + np.pi * t
            cols += [r * np.cos(ph), r * np.sin(ph)]
            cols += [rng.uniform(-0.05, 0.05) * np.exp(-2.0 * t) for _ in range(pos - 2)]
        elif pos:
            cols += [rng.uniform(-0.2, 0.2) * np.exp(-1.2 * t) for _ in range(pos)]
        cols += [rng.uniform(-0.4, 0.4) * np.exp(-1.2 * t) for _ in range(rot)]
        cols += [rng.uniform(-0.03, 0.03) * np.exp(-1.2 * t) for _ in range(grip)]
        ys = np.stack(cols, 1)
        states.append(ys)
        vels.append(np.gradient(ys, dt, axis=0))
    tgt = np.asarray(target.get(group, np.zeros(pos)), dtype=np.float64)
    return SkillData.from_demos(f"{group}_{'cycle' if cycle else 'point'}", group, tgt, states, vels, dt)


def train_group(data: SkillData, kind: str, out: Path, epochs: int = 2) -> Path:
    """Train a tiny field of any group and primitive on the data."""
    from lieskill.stages.train import train_skill

    group = "se3xr" if data.group.startswith("se3xr") else data.group
    model = ModelConfig(
        group=group,  # type: ignore[arg-type]
        flow=FlowConfig(hidden=[8, 8], steps=2),
        primitive=PrimitiveConfig(kind=kind, hidden=[8], omega_hidden=[8]),  # type: ignore[arg-type]
    )
    train = TrainConfig(
        epochs=epochs, batch_size=64, lr=1e-2, patience=50, checkpoint_every=5, threads=1,
        epoch_samples=None, candidates=[],
    )
    train_skill(data, model, train, out)
    return out
