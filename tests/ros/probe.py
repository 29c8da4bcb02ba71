"""The tests' ROS client, run in the ROS Python: a TF target broadcaster, a recorder and a service caller.

It answers one JSON request per line on stdin with one JSON line on stdout, and records in
the background what the tests check: every ``~status`` and every ``cmd_twist`` with the
time it arrived. Requests (``op``):

* ``status`` → the latest status; ``statuses`` (``since``) → those that arrived since.
* ``twists`` (``since``) → the twists that arrived since: ``[arrival, stamp, frame, v…]``.
* ``ee`` → the end effector's latest TF ``[x, y, z, qx, qy, qz, qw]`` and its stamp.
* ``gripper`` → the latest ``gripper_state`` values.
* ``target`` (``pose``) → broadcast the target frame (static TF, replacing the previous one).
* ``call`` (``service``) → call a ``std_srvs/Trigger`` service; its answer and the times around it.
* ``push`` (``topic``, ``offset``) → publish a ``geometry_msgs/Vector3`` push.
* ``param`` (``name``, ``value``) → set a parameter.
* ``now`` → the ROS time.
"""

from __future__ import annotations

import json
import sys
import threading

import rospy
import tf2_ros
from geometry_msgs.msg import TransformStamped, TwistStamped, Vector3
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger


def main() -> None:
    base, ee, target, node = sys.argv[1:5]
    rospy.init_node("probe", disable_signals=True)
    lock = threading.Lock()
    statuses: list[tuple[float, dict]] = []
    twists: list[list] = []
    gripper: list[float] = []

    def on_status(m: String) -> None:
        with lock:
            statuses.append((rospy.get_time(), json.loads(m.data)))

    def on_twist(m: TwistStamped) -> None:
        t, w = m.twist.linear, m.twist.angular
        with lock:
            twists.append(
                [rospy.get_time(), m.header.stamp.to_sec(), m.header.frame_id, t.x, t.y, t.z, w.x, w.y, w.z]
            )

    def on_gripper(m: Float64MultiArray) -> None:
        gripper[:] = list(m.data)

    rospy.Subscriber(f"/{node}/status", String, on_status, queue_size=100)
    rospy.Subscriber("/cmd_twist", TwistStamped, on_twist, queue_size=1000)
    rospy.Subscriber("/gripper_state", Float64MultiArray, on_gripper, queue_size=1)
    buf = tf2_ros.Buffer()
    tf2_ros.TransformListener(buf)
    static = tf2_ros.StaticTransformBroadcaster()
    pubs: dict[str, rospy.Publisher] = {}

    def handle(req: dict) -> dict:
        op = req["op"]
        if op == "now":
            return {"now": rospy.get_time()}
        if op == "status":
            with lock:
                return {"status": statuses[-1][1] if statuses else None}
        if op == "statuses":
            with lock:
                return {"statuses": [s for t, s in statuses if t >= req.get("since", 0.0)]}
        if op == "twists":
            with lock:
                return {"twists": [t for t in twists if t[0] >= req.get("since", 0.0)]}
        if op == "ee":
            try:
                tr = buf.lookup_transform(base, ee, rospy.Time(0), rospy.Duration(1.0))
            except (
                tf2_ros.LookupException,
                tf2_ros.ConnectivityException,
                tf2_ros.ExtrapolationException,
            ) as e:
                return {"pose": None, "error": str(e)}
            p, q = tr.transform.translation, tr.transform.rotation
            return {
                "pose": [p.x, p.y, p.z, q.x, q.y, q.z, q.w],
                "stamp": tr.header.stamp.to_sec(),
                "now": rospy.get_time(),
            }
        if op == "gripper":
            return {"gripper": list(gripper)}
        if op == "target":
            x = req["pose"]
            tr = TransformStamped()
            tr.header.stamp = rospy.Time.now()
            tr.header.frame_id, tr.child_frame_id = base, target
            tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z = x[:3]
            r = tr.transform.rotation
            r.x, r.y, r.z, r.w = x[3:]
            static.sendTransform(tr)
            return {}
        if op == "call":
            rospy.wait_for_service(req["service"], timeout=20.0)
            t0 = rospy.get_time()
            res = rospy.ServiceProxy(req["service"], Trigger)()
            return {"success": res.success, "message": res.message, "t0": t0, "t1": rospy.get_time()}
        if op == "push":
            topic = req["topic"]
            if topic not in pubs:
                pubs[topic] = rospy.Publisher(topic, Vector3, queue_size=1)
                deadline = rospy.get_time() + 10.0
                while pubs[topic].get_num_connections() == 0 and rospy.get_time() < deadline:
                    rospy.sleep(0.05)
            pubs[topic].publish(Vector3(*req["offset"]))
            return {"t": rospy.get_time()}
        if op == "param":
            rospy.set_param(req["name"], req["value"])
            return {}
        raise ValueError(f"unknown op {op!r}")

    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        try:
            out = {"ok": True, **handle(req)}
        except Exception as exc:  # reported to the test, which fails with it
            out = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        print(json.dumps(out), flush=True)
    rospy.signal_shutdown("stdin closed")


if __name__ == "__main__":
    main()
