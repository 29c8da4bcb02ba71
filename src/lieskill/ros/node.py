"""The skill node: ``lieskill serve ARTIFACT --ros`` (ROS 1, rospy).

Every control period it reads the end-effector pose (TF ``base_frame → ee_frame``,
or a ``PoseStamped`` topic), the target (TF ``base_frame → target_frame`` when it is
published, else the trained one), runs :class:`lieskill.ros.controller.Controller`
and publishes what the robot's controller takes:

====================  ===============================  =====================================
topic / service       type                              what
====================  ===============================  =====================================
``cmd_twist``         ``geometry_msgs/TwistStamped``    the twist (base or end-effector frame)
``cmd_pose``          ``geometry_msgs/PoseStamped``     the waypoint at t + horizon
``gripper_command``   ``std_msgs/Float64MultiArray``    gripper positions at t + horizon (SE3×R)
``gripper_state``     ``std_msgs/Float64MultiArray``    (subscribed) the measured gripper values
``~status``           ``std_msgs/String`` (latched)     JSON: state, reason, skill, distance, …
``~start``            ``std_srvs/Trigger``              start (refused with the reason if unsafe)
``~abort``            ``std_srvs/Trigger``              stop: a zero command at once
====================  ===============================  =====================================

The control core is ROS-free (:mod:`lieskill.ros.controller`); this module only moves
messages. rospy is imported here, never by the rest of lieskill.
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lieskill.errors import ConfigError, LieskillError
from lieskill.ros import geometry as G
from lieskill.ros.controller import Command, Controller, ControlSettings, Measurement
from lieskill.ros.params import SERVE_PARAMS, read_params
from lieskill.ros.rosimport import import_ros, require_master, spin_at
from lieskill.ros.signals import StopSignals
from lieskill.runtime import Skill, Task, VelocityLimits, load

__all__ = ["LatencyStats", "SkillNode", "serve_ros"]


class LatencyStats:
    """The last ``n`` durations in ms: the loop's (pose lookup → command published), the pose's age."""

    def __init__(self, n: int = 2000) -> None:
        self._v: deque[float] = deque(maxlen=n)
        self.count = 0

    def add(self, seconds: float) -> None:
        """Record one latency."""
        self._v.append(seconds)
        self.count += 1

    def summary(self) -> dict[str, float | int]:
        """``{"p50", "p99", "max", "n"}`` in ms over the kept window (empty before the first)."""
        if not self._v:
            return {}
        a = np.asarray(self._v) * 1000.0
        return {
            "p50": round(float(np.percentile(a, 50)), 3),
            "p99": round(float(np.percentile(a, 99)), 3),
            "max": round(float(a.max()), 3),
            "n": self.count,
        }


def _clean(v: Any) -> Any:
    """JSON-safe: non-finite floats become null."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def _frames(program: Skill | Task) -> tuple[str, str]:
    first = program.skills[0] if isinstance(program, Task) else program
    tgt = first.manifest.get("target", {})
    return str(tgt.get("frame_id", "world")), str(tgt.get("child_frame_id", "end_effector"))


