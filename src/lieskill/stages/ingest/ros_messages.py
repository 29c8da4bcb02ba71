"""Pose, gripper and transform extraction from deserialized ROS messages.

Also holds byte-level decoders of ``geometry_msgs/PoseStamped`` (ROS1 and
little-endian CDR) that skip generic deserialization: the bag reader's fast path.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

__all__ = [
    "GRIPPER_TYPES",
    "POSE_TYPES",
    "TF_TYPES",
    "PoseValues",
    "fast_pose_decoder",
    "pose_of",
    "stamp_ns",
]

PoseValues = tuple[float, float, float, float, float, float, float]

#: Message types of TF topics (ROS2 / ROS1 tf2, and ROS1's legacy ``tf/tfMessage``).
TF_TYPES: tuple[str, ...] = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
#: Message types a pose topic may have (``pkg/msg/Type``), with a description.
POSE_TYPES: dict[str, str] = {
    "geometry_msgs/msg/PoseStamped": "pose",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "pose.pose",
    "geometry_msgs/msg/TransformStamped": "transform",
    "nav_msgs/msg/Odometry": "pose.pose",
    "geometry_msgs/msg/Pose": "(unstamped)",
}
#: Message types a gripper topic may have.
GRIPPER_TYPES: tuple[str, ...] = (
    "sensor_msgs/msg/JointState",
    "std_msgs/msg/Float64",
    "std_msgs/msg/Float32",
)


def stamp_ns(msg: Any) -> int:
    """Header stamp of a message in nanoseconds, or 0 if it has no header."""
    header = getattr(msg, "header", None)
    if header is None:
        return 0
    st = header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _pose_values(pose: Any) -> PoseValues:
    p, q = pose.position, pose.orientation
    return (float(p.x), float(p.y), float(p.z), float(q.x), float(q.y), float(q.z), float(q.w))


def transform_values(tf: Any) -> PoseValues:
    """``(x, y, z, qx, qy, qz, qw)`` of a ``geometry_msgs/Transform``."""
    t, q = tf.translation, tf.rotation
    return (float(t.x), float(t.y), float(t.z), float(q.x), float(q.y), float(q.z), float(q.w))


def pose_of(msg: Any, msgtype: str) -> PoseValues:
    """The pose held by a message of one of :data:`POSE_TYPES`.

    Args:
        msg: Deserialized message.
        msgtype: Its type name (``pkg/msg/Type``).

    Returns:
        ``(x, y, z, qx, qy, qz, qw)``.
    """
    if msgtype == "geometry_msgs/msg/PoseStamped":
        return _pose_values(msg.pose)
    if msgtype in ("geometry_msgs/msg/PoseWithCovarianceStamped", "nav_msgs/msg/Odometry"):
        return _pose_values(msg.pose.pose)
    if msgtype == "geometry_msgs/msg/TransformStamped":
        return transform_values(msg.transform)
    return _pose_values(msg)


_U32 = struct.Struct("<I")
_I32_U32 = struct.Struct("<iI")
_U32_U32 = struct.Struct("<II")
_POSE = struct.Struct("<7d")


def _ros1_pose_stamped(raw: bytes | memoryview) -> tuple[int, PoseValues]:
    sec, nsec = _U32_U32.unpack_from(raw, 4)
    (n,) = _U32.unpack_from(raw, 12)
    values: PoseValues = _POSE.unpack_from(raw, 16 + n)
    return sec * 1_000_000_000 + nsec, values


def _cdr_pose_stamped(raw: bytes | memoryview) -> tuple[int, PoseValues]:
    if raw[1] != 1:  # big-endian CDR: leave it to the generic deserializer
        raise ValueError("big-endian CDR")
    sec, nsec = _I32_U32.unpack_from(raw, 4)
    (n,) = _U32.unpack_from(raw, 12)
    off = 4 + ((12 + n + 7) & ~7)  # doubles align to 8 from the end of the encapsulation header
    values: PoseValues = _POSE.unpack_from(raw, off)
    return sec * 1_000_000_000 + nsec, values


def fast_pose_decoder(
    msgtype: str, ros1: bool
) -> Callable[[bytes | memoryview], tuple[int, PoseValues]] | None:
    """A byte-level ``raw → (stamp_ns, pose)`` decoder for ``msgtype``, if there is one.

    Args:
        msgtype: Message type name.
        ros1: ROS1 serialization (else CDR).

    Returns:
        The decoder, or ``None`` when only generic deserialization applies.
    """
    if msgtype != "geometry_msgs/msg/PoseStamped":
        return None
    return _ros1_pose_stamped if ros1 else _cdr_pose_stamped
