"""`lieskill sim ARTIFACT`: the files it writes (sim.json, CSV, MCAP, rerun, GIF), its one-line errors."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from PIL import Image

from lieskill.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cli"))

from cli_helpers import run_cli as _cli

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("sim")]


@pytest.fixture(scope="module")
def door_run(door_artifact: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim_out") / "door"
    try:
        main(["sim", str(door_artifact), "--out", str(out), "--frames", "4", "--duration", "3"])
    except SystemExit as exc:
        assert exc.code in (0, None)
    return out


def test_every_output_is_written(door_run: Path) -> None:
    out = door_run
    names = {p.name for p in out.iterdir()}
    assert names == {
        "sim.json",
        "joints.csv",
        "end_effector.csv",
        "trajectory.mcap",
        "sim.rrd",
        "animation.gif",
        "still.png",
        "door.urdf",
    }
    s = json.loads((out / "sim.json").read_text())
    assert s["schema"] == "lieskill.sim" and s["policy"]["kind"] == "task"
    for key in ("tracking", "pushes", "joint_limits", "joint_velocity", "contacts", "door", "success"):
        assert key in s
    assert s["run"]["simulated_s"] == pytest.approx(3.0)
    assert len(s["pushes"]) == 1  # the default push
    rows = list(csv.DictReader((out / "joints.csv").open()))
    assert len(rows) == 301 and float(rows[-1]["t"]) == pytest.approx(3.0)
    assert {"q_joint1", "qd_cmd_joint7", "tau_joint4", "min_margin"} <= set(rows[0])
    ee = list(csv.DictReader((out / "end_effector.csv").open()))
    assert {"x", "cmd_qw", "gripper_0", "door_angle", "push"} <= set(ee[0])
    with (out / "trajectory.mcap").open("rb") as f:
        topics = {ch.topic for ch in make_reader(f).get_summary().channels.values()}  # type: ignore[union-attr]
    assert topics == {"/joint_states", "/ee_pose", "/ee_pose_commanded", "/gripper", "/door/joint_states"}
    with Image.open(out / "animation.gif") as gif:
        assert gif.n_frames == 4
    assert (out / "sim.rrd").stat().st_size > 1000


def test_an_existing_folder_that_is_not_a_simulation_is_refused(
    door_artifact: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "keep.txt").write_text("mine")
    code, _, err = _cli(["sim", door_artifact, "--out", tmp_path, "--duration", "1"], capsys)
    assert code == 9 and "not a simulation's output" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "keep.txt").read_text() == "mine"


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--start", "0.5,0,0.3"], "--start"),
        (["--base", "a,b,c,d"], "--base"),
        (["--robot", "ur5"], "not simulated"),
        (["--scene", "kitchen"], "unknown"),
        (["--duration", "0"], "--duration"),
        (["--start", "5,5,5,0,0,0,1"], "no base position of the Panda reaches"),
        (["--start", "5,5,5,0,0,0,1", "--base", "0,0,0,0"], "cannot reach the start"),
        (["--scene", "table"], "needs a limit-cycle skill"),
    ],
)
def test_bad_options_are_one_line(
    door_artifact: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    args: list[str],
    says: str,
) -> None:
    code, _, err = _cli(["sim", door_artifact, "--out", tmp_path / "o", *args, "--frames", "0"], capsys)
    assert code == 9, err
    assert says in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # nothing half-written
