"""ROS 2 messages lieskill writes (the example bags, rollout exports, simulated runs), built once.

Each takes a rosbags typestore (``get_typestore(Stores.ROS2_HUMBLE)``) and returns the
message object for ``typestore.serialize_cdr``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["POSE_STAMPED", "header", "pose_stamped", "split_ns"]

Vector = Sequence[float] | NDArray[np.floating[Any]]

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"


def split_ns(ns: int) -> tuple[int, int]:
    """A time in nanoseconds as ``builtin_interfaces/msg/Time``'s ``(sec, nanosec)``."""
    return ns // 1_000_000_000, ns % 1_000_000_000


def header(ts: Any, ns: int, frame_id: str) -> Any:
    """A ``std_msgs/msg/Header`` stamped ``ns`` (ns since the epoch) in ``frame_id``."""
    sec, nanosec = split_ns(ns)
    T = ts.types
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame_id
    )


def pose_stamped(ts: Any, ns: int, frame_id: str, position: Vector, quat_xyzw: Vector) -> Any:
    """A ``geometry_msgs/msg/PoseStamped``: ``position`` (x, y, z) and orientation ``quat_xyzw``."""
    T = ts.types
    p, q = position, quat_xyzw
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](
            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
        ),
    )
    return T[POSE_STAMPED](header=header(ts, ns, frame_id), pose=pose)
