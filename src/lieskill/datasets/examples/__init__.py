"""Embedded example generators: realistic demonstrations written as real demo files.

* ``swipe`` (thesis §5.3): oval swabbing on a table; rosbag2 (mcap) bags with
  ``geometry_msgs/msg/PoseStamped`` on ``/ee_pose``.
* ``door`` (thesis §5.2): approach + open the gripper, grasp, twist, pull; ROS1
  bags with a TF tree and joint states, or OptiTrack Motive CSVs.

Each generator writes its files and a ``ground_truth.json`` (the parameters it
used) into ``out_dir`` and returns an :class:`ExampleSet`. Output is
deterministic for a seed: the same arguments give byte-identical files.

Example:
    >>> from pathlib import Path
    >>> from lieskill.datasets.examples import EXAMPLES
    >>> result = EXAMPLES["swipe"](Path("/tmp/swipe"), n_demos=3, laps=1.5)  # doctest: +SKIP
    >>> result.ground_truth.center  # doctest: +SKIP
    (0.6, 0.0, 0.75)
"""

from __future__ import annotations

from collections.abc import Callable

from .base import GROUND_TRUTH_FILE, DemoTrajectory, ExampleSet
from .door import DoorDemoTruth, DoorParams, DoorTruth, door_trajectories, generate_door
from .swipe import SwipeDemoTruth, SwipeParams, SwipeTruth, generate_swipe, swipe_trajectories

__all__ = [
    "EXAMPLES",
    "GROUND_TRUTH_FILE",
    "DemoTrajectory",
    "DoorDemoTruth",
    "DoorParams",
    "DoorTruth",
    "ExampleSet",
    "SwipeDemoTruth",
    "SwipeParams",
    "SwipeTruth",
    "door_trajectories",
    "generate_door",
    "generate_swipe",
    "swipe_trajectories",
]

#: Example name → generator; every generator takes ``out_dir`` first and keyword options.
EXAMPLES: dict[str, Callable[..., ExampleSet]] = {
    "swipe": generate_swipe,
    "door": generate_door,
}
