"""Pose of one frame in another through a TF tree: several hops, static and dynamic links."""

from __future__ import annotations

import numpy as np
import pytest
from ingest_writers import BagWriter, foxglove_tf_mcap, tf_message, trajectory
from scipy.spatial.transform import Rotation, Slerp

from lieskill.errors import DataError, IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest import inspect_source, load_demos

STATIC = {
    ("world", "base"): np.array([0.1, 0.2, 0.0, *Rotation.from_euler("z", 30, degrees=True).as_quat()]),
    ("tool", "tcp"): np.array([0.0, 0.0, 0.12, *Rotation.from_euler("x", 180, degrees=True).as_quat()]),
    ("base", "camera"): np.array(
        [0.5, -0.1, 0.8, *Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_quat()]
    ),
}


def _T(v):
    return np.asarray(v[:3], dtype=float), Rotation.from_quat(v[3:])


def _mul(a, b):
    (pa, ra), (pb, rb) = a, b
    return pa + ra.apply(pb), ra * rb


def _inv(a):
    p, r = a
    return -r.inv().apply(p), r.inv()


def _pose(a):
    p, r = a
    q = r.as_quat()
    return np.concatenate([p, q], axis=-1)


def _same_rotation(a, b, atol=1e-6):
    """Poses equal to atol, quaternions up to sign."""
    assert np.allclose(a[:, :3], b[:, :3], atol=atol, rtol=0)
    dots = np.abs((a[:, 3:] * b[:, 3:]).sum(1))
    assert np.allclose(dots, 1.0, atol=atol), dots.min()


def _write_tf(path, kind, link_t, link_v, tool_t, tool_v, slash=False, odom=True):
    s = "/" if slash else ""
    with BagWriter(path, kind) as bw:
        statics = [(s + p, s + c, int(link_t[0]), v) for (p, c), v in STATIC.items()]
        bw.write("/tf_static", "tf2_msgs/msg/TFMessage", tf_message(bw.ts, statics), int(link_t[0]))
        events = [(int(t), ("base", "link1"), v) for t, v in zip(link_t, link_v, strict=True)]
        events += [(int(t), ("link1", "tool"), v) for t, v in zip(tool_t, tool_v, strict=True)]
        if odom:
            events += [(int(t), ("map", "odom"), link_v[0]) for t in tool_t[::5]]
        for t, (p, c), v in sorted(events, key=lambda e: e[0]):
            bw.write("/tf", "tf2_msgs/msg/TFMessage", tf_message(bw.ts, [(s + p, s + c, t, v)]), t)
    return path


def _chain(link, tool):
    T = _mul(_T(STATIC[("world", "base")]), link)
    T = _mul(T, tool)
    return _mul(T, _T(STATIC[("tool", "tcp")]))


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_multi_hop_static_and_dynamic_to_1e6(tmp_path, kind):
    t, link_v, _ = trajectory(60, seed=1)
    _, tool_v, _ = trajectory(60, seed=2)
    path = tmp_path / ("tf.bag" if kind == "ros1" else "tf_ros2")
    _write_tf(path, kind, t, link_v, t, tool_v, slash=kind == "ros1")
    link = (link_v[:, :3], Rotation.from_quat(link_v[:, 3:]))
    tool = (tool_v[:, :3], Rotation.from_quat(tool_v[:, 3:]))
    T = _chain(link, tool)
    demo = load_demos([path], IngestOptions(frame=("world", "tcp")))[0]
    assert demo.provenance.selector == "world->tcp"
    assert len(demo) == 60
    _same_rotation(demo.poses, _pose(T))
    # the reverse direction walks the path downwards: inverse transforms
    back = load_demos([path], IngestOptions(frame=("tcp", "world")))[0]
    _same_rotation(back.poses, _pose(_inv(T)))
    # across branches: up from camera to base, down to tcp
    cam = _T(STATIC[("base", "camera")])
    T_b_tcp = _mul(_mul(link, tool), _T(STATIC[("tool", "tcp")]))
    side = load_demos([path], IngestOptions(frame=("camera", "tcp")))[0]
    _same_rotation(side.poses, _pose(_mul(_inv(cam), T_b_tcp)))


