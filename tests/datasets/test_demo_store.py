"""Demo validation and the LeRobotDataset v3.0 demo store (write, read, atomicity)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import lieskill.datasets.store as store_mod
from lieskill.datasets.demo import POSE_NAMES, Demo, DemoProvenance
from lieskill.datasets.store import STATE_F64_KEY, read_store, write_store
from lieskill.errors import DataError, InputError


def _poses(n: int, seed: int = 0, scale: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = np.array([0.0, 0.0, 0.0, 1.0]) + np.cumsum(rng.normal(scale=0.05, size=(n, 4)), axis=0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[1:] *= np.cumprod(np.where((q[1:] * q[:-1]).sum(1) < 0, -1.0, 1.0))[:, None]
    return np.concatenate([scale * rng.normal(size=(n, 3)), q], axis=1)


def _demo(name: str, n: int = 30, k: int = 1, fps: int = 50, seed: int = 0, task: str = "pick"):
    rng = np.random.default_rng(seed + 100)
    prov = DemoProvenance(
        source_path=f"/data/{name}.bag",
        source_sha256="ab" * 32,
        source_format="rosbag",
        selector="/pose",
        original_rate_hz=49.8,
        start_time_s=1.7e9 + seed,
        segment=seed,
        gripper_source="/joint_states finger" if k else "",
        fixes=("renormalised 3 quaternions", "dropped 2 duplicate stamps"),
    )
    return Demo(
        name=name,
        fps=fps,
        poses=_poses(n, seed),
        gripper=rng.uniform(size=(n, k)),
        gripper_names=tuple(f"g{i}" for i in range(k)),
        task=task,
        provenance=prov,
    )


def test_demo_validates_its_arrays():
    good = _poses(5)
    with pytest.raises(DataError, match=r"shape"):
        Demo("a", 10, good[:, :6], np.zeros((5, 0)), (), "t")
    bad = good.copy()
    bad[2, 3:] *= 1.1
    with pytest.raises(DataError, match=r"frame 2: quaternion norm"):
        Demo("a", 10, bad, np.zeros((5, 0)), (), "t")
    flipped = good.copy()
    flipped[3, 3:] *= -1
    with pytest.raises(DataError, match=r"frame 3: quaternion sign flips"):
        Demo("a", 10, flipped, np.zeros((5, 0)), (), "t")
    with pytest.raises(DataError, match=r"fps"):
        Demo("a", 0, good, np.zeros((5, 0)), (), "t")
    with pytest.raises(DataError, match=r"gripper names"):
        Demo("a", 10, good, np.zeros((5, 2)), ("g",), "t")
    nan = good.copy()
    nan[0, 0] = np.nan
    with pytest.raises(DataError, match=r"finite"):
        Demo("a", 10, nan, np.zeros((5, 0)), (), "t")
    d = Demo("a", 10, good, np.zeros((5, 0)), (), "t")
    assert d.times.tolist() == [0.0, 0.1, 0.2, 0.3, 0.4]
    assert d.duration == pytest.approx(0.4)
    assert d.state_names == POSE_NAMES
    with pytest.raises(ValueError):
        d.poses[0, 0] = 1.0  # read-only


def test_round_trip_is_exact_and_keeps_provenance(tmp_path):
    demos = [_demo("a", 30, seed=1), _demo("b", 41, seed=2, task="place"), _demo("c", 25, seed=3)]
    root = write_store(demos, tmp_path / "store")
    back = read_store(root)
    assert [d.name for d in back] == ["a", "b", "c"]
    for d, r in zip(demos, back, strict=True):
        np.testing.assert_array_equal(r.poses, d.poses)
        np.testing.assert_array_equal(r.gripper, d.gripper)
        assert r.fps == 50 and r.task == d.task and r.gripper_names == ("g0",)
        assert r.provenance == d.provenance


def test_layout_matches_lerobot_v3(tmp_path):
    demos = [_demo("a", 30, seed=1), _demo("b", 41, seed=2, task="place")]
    root = write_store(demos, tmp_path / "store")
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["fps"] == 50
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (2, 71, 2)
    assert info["splits"] == {"train": "0:2"}
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] is None
    assert info["chunks_size"] == 1000 and info["data_files_size_in_mb"] == 100
    state = info["features"]["observation.state"]
    assert state == {"dtype": "float32", "shape": [8], "names": [*POSE_NAMES, "g0"]}
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert info["features"][key]["shape"] == [1]
    data = pq.read_table(root / "data/chunk-000/file-000.parquet")
    assert str(data.schema.field("observation.state").type) == "fixed_size_list<element: float>[8]"
    df = data.to_pandas()
    assert df["index"].tolist() == list(range(71))
    assert df["frame_index"].tolist() == list(range(30)) + list(range(41))
    assert df["episode_index"].tolist() == [0] * 30 + [1] * 41
    assert df["task_index"].tolist() == [0] * 30 + [1] * 41
    np.testing.assert_allclose(df["timestamp"], np.r_[np.arange(30), np.arange(41)] / 50, atol=1e-7)
    f32 = np.stack(df["observation.state"].to_numpy())
    np.testing.assert_allclose(f32[:30, :7], demos[0].poses, atol=1e-6)
    eps = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pandas()
    assert eps["dataset_from_index"].tolist() == [0, 30]
    assert eps["dataset_to_index"].tolist() == [30, 71]
    assert eps["length"].tolist() == [30, 41]
    assert [list(t) for t in eps["tasks"]] == [["pick"], ["place"]]
    assert eps["data/chunk_index"].tolist() == [0, 0] and eps["data/file_index"].tolist() == [0, 0]
    assert eps["meta/episodes/file_index"].tolist() == [0, 0]
    assert list(eps["lieskill/fixes"][0]) == list(demos[0].provenance.fixes)
    np.testing.assert_allclose(list(eps["stats/observation.state/max"][1]), f32[30:].max(0))
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    assert tasks.index.name == "task" and tasks.loc["place", "task_index"] == 1
    stats = json.loads((root / "meta/stats.json").read_text())
    s = stats["observation.state"]
    np.testing.assert_allclose(s["mean"], f32.mean(0), rtol=1e-6)
    np.testing.assert_allclose(s["std"], f32.std(0), rtol=1e-5)
    np.testing.assert_allclose(s["q50"], np.quantile(f32, 0.5, axis=0), rtol=1e-6)
    assert s["count"] == [71]
    assert set(stats) >= {"observation.state", "timestamp", "frame_index", "index"}


def test_store_without_f64_column_reads_float32_within_tolerance(tmp_path):
    demos = [_demo("a", 40, seed=4)]
    root = write_store(demos, tmp_path / "store")
    path = root / "data/chunk-000/file-000.parquet"
    pq.write_table(pq.read_table(path).drop([STATE_F64_KEY]), path)
    info = json.loads((root / "meta/info.json").read_text())
    del info["features"][STATE_F64_KEY]
    (root / "meta/info.json").write_text(json.dumps(info))
    back = read_store(root)[0]
    np.testing.assert_allclose(back.poses, demos[0].poses, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(back.quaternions, axis=1), 1.0, atol=1e-12)


def test_data_files_roll_over_by_size(tmp_path, monkeypatch):
    monkeypatch.setattr(store_mod, "DATA_FILES_SIZE_IN_MB", 1e-2)  # ~10 kB per file
    demos = [_demo(f"d{i}", 60, seed=i) for i in range(4)]
    root = write_store(demos, tmp_path / "store")
    files = sorted(p.name for p in (root / "data/chunk-000").iterdir())
    assert len(files) > 1
    eps = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pandas()
    assert eps["data/file_index"].is_monotonic_increasing and eps["data/file_index"].max() > 0
    for d, r in zip(demos, read_store(root), strict=True):
        np.testing.assert_array_equal(r.poses, d.poses)


def test_inconsistent_demos_are_refused(tmp_path):
    with pytest.raises(DataError, match=r"fps"):
        write_store([_demo("a"), _demo("b", fps=30)], tmp_path / "s")
    with pytest.raises(DataError, match=r"gripper columns"):
        write_store([_demo("a"), _demo("b", k=0)], tmp_path / "s")
    with pytest.raises(DataError, match=r"named 'a'"):
        write_store([_demo("a"), _demo("a")], tmp_path / "s")
    with pytest.raises(DataError, match=r"no demonstrations"):
        write_store([], tmp_path / "s")
    assert list(tmp_path.iterdir()) == []


def test_failed_write_leaves_no_partial_store_and_keeps_the_old(tmp_path, monkeypatch):
    root = write_store([_demo("old", 30)], tmp_path / "store")
    before = read_store(root)[0]

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(store_mod, "write_json", boom)
    with pytest.raises(RuntimeError):
        write_store([_demo("new", 30, seed=9)], root)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["store"]
    np.testing.assert_array_equal(read_store(root)[0].poses, before.poses)
    with pytest.raises(RuntimeError):
        write_store([_demo("new", 30, seed=9)], tmp_path / "fresh")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["store"]


def test_existing_store_is_replaced_but_other_folders_are_not(tmp_path):
    root = write_store([_demo("old", 30)], tmp_path / "store")
    write_store([_demo("new", 30, seed=5)], root)
    assert [d.name for d in read_store(root)] == ["new"]
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep me")
    with pytest.raises(InputError, match=r"not a demo store"):
        write_store([_demo("x", 30)], other)
    assert (other / "notes.txt").read_text() == "keep me"


def test_reading_a_broken_store_names_the_file(tmp_path):
    root = write_store([_demo("a", 30)], tmp_path / "store")
    (root / "data/chunk-000/file-000.parquet").write_bytes(b"garbage")
    with pytest.raises(InputError, match=r"file-000.parquet"):
        read_store(root)
    with pytest.raises(InputError, match=r"not a LeRobot dataset"):
        read_store(tmp_path / "nothing")
    (root / "meta/info.json").write_text("{")
    with pytest.raises(InputError, match=r"info.json"):
        read_store(root)


@settings(max_examples=15, deadline=None)
@given(
    lengths=st.lists(st.integers(min_value=1, max_value=40), min_size=1, max_size=4),
    k=st.integers(min_value=0, max_value=3),
    fps=st.integers(min_value=1, max_value=1000),
    scale=st.sampled_from([1e-3, 1.0, 300.0]),
)
def test_round_trip_property(tmp_path_factory, lengths, k, fps, scale):
    demos = [
        Demo(
            f"d{i}",
            fps,
            _poses(n, i, scale),
            np.random.default_rng(i).normal(size=(n, k)),
            tuple(f"g{j}" for j in range(k)),
            "t",
        )
        for i, n in enumerate(lengths)
    ]
    root = write_store(demos, tmp_path_factory.mktemp("s") / "store")
    back = read_store(root)
    for d, r in zip(demos, back, strict=True):
        np.testing.assert_array_equal(r.poses, d.poses)
        np.testing.assert_array_equal(r.gripper, d.gripper)
        np.testing.assert_allclose(r.times, np.arange(len(d)) / fps)


_KILL_CHILD = """
import os, shutil, signal, sys
from pathlib import Path
import dataclasses
import lieskill.atomic as A
from lieskill.datasets.store import read_store, write_store

