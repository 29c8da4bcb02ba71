"""The one place lieskill imports ROS 1 (rospy, tf2_ros, message classes).

Debian's ROS 1 packages live in Debian's own Python; a virtualenv made from
``/usr/bin/python3 --system-site-packages`` (``make ros``: ``.venv-ros``) sees them
and lieskill's runtime. Any other Python gets one line saying so, not a traceback.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

from lieskill.errors import RosError

__all__ = ["HOW_TO_GET_ROS", "import_ros", "require_master", "spin_at"]

HOW_TO_GET_ROS = (
    "on Debian run `make ros` in the lieskill checkout (as root: it apt-installs ROS 1 and makes .venv-ros, "
    "a virtualenv of /usr/bin/python3 that sees Debian's ROS packages) and use .venv-ros/bin/lieskill"
)


def import_ros() -> Any:
    """rospy, tf2_ros and the message classes the nodes use, as one namespace.

    Raises:
        RosError: this Python cannot import them (one line saying how to get them).
    """
    try:
        import rospy
        import tf2_ros
        from geometry_msgs.msg import PoseStamped, TransformStamped, TwistStamped, Vector3
        from std_msgs.msg import Float64MultiArray, Header, String
        from std_srvs.srv import Trigger, TriggerResponse
    except ImportError as exc:
        raise RosError(
            f"the ROS node needs ROS 1 (rospy, tf2_ros), which this Python ({sys.executable}) cannot import "
            f"({exc}); {HOW_TO_GET_ROS}"
        ) from None
    return SimpleNamespace(
        rospy=rospy,
        tf2_ros=tf2_ros,
        PoseStamped=PoseStamped,
        TransformStamped=TransformStamped,
        TwistStamped=TwistStamped,
        Vector3=Vector3,
        Float64MultiArray=Float64MultiArray,
        Header=Header,
        String=String,
        Trigger=Trigger,
        TriggerResponse=TriggerResponse,
    )


def require_master(ros: Any) -> None:
    """Refuse to start without a ROS master (rospy would wait for one forever, silently).

    Raises:
        RosError: no master answers at ``ROS_MASTER_URI``.
    """
    import rosgraph

    if not rosgraph.is_master_online():
        uri = os.environ.get("ROS_MASTER_URI", "http://localhost:11311 (ROS_MASTER_URI is not set)")
        raise RosError(f"no ROS master answers at {uri}: start roscore, or set ROS_MASTER_URI to the robot's")


def spin_at(rospy: Any, rate_hz: float, step: Callable[[], bool]) -> None:
    """Call ``step`` at ``rate_hz`` until ROS shuts down or ``step`` returns False.

    A clock that moved backwards (simulated time restarted) skips that sleep; an
    interrupted sleep (ROS shutting down) ends the loop.
    """
    rate = rospy.Rate(rate_hz)
    while not rospy.is_shutdown():
        if not step():
            break
        try:
            rate.sleep()
        except rospy.ROSInterruptException:
            break
        except rospy.ROSTimeMovedBackwardsException:
            continue
