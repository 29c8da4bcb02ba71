"""Write generated demonstrations as real ROS bags through rosbags' writers.

* :func:`write_pose_bag_ros2`: a rosbag2 (storage ``mcap``) with
  ``geometry_msgs/msg/PoseStamped`` messages.
* :func:`write_tf_bag_ros1`: a ROS1 bag with ``/tf_static``, ``/tf``
  (``tf2_msgs/msg/TFMessage``) and ``/joint_states`` (``sensor_msgs/msg/JointState``).

Both outputs are byte-identical for identical inputs (no wall-clock time is
written), but they embed the rosbags version (the mcap header's library field
reads ``rosbags-<version>``), so hashes change when rosbags is upgraded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lieskill.datasets.rosmsg import POSE_STAMPED, pose_stamped, split_ns

from ._motion import FloatArray, IntArray

__all__ = ["JointStates", "StaticTransform", "TfTrack", "write_pose_bag_ros2", "write_tf_bag_ros1"]

_POSE = POSE_STAMPED
_TF = "tf2_msgs/msg/TFMessage"
_JOINTS = "sensor_msgs/msg/JointState"
# ROS1 Noetic's typestore in rosbags has no tf2_msgs; this is the upstream definition
# (md5 94810edda583a504dfda3829e70d7eec, the same as a recorded bag carries).
_TF_MSGDEF = "geometry_msgs/TransformStamped[] transforms\n"


@dataclass(frozen=True)
class StaticTransform:
    """A fixed transform ``parent → child`` (child pose in the parent frame)."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    quat: tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class TfTrack:
    """A time-varying transform ``parent → child`` sampled at the bag's TF stamps."""

    parent: str
    child: str
    translation: FloatArray
    quat: FloatArray


@dataclass(frozen=True, eq=False)
class JointStates:
    """Joint states: names and per-sample positions/velocities ``(n, J)``; efforts are empty."""

    stamps_ns: IntArray
    names: list[str]
    position: FloatArray
    velocity: FloatArray
    frame_id: str = field(default="")


def write_pose_bag_ros2(
    path: Path,
    stamps_ns: IntArray,
    log_ns: IntArray,
    position: FloatArray,
    quat: FloatArray,
    *,
    topic: str = "/ee_pose",
    frame_id: str = "base_link",
) -> None:
    """Write poses as a rosbag2 directory (storage mcap, format version 9).

    Args:
        path: Bag directory to create (must not exist).
        stamps_ns: Header stamps, ns.
        log_ns: Receive (log) times, ns, non-decreasing.
        position: Positions ``(n, 3)``.
        quat: Orientations ``(n, 4)`` xyzw.
        topic: Topic name.
        frame_id: ``header.frame_id``.
    """
    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topic, _POSE, typestore=ts)
        for k in range(position.shape[0]):
            msg = pose_stamped(ts, int(stamps_ns[k]), frame_id, position[k], quat[k])
            writer.write(conn, int(log_ns[k]), ts.serialize_cdr(msg, _POSE))


def _ros1_typestore() -> Any:
    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg(_TF_MSGDEF, _TF))
    return ts


def write_tf_bag_ros1(
    path: Path,
    tf_stamps_ns: IntArray,
    static: list[StaticTransform],
    dynamic: list[TfTrack],
    joints: JointStates,
    *,
    latency_ns: tuple[int, int] = (600_000, 900_000),
) -> None:
    """Write a ROS1 bag with a TF tree and joint states.

    ``/tf_static`` gets one latched message holding every static transform,
    stamped 50 ms before the first TF sample. ``/tf`` gets one message per
    stamp holding every dynamic transform (as ``robot_state_publisher`` does);
    ``/joint_states`` one message per joint sample. Messages are logged at
    ``stamp + latency`` and written in log-time order.

    Args:
        path: ``.bag`` file to create (must not exist).
        tf_stamps_ns: Stamps of the dynamic transforms, ns.
        static: Static transforms.
        dynamic: Dynamic transforms, each sampled at ``tf_stamps_ns``.
        joints: Joint states.
        latency_ns: Log-time latency of ``/tf`` and ``/joint_states``.
    """
    ts = _ros1_typestore()
    records = [
        *_tf_records(ts, tf_stamps_ns, static, dynamic, latency_ns[0]),
        *_joint_records(ts, joints, latency_ns[1]),
    ]
    records.sort()
    with Writer1(path) as writer:
        conns = [
            writer.add_connection(
                "/tf_static", _TF, typestore=ts, callerid="/static_tf_publisher", latching=1
            ),
            writer.add_connection("/tf", _TF, typestore=ts, callerid="/robot_state_publisher"),
            writer.add_connection(
                "/joint_states", _JOINTS, typestore=ts, callerid="/joint_state_publisher"
            ),
        ]
        for log, topic, _, data in records:
            writer.write(conns[topic], log, data)


# A bag record: (log time, topic index: 0 /tf_static, 1 /tf, 2 /joint_states, message index, data).
_Record = tuple[int, int, int, bytes]


def _transform(ts: Any, ns: int, parent: str, child: str, t: Any, q: Any) -> Any:
    """A ``geometry_msgs/TransformStamped`` (header seq 0) of ``child`` in ``parent`` at ``ns``."""
    T = ts.types
    sec, nsec = split_ns(ns)
    return T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](
            seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=parent
        ),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(t[0]), y=float(t[1]), z=float(t[2])),
            rotation=T["geometry_msgs/msg/Quaternion"](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
            ),
        ),
    )


def _tf_records(
    ts: Any, stamps_ns: IntArray, static: list[StaticTransform], dynamic: list[TfTrack], latency: int
) -> list[_Record]:
    """The ``/tf_static`` message (50 ms before the first stamp) and one ``/tf`` message per stamp."""
    TFMessage = ts.types[_TF]
    static_ns = int(stamps_ns[0]) - 50_000_000
    msg = TFMessage(
        transforms=[_transform(ts, static_ns, s.parent, s.child, s.translation, s.quat) for s in static]
    )
    records = [(static_ns, 0, 0, bytes(ts.serialize_ros1(msg, _TF)))]
    for k in range(stamps_ns.shape[0]):
        ns = int(stamps_ns[k])
        msg = TFMessage(
            transforms=[_transform(ts, ns, d.parent, d.child, d.translation[k], d.quat[k]) for d in dynamic]
        )
        records.append((ns + latency, 1, k, bytes(ts.serialize_ros1(msg, _TF))))
    return records


def _joint_records(ts: Any, joints: JointStates, latency: int) -> list[_Record]:
    """One ``/joint_states`` message per joint sample (header seq = its index)."""
    T = ts.types
    records: list[_Record] = []
    for k in range(joints.stamps_ns.shape[0]):
        sec, nsec = split_ns(int(joints.stamps_ns[k]))
        msg = T[_JOINTS](
            header=T["std_msgs/msg/Header"](
                seq=k, stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=joints.frame_id
            ),
            name=list(joints.names),
            position=np.ascontiguousarray(joints.position[k], dtype=np.float64),
            velocity=np.ascontiguousarray(joints.velocity[k], dtype=np.float64),
            effort=np.zeros(0, dtype=np.float64),
        )
        records.append((int(joints.stamps_ns[k]) + latency, 2, k, bytes(ts.serialize_ros1(msg, _JOINTS))))
    return records