def test_dynamic_links_at_different_rates_are_interpolated(tmp_path):
    # link1 at 100 Hz, 3 ms late; tool at 50 Hz. Samples are taken at link1's stamps.
    t_tool, tool_v, _ = trajectory(40, rate=50.0, seed=3)
    t_link, link_v, _ = trajectory(85, rate=100.0, seed=4, t0_ns=int(t_tool[0]) - 7_000_000)
    path = _write_tf(tmp_path / "rates.bag", "ros1", t_link, link_v, t_tool, tool_v, odom=False)
    demo = load_demos([path], IngestOptions(frame=("world", "tcp")))[0]
    keep = (t_link >= t_tool[0]) & (t_link <= t_tool[-1])
    ts = t_link[keep]
    slerp = Slerp((t_tool - t_tool[0]) / 1e9, Rotation.from_quat(tool_v[:, 3:]))
    rel = (ts - t_tool[0]) / 1e9
    tool_p = np.stack([np.interp(rel, (t_tool - t_tool[0]) / 1e9, tool_v[:, k]) for k in range(3)], 1)
    T = _chain((link_v[keep, :3], Rotation.from_quat(link_v[keep, 3:])), (tool_p, slerp(rel)))
    assert demo.fps == 100
    assert len(demo) == keep.sum()
    _same_rotation(demo.poses, _pose(T))
    assert any("outside the time span" in f for f in demo.provenance.fixes)


def test_foxglove_frame_transforms(tmp_path):
    t, link_v, _ = trajectory(50, seed=5)
    _, tool_v, _ = trajectory(50, seed=6)
    items = [(p, c, int(t[0]), v) for (p, c), v in STATIC.items()]
    items += [("base", "link1", int(a), v) for a, v in zip(t, link_v, strict=True)]
    items += [("link1", "tool", int(a), v) for a, v in zip(t, tool_v, strict=True)]
    path = foxglove_tf_mcap(tmp_path / "fox_tf.mcap", items)
    demo = load_demos([path], IngestOptions(frame=("world", "tcp")))[0]
    link = (link_v[:, :3], Rotation.from_quat(link_v[:, 3:]))
    tool = (tool_v[:, :3], Rotation.from_quat(tool_v[:, 3:]))
    _same_rotation(demo.poses, _pose(_chain(link, tool)))
    assert demo.provenance.source_format == "mcap-json"


def test_tf_errors_name_the_missing_frame_or_link(tmp_path):
    t, v, _ = trajectory(40)
    path = _write_tf(tmp_path / "tf.bag", "ros1", t, v, t, v)
    with pytest.raises(
        IngestError, match=r"tf.bag: frame 'gripper' is not in the TF tree; frames: .*camera.*world"
    ):
        load_demos([path], IngestOptions(frame=("world", "gripper")))
    with pytest.raises(
        IngestError,
        match=r"no TF path from 'world' to 'odom'.*rooted at 'world'.*rooted at 'map'.*"
        r"link between 'world' and 'map'",
    ):
        load_demos([path], IngestOptions(frame=("world", "odom")))
    with pytest.raises(IngestError, match="static"):
        load_demos([path], IngestOptions(frame=("world", "camera")))


def test_tf_with_a_non_unit_rotation_names_the_message(tmp_path):
    t, v, _ = trajectory(40)
    bad = v.copy()
    bad[7, 3:] *= 1.5
    path = _write_tf(tmp_path / "bad.bag", "ros1", t, bad, t, v)
    with pytest.raises(DataError, match=r"bad.bag: transform base->link1: message \d+: rotation norm 1.5"):
        load_demos([path], IngestOptions(frame=("world", "tcp")))


def test_inspect_shows_the_tf_tree(tmp_path):
    t, v, _ = trajectory(40)
    path = _write_tf(tmp_path / "tf.bag", "ros1", t, v, t, v, slash=True)
    s = inspect_source(path)
    text = "\n".join(s.tree)
    assert text.splitlines()[0] in ("map", "world")
    assert "└─ base  (static)" in text and "└─ link1  (40 transforms)" in text
    assert "└─ tcp  (static)" in text
    topics = {row[0]: row for row in s.tables[0].rows}
    assert topics["/tf"][3] == "--frame"
