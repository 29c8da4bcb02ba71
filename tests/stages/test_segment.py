"""segment: door gripper cuts vs ground truth, velocity conflicts, chart velocities, manual cuts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lieskill.datasets.examples import generate_door
from lieskill.errors import ConfigError
from lieskill.pipeline.examples import example_config
from lieskill.schemas.config import AutoSegmentConfig, PrepareConfig, WorkspaceConfig
from lieskill.stages.ingest import load_demos
from lieskill.stages.prepare import PreparedSet, prepare_demos
from lieskill.stages.segment import load_segments_file, segment_demos, write_segments
from lieskill.stages.segment_proposals import find_conflicts


@pytest.fixture(scope="module")
def door(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[PreparedSet, dict[str, float], WorkspaceConfig]:
    out = tmp_path_factory.mktemp("door")
    ex = generate_door(out, n_demos=4, seed=3)
    cfg = example_config("door")
    demos = load_demos(ex.files, cfg.sources.ingest)
    prep = prepare_demos(demos, PrepareConfig())
    gt = json.loads(ex.ground_truth_path.read_text())
    truth = {d["name"]: float(d["t_segment_s"]) for d in gt["demos"]}
    return prep, truth, cfg


def test_door_gripper_cut_near_ground_truth(
    door: tuple[PreparedSet, dict[str, float], WorkspaceConfig],
) -> None:
    prep, truth, cfg = door
    result = segment_demos(prep, cfg)
    for c in result.cuts:
        kinds = [e.kind for e in c.events]
        assert kinds == ["gripper_open", "gripper_close"], (c.name, kinds)
        assert len(c.cuts) == 1
        t_cut = c.cuts[0] / prep.fps
        assert abs(t_cut - truth[c.name]) < 0.25, (c.name, t_cut, truth[c.name])
    approach = result.skills["approach"]
    pull = result.skills["grasp_twist_pull"]
    assert approach.group == "se3xr1" and approach.states.shape[1] == 7
    # skill 1 ends at the grasp: the gripper is open there, skill 2 ends closed
    assert approach.target[7] > 0.07 and pull.target[7] < 0.03


def test_chart_velocities_are_derivatives_of_chart_states(tmp_path: Path) -> None:
    ex = generate_door(tmp_path, n_demos=2, seed=5, noise=False)
    cfg = example_config("door")
    prep = prepare_demos(load_demos(ex.files, cfg.sources.ingest), PrepareConfig())
    skills = [s.model_copy(update={"stride": 1}) for s in cfg.skills]
    cfg1 = cfg.model_copy(update={"skills": skills})
    for name in ("approach", "grasp_twist_pull"):
        data = segment_demos(prep, cfg1).skills[name]
        for idx in data.demo_slices():
            s, v = data.states[idx], data.velocities[idx]
            fd = np.gradient(s, data.dt, axis=0)
            inner = slice(5, -5)
            scale = np.abs(v[inner]).max(0) + 1e-3
            # central differences of the filtered trajectory in the new chart ≈ converted velocities
            assert (np.abs(fd[inner] - v[inner]) / scale).max() < 0.05, name


def test_write_and_manual_segments(
    tmp_path: Path, door: tuple[PreparedSet, dict[str, float], WorkspaceConfig]
) -> None:
    prep, _, cfg = door
    result = segment_demos(prep, cfg)
    write_segments(result, cfg, tmp_path / "seg")
    assert {p.name for p in (tmp_path / "seg").iterdir()} >= {
        "proposals.yaml",
        "cuts.json",
        "tasks.json",
        "skills",
    }
    name = prep.demos[0].name
    seg = tmp_path / "segments.yaml"
    seg.write_text(f"{name}:\n  - t: 2.0\n")
    cuts = load_segments_file(seg, prep)
    assert cuts == {name: [200]}
    manual = segment_demos(prep, cfg, seg)
    assert manual.cuts[0].cuts == [200] and manual.cuts[0].source == "manual"
    seg.write_text("nobody:\n  - t: 1.0\n")
    with pytest.raises(ConfigError, match="unknown demo 'nobody'"):
        load_segments_file(seg, prep)
    seg.write_text(f"{name}:\n  - when: 1.0\n")
    with pytest.raises(ConfigError, match=r"allowed: \{t: seconds\} or \{frame: index\}"):
        load_segments_file(seg, prep)


def _curve(kind: str, laps: float = 3.0, fps: int = 100) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, laps * 2 * np.pi, 2 * np.pi / (4 * fps))
    if kind == "eight":  # crossing at the origin with branches (1, ±0.6): 118° apart
        x, y = np.sin(t), 0.3 * np.sin(2 * t)
        vx, vy = np.cos(t), 0.6 * np.cos(2 * t)
    else:
        x, y = np.cos(t), 0.5 * np.sin(t)
        vx, vy = -np.sin(t), 0.5 * np.cos(t)
    return np.stack([x, y], 1), np.stack([vx, vy], 1)


@pytest.mark.parametrize("kind", ["eight", "oval"])
def test_velocity_conflicts_eight_vs_oval(kind: str) -> None:
    rng = np.random.default_rng(0)
    s, v = _curve(kind)
    s = s + 1e-3 * rng.normal(size=s.shape)
    n = s.shape[0]
    found = find_conflicts(
        s,
        v,
        np.zeros(n, dtype=np.int64),
        np.arange(n, dtype=np.int64),
        np.ones(2),
        AutoSegmentConfig(),
    )
    if kind == "oval":
        assert found == []
    else:
        assert found
        for c in found:  # every conflict is at the crossing, reported with a cut at the later pass
            assert np.linalg.norm(s[c.frame]) < 0.1 and np.linalg.norm(s[c.other_frame]) < 0.1
            assert c.angle_deg > 90.0
            assert c.cut_frame == max(c.frame, c.other_frame)


def test_conflicts_between_demos() -> None:
    s, v = _curve("oval", laps=1.0)
    n = s.shape[0]
    states = np.concatenate([s, s])
    vels = np.concatenate([v, -v])  # the second demo runs the other way round
    demo = np.repeat(np.arange(2, dtype=np.int64), n)
    frames = np.concatenate([np.arange(n), np.arange(n)]).astype(np.int64)
    found = find_conflicts(states, vels, demo, frames, np.ones(2), AutoSegmentConfig())
    assert found and all(c.demo != c.other_demo and c.angle_deg > 170 for c in found)
