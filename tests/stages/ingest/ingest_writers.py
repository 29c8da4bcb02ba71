"""Synthetic trajectories and real writers (rosbags, mcap, CSV text) for ingest tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

ROS1 = get_typestore(Stores.ROS1_NOETIC)
ROS1.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
ROS2 = get_typestore(Stores.ROS2_HUMBLE)
T0_NS = 1_700_000_000_000_000_000


def trajectory(n: int, rate: float = 50.0, seed: int = 0, t0_ns: int = T0_NS):
    """Smooth (t_ns, poses (n, 7) xyzw continuous, gripper (n,)) at ``rate``."""
    rng = np.random.default_rng(seed)
    t_ns = t0_ns + np.round(np.arange(n) * (1e9 / rate)).astype(np.int64)
    s = np.linspace(0.0, 1.0, n)
    a = rng.uniform(0.2, 0.8, size=3)
    pos = np.stack([a[0] * np.sin(2 * s + 0.3), a[1] * np.cos(3 * s), 0.5 + a[2] * s], axis=1)
    rotvec = np.stack([0.8 * np.sin(2 * s), 1.5 * s - 0.5, 0.4 * np.cos(s)], axis=1)
    q = Rotation.from_rotvec(rotvec).as_quat()
    q *= np.sign(q[:, 3:4] + 1e-300)
    signs = np.where((q[1:] * q[:-1]).sum(1) < 0, -1.0, 1.0)
    q[1:] *= np.cumprod(signs)[:, None]
    return t_ns, np.concatenate([pos, q], axis=1), 0.04 * (1 + np.sin(5 * s))


def _ros_time(ts, t_ns: int):
    Time = ts.types["builtin_interfaces/msg/Time"]
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def _header(ts, t_ns: int, frame: str = "world", seq: int = 0):
    H = ts.types["std_msgs/msg/Header"]
    if "seq" in H.__dataclass_fields__:
        return H(seq=seq, stamp=_ros_time(ts, t_ns), frame_id=frame)
    return H(stamp=_ros_time(ts, t_ns), frame_id=frame)


def _pose(ts, v):
    P = ts.types["geometry_msgs/msg/Pose"]
    Pt = ts.types["geometry_msgs/msg/Point"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    return P(position=Pt(x=v[0], y=v[1], z=v[2]), orientation=Q(x=v[3], y=v[4], z=v[5], w=v[6]))


def _transform(ts, v):
    T = ts.types["geometry_msgs/msg/Transform"]
    V = ts.types["geometry_msgs/msg/Vector3"]
    Q = ts.types["geometry_msgs/msg/Quaternion"]
    return T(translation=V(x=v[0], y=v[1], z=v[2]), rotation=Q(x=v[3], y=v[4], z=v[5], w=v[6]))


def pose_msg(ts, msgtype: str, t_ns: int, v, i: int = 0):
    """A message of ``msgtype`` holding pose ``v`` stamped ``t_ns``."""
    cls = ts.types[msgtype]
    h = _header(ts, t_ns, "world", i)
    if msgtype == "geometry_msgs/msg/PoseStamped":
        return cls(header=h, pose=_pose(ts, v))
    if msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped":
        PWC = ts.types["geometry_msgs/msg/PoseWithCovariance"]
        return cls(header=h, pose=PWC(pose=_pose(ts, v), covariance=np.zeros(36)))
    if msgtype == "geometry_msgs/msg/TransformStamped":
        return cls(header=h, child_frame_id="tool", transform=_transform(ts, v))
    if msgtype == "nav_msgs/msg/Odometry":
        PWC = ts.types["geometry_msgs/msg/PoseWithCovariance"]
        TWC = ts.types["geometry_msgs/msg/TwistWithCovariance"]
        Tw = ts.types["geometry_msgs/msg/Twist"]
        V = ts.types["geometry_msgs/msg/Vector3"]
        tw = Tw(linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0))
        return cls(
            header=h,
            child_frame_id="base",
            pose=PWC(pose=_pose(ts, v), covariance=np.zeros(36)),
            twist=TWC(twist=tw, covariance=np.zeros(36)),
        )
    raise ValueError(msgtype)


def joint_state(ts, t_ns: int, names, values):
    JS = ts.types["sensor_msgs/msg/JointState"]
    return JS(
        header=_header(ts, t_ns, ""),
        name=list(names),
        position=np.asarray(values, dtype=np.float64),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )


def tf_message(ts, items):
    """TFMessage from ``[(parent, child, t_ns, v7), ...]``."""
    TS = ts.types["geometry_msgs/msg/TransformStamped"]
    TF = ts.types["tf2_msgs/msg/TFMessage"]
    return TF(
        transforms=[
            TS(header=_header(ts, t, p), child_frame_id=c, transform=_transform(ts, v))
            for p, c, t, v in items
        ]
    )


class BagWriter:
    """Uniform front-end over rosbag1 and rosbag2 (sqlite3 / mcap) writers."""

    def __init__(self, path: Path, kind: str) -> None:
        self.kind = kind
        self.ts = ROS1 if kind == "ros1" else ROS2
        if kind == "ros1":
            self.w = Writer1(path)
        else:
            plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
            self.w = Writer2(path, version=9, storage_plugin=plugin)
        self.conns: dict[str, object] = {}

    def __enter__(self) -> BagWriter:
        self.w.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.w.close()

    def write(self, topic: str, msgtype: str, msg, log_ns: int) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.w.add_connection(topic, msgtype, typestore=self.ts)
        if self.kind == "ros1":
            raw = self.ts.serialize_ros1(msg, msgtype)
        else:
            raw = self.ts.serialize_cdr(msg, msgtype)
        self.w.write(self.conns[topic], log_ns, raw)


def write_pose_bag(
    path: Path,
    kind: str,
    t_ns,
    poses,
    topic: str = "/pose",
    msgtype: str = "geometry_msgs/msg/PoseStamped",
    gripper=None,
    gripper_kind: str = "joint_state",
    extra_topic: bool = False,
) -> Path:
    """A bag with one pose topic (and optionally a gripper topic, a distractor topic)."""
    with BagWriter(path, kind) as bw:
        ts = bw.ts
        for i, (t, v) in enumerate(zip(t_ns, poses, strict=True)):
            bw.write(topic, msgtype, pose_msg(ts, msgtype, int(t), v, i), int(t) + 1_000_000)
            if gripper is not None:
                if gripper_kind == "joint_state":
                    js = joint_state(ts, int(t), ["finger_a", "wrist"], [gripper[i], 0.1])
                    bw.write("/joint_states", "sensor_msgs/msg/JointState", js, int(t) + 2_000_000)
                else:
                    F = ts.types["std_msgs/msg/Float64"]
                    bw.write("/gripper", "std_msgs/msg/Float64", F(data=float(gripper[i])), int(t))
            if extra_topic:
                F = ts.types["std_msgs/msg/Float64"]
                bw.write("/noise", "std_msgs/msg/Float64", F(data=1.0), int(t) + 3)
    return path


def foxglove_pose_mcap(path: Path, t_ns, poses, topic: str = "/ee", stamp: bool = True) -> Path:
    with path.open("wb") as fh:
        w = McapWriter(fh)
        w.start(profile="", library="test")
        sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        cid = w.register_channel(topic, "json", sid)
        other = w.register_schema("foxglove.Log", "jsonschema", b"{}")
        lid = w.register_channel("/log", "json", other)
        for t, v in zip(t_ns, poses, strict=True):
            t = int(t)
            msg = {
                "frame_id": "world",
                "pose": {
                    "position": {"x": v[0], "y": v[1], "z": v[2]},
                    "orientation": {"x": v[3], "y": v[4], "z": v[5], "w": v[6]},
                },
            }
            if stamp:
                msg["timestamp"] = {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000}
            w.add_message(cid, t + 5_000_000, json.dumps(msg).encode(), t)
            w.add_message(lid, t + 1, b'{"message": "hi"}', t)
        w.finish()
    return path


def foxglove_tf_mcap(path: Path, items) -> Path:
    """``items``: ``[(parent, child, t_ns, v7)]`` written as foxglove.FrameTransform."""
    with path.open("wb") as fh:
        w = McapWriter(fh)
        w.start(profile="", library="test")
        sid = w.register_schema("foxglove.FrameTransform", "jsonschema", b"{}")
        cid = w.register_channel("/tf", "json", sid)
        for p, c, t, v in sorted(items, key=lambda x: x[2]):
            msg = {
                "timestamp": {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000},
                "parent_frame_id": p,
                "child_frame_id": c,
                "translation": {"x": v[0], "y": v[1], "z": v[2]},
                "rotation": {"x": v[3], "y": v[4], "z": v[5], "w": v[6]},
            }
            w.add_message(cid, t, json.dumps(msg).encode(), t)
        w.finish()
    return path


def motive_csv(
    path: Path,
    bodies: dict[str, np.ndarray],
    times: np.ndarray,
    unit: str = "Millimeters",
    rotation_type: str = "Quaternion",
    occluded: dict[str, list[int]] | None = None,
    rate: float = 120.0,
    version: str = "1.23",
    extra_rows: tuple[str, ...] = (),
) -> Path:
    """A Motive export; ``bodies[name]`` are (n, 7) poses in metres (xyzw).

    ``version="1.23"`` writes the header as Motive 2.x does, its description rows
    labelled in the second cell (``,Type,Rigid Body,…``); ``"1.21"`` as Motive 1.x
    does: the same rows with empty label cells (``,,Rigid Body,…``), an ``Error Per
    Marker`` column and quoted IDs. ``extra_rows`` adds labelled description rows
    after ``ID`` (a later Motive's ``Parent``).
    """
    legacy = version in ("1.2", "1.21")
    scale = 1000.0 if unit == "Millimeters" else 1.0
    occluded = occluded or {}
    n = len(times)
    meta = (
        f"Format Version,{version},Take Name,Take 1,Take Notes,,Capture Frame Rate,{rate:.6f},"
        f"Export Frame Rate,{rate:.6f},Capture Start Time,2024-01-01 10.00.00.000 AM,"
        f"Capture Start Frame,0,Total Frames in Take,{n},Total Exported Frames,{n},"
        f"Rotation Type,{rotation_type},Length Units,{unit},Coordinate Space,Global"
    )
    label = (lambda _: "") if legacy else (lambda text: text)
    types, names, ids = ["", label("Type")], ["", label("Name")], ["", label("ID")]
    extras = [["", label(r)] for r in extra_rows]
    comps, axes = ["", ""], ["Frame", "Time (Seconds)"]
    error = "Error Per Marker" if legacy else "Mean Marker Error"
    for k, name in enumerate(bodies):
        cols = [("Rotation", a) for a in "XYZW"] + [("Position", a) for a in "XYZ"]
        cols += [(error, "")]
        for comp, ax in cols:
            types.append("Rigid Body")
            names.append(name)
            ids.append(f'"{k + 1}"' if legacy else str(k + 1))
            for e in extras:
                e.append("")
            comps.append(comp)
            axes.append(ax)
        for m in range(3):  # a marker of the body, to be ignored
            for ax in "XYZ":
                types.append("Rigid Body Marker")
                names.append(f"{name}:Marker{m + 1}")
                ids.append(f"{k + 1}{m}")
                for e in extras:
                    e.append(name)
                comps.append("Position")
                axes.append(ax)
    lines = [meta, "", ",".join(types), ",".join(names), ",".join(ids)]
    lines += [",".join(e) for e in extras]
    lines += [",".join(comps), ",".join(axes)]
    for i in range(n):
        cells = [str(i), f"{times[i]:.9f}"]
        for name, poses in bodies.items():
            v = poses[i]
            if i in occluded.get(name, []):
                cells += [""] * 8
            else:
                cells += [f"{x:.12g}" for x in v[3:7]]
                cells += [f"{x * scale:.12g}" for x in v[:3]]
                cells += ["0.0001"]
            cells += ["1.0", "2.0", "3.0"] * 3
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def rostopic_csv(path: Path, t_ns, poses, stamp: bool = True) -> Path:
    cols = ["%time", "field.header.seq", "field.header.stamp", "field.header.frame_id"]
    cols += [f"field.pose.position.{a}" for a in "xyz"]
    cols += [f"field.pose.orientation.{a}" for a in "xyzw"]
    lines = [",".join(cols)]
    for i, (t, v) in enumerate(zip(t_ns, poses, strict=True)):
        st = int(t) if stamp else 0
        lines.append(
            ",".join([str(int(t) + 3_000_000), str(i), str(st), "world"] + [repr(float(x)) for x in v])
        )
    path.write_text("\n".join(lines) + "\n")
    return path


def motive_bodies(n: int, names: tuple[str, str], seeds: tuple[int, int]):
    """Frame times at 120 Hz and two rigid bodies' poses for :func:`motive_csv`."""
    t = np.arange(n) / 120.0
    poses = [trajectory(n, rate=120.0, seed=seed)[1] for seed in seeds]
    return t, dict(zip(names, poses, strict=True))


def pose_table(n: int, rate: float = 50.0, seed: int = 0):
    """A ``time, x, y, z, qx, qy, qz, qw`` table of a trajectory, and its poses."""
    t, p, _ = trajectory(n, rate=rate, seed=seed)
    df = pd.DataFrame({"time": (t - t[0]) / 1e9})
    for k, c in enumerate(("x", "y", "z", "qx", "qy", "qz", "qw")):
        df[c] = p[:, k]
    return df, p


def close(a, b, atol: float = 1e-6) -> bool:
    return bool(np.allclose(a, b, atol=atol, rtol=0))