class SkillNode:
    """The ROS side of the skill node (call :meth:`spin` after construction).

    Args:
        artifact: the artifact path from the command line, or ``None`` (``~artifact``).

    Raises:
        ConfigError: a bad parameter; ArtifactError: an artifact that does not load.
    """

    def __init__(self, artifact: str | None) -> None:
        ros = import_ros()
        self.rospy = rospy = ros.rospy
        self.msg = ros
        raw = read_params(lambda n, d: rospy.get_param("~" + n, d), SERVE_PARAMS)
        path = artifact or raw["artifact"]
        if not path:
            raise ConfigError(
                "no artifact: give it on the command line (lieskill serve ART --ros) or as ~artifact"
            )
        keys = [Path(k) for k in raw["trusted_keys"]] or None
        program = load(path, trusted_keys=keys)
        base, ee = _frames(program)
        p = read_params(lambda n, d: rospy.get_param("~" + n, d), SERVE_PARAMS,
                        {"base_frame": base, "ee_frame": ee})  # fmt: skip
        self.p = p
        settings = ControlSettings(
            rate=p["rate"],
            tolerance=p["tolerance"],
            hold=p["hold"],
            tf_timeout=p["tf_timeout"],
            jump_linear=p["jump_linear"],
            jump_angular=p["jump_angular"],
            acc_linear=p["max_linear_acceleration"],
            acc_angular=p["max_angular_acceleration"],
            acc_gripper=p["max_gripper_acceleration"],
            horizon=p["horizon"],
            target_skill=p["target_skill"],
            target_orientation=p["target_orientation"],
        )
        limits = VelocityLimits(
            p["max_linear_velocity"], p["max_angular_velocity"], p["max_gripper_velocity"]
        )
        self.ctl = Controller(program, settings, limits, p["gripper_start"])
        self.ctl.warm_up()
        self.base, self.ee = p["base_frame"], p["ee_frame"]
        self.lock = threading.Lock()
        self.latency = LatencyStats()
        self.pose_age = LatencyStats()
        self.overruns = 0
        self._last_status = 0.0
        self._gripper: np.ndarray | None = None
        self._pose_msg: Any = None
        self._autostart = bool(p["autostart"])
        self._waiting = ""

        self.tf_buffer = ros.tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self.tf_listener = ros.tf2_ros.TransformListener(self.tf_buffer)
        self.twist_pub = rospy.Publisher("cmd_twist", ros.TwistStamped, queue_size=1)
        self.pose_pub = rospy.Publisher("cmd_pose", ros.PoseStamped, queue_size=1)
        self.grip_pub = (
            rospy.Publisher("gripper_command", ros.Float64MultiArray, queue_size=1)
            if self.ctl.gripper_dims
            else None
        )
        self.status_pub = rospy.Publisher("~status", ros.String, queue_size=10, latch=True)
        if self.ctl.gripper_dims:
            rospy.Subscriber("gripper_state", ros.Float64MultiArray, self._on_gripper, queue_size=1)
        if p["pose_topic"]:
            rospy.Subscriber(p["pose_topic"], ros.PoseStamped, self._on_pose, queue_size=1)
        self._update_target()
        self.start_srv = rospy.Service("~start", ros.Trigger, self._srv_start)
        self.abort_srv = rospy.Service("~abort", ros.Trigger, self._srv_abort)
        rospy.on_shutdown(self._on_shutdown)
        now = rospy.get_time()
        with self.lock:
            self._publish_status(now)
        rospy.loginfo(
            "lieskill: %s %r ready (%s → %s at %g Hz, command %s, target %s); call %s to start",
            self.ctl.kind, self.ctl.name, self.base, self.ee, p["rate"], p["command"],
            p["target_frame"] or "trained", rospy.resolve_name("~start"),
        )  # fmt: skip
        if self._autostart:
            self._try_autostart()

    # ------------------------------------------------------------------ inputs
    def _on_gripper(self, msg: Any) -> None:
        self._gripper = np.asarray(msg.data, dtype=np.float64)

    def _on_pose(self, msg: Any) -> None:
        self._pose_msg = msg

    def _measure(self) -> tuple[Measurement | None, str]:
        """The latest end-effector pose, or (None, why)."""
        grip = None if self._gripper is None else self._gripper.copy()
        if self.p["pose_topic"]:
            m = self._pose_msg
            if m is None:
                return None, f"no message on {self.p['pose_topic']} yet"
            if m.header.frame_id.lstrip("/") != self.base.lstrip("/"):
                return None, (
                    f"{self.p['pose_topic']} is in frame {m.header.frame_id!r}, not base_frame {self.base!r}"
                )
            q, o = m.pose.position, m.pose.orientation
            pose = np.array([q.x, q.y, q.z, o.x, o.y, o.z, o.w])
            return Measurement(pose, m.header.stamp.to_sec(), grip), ""
        tf2 = self.msg.tf2_ros
        try:
            tr = self.tf_buffer.lookup_transform(self.base, self.ee, self.rospy.Time(0))
        except (tf2.LookupException, tf2.ConnectivityException, tf2.ExtrapolationException) as exc:
            return (
                None,
                f"no TF {self.base} → {self.ee}: {(str(exc).splitlines() or [type(exc).__name__])[0]}",
            )
        t, r = tr.transform.translation, tr.transform.rotation
        pose = np.array([t.x, t.y, t.z, r.x, r.y, r.z, r.w])
        return Measurement(pose, tr.header.stamp.to_sec(), grip), ""

    def _update_target(self) -> None:
        frame = self.p["target_frame"]
        if not frame:
            return
        tf2 = self.msg.tf2_ros
        try:
            tr = self.tf_buffer.lookup_transform(self.base, frame, self.rospy.Time(0))
        except (tf2.LookupException, tf2.ConnectivityException, tf2.ExtrapolationException):
            return
        t, r = tr.transform.translation, tr.transform.rotation
        try:
            with self.lock:
                self.ctl.set_target([t.x, t.y, t.z, r.x, r.y, r.z, r.w])
        except LieskillError as exc:
            self.rospy.logwarn_throttle(5.0, f"lieskill: target frame {frame!r} ignored: {exc}")

    # ------------------------------------------------------------------ outputs
    def _header(self, frame: str, stamp: float) -> Any:
        h = self.msg.Header()
        h.frame_id = frame
        h.stamp = self.rospy.Time.from_sec(stamp)
        return h

    def _send_twist(self, twist: np.ndarray, pose: np.ndarray | None, now: float) -> None:
        m = self.msg.TwistStamped()
        body = self.p["twist_frame"] == "body"
        v = twist if body or pose is None else G.to_base_twist(pose, twist)
        m.header = self._header(self.ee if body else self.base, now)
        m.twist.linear.x, m.twist.linear.y, m.twist.linear.z = (float(a) for a in v[:3])
        m.twist.angular.x, m.twist.angular.y, m.twist.angular.z = (float(a) for a in v[3:6])
        self.twist_pub.publish(m)

    def _send_pose(self, pose: np.ndarray, stamp: float) -> None:
        m = self.msg.PoseStamped()
        m.header = self._header(self.base, stamp)
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(a) for a in pose[:3])
        o = m.pose.orientation
        o.x, o.y, o.z, o.w = (float(a) for a in pose[3:7])
        self.pose_pub.publish(m)

    def _send_gripper(self, values: np.ndarray) -> None:
        if self.grip_pub is not None:
            self.grip_pub.publish(self.msg.Float64MultiArray(data=[float(v) for v in values]))

    def _publish(self, cmd: Command, now: float) -> None:
        mode = self.p["command"]
        if mode in ("twist", "both"):
            self._send_twist(cmd.twist, cmd.pose, now)
        if mode in ("pose", "both"):
            self._send_pose(cmd.waypoint, cmd.due)
        if self.ctl.gripper_dims:
            self._send_gripper(cmd.gripper)

    def _publish_stop(self, now: float) -> None:
        """A zero twist at once; no further waypoints or gripper commands.

        A position-controlled robot stays at its last waypoint, one horizon ahead: a
        "hold" waypoint at the last measured pose would pull it back (after a jump, by
        the jump).
        """
        if self.p["command"] in ("twist", "both"):
            self._send_twist(np.zeros(6), None, now)

    def _publish_status(self, now: float) -> None:
        extra = {
            "rate_hz": self.p["rate"],
            "command": self.p["command"],
            "twist_frame": self.p["twist_frame"],
            "base_frame": self.base,
            "ee_frame": self.ee,
            "pose_source": self.p["pose_topic"] or "tf",
            "target_frame": self.p["target_frame"],
            "latency_ms": self.latency.summary(),
            "pose_age_ms": self.pose_age.summary(),
            "overruns": self.overruns,
        }
        st = _clean(self.ctl.status(now, extra))
        self.status_pub.publish(self.msg.String(data=json.dumps(st, allow_nan=False)))
        self.ctl.changed = False
        self._last_status = now

    # ------------------------------------------------------------------ services
    def _srv_start(self, req: Any) -> Any:
        with self.lock:
            self._autostart = False  # started by hand (or by autostart): autostart is done
            meas, missing = self._measure()
            now = self.rospy.get_time()
            ok, message = self.ctl.start(now)
            if ok:
                dec = self.ctl.update(meas, now, missing)
                if dec.stop:
                    ok, message = False, f"refused: {self.ctl.reason}"
                    self._publish_stop(now)
                elif dec.command is not None:
                    self._publish(dec.command, now)
            self._publish_status(now)
        return self.msg.TriggerResponse(success=ok, message=message)

    def _srv_abort(self, req: Any) -> Any:
        with self.lock:
            now = self.rospy.get_time()
            was = self.ctl.abort(now)
            if was:
                self._publish_stop(now)
            self._publish_status(now)
            state = self.ctl.state
        msg = "aborted: zero command sent" if was else f"nothing to abort (state {state})"
        return self.msg.TriggerResponse(success=True, message=msg)

    def _try_autostart(self) -> None:
        """``autostart``: start once the end-effector pose is fresh (the robot may start later)."""
        with self.lock:
            meas, missing = self._measure()
            now = self.rospy.get_time()
            if meas is not None and not G.is_valid_pose(meas.pose):
                missing = "the end-effector pose is not finite or has a zero quaternion"
            elif meas is not None and now - meas.stamp > self.p["tf_timeout"]:
                age, limit = now - meas.stamp, self.p["tf_timeout"]
                missing = f"the end-effector pose is {age:.3f} s old (tf_timeout {limit:g} s)"
            if meas is None or missing:
                if missing != self._waiting:
                    self._waiting = missing
                    self.rospy.loginfo("lieskill: autostart waits for the end-effector pose: %s", missing)
                return
        res = self._srv_start(None)
        self.rospy.loginfo("lieskill: autostart: %s", res.message)

    def shutdown(self, reason: str) -> None:
        """Stop the skill (a zero twist, ``~status`` ``aborted`` with ``reason``)."""
        with self.lock:
            now = self.rospy.get_time()
            if self.ctl.abort(now, reason):
                self._publish_stop(now)
            with contextlib.suppress(Exception):  # the publisher may be closed already
                self._publish_status(now)

    def _on_shutdown(self) -> None:
        # rospy's shutdown from another thread (``rosnode kill``: the XML-RPC thread); signals
        # never run this (StopSignals): the main thread, which holds the lock, is not interrupted
        self.shutdown("the node is shutting down")

    # ------------------------------------------------------------------ loop
    def cycle(self) -> None:
        """One control period: measure, decide, publish; then the target and the status."""
        rospy = self.rospy
        t0 = time.perf_counter()
        if self._autostart and not self.ctl.moving:
            self._try_autostart()
        moving = self.ctl.moving
        with self.lock:  # measured under the lock: a service holding it cannot age the pose unseen
            meas, missing = self._measure() if moving else (None, "")
            now = rospy.get_time()
            try:
                dec = self.ctl.update(meas, now, missing) if moving else None
                if dec is not None and dec.command is not None:
                    self._publish(dec.command, now)
                    self.latency.add(time.perf_counter() - t0)
                    self.pose_age.add(now - dec.command.stamp)
                elif dec is not None and dec.stop:
                    self._publish_stop(now)
                    rospy.logwarn(
                        "lieskill: stopped (%s): %s", self.ctl.state, self.ctl.reason or "converged"
                    )
            except Exception as exc:  # a bug must still stop the robot, and say why
                if self.ctl.fail(now, f"internal error: {type(exc).__name__}: {exc}"):
                    self._publish_stop(now)
                rospy.logerr("lieskill: internal error: %s: %s", type(exc).__name__, exc)
        if moving or now - self._last_status >= 1.0 / self.p["status_rate"]:
            self._update_target()
        with self.lock:
            due = self.ctl.moving and now - self._last_status >= 1.0 / self.p["status_rate"]
            if self.ctl.changed or due:
                self._publish_status(now)
        if time.perf_counter() - t0 > 1.0 / self.p["rate"]:
            self.overruns += 1

    def spin(self, stop: StopSignals | None = None) -> None:
        """Run the control loop until ROS shuts down or ``stop`` is requested (then stop the skill)."""

        def step() -> bool:
            if stop is not None and stop.requested:
                self.shutdown(f"the node is shutting down ({stop.name})")
                return False
            self.cycle()
            return True

        spin_at(self.rospy, self.p["rate"], step)