root, kill_at, steps = Path(sys.argv[1]), int(sys.argv[2]), 0

def step():
    global steps
    steps += 1
    if steps == kill_at:
        os.kill(os.getpid(), signal.SIGKILL)

for mod, name in ((os, "rename"), (os, "replace"), (shutil, "rmtree")):
    orig = getattr(mod, name)
    setattr(mod, name, lambda *a, _o=orig, **k: (step(), _o(*a, **k))[1])
if A._EXCHANGE is not None:
    ex = A._EXCHANGE
    A._EXCHANGE = lambda a, b: (step(), ex(a, b))[1]
write_store([dataclasses.replace(read_store(root)[0], name="new")], root)
print(steps)
"""


def test_sigkill_at_every_step_of_the_store_swap_leaves_a_readable_store(tmp_path):
    """Issue 11.5: the old two-rename swap left store/ missing after a kill between them."""
    import os
    import signal
    import subprocess
    import sys
    from pathlib import Path

    from lieskill.atomic import clean_stale_temps

    src = str(Path(store_mod.__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": src}

    def child(root, k):
        return subprocess.run(
            [sys.executable, "-c", _KILL_CHILD, str(root), str(k)],
            capture_output=True, text=True, env=env, timeout=120, check=False,
        )  # fmt: skip

    dry = write_store([_demo("old", 30)], tmp_path / "dry" / "store")
    done = child(dry, 0)
    assert done.returncode == 0, done.stderr[-2000:]
    n_steps = int(done.stdout.split()[-1])
    assert [d.name for d in read_store(dry)] == ["new"]
    for k in range(1, n_steps + 1):
        root = write_store([_demo("old", 30)], tmp_path / f"kill-{k}" / "store")
        killed = child(root, k)
        assert killed.returncode == -signal.SIGKILL, (k, killed.stderr[-2000:])
        assert [d.name for d in read_store(root)] in (["old"], ["new"]), k
        clean_stale_temps(root.parent)
        assert sorted(p.name for p in root.parent.iterdir()) == ["store"], k
