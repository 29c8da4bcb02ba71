"""Write a run's outputs into one folder, atomically (:func:`write_outputs`).

Files:

* ``sim.json`` — the figures (:func:`lieskill.sim.metrics.summarize`);
* ``joints.csv`` — per control step: time, active skill, joint positions, velocities,
  commanded velocities and torques, the smallest joint-limit margin;
* ``end_effector.csv`` — per control step: the executed and the commanded pose (and
  gripper), the fingers' measured opening, the push flag, the door's angles;
* ``trajectory.mcap`` — ROS 2 MCAP: ``/joint_states`` (``sensor_msgs/msg/JointState``),
  ``/ee_pose`` and ``/ee_pose_commanded`` (``geometry_msgs/msg/PoseStamped``), ``/gripper``
  (``std_msgs/msg/Float64``), and ``/door/joint_states`` with a door;
* ``sim.rrd`` — a rerun recording: the arm as a line strip over time, the executed and
  commanded paths, joint margins and the door's angle as time series;
* ``animation.gif`` and ``still.png`` — frames of the simulator's offscreen camera
  (TinyRenderer, works headless);
* ``door.urdf`` — the generated door, when the scene has one.
"""

from __future__ import annotations

import io
import json
import math
import uuid
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lieskill.atomic import atomic_directory
from lieskill.errors import SimError
from lieskill.sim.run import SimRun

__all__ = ["FILES", "is_sim_folder", "json_ready", "write_images", "write_outputs"]

Array = NDArray[np.float64]

FILES = (
    "sim.json",
    "joints.csv",
    "end_effector.csv",
    "trajectory.mcap",
    "sim.rrd",
    "animation.gif",
    "still.png",
    "door.urdf",
)
GIF_FPS = 10


def is_sim_folder(path: Path) -> bool:
    """Whether ``path`` is a folder ``write_outputs`` wrote (it holds a ``sim.json`` of this schema)."""
    f = path / "sim.json"
    if not f.is_file():
        return False
    try:
        return bool(json.loads(f.read_text(encoding="utf-8")).get("schema") == "lieskill.sim")
    except (OSError, ValueError, AttributeError):
        return False


def _csv(path: Path, header: list[str], cols: list[Array]) -> None:
    data = np.column_stack(cols)
    with path.open("w", encoding="utf-8") as f:
        f.write(",".join(header) + "\n")
        np.savetxt(f, data, delimiter=",", fmt="%.9g")


def _write_csvs(run: SimRun, out: Path) -> None:
    names = [n.removeprefix("panda_") for n in run.joint_names]
    margin = np.minimum(run.q - run.lower, run.upper - run.q).min(axis=1)
    _csv(
        out / "joints.csv",
        [
            "t",
            "active",
            *[f"q_{n}" for n in names],
            *[f"qd_{n}" for n in names],
            *[f"qd_cmd_{n}" for n in names],
            *[f"tau_{n}" for n in names],
            "min_margin",
        ],
        [run.t, run.active.astype(np.float64), run.q, run.qd, run.qd_cmd, run.tau, margin],
    )
    pose = ["x", "y", "z", "qx", "qy", "qz", "qw"]
    grip = [f"gripper_{j}" for j in range(run.gripper_dims)]
    _csv(
        out / "end_effector.csv",
        [
            "t",
            "active",
            *pose,
            *grip,
            *[f"cmd_{c}" for c in pose + grip],
            "cmd_active",
            "opening",
            "push",
            "door_angle",
            "handle_angle",
        ],
        [
            run.t,
            run.active.astype(np.float64),
            run.state,
            run.commanded,
            run.commanded_active.astype(np.float64),
            run.opening,
            run.push_on.astype(np.float64),
            run.door_angle,
            run.handle_angle,
        ],
    )


