"""The fake robot node: ``lieskill fake-robot`` (ROS 1), for tests and for trying a skill without hardware.

It moves a :class:`lieskill.ros.fake_arm.FakeArm` as commanded and broadcasts where it is:

=====================  ===============================  =============================================
topic                  type                              what
=====================  ===============================  =============================================
``cmd_twist``          ``geometry_msgs/TwistStamped``    integrated (frame ``ee_frame``: body twist;
                                                         ``base_frame``: base twist)
``cmd_pose``           ``geometry_msgs/PoseStamped``     a waypoint, reached at its stamp
``gripper_command``    ``std_msgs/Float64MultiArray``    gripper positions
``~push``              ``geometry_msgs/Vector3``         push by this displacement (m, base frame)
TF                     ``base_frame → ee_frame``         at ``~rate``, stamped now
``ee_pose``            ``geometry_msgs/PoseStamped``     the same pose as a topic
``gripper_state``      ``std_msgs/Float64MultiArray``    the gripper values
=====================  ===============================  =============================================
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

from lieskill.errors import ConfigError
from lieskill.ros.fake_arm import FakeArm
from lieskill.ros.params import FAKE_ROBOT_PARAMS, read_params
from lieskill.ros.rosimport import import_ros, require_master, spin_at

__all__ = ["FakeRobotNode", "fake_robot"]


class FakeRobotNode:
    """The ROS side of the fake robot (call :meth:`spin`)."""

    def __init__(self) -> None:
        ros = import_ros()
        self.ros = ros
        rospy = ros.rospy
        p = read_params(lambda n, d: rospy.get_param("~" + n, d), FAKE_ROBOT_PARAMS)
        self.p = p
        try:
            self.arm = FakeArm(p["start"], p["gripper_start"], p["command_timeout"])
        except ValueError as exc:
            raise ConfigError(f"parameter ~start: {exc}") from None
        self.base, self.ee = p["base_frame"], p["ee_frame"]
        self.lock = threading.Lock()  # the arm is moved by the loop and commanded by the subscribers
        self._pushed = p["push_after"] is None
        self._first_move: float | None = None
        self.broadcaster = ros.tf2_ros.TransformBroadcaster()
        self.pose_pub = rospy.Publisher("ee_pose", ros.PoseStamped, queue_size=1)
        self.grip_pub = rospy.Publisher("gripper_state", ros.Float64MultiArray, queue_size=1)
        rospy.Subscriber("cmd_twist", ros.TwistStamped, self._on_twist, queue_size=1)
        rospy.Subscriber("cmd_pose", ros.PoseStamped, self._on_pose, queue_size=1)
        rospy.Subscriber("gripper_command", ros.Float64MultiArray, self._on_gripper, queue_size=1)
        rospy.Subscriber("~push", ros.Vector3, self._on_push, queue_size=10)

    def _on_twist(self, m: Any) -> None:
        frame = m.header.frame_id.lstrip("/")
        if frame == self.ee.lstrip("/"):
            kind = "body"
        elif frame == self.base.lstrip("/"):
            kind = "base"
        else:
            self.ros.rospy.logwarn_throttle(
                5.0,
                f"fake robot: a twist in frame {frame!r} is neither {self.base!r} nor {self.ee!r}; ignored",
            )
            return
        t, w = m.twist.linear, m.twist.angular
        now = self.ros.rospy.get_time()
        with self.lock:
            self.arm.command_twist([t.x, t.y, t.z, w.x, w.y, w.z], kind, now)
            self._moved(now)

    def _on_pose(self, m: Any) -> None:
        if m.header.frame_id.lstrip("/") != self.base.lstrip("/"):
            self.ros.rospy.logwarn_throttle(5.0, f"fake robot: a waypoint not in {self.base!r}; ignored")
            return
        q, o = m.pose.position, m.pose.orientation
        with self.lock:
            self.arm.command_waypoint([q.x, q.y, q.z, o.x, o.y, o.z, o.w], m.header.stamp.to_sec())
            self._moved(self.ros.rospy.get_time())

    def _on_gripper(self, m: Any) -> None:
        with self.lock:
            self.arm.command_gripper(list(m.data))

    def _on_push(self, m: Any) -> None:
        # ~push_duration is read at each push, so one run can try gentle pushes and jumps
        spec = next(q for q in FAKE_ROBOT_PARAMS if q.name == "push_duration")
        try:
            duration = spec.check(self.ros.rospy.get_param("~push_duration", self.p["push_duration"]))
        except ConfigError as exc:
            self.ros.rospy.logwarn(f"fake robot: push ignored: {exc}")
            return
        with self.lock:
            self.arm.push([m.x, m.y, m.z], self.ros.rospy.get_time(), duration)

    def _moved(self, now: float) -> None:
        if self._first_move is None and self.arm.moving_commands:
            self._first_move = now

    def step(self) -> None:
        """Advance the arm to now and broadcast its pose."""
        rospy, ros = self.ros.rospy, self.ros
        now = rospy.get_time()
        with self.lock:
            first = self._first_move
            if not self._pushed and first is not None and now - first >= self.p["push_after"]:
                self.arm.push(self.p["push_offset"], now, self.p["push_duration"])
                self._pushed = True
            x = self.arm.advance(now)
            grip = self.arm.gripper.copy()
        stamp = rospy.Time.from_sec(now)
        tr = ros.TransformStamped()
        tr.header.stamp, tr.header.frame_id, tr.child_frame_id = stamp, self.base, self.ee
        tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z = (
            float(v) for v in x[:3]
        )
        r = tr.transform.rotation
        r.x, r.y, r.z, r.w = (float(v) for v in x[3:])
        self.broadcaster.sendTransform(tr)
        ps = ros.PoseStamped()
        ps.header.stamp, ps.header.frame_id = stamp, self.base
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(v) for v in x[:3])
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in x[3:])
        self.pose_pub.publish(ps)
        if grip.size:
            self.grip_pub.publish(ros.Float64MultiArray(data=[float(v) for v in grip]))

    def spin(self) -> None:
        """Run until ROS shuts down."""

        def step() -> bool:
            self.step()
            return True

        spin_at(self.ros.rospy, self.p["rate"], step)


def fake_robot(ros_args: Sequence[str], name: str = "fake_robot") -> None:
    """Run the fake robot node until ROS shuts it down (``ros_args``: ``_rate:=200`` and remappings).

    Raises:
        RosError: rospy is missing or no ROS master answers.
        ConfigError: a bad parameter.
    """
    ros = import_ros()
    require_master(ros)
    ros.rospy.init_node(name, argv=[name, *ros_args])
    try:
        node = FakeRobotNode()
    except ConfigError:
        ros.rospy.signal_shutdown("bad configuration")
        raise
    node.spin()
