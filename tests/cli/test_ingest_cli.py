"""`lieskill inspect` / `lieskill ingest`: output, exit codes, one-line errors, no partial store."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "stages" / "ingest"))
from cli_helpers import run_cli as run
from ingest_writers import (
    close,
    foxglove_pose_mcap,
    motive_csv,
    rostopic_csv,
    trajectory,
    write_pose_bag,
)

from lieskill.datasets.store import read_store


def test_ingest_writes_a_store_and_prints_a_summary(tmp_path, capsys):
    t, p, g = trajectory(60)
    bag = write_pose_bag(tmp_path / "a.bag", "ros1", t, p, gripper=g)
    out = tmp_path / "store"
    code, stdout, err = run(
        ["ingest", bag, "--out", out, "--topic", "/pose", "--gripper-topic", "/joint_states",
         "--gripper-joint", "finger_a", "--task", "wipe the table"],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    assert "ingested demos" in stdout and "/pose" in stdout and "60" in stdout
    assert "wrote 1 demos (60 frames) at 50 fps" in err
    demo = read_store(out)[0]
    assert close(demo.poses, p) and close(demo.gripper[:, 0], g)
    assert demo.task == "wipe the table" and demo.gripper_names == ("finger_a",)


def test_ingest_several_sources_and_frame_option(tmp_path, capsys):
    t, p, _ = trajectory(60)
    a = rostopic_csv(tmp_path / "a.csv", t, p)
    b = foxglove_pose_mcap(tmp_path / "b.mcap", t, p)
    code, _, err = run(["ingest", a, b, "--out", tmp_path / "s", "--fps", "25"], capsys)
    assert code == 0, err
    demos = read_store(tmp_path / "s")
    assert [d.name for d in demos] == ["a", "b"] and all(d.fps == 25 for d in demos)
    assert close(demos[1].poses, p[::2])


def test_inspect_prints_topics_and_bodies(tmp_path, capsys):
    t, p, g = trajectory(30)
    bag = write_pose_bag(tmp_path / "a.bag", "ros1", t, p, gripper=g)
    times = np.arange(30) / 120.0
    take = motive_csv(tmp_path / "take.csv", {"wand": p}, times)
    code, stdout, _ = run(["inspect", bag, take], capsys)
    assert code == 0
    assert "/pose" in stdout and "geometry_msgs/msg/PoseStamped" in stdout
    assert "finger_a, wrist" in stdout
    assert "rigid bodies" in stdout and "wand" in stdout


def _empty(tmp):
    (tmp / "e.bag").write_bytes(b"")
    return tmp / "e.bag", [], "e.bag: empty file"


def _truncated(tmp):
    t, p, _ = trajectory(200)
    bag = write_pose_bag(tmp / "full.bag", "ros1", t, p)
    data = bag.read_bytes()
    (tmp / "cut.bag").write_bytes(data[: len(data) // 2])
    return tmp / "cut.bag", [], "cut.bag: cannot read the bag"


def _corrupted(tmp):
    t, p, _ = trajectory(60)
    src = foxglove_pose_mcap(tmp / "ok.mcap", t, p)
    data = bytearray(src.read_bytes())
    data[60:-40] = bytes(len(data) - 100)
    (tmp / "bad.mcap").write_bytes(bytes(data))
    return tmp / "bad.mcap", [], "bad.mcap: .*(corrupted|truncated)"


def _truncated_mcap(tmp):
    t, p, _ = trajectory(60)
    src = foxglove_pose_mcap(tmp / "ok.mcap", t, p)
    data = src.read_bytes()
    (tmp / "short.mcap").write_bytes(data[: len(data) - 200])
    return tmp / "short.mcap", [], "short.mcap: "


def _corrupted_db3(tmp):
    (tmp / "c.db3").write_bytes(b"SQLite format 3\x00" + bytes(range(256)) * 8)
    return tmp / "c.db3", [], "c.db3: cannot read the bag"


def _unknown(tmp):
    (tmp / "x.xyz").write_text("hello")
    return tmp / "x.xyz", [], "x.xyz: unknown format"


def _missing_topic(tmp):
    t, p, _ = trajectory(60)
    bag = write_pose_bag(tmp / "a.bag", "ros1", t, p)
    return bag, ["--topic", "/nope"], r"a.bag: no topic '/nope'; pose topics: /pose"


def _missing_frame(tmp):
    t, p, _ = trajectory(60)
    bag = write_pose_bag(tmp / "a.bag", "ros1", t, p)
    return bag, ["--frame", "world", "tool"], "a.bag: no TF topic"


def _missing_body(tmp):
    _, p, _ = trajectory(60)
    take = motive_csv(tmp / "take.csv", {"wand": p}, np.arange(60) / 120.0)
    return take, ["--rigid-body", "hand"], "take.csv: no rigid body 'hand'; rigid bodies: wand"


def _nan(tmp):
    t, p, _ = trajectory(60)
    p[10, 3] = np.nan
    return write_pose_bag(tmp / "n.bag", "ros1", t, p), [], "n.bag: /pose: message 11: pose has NaN"


def _non_unit(tmp):
    t, p, _ = trajectory(60)
    p[12, 3:] *= 2
    return rostopic_csv(tmp / "u.csv", t, p), [], "u.csv: field.pose: line 14: quaternion norm 2"


def _backwards(tmp):
    t, p, _ = trajectory(60)
    t = t.copy()
    t[30:] -= 2_000_000_000
    return rostopic_csv(tmp / "b.csv", t, p), [], "b.csv: field.pose: line 32: time goes back"


def _short(tmp):
    t, p, _ = trajectory(12)
    return write_pose_bag(tmp / "s.bag", "ros1", t, p), [], "s.bag: /pose: demo 's' has 12 frames"


CASES = {
    "empty": (_empty, 3),
    "truncated": (_truncated, 3),
    "corrupted": (_corrupted, 3),
    "truncated-mcap": (_truncated_mcap, 3),
    "corrupted-db3": (_corrupted_db3, 3),
    "unknown": (_unknown, 3),
    "missing-topic": (_missing_topic, 3),
    "missing-frame": (_missing_frame, 3),
    "missing-body": (_missing_body, 3),
    "nan": (_nan, 4),
    "non-unit": (_non_unit, 4),
    "backwards": (_backwards, 4),
    "short": (_short, 4),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_nonzero_and_leaves_nothing(tmp_path, capsys, case):
    make, expected_code = CASES[case]
    src_dir = tmp_path / "src"
    src_dir.mkdir()
    src, extra, message = make(src_dir)
    work = tmp_path / "work"
    work.mkdir()
    code, stdout, err = run(["ingest", src, "--out", work / "store", *extra], capsys)
    assert code == expected_code, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("lieskill: error: ")
    assert message.replace("\\", "") in lines[0] or __import__("re").search(message, lines[0]), lines[0]
    assert "Traceback" not in err + stdout
    assert list(work.iterdir()) == []  # no store, no temp directory


def test_good_source_then_bad_source_writes_nothing(tmp_path, capsys):
    t, p, _ = trajectory(60)
    good = rostopic_csv(tmp_path / "good.csv", t, p)
    (tmp_path / "bad.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    code, _, err = run(["ingest", good, tmp_path / "bad.bag", "--out", tmp_path / "out"], capsys)
    assert code == 3 and "bad.bag" in err
    assert not (tmp_path / "out").exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.bag", "good.csv"]


def test_invalid_option_values_are_config_errors(tmp_path, capsys):
    t, p, _ = trajectory(60)
    good = rostopic_csv(tmp_path / "good.csv", t, p)
    code, _, err = run(["ingest", good, "--out", tmp_path / "o", "--fps", "0"], capsys)
    assert code == 2 and "fps" in err and "Traceback" not in err
    code, _, err = run(["ingest", good, "--out", tmp_path / "o", "--format", "png"], capsys)
    assert code == 2 and "--format 'png'" in err
    code, _, err = run(["inspect", tmp_path / "missing.bag"], capsys)
    assert code == 3 and "missing.bag: no such file or folder" in err


def _euroc_table(path, n=60):
    """A ground-truth table whose column names carry units in brackets, as EuRoC's do."""
    t, p, _ = trajectory(n)
    cols = ["#timestamp [ns]", "p_RS_R_x [m]", "p_RS_R_y [m]", "p_RS_R_z [m]"]
    cols += ["q_RS_w []", "q_RS_x []", "q_RS_y []", "q_RS_z []"]
    lines = [",".join(cols)]
    for ti, v in zip(t, p, strict=True):
        row = [str(int(ti))] + [repr(float(x)) for x in (*v[:3], v[6], v[3], v[4], v[5])]
        lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n")
    return p


