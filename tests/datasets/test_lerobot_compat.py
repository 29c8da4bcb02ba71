"""Optional: the demo store loads with LeRobot's own ``LeRobotDataset`` (if installed).

lerobot is not a dependency of lieskill (its releases pin torch < 2.11 while the
project pins 2.13), so this test is skipped unless lerobot is importable.
"""

from __future__ import annotations

import numpy as np
import pytest

from lieskill.datasets.demo import Demo
from lieskill.datasets.store import write_store

lerobot_dataset = pytest.importorskip(
    "lerobot.datasets.lerobot_dataset",
    reason="lerobot is not installed beside the project's torch 2.13 (optional check)",
)


def _demo(name: str, n: int, seed: int, task: str) -> Demo:
    rng = np.random.default_rng(seed)
    q = np.array([0.0, 0.0, 0.0, 1.0]) + np.cumsum(rng.normal(scale=0.02, size=(n, 4)), 0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    poses = np.concatenate([rng.normal(size=(n, 3)), q], axis=1)
    return Demo(name, 30, poses, rng.uniform(size=(n, 1)), ("finger",), task)


def test_lerobot_dataset_loads_the_store(tmp_path):
    demos = [_demo("a", 40, 1, "pick"), _demo("b", 55, 2, "place")]
    root = write_store(demos, tmp_path / "store")
    ds = lerobot_dataset.LeRobotDataset("local/lieskill-demos", root=root)
    assert len(ds) == 95 and ds.num_episodes == 2 and ds.fps == 30
    names = ds.meta.features["observation.state"]["names"]
    assert names == ["x", "y", "z", "qx", "qy", "qz", "qw", "finger"]
    item = ds[40 + 7]
    assert item["episode_index"].item() == 1 and item["frame_index"].item() == 7
    assert item["task"] == "place"
    assert abs(item["timestamp"].item() - 7 / 30) < 1e-6
    np.testing.assert_allclose(item["observation.state"].numpy(), demos[1].state[7], atol=1e-6)
    # LeRobot hands every float feature out at float32 precision; lieskill's reader is exact
    np.testing.assert_allclose(item["observation.state_f64"].numpy(), demos[1].state[7], atol=1e-6)
    assert set(ds.meta.stats["observation.state"]) >= {"min", "max", "mean", "std", "count"}
