"""foxglove JSON MCAP, Motive CSV, rostopic echo -p CSV, generic tables and LeRobot folders."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from ingest_writers import close, foxglove_pose_mcap, motive_bodies, motive_csv, rostopic_csv, trajectory
from scipy.spatial.transform import Rotation

from lieskill.datasets.demo import Demo
from lieskill.datasets.store import write_store
from lieskill.errors import ConfigError, IngestError
from lieskill.schemas.ingest import IngestOptions, LeRobotMapping, TableMapping
from lieskill.stages.ingest import detect_format, inspect_source, load_demos


@pytest.mark.parametrize("stamp", [True, False])
def test_foxglove_pose_in_frame(tmp_path, stamp):
    t, p, _ = trajectory(50, seed=1)
    path = foxglove_pose_mcap(tmp_path / "fox.mcap", t, p, stamp=stamp)
    assert detect_format(path) == "mcap-json"
    demo = load_demos([path], IngestOptions())[0]
    assert close(demo.poses, p)
    assert demo.provenance.selector == "/ee"
    expected_start = t[0] if stamp else t[0] + 5_000_000  # falls back to the log time
    assert demo.provenance.start_time_s == pytest.approx(expected_start / 1e9)
    with pytest.raises(IngestError, match=r"no channel '/x'; pose channels: /ee"):
        load_demos([path], IngestOptions(topic="/x"))
    with pytest.raises(IngestError, match=r"'/log' has schema 'foxglove.Log'"):
        load_demos([path], IngestOptions(topic="/log"))
    rows = {r[0]: r for r in inspect_source(path).tables[0].rows}
    assert rows["/ee"][1:4] == ("foxglove.PoseInFrame", "json", "50")


def test_inspect_refuses_an_unknown_format_name(tmp_path):
    t, p, _ = trajectory(20)
    path = rostopic_csv(tmp_path / "a.csv", t, p)
    with pytest.raises(ConfigError, match=r"--format 'png' is not one of auto, rosbag"):
        inspect_source(path, "png")


def test_motive_rigid_body_in_millimetres_with_occlusions(tmp_path):
    t, bodies = motive_bodies(80, ("tool", "Rigid Body 2"), (2, 3))
    occ = [10, 11, 12, 40]
    path = motive_csv(tmp_path / "take.csv", bodies, t, occluded={"tool": occ})
    assert detect_format(path) == "motive"
    demo = load_demos([path], IngestOptions(rigid_body="tool"))[0]
    assert demo.fps == 120 and len(demo) == 80
    seen = np.setdiff1d(np.arange(80), occ)
    assert close(demo.poses[seen], bodies["tool"][seen])
    assert "dropped 4 occluded frames" in demo.provenance.fixes
    # occluded frames were bridged by interpolation
    assert np.abs(demo.poses[occ, :3] - bodies["tool"][occ, :3]).max() < 1e-3
    other = load_demos([path], IngestOptions(rigid_body="Rigid Body 2"))[0]
    assert close(other.poses, bodies["Rigid Body 2"])
    s = inspect_source(path)
    assert [r[0] for r in s.tables[0].rows] == ["tool", "Rigid Body 2"]
    assert ("Length Units", "Millimeters") in s.facts


def test_motive_in_metres_and_unit_override(tmp_path):
    t, bodies = motive_bodies(40, ("tool", "Rigid Body 2"), (2, 3))
    one = {"tool": bodies["tool"]}
    path = motive_csv(tmp_path / "m.csv", one, t, unit="Meters")
    assert close(load_demos([path], IngestOptions())[0].poses, one["tool"])
    forced = load_demos([path], IngestOptions(length_unit="mm"))[0]
    assert close(forced.positions, one["tool"][:, :3] * 1e-3)


def test_motive_errors(tmp_path):
    t, bodies = motive_bodies(40, ("tool", "Rigid Body 2"), (2, 3))
    path = motive_csv(tmp_path / "two.csv", bodies, t)
    with pytest.raises(
        IngestError, match=r"several rigid bodies; choose one with --rigid-body: tool, Rigid Body 2"
    ):
        load_demos([path], IngestOptions())
    with pytest.raises(IngestError, match=r"no rigid body 'hand'; rigid bodies: tool, Rigid Body 2"):
        load_demos([path], IngestOptions(rigid_body="hand"))
    euler = motive_csv(tmp_path / "e.csv", bodies, t, rotation_type="XYZ")
    with pytest.raises(IngestError, match=r"Rotation Type 'XYZ'.*Quaternion"):
        load_demos([euler], IngestOptions(rigid_body="tool"))
    text = path.read_text().splitlines()
    (tmp_path / "cut.csv").write_text("\n".join(text[:4]) + "\n")
    with pytest.raises(IngestError, match=r"cut.csv: no axis row starting with 'Frame,'"):
        load_demos([tmp_path / "cut.csv"], IngestOptions(rigid_body="tool"))
    text[20] = text[20].replace(text[20].split(",")[3], "abc", 1)
    (tmp_path / "bad.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(IngestError, match=r"bad.csv: line 21: "):
        load_demos([tmp_path / "bad.csv"], IngestOptions(rigid_body="tool"))


@pytest.mark.parametrize("stamp", [True, False])
def test_rostopic_echo_csv(tmp_path, stamp):
    t, p, _ = trajectory(45, seed=4)
    path = rostopic_csv(tmp_path / "echo.csv", t, p, stamp=stamp)
    assert detect_format(path) == "rostopic-csv"
    demo = load_demos([path], IngestOptions())[0]
    assert close(demo.poses, p)
    assert demo.provenance.selector == "field.pose"
    start = t[0] if stamp else t[0] + 3_000_000
    assert demo.provenance.start_time_s == pytest.approx(start / 1e9)


def test_generic_csv_wxyz_milliseconds_and_gripper(tmp_path):
    t, p, g = trajectory(50, seed=5)
    df = pd.DataFrame(
        {
            "stamp_ms": (t - t[0]) / 1e6,
            "px": p[:, 0] * 1000, "py": p[:, 1] * 1000, "pz": p[:, 2] * 1000,
            "w": p[:, 6], "i": p[:, 3], "j": p[:, 4], "k": p[:, 5],
            "grip": g,
        }
    )  # fmt: skip
    path = tmp_path / "log.csv"
    df.to_csv(path, index=False, float_format="%.17g")
    table = TableMapping(
        time_column="stamp_ms",
        time_unit="ms",
        position_columns=("px", "py", "pz"),
        quaternion_columns=("w", "i", "j", "k"),
        quaternion_order="wxyz",
        gripper_columns=("grip",),
    )
    demo = load_demos([path], IngestOptions(table=table, length_unit="mm"))[0]
    assert close(demo.poses, p)
    assert close(demo.gripper[:, 0], g)
    assert demo.gripper_names == ("grip",)
    with pytest.raises(
        IngestError, match=r"log.csv: no column\(s\) 'time', 'x'.*'qx'.*columns: stamp_ms, px"
    ):
        load_demos([path], IngestOptions())


def test_generic_parquet_with_euler_degrees(tmp_path):
    t, p, _ = trajectory(50, seed=6)
    eul = Rotation.from_quat(p[:, 3:]).as_euler("ZYX", degrees=True)
    df = pd.DataFrame({"t": (t - t[0]) / 1e9, "x": p[:, 0], "y": p[:, 1], "z": p[:, 2]})
    df[["yaw", "pitch", "roll"]] = eul
    path = tmp_path / "log.parquet"
    df.to_parquet(path)
    table = TableMapping(
        time_column="t", euler_columns=("yaw", "pitch", "roll"), euler_convention="ZYX",
        euler_unit="deg",
    )  # fmt: skip
    demo = load_demos([path], IngestOptions(table=table))[0]
    dots = np.abs((demo.quaternions * p[:, 3:]).sum(1))
    assert close(demo.positions, p[:, :3]) and close(dots, 1.0)


def _lerobot_folder(tmp_path, p, g):
    """A foreign layout: state = [gripper, x, y, z, qw, qx, qy, qz]."""
    n = len(p)
    wxyz = p[:, [6, 3, 4, 5]]
    fake = np.concatenate([g[:, None], p[:, :3], wxyz], axis=1)
    # write through the store writer, then the state's first 7 names are not a pose
    demo = Demo("ep", 50, p, fake, tuple(f"s{i}" for i in range(8)), "pour")
    return write_store([demo], tmp_path / "lr"), n


def test_lerobot_folder_with_a_custom_layout(tmp_path):
    _, p, g = trajectory(40, seed=7)
    root, _ = _lerobot_folder(tmp_path, p, g)
    assert detect_format(root) == "lerobot"
    mapping = LeRobotMapping(
        state_feature="observation.state_f64", pose_offset=8, quaternion_order="wxyz",
        gripper_indices=(7,),
    )  # fmt: skip
    demo = load_demos([root], IngestOptions(lerobot=mapping))[0]
    assert close(demo.poses, p) and close(demo.gripper[:, 0], g)
    assert demo.task == "pour" and demo.name == "lr#ep0"
    assert demo.gripper_names == ("s0",)
    with pytest.raises(IngestError, match=r"no feature 'obs'"):
        load_demos([root], IngestOptions(lerobot=LeRobotMapping(state_feature="obs")))
    with pytest.raises(IngestError, match=r"has 15 values"):
        load_demos([root], IngestOptions(lerobot=LeRobotMapping(pose_offset=12)))
    assert ("episodes", "1") in inspect_source(root).facts


def test_options_that_do_not_apply_are_refused(tmp_path):
    t, p, _ = trajectory(40)
    path = rostopic_csv(tmp_path / "echo.csv", t, p)
    with pytest.raises(IngestError, match=r"--rigid-body does not apply to a rostopic-csv source"):
        load_demos([path], IngestOptions(rigid_body="tool"))
