"""A skill's or task's rollout as a file: CSV, one MCAP file or a rosbag2 folder (``lieskill rollout``).

:func:`roll_out` executes a loaded artifact from one start and returns a
:class:`Trajectory` (times, states, column names, the active skill of each state
for a task); :func:`write_trajectory` writes it by the output's suffix with
:func:`write_csv` or :func:`write_mcap`. Both writers replace their output in one
step (temporary file or folder, then rename).
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from lieskill.errors import ConfigError
from lieskill.runtime import Skill, Task

__all__ = ["POSE_COLUMNS", "Trajectory", "roll_out", "write_csv", "write_mcap", "write_trajectory"]

#: State columns of an SE(3) rollout (then ``gripper_<j>`` columns).
POSE_COLUMNS = ("x", "y", "z", "qx", "qy", "qz", "qw")
_STAMP0_NS = 1_700_000_000_000_000_000  # MCAP log time of the rollout's first state


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A rollout ready to be written.

    Attributes:
        t: Times ``(steps + 1,)``, s from the start.
        states: Desired states ``(steps + 1, state_dim)``.
        columns: One name per state entry (``x … qw, gripper_<j>`` or ``s<j>``).
        group: The skill's group name (``se3``, ``se3xr1``, ``so3``, ``r2`` …).
        n_gripper: Gripper entries after the pose (SE(3) skills).
        frame_id: Frame of the poses (the target's ``frame_id``).
        topic: MCAP topic of the poses (``/lieskill/<first skill>/pose``).
        active: For a task, the name of the skill active at each state; else ``None``.
        final_distance: For a skill, the last state's distance to its target ``x_H``
            (``None`` for a task, or when the rollout left the finite numbers).
    """

    t: NDArray[np.float64]
    states: NDArray[np.float64]
    columns: list[str]
    group: str
    n_gripper: int
    frame_id: str
    topic: str
    active: list[str] | None = None
    final_distance: float | None = None

    @property
    def finite(self) -> bool:
        """Whether every state is finite."""
        return bool(np.isfinite(self.states).all())

    @property
    def has_poses(self) -> bool:
        """Whether the states start with a pose ``x, y, z, qx, qy, qz, qw`` (MCAP can hold them)."""
        return bool(self.states.shape[-1] >= 7)


def _columns(skill: Skill) -> list[str]:
    if skill.state_dim < 7:
        return [f"s{j}" for j in range(skill.state_dim)]
    return [*POSE_COLUMNS, *(f"gripper_{j}" for j in range(skill.gripper_dims))]


def roll_out(
    obj: Skill | Task,
    start: Sequence[float],
    gripper: Sequence[float] | None,
    dt: float,
    steps: int,
    mode: Literal["open_loop", "reactive"] = "open_loop",
) -> Trajectory:
    """Execute a skill or task from one start (see :meth:`lieskill.runtime.Skill.rollout`).

    Args:
        obj: The loaded skill or task.
        start: The start state (a pose, or the skill's own coordinates).
        gripper: Start gripper values, or ``None`` (the target's).
        dt: Step, s.
        steps: Number of steps.
        mode: ``open_loop`` or ``reactive``.

    Returns:
        The :class:`Trajectory` (``steps + 1`` states).
    """
    first = obj if isinstance(obj, Skill) else obj.skills[0]
    active: list[str] | None = None
    if isinstance(obj, Skill):
        states = obj.rollout(start, dt, steps, mode=mode, gripper=gripper).desired
    else:
        r = obj.rollout(start, dt, steps, mode=mode, gripper=gripper)
        states, active = r.desired, [obj.skills[a].name for a in r.active]
    finite = bool(np.isfinite(states).all())
    distance = float(first.distance(states[-1])) if isinstance(obj, Skill) and finite else None
    return Trajectory(
        t=np.arange(steps + 1, dtype=np.float64) * dt,
        states=states,
        columns=_columns(first),
        group=first.group.name,
        n_gripper=first.gripper_dims,
        frame_id=str(first.manifest.get("target", {}).get("frame_id", "world")),
        topic=f"/lieskill/{first.manifest['name']}/pose",
        active=active,
        final_distance=distance,
    )


