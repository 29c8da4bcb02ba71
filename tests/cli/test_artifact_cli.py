"""CLI of the artifact area: package, package-task, info, rollout (CSV, MCAP, rosbag2), verify."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_helpers import run_cli as _cli
from cli_helpers import run_ok as _ok
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from lieskill.cli import main
from lieskill.pipeline import Workspace, build_stages, run_stages
from lieskill.pipeline.examples import example_config, init_workspace
from lieskill.runtime.artifact import manifest_digest
from lieskill.schemas.config import parse_config

# one worker runs the whole module: its module-scoped workspace (20 s to train) is built once,
# not once per stretch of this module's tests that xdist hands a worker between others
pytestmark = pytest.mark.xdist_group("artifact_cli")

START = "0.62,0.0,0.75,1,0,0,0"


def _tiny_workspace(root: Path, example: str) -> Path:
    # 2 epochs, no binding wall-clock cap: `verify` re-trains and compares weights, which a cap
    # makes depend on the machine's load (a loaded run stopped the approach after 1 epoch)
    cfg = example_config(example, 100_000.0, 2).model_dump(mode="json")
    for s in cfg["skills"]:
        s["model"]["flow"]["hidden"] = [8, 8]
        s["model"]["primitive"].update(hidden=[8], omega_hidden=[8])
        s["train"]["threads"] = 1
        s["stride"] = 10
    cfg["report"]["enabled"] = False
    init_workspace(root, example, 2, config=parse_config(cfg))
    ws = Workspace.open(root)
    stages = build_stages(ws, ws.config(), lambda _: None)
    only = {s.name for s in stages if s.name.split(":")[0] in ("ingest", "prepare", "segment", "train")}
    run_stages(stages, ws.lock_path, lambda _: None, only=only)
    return root


@pytest.fixture(scope="module")
def swipe_ws(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny swipe workspace (2 demos, ψ 8×8, 2 epochs) run through the real pipeline."""
    root = _tiny_workspace(tmp_path_factory.mktemp("swipe_cli") / "ws", "swipe")
    main_args = ["package", str(root / "skills" / "swipe")]
    try:
        main(main_args)
    except SystemExit as exc:
        assert exc.code in (0, None)
    return root


def test_package_writes_folder_and_zip(swipe_ws: Path) -> None:
    art = swipe_ws / "artifacts"
    assert (art / "swipe" / "manifest.json").is_file() and (art / "swipe.lieskill").is_file()