def test_inspect_prints_names_verbatim_and_ingest_accepts_them(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # rich folds table cells to the terminal width
    path = tmp_path / "gt [bold].csv"
    p = _euroc_table(path)
    code, stdout, err = run(["inspect", path], capsys)
    assert code == 0, err
    assert "gt [bold].csv" in stdout  # a file name is not markup either
    for name in ("#timestamp [ns]", "p_RS_R_x [m]", "q_RS_w []"):
        assert name in stdout, stdout
    code, stdout, err = run(
        ["ingest", path, "--out", tmp_path / "s", "--time-column", "#timestamp [ns]",
         "--time-unit", "ns", "--position-columns", "p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m]",
         "--quaternion-columns", "q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []",
         "--quaternion-order", "wxyz"],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    assert "p_RS_R_x [m]" in stdout and "q_RS_w []" in stdout  # the summary's selector
    assert close(read_store(tmp_path / "s")[0].poses, p)


def test_dropped_pieces_are_warned_about(tmp_path, capsys):
    t, p, _ = trajectory(80)
    t = t.copy()
    t[1:] += 1_980_000_000  # a stray first sample, then 1.98 s of nothing
    bag = write_pose_bag(tmp_path / "gt.bag", "ros1", t, p)
    code, stdout, err = run(["ingest", bag, "--out", tmp_path / "s", "--on-gap", "split"], capsys)
    assert code == 0, err
    assert "warning: " in err and "gt.bag: /pose: dropped piece #0 (1 frame at 0.00 s)" in err
    assert "dropped piece #0" in stdout  # and in the summary table's fixes
    assert "wrote 1 demos (79 frames)" in err


def test_orientation_only_rotation_vectors_from_the_command_line(tmp_path, capsys):
    t, p, _ = trajectory(50)
    rv = Rotation.from_quat(p[:, 3:]).as_rotvec()
    lines = ["time,rx,ry,rz"] + [
        f"{(ti - t[0]) / 1e9:.17g},{a:.17g},{b:.17g},{c:.17g}" for ti, (a, b, c) in zip(t, rv, strict=True)
    ]
    path = tmp_path / "imu.csv"
    path.write_text("\n".join(lines) + "\n")
    code, _, err = run(
        ["ingest", path, "--out", tmp_path / "s", "--format", "table", "--position-columns",
         "none", "--rotvec-columns", "rx,ry,rz"],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    demo = read_store(tmp_path / "s")[0]
    assert np.all(demo.positions == 0) and close(demo.quaternions, p[:, 3:], 1e-9)
    code, _, err = run(
        ["ingest", path, "--out", tmp_path / "t", "--format", "table", "--rotvec-columns",
         "rx,ry,rz", "--euler-columns", "rx,ry,rz"],
        capsys,
    )  # fmt: skip
    assert code == 2 and "give one of quaternion_columns, euler_columns, rotvec_columns" in err


def test_a_huge_rate_is_a_config_error(tmp_path, capsys):
    t, p, _ = trajectory(60)
    good = rostopic_csv(tmp_path / "good.csv", t, p)
    code, _, err = run(["ingest", good, "--out", tmp_path / "o", "--fps", "100000000"], capsys)
    assert code == 2 and "fps" in err and "allowed: > 0 and <= 10000" in err
    assert len(err.strip().splitlines()) == 1
