"""The ROS commands without ROS: one clear line, the layering, the parameters, the bundled ROS package."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest

from lieskill.cli import main
from lieskill.errors import ConfigError
from lieskill.ros import PACKAGE_PATH
from lieskill.ros.params import FAKE_ROBOT_PARAMS, SERVE_PARAMS, read_params

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "src" / "lieskill"


def _cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        main(args)
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def _has_rospy() -> bool:
    try:
        import rospy  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(_has_rospy(), reason="this Python has rospy: the message for its absence cannot show")
def test_serve_without_rospy_says_how_to_get_it_in_one_line(
    point_artifact: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for args in (["serve", str(point_artifact), "--ros"], ["fake-robot"]):
        code, _, err = _cli(args, capsys)
        assert code == 9, err
        assert len(err.strip().splitlines()) == 1 and "make ros" in err and ".venv-ros" in err
        assert "Traceback" not in err


def test_serve_refuses_bad_command_lines_in_one_line(
    point_artifact: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for args, word in (
        (["serve", str(point_artifact)], "--ros"),
        (["serve", str(point_artifact), "--ros", "--rate", "5"], "_rate:=100"),
        (["serve", str(point_artifact), "other", "--ros"], "one artifact"),
        (["fake-robot", "stray"], "no arguments"),
    ):
        code, _, err = _cli(args, capsys)
        assert code == 2 and word in err and len(err.strip().splitlines()) == 1, (args, err)


def test_package_path_is_a_ros_package_with_executable_nodes(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _cli(["serve", "--package-path"], capsys)
    assert code == 0 and Path(out.strip()) == PACKAGE_PATH
    assert "<name>lieskill_ros</name>" in (PACKAGE_PATH / "package.xml").read_text()
    for node in ("serve", "fake_robot"):
        assert os.access(PACKAGE_PATH / "nodes" / node, os.X_OK), node
    launch = (PACKAGE_PATH / "launch" / "fake_robot_demo.launch").read_text()
    assert 'type="serve"' in launch and 'type="fake_robot"' in launch
    # rospack and roslaunch parse them as XML (a "--" in a comment made rospack refuse the package)
    for xml in (PACKAGE_PATH / "package.xml", *sorted((PACKAGE_PATH / "launch").glob("*.launch"))):
        ElementTree.parse(xml)


def test_lieskill_imports_without_ros_and_the_layering_holds() -> None:
    code = (
        "import sys, lieskill, lieskill.cli, lieskill.runtime, lieskill.ros, lieskill.ros.node, "
        "lieskill.ros.fake_robot\n"
        "leaked = [m for m in ('rospy', 'tf2_ros', 'rosgraph', 'geometry_msgs') if m in sys.modules]\n"
        "assert not leaked, leaked\n"
    )
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(REPO / "src"), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    allowed = ("lieskill.runtime", "lieskill.lie", "lieskill.errors", "lieskill.ros")
    for path in sorted((SRC / "ros").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                if n.startswith("lieskill"):
                    assert n.startswith(allowed), f"{path.name} imports {n}"
    for path in sorted(SRC.rglob("*.py")):
        if "ros" in path.relative_to(SRC).parts[:1] or path == SRC / "cli" / "ros.py":
            continue
        assert not re.search(r"\blieskill\.ros\b|\bimport rospy\b", path.read_text()), path


def test_parameters_are_checked_with_one_line_naming_them() -> None:
    def get(values: dict[str, object]):  # type: ignore[no-untyped-def]
        return lambda name, default: values.get(name, default)

    p = read_params(get({"rate": 250}), SERVE_PARAMS, {"base_frame": "base_link"})
    assert p["rate"] == 250.0 and p["base_frame"] == "base_link" and p["target_frame"] == "lieskill_target"
    assert p["max_linear_velocity"] is None and p["max_linear_acceleration"] == 2.0
    for name, value, word in (
        ("rate", 0, "> 0"),
        ("rate", True, "a number"),
        ("rate", "fast", "a number"),
        ("tf_timeout", float("nan"), "a number"),
        ("command", "torque", "'twist' or 'pose' or 'both'"),
        ("hold", "yes", "true or false"),
        ("target_skill", 1.5, "an integer"),
        ("trusted_keys", "k.pub", "a list of strings"),
    ):
        with pytest.raises(ConfigError) as e:
            read_params(get({name: value}), SERVE_PARAMS)
        msg = str(e.value)
        assert msg.startswith(f"parameter ~{name}: ") and word in msg and "\n" not in msg, msg
    with pytest.raises(ConfigError, match=r"~start.*a list of 7 finite numbers"):
        read_params(get({"start": [0.1, 0.2]}), FAKE_ROBOT_PARAMS)


def test_the_readme_documents_every_parameter() -> None:
    readme = (REPO / "README.md").read_text()
    section = readme[readme.index("## Running on a ROS robot") :]
    for p in (*SERVE_PARAMS, *FAKE_ROBOT_PARAMS):
        assert f"`{p.name}`" in section, p.name