def test_info(swipe_ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _ok(["info", str(swipe_ws / "artifacts" / "swipe.lieskill")], capsys)
    for word in (
        "swipe",
        "se3 / decoupled",
        "limit_cycle",
        "integrity",
        "evaluator here",
        "native kernel (PyTorch BLAS)",
        "sources/swipe_000",
        "best_val_loss",
    ):
        assert word in out, word


def test_info_refuses_a_tampered_artifact(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    art = tmp_path / "swipe"
    shutil.copytree(swipe_ws / "artifacts" / "swipe", art)
    (art / "config.json").write_text("{}")
    code, _, err = _cli(["info", str(art)], capsys)
    assert code == 8 and "config.json was modified" in err and len(err.strip().splitlines()) == 1


def test_rollout_csv_and_retarget(swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "traj.csv"
    _ok(["rollout", str(swipe_ws / "artifacts" / "swipe.lieskill"), "--start", START, "--steps", "20",
         "--dt", "0.01", "--out", str(out)], capsys)  # fmt: skip
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 21 and list(rows[0]) == ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]
    np.testing.assert_allclose(
        [float(rows[0][k]) for k in ("x", "y", "z", "qx", "qw")], [0.62, 0, 0.75, 1, 0]
    )
    assert float(rows[-1]["t"]) == pytest.approx(0.2)
    moved = tmp_path / "moved.csv"
    _ok(["rollout", str(swipe_ws / "artifacts" / "swipe"), "--start", START, "--steps", "20",
         "--target", "0.1,0.2,0.3", "--out", str(moved), "--mode", "reactive"], capsys)  # fmt: skip
    rows2 = list(csv.DictReader(moved.open()))
    assert rows2[5] != rows[5]


def test_rollout_reports_the_distance_to_the_target_it_ran_to(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With --target the printed final distance is to the new x_H (it was to the packaged one)."""
    from lieskill.runtime import load_skill

    art = swipe_ws / "artifacts" / "swipe"
    out = tmp_path / "moved.csv"
    printed = _ok(["rollout", str(art), "--start", START, "--steps", "20", "--target", "0.1,0.2,0.3",
                   "--out", str(out)], capsys)  # fmt: skip
    last = np.loadtxt(out, delimiter=",", skiprows=1)[-1, 1:]
    skill = load_skill(art)
    new, old = float(skill.retarget([0.1, 0.2, 0.3]).distance(last)), float(skill.distance(last))
    assert f"{new:.4g}" != f"{old:.4g}"
    assert printed.strip().endswith(f"final distance to x_H {new:.4g}")


def test_rollout_mcap_file_and_bag(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    out = tmp_path / "traj.mcap"
    art = str(swipe_ws / "artifacts" / "swipe")
    _ok(["rollout", art, "--start", START, "--steps", "30", "--out", str(out)], capsys)
    with out.open("rb") as fh:
        msgs = list(make_reader(fh).iter_messages())
    assert len(msgs) == 31
    schema, channel, message = msgs[0]
    assert schema is not None and schema.name == "geometry_msgs/msg/PoseStamped"
    assert channel.topic == "/lieskill/swipe/pose"
    first = ts.deserialize_cdr(message.data, "geometry_msgs/msg/PoseStamped")
    assert first.header.frame_id == "world"
    assert (first.pose.position.x, first.pose.orientation.x) == pytest.approx((0.62, 1.0))
    bag = tmp_path / "bag"
    _ok(["rollout", art, "--start", START, "--steps", "9", "--out", str(bag)], capsys)
    with Reader(bag) as reader:
        assert reader.message_count == 10
        assert [c.msgtype for c in reader.connections] == ["geometry_msgs/msg/PoseStamped"]


def test_rollout_bad_inputs(swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    art = str(swipe_ws / "artifacts" / "swipe")
    code, _, err = _cli(["rollout", art, "--start", "1,2,3", "--out", str(tmp_path / "a.csv")], capsys)
    assert code == 2 and "--start" in err
    code, _, err = _cli(["rollout", art, "--start", START, "--out", str(tmp_path / "a.txt")], capsys)
    assert code == 2 and ".csv or .mcap" in err
    code, _, err = _cli(
        ["rollout", str(tmp_path / "none"), "--start", START, "--out", str(tmp_path / "a.csv")], capsys
    )
    assert code == 8 and "no such artifact" in err


def test_verify_reproduces_an_untouched_workspace(swipe_ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _ok(
        ["verify", str(swipe_ws / "artifacts" / "swipe.lieskill"), "--workspace", str(swipe_ws)], capsys
    )
    assert "swipe: weights same" in out and "verify: reproduced" in out
    out = _ok(
        ["verify", str(swipe_ws / "artifacts" / "swipe"), "--workspace", str(swipe_ws), "--tolerant"], capsys
    )
    assert "verify: reproduced" in out


def test_verify_fails_after_an_input_changed(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ws = tmp_path / "ws"
    shutil.copytree(swipe_ws, ws)
    with (ws / "sources" / "swipe_001" / "metadata.yaml").open("a") as fh:
        fh.write("# edited\n")
    code, out, _ = _cli(["verify", str(ws / "artifacts" / "swipe"), "--workspace", str(ws)], capsys)
    assert code == 1
    assert "NOT reproduced" in out and "sources/swipe_001" in out and "content changed" in out


def _with_recorded_metric(src: Path, dst: Path, key: str, factor: float) -> float:
    """Copy artifact folder ``src`` to ``dst`` with metric ``key`` recorded ``factor`` × its value.

    The manifest is re-hashed as the packager hashes it, so the copy is an intact artifact
    whose recorded headline differs from what the (bit-identical) re-run produces, as
    when it was packaged on a machine whose training came out differently.
    """
    shutil.copytree(src, dst)
    m = json.loads((dst / "manifest.json").read_text())
    m["metrics"][key] = m["metrics"][key] * factor
    m["manifest_sha256"] = manifest_digest(m)
    (dst / "manifest.json").write_text(json.dumps(m, indent=2, sort_keys=True) + "\n")
    return float(m["tolerances"][key])


def test_verify_tolerant_fails_when_a_metric_is_outside_its_tolerance(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = swipe_ws / "artifacts" / "swipe"
    tol = _with_recorded_metric(src, tmp_path / "far" / "swipe", "best_val_loss", 2.0)
    assert tol < 0.5  # the re-run's value is half the recorded one: 50 % off
    art = str(tmp_path / "far" / "swipe")
    code, out, _ = _cli(["verify", art, "--workspace", str(swipe_ws), "--tolerant"], capsys)
    assert code == 1, out
    (verdict,) = [ln for ln in out.splitlines() if "NOT reproduced" in ln]
    assert "metric best_val_loss" in verdict and f"> {tol:.0%}" in verdict
    metric = {ln.split()[2]: ln for ln in out.splitlines() if ln.startswith("swipe: metric ")}
    assert metric["best_val_loss"].endswith("DIFFERS")
    assert metric["initial_val_loss"].endswith("ok") and metric["best_train_loss"].endswith("ok")
    assert "swipe: weights same" in out  # not what --tolerant compares
    # without --tolerant the weights decide, and they are the same: reproduced
    out = _ok(["verify", art, "--workspace", str(swipe_ws)], capsys)
    assert "verify: reproduced" in out
    # inside its tolerance the same edit passes
    _with_recorded_metric(src, tmp_path / "near" / "swipe", "best_val_loss", 1 + tol / 2)
    near = str(tmp_path / "near" / "swipe")
    out = _ok(["verify", near, "--workspace", str(swipe_ws), "--tolerant"], capsys)
    assert "verify: reproduced" in out


def test_verify_tolerant_does_not_compare_metrics_without_a_tolerance(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """best_epoch has no stated tolerance: across machines it is shown, not compared."""
    dst = tmp_path / "epoch" / "swipe"
    shutil.copytree(swipe_ws / "artifacts" / "swipe", dst)
    m = json.loads((dst / "manifest.json").read_text())
    assert "best_epoch" not in m["tolerances"]
    m["metrics"]["best_epoch"] += 3
    m["manifest_sha256"] = manifest_digest(m)
    (dst / "manifest.json").write_text(json.dumps(m, indent=2, sort_keys=True) + "\n")
    out = _ok(["verify", str(dst), "--workspace", str(swipe_ws), "--tolerant"], capsys)
    (line,) = [ln for ln in out.splitlines() if ln.startswith("swipe: metric best_epoch")]
    assert line.endswith("differs (not compared)") and "no tolerance" in line
    assert "verify: reproduced" in out


def test_verify_finds_moved_inputs_and_reports_missing(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    elsewhere = tmp_path / "copies" / "deep"
    elsewhere.mkdir(parents=True)
    shutil.copytree(swipe_ws / "sources" / "swipe_000", elsewhere / "swipe_000")
    code, out, _ = _cli(
        ["verify", str(swipe_ws / "artifacts" / "swipe"), "--workspace", str(tmp_path)], capsys
    )
    assert (
        code == 1 and "input sources/swipe_000: found" in out and "input sources/swipe_001 not found" in out
    )


def test_package_without_workspace_and_task(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    train = tmp_path / "swipe"
    shutil.copytree(swipe_ws / "skills" / "swipe", train)
    out = _ok(["package", str(train), "--data", str(swipe_ws / "segments" / "skills" / "swipe"),
               "--out", str(tmp_path / "arts")], capsys)  # fmt: skip
    assert "cannot re-run" in out
    code, out, _ = _cli(["verify", str(tmp_path / "arts" / "swipe"), "--workspace", str(swipe_ws)], capsys)
    assert code == 1 and "no workspace configuration" in out
    _ok(["package-task", "wipe", str(tmp_path / "arts" / "swipe"), "--out", str(tmp_path / "arts"),
         "--tolerance", "0.05"], capsys)  # fmt: skip
    out = _ok(["info", str(tmp_path / "arts" / "wipe.lieskill")], capsys)
    assert "skill 1" in out and "0.05" in out
    csv_out = tmp_path / "task.csv"
    _ok(["rollout", str(tmp_path / "arts" / "wipe"), "--start", START, "--steps", "3", "--out", str(csv_out)],
        capsys)  # fmt: skip
    assert csv_out.read_text().splitlines()[0].endswith(",skill")


def test_door_task_packaged_run_and_verified(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = _tiny_workspace(tmp_path / "door", "door")
    out = _ok(["package", str(root / "skills" / "approach")], capsys)
    assert "waiting for grasp_twist_pull" in out
    out = _ok(["package", str(root / "skills" / "grasp_twist_pull")], capsys)
    assert "packaged task" in out
    # the workspace form runs the pipeline's package stages (same artifacts, byte for byte)
    first = (root / "artifacts" / "open_door.lieskill").read_bytes()
    out = _ok(["package", str(root)], capsys)
    assert "package:task:open_door" in out
    assert (root / "artifacts" / "open_door.lieskill").read_bytes() == first
    task = root / "artifacts" / "open_door.lieskill"
    out = _ok(["info", str(task)], capsys)
    assert "approach" in out and "grasp_twist_pull" in out and "0.01" in out
    traj = tmp_path / "door.csv"
    _ok(["rollout", str(task), "--start", "0.5,0.1,0.4,0,0,0,1", "--gripper", "0.02", "--steps", "5",
         "--out", str(traj)], capsys)  # fmt: skip
    header = traj.read_text().splitlines()[0]
    assert header == "t,x,y,z,qx,qy,qz,qw,gripper_0,skill"
    out = _ok(["verify", str(task), "--workspace", str(root)], capsys)
    assert "approach: weights same" in out and "grasp_twist_pull: weights same" in out
    assert out.count("ingest: running") == 1  # one re-run for both skills


def test_verify_refuses_a_tampered_artifact(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    art = tmp_path / "swipe"
    shutil.copytree(swipe_ws / "artifacts" / "swipe", art)
    raw = bytearray((art / "model.safetensors").read_bytes())
    raw[-2] ^= 0x10
    (art / "model.safetensors").write_bytes(bytes(raw))
    code, out, err = _cli(["verify", str(art), "--workspace", str(swipe_ws)], capsys)
    assert code == 8 and "model.safetensors was modified" in err and "ingest" not in out


# ---------------------------------------------------------------------- verify never deletes, never escapes
def test_verify_keep_refuses_the_workspace_and_non_empty_folders(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 11.1: --keep used to rmtree its folder first; --keep WS erased the workspace."""
    art = str(swipe_ws / "artifacts" / "swipe")
    before = sorted(p.relative_to(swipe_ws) for p in swipe_ws.rglob("*"))
    for keep in (swipe_ws, swipe_ws.parent, swipe_ws / ".."):
        code, out, err = _cli(["verify", art, "--workspace", str(swipe_ws), "--keep", str(keep)], capsys)
        assert code == 2 and "--keep" in err and "workspace" in err, err
        assert len(err.strip().splitlines()) == 1 and "ingest" not in out
    assert sorted(p.relative_to(swipe_ws) for p in swipe_ws.rglob("*")) == before
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    code, _, err = _cli(["verify", art, "--workspace", str(swipe_ws), "--keep", str(mine)], capsys)
    assert code == 2 and "not empty" in err and (mine / "thesis.tex").read_text() == "precious"
    afile = tmp_path / "a-file"
    afile.write_text("x")
    code, _, err = _cli(["verify", art, "--workspace", str(swipe_ws), "--keep", str(afile)], capsys)
    assert code == 2 and "not a folder" in err and afile.read_text() == "x"
    link = tmp_path / "link"
    link.symlink_to(swipe_ws)
    code, _, err = _cli(["verify", art, "--workspace", str(swipe_ws), "--keep", str(link)], capsys)
    assert code == 2 and "workspace" in err
    assert sorted(p.relative_to(swipe_ws) for p in swipe_ws.rglob("*")) == before


def test_verify_keep_uses_a_new_or_empty_folder(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    out = _ok(["verify", str(swipe_ws / "artifacts" / "swipe"), "--workspace", str(swipe_ws),
               "--keep", str(empty)], capsys)  # fmt: skip
    assert "verify: reproduced" in out
    assert (empty / "lieskill.yaml").is_file()
    assert (empty / "skills" / "swipe" / "model.safetensors").is_file()


def _with_recorded_source(src: Path, dst: Path, path: str) -> Path:
    """Copy artifact ``src`` to ``dst`` with its first recorded input path replaced (manifest re-hashed)."""
    shutil.copytree(src, dst)
    m = json.loads((dst / "manifest.json").read_text())
    m["dataset"]["sources"][0]["path"] = path
    m["manifest_sha256"] = manifest_digest(m)
    (dst / "manifest.json").write_text(json.dumps(m))
    return dst


@pytest.mark.parametrize("path", ["/", "/etc/passwd", "../../../../../../etc/passwd", "sources/../../x", ""])
def test_verify_refuses_recorded_paths_outside_the_workspace(
    swipe_ws: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    path: str,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Issue 11.9: a recorded "/" walked the whole file system, "../../.." hashed a system file."""
    from lieskill.stages.ingest import hashing

    hashed: list[Path] = []
    real = hashing.sha256_of
    monkeypatch.setattr(hashing, "sha256_of", lambda p: hashed.append(Path(p)) or real(p))
    art = _with_recorded_source(swipe_ws / "artifacts" / "swipe", tmp_path / "swipe", path)
    code, out, err = _cli(["verify", str(art), "--workspace", str(swipe_ws)], capsys)
    assert code == 8, (out, err)
    assert "workspace" in err and len(err.strip().splitlines()) == 1 and "ingest" not in out
    assert hashed == [] and "sha256" not in out + err


def test_verify_does_not_follow_a_symlink_out_of_the_workspace(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ws = tmp_path / "ws"
    shutil.copytree(swipe_ws, ws, symlinks=True)
    (ws / "escape").symlink_to("/etc")
    art = _with_recorded_source(ws / "artifacts" / "swipe", tmp_path / "swipe", "escape/passwd")
    code, out, err = _cli(["verify", str(art), "--workspace", str(ws)], capsys)
    assert code == 8 and "outside the workspace" in err and "sha256" not in out


# ---------------------------------------------------------------------- info on crafted manifests (11.9)
def _crafted(src: Path, dst: Path, edit: Any) -> Path:
    shutil.copytree(src, dst)
    m = json.loads((dst / "manifest.json").read_text())
    edit(m)
    m["manifest_sha256"] = manifest_digest(m)
    (dst / "manifest.json").write_text(json.dumps(m))
    return dst


@pytest.mark.parametrize("name", ["[/]", "[bold red]evil[/bold red]", "a\x1b[2Jb", "[link=file:///etc]x[/link]"])
def test_info_prints_artifact_text_as_text(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    """Rich markup (or a terminal escape) in a manifest is shown literally, never interpreted."""

    def edit(m: dict[str, Any]) -> None:
        m["name"] = name
        m["target"]["frame_id"] = name
        m["dataset"]["sources"][0]["role"] = name

    art = _crafted(swipe_ws / "artifacts" / "swipe", tmp_path / "swipe", edit)
    out = _ok(["info", str(art)], capsys)
    shown = name.replace("\x1b", "\\x1b")
    assert shown in out and "\x1b" not in out
    assert out.count(shown) >= 2  # title and frame (the narrow role column may wrap)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda m: m.pop("network"), "has no 'network'"),
        (lambda m: m.pop("target"), "has no 'target'"),
        (lambda m: m["network"].__setitem__("field_spec", 3), "network.field_spec"),
        (lambda m: m.__setitem__("metrics", {"x": [1]}), "metrics.x"),
        (lambda m: m["dataset"]["sources"].append({"path": 1}), r"dataset.sources\[2\]"),
        (lambda m: m.__setitem__("kind", "model"), "'kind'"),
        (lambda m: m.__setitem__("files", []), "'files'"),
    ],
)
def test_info_and_load_refuse_malformed_manifests_in_one_line(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: Any, match: str
) -> None:
    import re

    art = _crafted(swipe_ws / "artifacts" / "swipe", tmp_path / "swipe", edit)
    rollout = ["rollout", str(art), "--start", START, "--out", str(tmp_path / "r.csv")]
    for cmd in (["info", str(art)], rollout):
        code, out, err = _cli(cmd, capsys)
        assert code == 8, (cmd, out, err)
        assert len(err.strip().splitlines()) == 1 and re.search(match, err), err
    assert not (tmp_path / "r.csv").exists()


def test_info_refuses_a_zip_bomb_without_inflating_it(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import zipfile

    bomb = tmp_path / "bomb.lieskill"
    shutil.copyfile(swipe_ws / "artifacts" / "swipe.lieskill", bomb)
    with zipfile.ZipFile(bomb, "a", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("report/zeros.bin", bytes(16 << 20))
    assert bomb.stat().st_size < (swipe_ws / "artifacts" / "swipe.lieskill").stat().st_size + 100_000
    code, _, err = _cli(["info", str(bomb)], capsys)
    assert code == 8 and "zip bomb" in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------------- rollout inputs (11.10, 11.15)
def test_rollout_refuses_a_zero_quaternion_before_writing(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    art = str(swipe_ws / "artifacts" / "swipe")
    out = tmp_path / "nan.csv"
    code, _, err = _cli(["rollout", art, "--start", "0.6,0,0.75,0,0,0,0", "--out", str(out)], capsys)
    assert code == 2 and "zero quaternion" in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and not list(tmp_path.iterdir())
    code, _, err = _cli(["rollout", art, "--start", START, "--dt", "inf", "--out", str(out)], capsys)
    assert code != 0 and code != 70 and not out.exists()
    code, _, err = _cli(["rollout", art, "--start", START, "--target", "0.6,0,0.75,0,0,0,0",
                         "--out", str(out)], capsys)  # fmt: skip
    assert code == 5 and "zero quaternion" in err and not out.exists()


def test_rollout_never_replaces_a_folder_it_did_not_write(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    code, _, err = _cli(["rollout", str(swipe_ws / "artifacts" / "swipe"), "--start", START, "--steps", "3",
                         "--out", str(mine)], capsys)  # fmt: skip
    assert code == 2 and "not a rosbag2" in err and (mine / "notes.txt").read_text() == "keep"


def test_rollout_start_takes_the_skills_own_state_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An Rⁿ skill takes n numbers for --start (it wanted 7), and the error says which."""
    import sys

    sys.path.insert(0, str(Path(__file__).parents[1] / "runtime"))
    from artifact_factory import packaged, r2_skill_data

    art = packaged(tmp_path, r2_skill_data())
    out = tmp_path / "plane.csv"
    _ok(["rollout", str(art), "--start", "2.3,-0.8", "--steps", "5", "--out", str(out)], capsys)
    rows = out.read_text().splitlines()
    assert rows[0] == "t,s0,s1" and len(rows) == 7
    code, _, err = _cli(["rollout", str(art), "--start", START, "--out", str(out)], capsys)
    assert code == 2 and "needs 2 finite numbers (the 2 coordinates of this r2 skill)" in err


# ---------------------------------------------------------------------- signatures (11.4)
def test_keygen_package_sign_info_and_verify_key(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import os
    import stat

    out = _ok(["keygen", "--out", str(tmp_path / "keys")], capsys)
    priv, pub = tmp_path / "keys" / "lieskill_ed25519", tmp_path / "keys" / "lieskill_ed25519.pub"
    assert stat.S_IMODE(os.stat(priv).st_mode) == 0o600 and "fingerprint" in out
    fp = out.split("fingerprint ")[1].strip()
    code, _, err = _cli(["keygen", "--out", str(tmp_path / "keys")], capsys)
    assert code == 2 and "already exists" in err
    _ok(["keygen", "--out", str(tmp_path / "other")], capsys)
    ws = tmp_path / "ws"
    shutil.copytree(swipe_ws, ws)
    out = _ok(["package", str(ws), "--sign", str(priv)], capsys)
    assert "package:swipe" in out and "signed with" in out
    for art in (ws / "artifacts" / "swipe", ws / "artifacts" / "swipe.lieskill"):
        m = json.loads((ws / "artifacts" / "swipe" / "manifest.json").read_text())
        assert m["signer"]["fingerprint"] == fp
        info = _ok(["info", str(art), "--key", str(pub)], capsys)
        assert f"valid, ed25519 key {fp[:16]}" in info
    info = _ok(["info", str(swipe_ws / "artifacts" / "swipe")], capsys)
    assert "unsigned" in info
    code, _, err = _cli(["info", str(swipe_ws / "artifacts" / "swipe"), "--key", str(pub)], capsys)
    assert code == 8 and "not signed" in err
    code, out, err = _cli(["verify", str(ws / "artifacts" / "swipe"), "--workspace", str(ws),
                           "--key", str(tmp_path / "other" / "lieskill_ed25519.pub")], capsys)  # fmt: skip
    assert code == 8 and "not one of the 1 trusted" in err and "ingest" not in out
    out = _ok(["verify", str(ws / "artifacts" / "swipe"), "--workspace", str(ws), "--key", str(pub)], capsys)
    assert "signature: valid" in out and "verify: reproduced" in out
    # the train-folder form signs too
    out = _ok(["package", str(ws / "skills" / "swipe"), "--out", str(tmp_path / "arts"), "--sign", str(priv)],
              capsys)  # fmt: skip
    assert "signer" in json.loads((tmp_path / "arts" / "swipe" / "manifest.json").read_text())
    os.chmod(priv, 0o640)
    code, _, err = _cli(["package", str(ws), "--sign", str(priv)], capsys)
    assert code == 2 and "chmod 600" in err


def test_verify_of_manifests_without_dataset_or_weights_is_one_line(
    swipe_ws: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = swipe_ws / "artifacts" / "swipe"
    art = _crafted(src, tmp_path / "a" / "swipe", lambda m: m.update(dataset=None))
    code, out, err = _cli(["verify", str(art), "--workspace", str(swipe_ws)], capsys)
    assert code == 1 and "records no input files" in out and not err

    def no_weights(m: dict[str, Any]) -> None:
        del m["files"]["model.safetensors"]

    art = _crafted(swipe_ws / "artifacts" / "swipe", tmp_path / "b" / "swipe", no_weights)
    (art / "model.safetensors").unlink()
    for cmd in (["verify", str(art), "--workspace", str(swipe_ws)], ["info", str(art)]):
        code, _, err = _cli(cmd, capsys)
        assert code == 8 and "lists no model.safetensors" in err and len(err.strip().splitlines()) == 1
