"""Small trained artifacts for the ROS tests: a point skill, a limit-cycle skill and a two-skill task.

Tiny networks and a few epochs (seconds): the tests check what the node does with a
skill (convergence, retargeting, pushes, stops), which the construction guarantees
for any weights, not how faithful the skill is to its demos.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "runtime"))

from artifact_factory import packaged, quat_z, se3_skill_data

from lieskill.schemas.skill import FlowConfig, ModelConfig, PrimitiveConfig, TrainConfig
from lieskill.stages.package import package_skill, package_task
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train import train_skill

POINT_TARGET = np.array([0.5, 0.1, 0.3, 0.0, 0.0, 0.0, 1.0])
CYCLE_TARGET = np.array([0.5, 0.0, 0.2, 0.0, 0.0, 0.0, 1.0])
FRAMES = {"frame_id": "base_link", "child_frame_id": "tool0"}


def point_skill(tmp: Path) -> Path:
    """An SE(3) tanh point skill reaching POINT_TARGET (the artifact folder)."""
    return packaged(tmp, se3_skill_data("reach", POINT_TARGET), "tanh", **FRAMES)


def cycle_data(target: np.ndarray = CYCLE_TARGET, n_demos: int = 3, n: int = 100) -> SkillData:
    """SE(3) demos spiralling onto a 0.1 m circle about the target in its xy plane (period 2 s)."""
    rng = np.random.default_rng(3)
    dt = 0.05
    t = np.arange(n) * dt
    states, vels = [], []
    for _ in range(n_demos):
        r = 0.1 + (rng.uniform(0.03, 0.2) - 0.1) * np.exp(-2.0 * t)
        ph = rng.uniform(0, 2 * np.pi) + np.pi * t
        cols = [r * np.cos(ph), r * np.sin(ph), rng.uniform(-0.05, 0.05) * np.exp(-2.0 * t)]
        cols += [rng.uniform(-0.3, 0.3) * np.exp(-1.2 * t) for _ in range(3)]
        ys = np.stack(cols, 1)
        states.append(ys)
        vels.append(np.gradient(ys, dt, axis=0))
    return SkillData.from_demos("swipe", "se3", np.asarray(target, dtype=np.float64), states, vels, dt)


def cycle_skill(tmp: Path, epochs: int = 3) -> Path:
    """An SE(3) limit-cycle skill about CYCLE_TARGET (the artifact folder)."""
    data = cycle_data()
    model = ModelConfig(
        group="se3",
        flow=FlowConfig(hidden=[16, 16], steps=2),
        primitive=PrimitiveConfig(kind="limit_cycle", hidden=[8], omega_hidden=[8]),
    )
    train = TrainConfig(
        epochs=epochs, batch_size=64, lr=1e-2, patience=50, checkpoint_every=5, threads=1,
        epoch_samples=None, candidates=[],  # one tiny model: the tests are about the node, not fidelity
    )
    out = tmp / "skills" / data.name
    train_skill(data, model, train, out)
    return package_skill(out, data, tmp / "artifacts", **FRAMES)  # type: ignore[arg-type]


def door_task(tmp: Path) -> Path:
    """Two SE(3)×R linear skills (approach with the gripper open, then pull it closed) as a task."""
    a = se3_skill_data("approach", np.array([0.5, 0.0, 0.3, *quat_z(0.0)]), gripper=0.08, seed=1)
    b = se3_skill_data("pull", np.array([0.35, 0.15, 0.3, *quat_z(0.5)]), gripper=0.0, seed=2)
    fa = packaged(tmp, a, "linear", **FRAMES)
    fb = packaged(tmp, b, "linear", **FRAMES)
    return package_task("door", [fa, fb], tmp / "artifacts", tolerances=[0.02, 0.01])
