"""Control-loop latency of the ROS skill node (issue 16): pose lookup → command published, at 100 Hz.

Starts a real roscore on 127.0.0.1, the fake robot (TF at 200 Hz) and ``lieskill serve
ARTIFACT --ros`` in the ROS Python (``make ros``: .venv-ros), runs the skill for
``--seconds`` and prints, from the node's own ``~status``, the in-node latency (TF lookup
to ``cmd_twist`` published) and the pose's age at the lookup, and, from a subscriber, the
time from a command's stamp to its arrival. Everything it starts is ended at the end.
First, without ROS, it times the control core alone (``Controller.update`` closing the
loop on a :class:`~lieskill.ros.fake_arm.FakeArm` at the same rate) and the runtime's
twist query in it, to tell the node's own work from TF and rospy.

    python bench/ros_latency.py --artifact demo-workspace/artifacts/swipe.lieskill
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "ros"))

from harness import RosGraph, ros_missing, wait_for


def time_core(artifact: Path, rate: float, start: list[float], n: int = 2000) -> dict[str, float]:
    """p50 / p99 (ms) of ``Controller.update`` and of ``Skill.velocity`` over ``n`` closed-loop periods."""
    from lieskill.ros.controller import Controller, ControlSettings, Measurement
    from lieskill.ros.fake_arm import FakeArm
    from lieskill.runtime import Task, load

    prog = load(artifact)
    ctl = Controller(prog, ControlSettings(rate=rate))
    ctl.warm_up()
    arm = FakeArm(start, list(ctl.skills[0].target[7:]))
    now, upd, vel = 0.0, [], []
    ctl.start(now)
    for _ in range(n):
        now += 1.0 / rate
        x = arm.advance(now)
        t0 = time.perf_counter()
        d = ctl.update(Measurement(x, now), now)
        upd.append(time.perf_counter() - t0)
        if d.command is None:
            break
        arm.command_twist(d.command.twist, "body", now)
        sk = ctl.skill
        xs = ctl.last_state
        t0 = time.perf_counter()
        sk.velocity(xs)
        vel.append(time.perf_counter() - t0)
    kind = "task" if isinstance(prog, Task) else "skill"
    u, v = np.asarray(upd) * 1e3, np.asarray(vel) * 1e3
    return {
        "kind": kind,
        "periods": len(upd),
        "update_p50": round(float(np.percentile(u, 50)), 3),
        "update_p99": round(float(np.percentile(u, 99)), 3),
        "velocity_p50": round(float(np.percentile(v, 50)), 3),
        "velocity_p99": round(float(np.percentile(v, 99)), 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--artifact", type=Path, required=True)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument(
        "--start", default="[0.6, 0.05, 0.75, 1.0, 0.0, 0.0, 0.0]", help="the fake robot's start pose"
    )
    a = ap.parse_args()
    why = ros_missing()
    if why:
        sys.exit(f"ros_latency: {why}")
    from lieskill.runtime import load

    core = time_core(a.artifact, a.rate, json.loads(a.start))
    prog = load(a.artifact)
    first = prog.skills[0] if hasattr(prog, "skills") else prog
    base, ee = first.manifest["target"]["frame_id"], first.manifest["target"]["child_frame_id"]
    with tempfile.TemporaryDirectory() as tmp:
        g = RosGraph(Path(tmp))
        try:
            g.roscore()
            g.lieskill(
                "fake_robot", "fake-robot", f"_base_frame:={base}", f"_ee_frame:={ee}", f"_start:={a.start}"
            )
            g.lieskill("node", "serve", str(a.artifact.resolve()), "--ros", f"_rate:={a.rate:g}")
            pr = g.probe(base, ee, "lieskill_target")
            wait_for(pr.status, 120.0, "the node")
            wait_for(lambda: (lambda e: e["pose"] and e["now"] - e["stamp"] < 0.05)(pr("ee")), 60.0, "TF")
            r = pr("call", service="/lieskill/start")
            if not r["success"]:
                sys.exit(f"ros_latency: start refused: {r['message']}")
            t0 = pr("now")["now"]
            load0 = os.getloadavg()
            time.sleep(a.seconds)
            st = pr.status()
            tw = np.asarray([t[:2] for t in pr("twists", since=t0 + 1.0)["twists"]])
            load1 = os.getloadavg()
        finally:
            g.close()
    assert st is not None
    arrival = (tw[:, 0] - tw[:, 1]) * 1000.0 if len(tw) else np.zeros(1)
    span = float(tw[-1, 1] - tw[0, 1]) if len(tw) > 1 else 0.0
    out = {
        "artifact": str(a.artifact),
        "rate_hz": a.rate,
        "state": st["state"],
        "reason": st["reason"],
        "commands_per_s": round((len(tw) - 1) / span, 1) if span else None,
        "lookup_to_publish_ms": st["latency_ms"],
        "pose_age_at_lookup_ms": st["pose_age_ms"],
        "stamp_to_subscriber_ms": {
            "p50": round(float(np.percentile(arrival, 50)), 3),
            "p99": round(float(np.percentile(arrival, 99)), 3),
            "max": round(float(arrival.max()), 3),
        },
        "overruns_since_node_start": st["overruns"],
        "core_alone_ms": core,
        "cores": os.cpu_count(),
        "load_average": [round(x, 2) for x in (*load0, *load1)],
    }
    print(json.dumps(out, indent=1))
    if st["state"] not in ("running", "converged"):
        # a stop during the run (on a loaded machine: a TF message later than tf_timeout) makes
        # the figures those of the periods before it: say so, and fail
        sys.exit(f"ros_latency: the node stopped during the run ({st['state']}: {st['reason']})")


if __name__ == "__main__":
    main()
