"""The scene around the arm: floor, pedestal, a table under a cycle, a door for a door task; base placement.

The skill's frame is the simulator's world (z up; the floor at z = 0, or 40 cm below the lowest
commanded pose when that is lower). The arm's base is placed where the
commanded motion is comfortably reachable: candidate bases at several distances and
heights behind the target (facing it) are scored by solving inverse kinematics along the
commanded path (every pose reached to 2 mm and 0.02 rad) and keeping the base whose
worst joint-limit margin along the path is largest. The arm stands on a pedestal when
its base is above the floor.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lieskill.errors import SimError
from lieskill.sim.bullet import bullet_data
from lieskill.sim.door import DoorGeometry, door_frame, door_urdf
from lieskill.sim.panda import Panda

__all__ = ["BasePlacement", "Table", "add_door", "add_floor", "add_table", "place_base"]

Array = NDArray[np.float64]

TABLE_CLEARANCE = 0.015  # table top below the cycle plane: the fingertips reach 7.4 mm past the TCP
DISTANCES = (0.45, 0.55, 0.65)
HEIGHTS = (-0.55, -0.4, -0.25, -0.1, 0.05)  # base height relative to the target's
YAWS_DEG = (0.0, -30.0, 30.0)
POS_TOL = 0.002
ROT_TOL = 0.02


@dataclass(frozen=True)
class Table:
    """A table slab under a cycle: its top ``clearance`` below the demos' cycle plane.

    The clearance is :data:`TABLE_CLEARANCE` plus how far the commanded motion dips below
    the plane (:func:`lieskill.sim.world.table_clearance`).

    Attributes:
        centre: the plane's centre (on the cycle plane, world).
        normal: the plane's unit normal (pointing up).
        axes: the in-plane unit axes (2 × 3).
        size: the slab's extent along the axes (m).
        clearance: the top's distance below the plane (m).
    """

    centre: Array
    normal: Array
    axes: Array
    size: tuple[float, float]
    clearance: float = TABLE_CLEARANCE


@dataclass(frozen=True)
class BasePlacement:
    """Where the arm's base stands and how well it reaches the commanded path.

    Attributes:
        position: the base's position (world).
        yaw: its rotation about z (rad).
        min_margin: the worst joint-limit margin of the IK solutions along the path (rad).
        reachable: every sampled path pose was reached within 2 mm and 0.02 rad.
        chosen_by: ``"search"`` or ``"given"``.
        candidates: how many bases were tried.
    """

    position: Array
    yaw: float
    min_margin: float
    reachable: bool
    chosen_by: str
    candidates: int


def add_floor(pb: ModuleType, client: int, z: float = 0.0) -> int:
    """The ground plane of ``pybullet_data`` at height ``z``."""
    return int(pb.loadURDF(f"{bullet_data()}/plane.urdf", [0.0, 0.0, z], physicsClientId=client))


def add_pedestal(pb: ModuleType, client: int, base: Array, floor_z: float) -> int | None:
    """A fixed column under an arm base above the floor (``None`` when the base is on the floor)."""
    height = float(base[2] - floor_z)
    if height < 0.02:
        return None
    half = [0.11, 0.11, height / 2 - 0.001]
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = pb.createVisualShape(
        pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.3, 0.3, 0.32, 1], physicsClientId=client
    )
    pos = [float(base[0]), float(base[1]), float(floor_z + height / 2)]
    return int(pb.createMultiBody(0.0, col, vis, basePosition=pos, physicsClientId=client))


def add_table(pb: ModuleType, client: int, table: Table) -> int:
    """The table slab (5 cm thick), its top ``table.clearance`` below the cycle plane."""
    thick = 0.05
    R = np.stack([table.axes[0], np.cross(table.normal, table.axes[0]), table.normal], axis=1)
    centre = table.centre - (table.clearance + thick / 2) * table.normal
    half = [table.size[0] / 2, table.size[1] / 2, thick / 2]
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = pb.createVisualShape(
        pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.42, 0.3, 1], physicsClientId=client
    )
    quat = Rotation.from_matrix(R).as_quat()
    return int(
        pb.createMultiBody(
            0.0, col, vis, basePosition=centre.tolist(), baseOrientation=quat.tolist(), physicsClientId=client
        )
    )


def add_door(pb: ModuleType, client: int, door: DoorGeometry, floor_z: float) -> tuple[int, str]:
    """Generate the door's URDF (:func:`lieskill.sim.door.door_urdf`), load it at its frame.

    Returns:
        ``(body id, the URDF text)``.
    """
    text = door_urdf(door, floor_z)
    origin, quat = door_frame(door)
    with tempfile.TemporaryDirectory(prefix="lieskill-door-") as tmp:
        path = Path(tmp) / "door.urdf"
        path.write_text(text, encoding="utf-8")
        try:
            body = pb.loadURDF(
                str(path), origin.tolist(), quat.tolist(), useFixedBase=True, physicsClientId=client
            )
        except pb.error as exc:
            raise SimError(f"the generated door does not load into PyBullet ({exc}); this is a bug") from None
    return int(body), text


def _facing_yaw(target: Array) -> float:
    """The direction the arm faces: the target's approach axis when horizontal, else away from the origin."""
    z = Rotation.from_quat(target[3:7]).as_matrix()[:, 2]
    h = np.array([z[0], z[1]])
    if np.linalg.norm(h) > 0.5:
        return math.atan2(float(h[1]), float(h[0]))
    p = target[:2]
    return math.atan2(float(p[1]), float(p[0])) if np.linalg.norm(p) > 1e-6 else 0.0