def write_trajectory(out: Path, traj: Trajectory) -> None:
    """Write a trajectory by ``out``'s suffix: ``.csv`` (:func:`write_csv`), else MCAP (:func:`write_mcap`).

    A task's CSV gets a last column ``skill`` (the active skill of each state).

    Raises:
        ConfigError: MCAP output of a trajectory without poses (an SO(3) or Rⁿ skill).
    """
    if out.suffix == ".csv":
        extra: dict[str, Any] = {} if traj.active is None else {"skill": traj.active}
        write_csv(out, traj.t, traj.states, traj.columns, extra)
        return
    if not traj.has_poses:
        raise ConfigError(f"{out}: MCAP poses need an SE(3) skill; {traj.group} rolls out to CSV only")
    write_mcap(out, traj.t, traj.states, traj.frame_id, traj.topic, traj.n_gripper)


def write_csv(
    path: Path, t: np.ndarray, states: np.ndarray, columns: list[str], extra: dict[str, Any]
) -> None:
    """Write a trajectory as CSV: ``t`` then one column per state entry (then ``extra`` columns)."""
    from lieskill.atomic import write_text

    cols = ["t", *columns, *extra]
    rows = [",".join(cols)]
    for i in range(len(t)):
        vals = [f"{t[i]:.6f}", *(f"{v:.9g}" for v in states[i]), *(str(e[i]) for e in extra.values())]
        rows.append(",".join(vals))
    write_text(path, "\n".join(rows) + "\n")


def _write_bag(bag: Path, t: np.ndarray, states: np.ndarray, frame_id: str, topic: str, n_grip: int) -> None:
    """Record the poses (and gripper values) as a new rosbag2 folder ``bag`` (MCAP storage)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from lieskill.datasets.rosmsg import pose_stamped

    ts = get_typestore(Stores.ROS2_HUMBLE)
    w = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conn = w.add_connection(topic, "geometry_msgs/msg/PoseStamped", typestore=ts)
    gconns = [
        w.add_connection(f"{topic.rsplit('/', 1)[0]}/gripper_{j}", "std_msgs/msg/Float64", typestore=ts)
        for j in range(n_grip)
    ]
    for i in range(len(t)):
        ns = _STAMP0_NS + round(float(t[i]) * 1e9)
        msg = pose_stamped(ts, ns, frame_id, states[i][:3], states[i][3:7])
        w.write(conn, ns, ts.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))
        for j, gc in enumerate(gconns):
            g = ts.types["std_msgs/msg/Float64"](data=float(states[i][7 + j]))
            w.write(gc, ns, ts.serialize_cdr(g, "std_msgs/msg/Float64"))
    w.close()


def write_mcap(path: Path, t: np.ndarray, states: np.ndarray, frame_id: str, topic: str, n_grip: int) -> None:
    """Write a trajectory as ROS 2 ``geometry_msgs/msg/PoseStamped`` (and gripper ``std_msgs/msg/Float64``).

    ``path`` ending in ``.mcap``: one MCAP file (Foxglove opens it); otherwise a
    rosbag2 folder with MCAP storage (``ros2 bag play`` plays it).
    """
    tmp = Path(tempfile.mkdtemp(prefix=".lieskill-rollout-", dir=path.parent))
    bag = tmp / "bag"
    try:
        _write_bag(bag, t, states, frame_id, topic, n_grip)
        if path.suffix == ".mcap":
            (mc,) = bag.glob("*.mcap")
            mc.replace(path)
        else:
            from lieskill.atomic import commit_directory

            commit_directory(bag, path)  # replaces an older rosbag2 folder in one step
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
