"""Run lieskill skills on ROS 1 robots: the skill node and a fake robot.

* :mod:`lieskill.ros.node` — ``lieskill serve ARTIFACT --ros``: the end-effector pose
  from TF (or a pose topic), the target from a TF frame, ``~start``/``~abort``,
  a latched ``~status``, twist / waypoint / gripper commands at the control rate,
  stops on stale, jumping or non-finite poses.
* :mod:`lieskill.ros.fake_robot` — ``lieskill fake-robot``: integrates the commands
  and broadcasts the end-effector TF, with pushes.
* :mod:`lieskill.ros.controller`, :mod:`lieskill.ros.fake_arm`, :mod:`lieskill.ros.geometry`,
  :mod:`lieskill.ros.params` — the ROS-free parts (tested without ROS).

Layering: this package uses :mod:`lieskill.runtime`, :mod:`lieskill.lie` and
:mod:`lieskill.errors`; only the CLI imports it. rospy is imported in
:mod:`lieskill.ros.rosimport` only, when a node starts, so importing this package
(or lieskill) works without ROS.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["PACKAGE_PATH"]

#: the bundled ROS package ``lieskill_ros`` (its launch files and node scripts): put
#: its parent folder on ``ROS_PACKAGE_PATH`` for ``roslaunch lieskill_ros …``
PACKAGE_PATH = Path(__file__).resolve().parent / "share" / "lieskill_ros"