def _write_mcap(run: SimRun, path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from lieskill.datasets.rosmsg import header as ros_header
    from lieskill.datasets.rosmsg import pose_stamped

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    t0 = 1_700_000_000_000_000_000
    bag = path.parent / ".bag"
    w = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    js = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
    ee = w.add_connection("/ee_pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
    cmd = w.add_connection("/ee_pose_commanded", "geometry_msgs/msg/PoseStamped", typestore=ts)
    grip = w.add_connection("/gripper", "std_msgs/msg/Float64", typestore=ts) if run.gripper_dims else None
    door = (
        w.add_connection("/door/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        if run.door
        else None
    )

    def header(ns: int, frame: str) -> Any:
        return ros_header(ts, ns, frame)

    def pose_msg(ns: int, s: Array) -> Any:
        return pose_stamped(ts, ns, "world", s[:3], s[3:7])

    names = list(run.joint_names)
    for k in range(len(run.t)):
        ns = t0 + round(float(run.t[k]) * 1e9)
        msg = T["sensor_msgs/msg/JointState"](
            header=header(ns, "panda_link0"),
            name=names,
            position=np.ascontiguousarray(run.q[k], dtype=np.float64),
            velocity=np.ascontiguousarray(run.qd[k], dtype=np.float64),
            effort=np.ascontiguousarray(run.tau[k], dtype=np.float64),
        )
        w.write(js, ns, ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
        w.write(ee, ns, ts.serialize_cdr(pose_msg(ns, run.state[k]), "geometry_msgs/msg/PoseStamped"))
        w.write(cmd, ns, ts.serialize_cdr(pose_msg(ns, run.commanded[k]), "geometry_msgs/msg/PoseStamped"))
        if grip is not None:
            g = T["std_msgs/msg/Float64"](data=float(run.state[k, 7]))
            w.write(grip, ns, ts.serialize_cdr(g, "std_msgs/msg/Float64"))
        if door is not None:
            dm = T["sensor_msgs/msg/JointState"](
                header=header(ns, "door"),
                name=["hinge", "handle"],
                position=np.array([run.door_angle[k], run.handle_angle[k]], dtype=np.float64),
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            w.write(door, ns, ts.serialize_cdr(dm, "sensor_msgs/msg/JointState"))
    w.close()
    (mc,) = bag.glob("*.mcap")
    mc.replace(path)
    for f in bag.iterdir():
        f.unlink()
    bag.rmdir()


def _write_rerun(run: SimRun, path: Path) -> None:
    import rerun as rr
    import rerun.blueprint as rrb

    rec = rr.RecordingStream(
        "lieskill-sim", recording_id=uuid.uuid5(uuid.NAMESPACE_URL, f"lieskill/sim/{run.name}")
    )
    bp = rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="arm"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/margin", name="joint-limit margins (rad)"),
                rrb.TimeSeriesView(origin="plots/tracking", name="distance from the commanded motion (m)"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )
    rec.save(str(path), default_blueprint=bp)
    try:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            "world/commanded",
            rr.LineStrips3D([run.commanded[:, :3]], colors=[[31, 119, 180]], radii=0.002),
            static=True,
        )
        for i, tgt in enumerate(run.targets):
            rec.log(
                f"world/targets/{i}",
                rr.Transform3D(translation=tgt[:3], quaternion=rr.Quaternion(xyzw=tgt[3:7])),
                static=True,
            )
            rec.log(f"world/targets/{i}", rr.TransformAxes3D(0.08), static=True)
        if run.plane is not None:
            pl = run.plane
            th = np.linspace(0.0, 2 * math.pi, 65)
            ring = (
                pl.centre
                + np.outer(pl.radii[0] * np.cos(th), pl.axes[0])
                + np.outer(pl.radii[1] * np.sin(th), pl.axes[1])
            )
            rec.log(
                "world/plane", rr.LineStrips3D([ring], colors=[[120, 120, 120]], radii=0.001), static=True
            )
        step = max(1, len(run.t) // 600)
        margins = np.minimum(run.q - run.lower, run.upper - run.q)
        times = rr.TimeColumn("time", duration=run.t)
        for j, name in enumerate(run.joint_names):
            rec.send_columns(
                f"plots/margin/{name}", indexes=[times], columns=rr.Scalars.columns(scalars=margins[:, j])
            )
        err = np.linalg.norm(run.state[:, :3] - run.commanded[:, :3], axis=1)
        rec.send_columns(
            "plots/tracking/time_aligned", indexes=[times], columns=rr.Scalars.columns(scalars=err)
        )
        if run.door is not None:
            rec.send_columns(
                "plots/door/angle_deg",
                indexes=[times],
                columns=rr.Scalars.columns(scalars=np.degrees(run.door_angle)),
            )
        for k in range(0, len(run.t), step):
            rec.set_time("time", duration=float(run.t[k]))
            rec.log("world/arm", rr.LineStrips3D([run.links[k]], colors=[[230, 230, 230]], radii=0.025))
            rec.log(
                "world/executed",
                rr.LineStrips3D([run.state[: k + 1, :3]], colors=[[214, 39, 40]], radii=0.002),
            )
    finally:
        rec.flush()
        rec.disconnect()


def write_images(run: SimRun, out: Path) -> None:
    """``animation.gif`` and ``still.png`` from the run's frames (nothing without frames)."""
    from PIL import Image

    if not run.frames:
        return
    images = [Image.fromarray(f) for f in run.frames]
    pal = [im.convert("P", palette=Image.Palette.ADAPTIVE, colors=128) for im in images]
    span = run.frame_times[-1] - run.frame_times[0] if len(run.frame_times) > 1 else 1.0
    ms = max(40, round(1000 * span / max(1, len(pal) - 1) / 3))  # 3× faster than real time
    pal[0].save(
        out / "animation.gif", save_all=True, append_images=pal[1:], duration=ms, loop=0, optimize=True
    )
    still = images[_still_index(run)]
    buf = io.BytesIO()
    still.save(buf, format="PNG", optimize=True)
    (out / "still.png").write_bytes(buf.getvalue())


def _still_index(run: SimRun) -> int:
    """The still frame: the door at its widest, a cycle's middle, else the last frame."""
    if run.door is not None:
        ft = np.asarray(run.frame_times)
        k = np.searchsorted(run.t, ft).clip(0, len(run.t) - 1)
        return int(np.nanargmax(run.door_angle[k]))
    if run.is_cycle:
        return len(run.frames) // 2
    return len(run.frames) - 1


def json_ready(v: Any) -> Any:
    """JSON-ready: non-finite floats become ``null``; NumPy numbers plain numbers."""
    if isinstance(v, dict):
        return {str(k): json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_ready(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(float(v)) else None
    return v


def write_outputs(run: SimRun, summary: dict[str, Any], out: Path | str, replace: bool = True) -> Path:
    """Write every output of the run into ``out`` (built in a temporary folder, then swapped in).

    Args:
        run: the run.
        summary: its figures (``sim.json``).
        out: the folder.
        replace: an existing folder ``write_outputs`` wrote may be replaced; any other
            existing, non-empty folder is refused.

    Returns:
        ``out``.

    Raises:
        SimError: ``out`` is a file, or a non-empty folder that is not a simulation's output.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SimError(f"--out {out}: is a file; give a folder")
    if out.is_dir() and any(out.iterdir()) and not (replace and is_sim_folder(out)):
        raise SimError(
            f"--out {out}: a non-empty folder that is not a simulation's output; give a new or empty one"
        )
    with atomic_directory(out) as tmp:
        (tmp / "sim.json").write_text(
            json.dumps(json_ready(summary), indent=2, allow_nan=False) + "\n", encoding="utf-8"
        )
        _write_csvs(run, tmp)
        _write_mcap(run, tmp / "trajectory.mcap")
        _write_rerun(run, tmp / "sim.rrd")
        write_images(run, tmp)
        if run.door_urdf is not None:
            (tmp / "door.urdf").write_text(run.door_urdf, encoding="utf-8")
    return out