def serve_ros(artifact: str | None, ros_args: Sequence[str], name: str = "lieskill") -> None:
    """Run the skill node until ROS shuts it down.

    Args:
        artifact: the artifact (``None``: the ``~artifact`` parameter).
        ros_args: ROS command-line arguments (``_rate:=100``, ``cmd_twist:=/arm/cmd``,
            ``__name:=arm_skill``).
        name: the default node name.

    Raises:
        RosError: rospy is missing or no ROS master answers.
        ConfigError: a bad parameter; ArtifactError: an artifact that does not load.
    """
    ros = import_ros()
    require_master(ros)
    # rospy's signal handler would run the shutdown hook in the main thread, which may hold the
    # node's lock: the node handles SIGINT/SIGTERM itself (lieskill.ros.signals)
    stop = StopSignals().install()
    try:
        ros.rospy.init_node(name, argv=[name, *ros_args], disable_signals=True)
        try:
            node = SkillNode(artifact)
        except LieskillError:
            ros.rospy.signal_shutdown("bad configuration")
            raise
        if stop.requested:  # a signal while the artifact loaded
            ros.rospy.signal_shutdown(stop.name)
            return
        node.spin(stop)
        ros.rospy.signal_shutdown(stop.name or "the control loop ended")
    finally:
        stop.restore()