def _score(robot: Panda, path: Array) -> tuple[bool, float]:
    """IK along the path (warm-started): whether every pose is reached, and the worst margin."""
    q = robot.comfort.copy()
    worst = math.inf
    for pose in path:
        q, ep, er = robot.solve_ik(pose, q, iterations=120, tol=1e-5)
        if ep > POS_TOL or er > ROT_TOL:
            return False, float(robot.margin(q).min())
        worst = min(worst, float(robot.margin(q).min()))
    return True, worst


def place_base(
    pb: ModuleType,
    client: int,
    target: Array,
    path: Array,
    given: tuple[float, float, float, float] | None = None,
    floor_z: float = 0.0,
) -> BasePlacement:
    """Choose the arm's base: the given one, or the best of a search (module doc).

    Args:
        pb: the ``pybullet`` module.
        client: a physics client (a scratch arm is loaded and removed again).
        target: the (first) target pose the arm faces.
        path: the commanded poses to reach (k × 7; a few dozen samples).
        given: ``(x, y, z, yaw)`` to use instead of searching.
        floor_z: the floor's height: no base below it.

    Returns:
        The :class:`BasePlacement`.

    Raises:
        SimError: a given base cannot reach the path's start, or no candidate reaches the path.
    """
    facing = _facing_yaw(target)
    if given is not None:
        pos = np.array(given[:3], dtype=np.float64)
        robot = Panda(pb, client, pos, float(given[3]))
        try:
            ok, margin = _score(robot, path)
        finally:
            pb.removeBody(robot.id, physicsClientId=client)
        return BasePlacement(pos, float(given[3]), margin, ok, "given", 1)
    best: tuple[float, Array, float] | None = None
    tried = 0
    robot = Panda(pb, client, np.zeros(3), 0.0)
    try:
        for dyaw in YAWS_DEG:
            yaw = facing + math.radians(dyaw)
            for dist in DISTANCES:
                for dz in HEIGHTS:
                    back = np.array([math.cos(yaw), math.sin(yaw), 0.0])
                    pos = target[:3] - dist * back + np.array([0.0, 0.0, dz])
                    pos[2] = max(pos[2], floor_z)
                    robot.move_base(pos, yaw)
                    tried += 1
                    ok, margin = _score(robot, path)
                    if ok and (best is None or margin > best[0] + 1e-9):
                        best = (margin, pos.copy(), yaw)
    finally:
        pb.removeBody(robot.id, physicsClientId=client)
    if best is None:
        raise SimError(
            f"no base position of the Panda reaches the commanded motion (tried {tried} around the target "
            f"{np.round(target[:3], 3).tolist()}); give one with --base x,y,z,yaw"
        )
    return BasePlacement(best[1], best[2], best[0], True, "search", tried)
