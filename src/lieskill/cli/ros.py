"""`lieskill` commands of the ROS area: serve (the skill node) and fake-robot.

ROS node settings are ROS private parameters (``_rate:=100`` on the command line, or
``<param>`` in a launch file); remappings (``cmd_twist:=/arm/command``) and
``__name:=``/``__ns:=`` work as for any ROS node. rospy is needed only when a node
starts: without it the command says in one line how to get it.
"""

from __future__ import annotations

from typing import Annotated

import typer

from lieskill.cli.app import app
from lieskill.errors import ConfigError

__all__ = ["app"]

_ROS_ARGS = {"allow_extra_args": True, "ignore_unknown_options": True}


def _split(args: list[str]) -> tuple[list[str], list[str]]:
    """(plain arguments, ROS arguments ``name:=value``); an unknown ``--option`` is refused."""
    plain, ros = [], []
    for a in args:
        if ":=" in a:
            ros.append(a)
        elif a.startswith("-"):
            raise ConfigError(
                f"unknown option {a!r}: the node's settings are ROS parameters, e.g. _rate:=100 "
                "(see the README's 'Running on a ROS robot')"
            )
        else:
            plain.append(a)
    return plain, ros


@app.command(context_settings=_ROS_ARGS)
def serve(
    ctx: typer.Context,
    artifact: Annotated[
        str | None,
        typer.Argument(help="Skill or task artifact (or the ~artifact parameter).", show_default=False),
    ] = None,
    ros: Annotated[
        bool, typer.Option("--ros", help="Serve it as a ROS 1 node (the only transport so far).")
    ] = False,
    package_path: Annotated[
        bool,
        typer.Option(
            "--package-path", help="Print the folder of the bundled ROS package lieskill_ros and exit."
        ),
    ] = False,
) -> None:
    """Run a skill or a task on a robot: a ROS 1 node with ~start, ~abort and ~status.

    Settings are ROS parameters: `lieskill serve ART --ros _rate:=100 _base_frame:=base_link`.
    """
    if package_path:
        from lieskill.ros import PACKAGE_PATH

        typer.echo(str(PACKAGE_PATH))
        return
    if not ros:
        raise ConfigError("serve: add --ros (a ROS 1 node: the only way to serve a skill so far)")
    plain, ros_args = _split(([artifact] if artifact else []) + list(ctx.args))
    if len(plain) > 1:
        raise ConfigError(f"serve takes one artifact, got {plain}")
    from lieskill.ros.node import serve_ros

    serve_ros(plain[0] if plain else None, ros_args)


@app.command("fake-robot", context_settings=_ROS_ARGS)
def fake_robot(ctx: typer.Context) -> None:
    """A fake robot (ROS 1): integrates cmd_twist / follows cmd_pose, broadcasts the end-effector TF.

    Settings are ROS parameters: `lieskill fake-robot _start:="[0.6, 0, 0.4, 0, 0, 0, 1]"`.
    """
    plain, ros_args = _split(list(ctx.args))
    if plain:
        raise ConfigError(f"fake-robot takes no arguments but ROS ones (name:=value), got {plain}")
    from lieskill.ros.fake_robot import fake_robot as run

    run(ros_args)
