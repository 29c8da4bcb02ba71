"""The simulated world of a run: its scene, the arm on its base, the arm's start posture.

:func:`build_world` sets PyBullet's physics up, then adds (in this order, which the
physics' determinism depends on) the floor, the arm on the base placed to reach the
commanded motion, its pedestal, and the table under a limit cycle or the door fitted
to a task. :func:`start_posture` solves the start pose's inverse kinematics and, for a
perturbed start, moves the arm along its self-motion toward a joint limit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from lieskill.errors import SimError
from lieskill.runtime import Task
from lieskill.sim.door import DoorGeometry, fit_door
from lieskill.sim.panda import Panda
from lieskill.sim.record import CyclePlane, RunPlan
from lieskill.sim.scene import (
    TABLE_CLEARANCE,
    BasePlacement,
    Table,
    add_door,
    add_floor,
    add_pedestal,
    add_table,
    place_base,
)

__all__ = ["FLOOR_BELOW", "PERTURB_MARGIN", "World", "build_world", "start_posture", "table_clearance"]

Array = NDArray[np.float64]

PERTURB_MARGIN = 0.25  # the perturbed posture ends this close to a joint limit (rad)
FLOOR_BELOW = 0.4  # the floor is at z = 0, or this far below the lowest commanded pose
BASE_PATH_POSES = 36  # poses of the commanded motion the base placement must reach


@dataclass
class World:
    """A run's PyBullet world.

    Attributes:
        pb: the PyBullet module.
        client: its physics client.
        robot: the arm.
        base: where its base stands and why.
        names: every body's name (``floor``, ``panda``, ``pedestal``, ``table``, ``door``).
        scene: the scene as resolved (``none``, ``table`` or ``door``).
        floor_z: the floor's height.
        table: the table under a limit cycle, or None.
        door: the door fitted to a task, or None.
        door_id: the door's body (−1: none).
        door_urdf: the door's generated URDF, or None.
    """

    pb: ModuleType
    client: int
    robot: Panda
    base: BasePlacement
    names: dict[int, str]
    scene: str
    floor_z: float
    table: Table | None = None
    door: DoorGeometry | None = None
    door_id: int = -1
    door_urdf: str | None = None


def table_clearance(plane: CyclePlane, commanded: Array) -> float:
    """How far below the demos' cycle plane the table's top is.

    ``TABLE_CLEARANCE`` (the fingertips reach 7.4 mm past the tool centre point), and as
    much again as the commanded motion dips below the plane: a skill that strays from
    its demos' plane is measured by its plane deviation (``sim.json``'s ``cycle``), the
    table is hit only by an arm that does not follow the skill.
    """
    below = float(np.max((plane.centre - commanded[:, :3]) @ plane.normal, initial=0.0))
    return TABLE_CLEARANCE + max(0.0, below)


def resolve_scene(
    asked: str, task: Task, is_task: bool, plane: CyclePlane | None
) -> tuple[str, DoorGeometry | None]:
    """The scene to build for ``--scene asked``, and the door fitted to the task's targets.

    ``auto``: a door when the task's first and last targets fit one, a table under a limit
    cycle, else none.

    Raises:
        SimError: ``door`` for a policy no door fits, ``table`` for one without a cycle.
    """
    skills, last = task.skills, task.skills[-1]
    scene, door = asked, None
    if scene in ("auto", "door") and is_task and len(skills) >= 2:
        try:
            grip_w = float(last.target[7]) if last.gripper_dims else None
            door = fit_door(skills[0].target[:7], last.target[:7], grip_w)
            scene = "door"
        except SimError:
            if scene == "door":
                raise
            scene = "none"
    elif scene == "door":
        raise SimError(f"{task.name}: --scene door needs a task of two or more skills (grasp … open)")
    if scene == "auto":
        scene = "table" if plane is not None else "none"
    if scene == "table" and plane is None:
        raise SimError(f"{task.name}: --scene table needs a limit-cycle skill (a table under its cycle)")
    return scene, door


def build_world(pb: ModuleType, client: int, plan: RunPlan, progress: Callable[[str], None]) -> World:
    """Set the physics up and add the scene and the arm (module doc); a warning when the base falls short.

    Args:
        pb: the PyBullet module.
        client: a fresh physics client.
        plan: the run's plan.
        progress: told when the base is being placed.

    Raises:
        SimError: a scene that does not fit the policy (:func:`resolve_scene`).
    """
    commanded, plane = plan.commanded, plan.plane
    pb.resetSimulation(physicsClientId=client)
    pb.setGravity(0.0, 0.0, -9.81, physicsClientId=client)
    pb.setPhysicsEngineParameter(
        fixedTimeStep=plan.physics_dt,
        numSolverIterations=50,
        deterministicOverlappingPairs=1,
        physicsClientId=client,
    )
    scene, door = resolve_scene(plan.options.scene, plan.task, plan.kind == "task", plane)
    names: dict[int, str] = {}
    floor_z = min(0.0, float(np.min(commanded[:, 2])) - FLOOR_BELOW)
    names[add_floor(pb, client, floor_z)] = "floor"
    progress("placing the arm's base")
    base = _place_base(pb, client, plan, floor_z)
    robot = Panda(pb, client, base.position, base.yaw)
    names[robot.id] = "panda"
    ped = add_pedestal(pb, client, base.position, floor_z)
    if ped is not None:
        names[ped] = "pedestal"
    world = World(pb, client, robot, base, names, scene, floor_z)
    if scene == "table" and plane is not None:
        size = (max(0.5, 4.0 * plane.radii[0] + 0.2), max(0.4, 4.0 * plane.radii[1] + 0.2))
        world.table = Table(plane.centre, plane.normal, plane.axes, size, table_clearance(plane, commanded))
        names[add_table(pb, client, world.table)] = "table"
    if door is not None:
        _add_door(world, door)
    return world


def _place_base(pb: ModuleType, client: int, plan: RunPlan, floor_z: float) -> BasePlacement:
    """The base that reaches the commanded motion (sampled) and every target (:func:`place_base`)."""
    commanded, skills = plan.commanded, plan.task.skills
    idx = np.linspace(0, len(commanded) - 1, BASE_PATH_POSES).round().astype(int)
    path = np.concatenate([commanded[idx, :7], np.stack([s.target[:7] for s in skills])])
    base = place_base(pb, client, skills[0].target[:7], path, plan.options.base, floor_z)
    if not base.reachable:
        plan.warnings.append(
            "the given base does not reach every pose of the commanded motion within 2 mm / 0.02 rad"
        )
    return base


def _add_door(world: World, door: DoorGeometry) -> None:
    """Load the fitted door; its joints free (their motors off), the lever's grip firm."""
    pb, client = world.pb, world.client
    world.door = door
    world.door_id, world.door_urdf = add_door(pb, client, door, world.floor_z)
    world.names[world.door_id] = "door"
    for j in (0, 1):
        pb.setJointMotorControl2(world.door_id, j, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=client)
    pb.changeDynamics(world.door_id, 1, lateralFriction=1.5, physicsClientId=client)


def start_posture(world: World, name: str, start_pose: Array, perturb: bool) -> Array:
    """The arm's joints at the start pose (inverse kinematics from its comfort posture).

    With ``perturb`` the posture moves along the arm's self-motion toward a joint limit
    (:func:`_perturb_posture`).

    Raises:
        SimError: the arm cannot reach the start pose from its base.
    """
    robot, base = world.robot, world.base
    q0, ep, er = robot.solve_ik(start_pose, robot.comfort, iterations=400)
    if ep > 2e-3 or er > 2e-2:
        raise SimError(
            f"{name}: the Panda cannot reach the start {np.round(start_pose, 3).tolist()} "
            "from its base "
            f"at {np.round(base.position, 3).tolist()} (off by {1000 * ep:.0f} mm, {er:.2f} rad); "
            "give another --start or --base"
        )
    if perturb:
        scenery = [b for b, what in world.names.items() if what in ("table", "door", "floor")]
        q0 = _perturb_posture(robot, q0, start_pose, scenery)
    return q0


def _touches(robot: Panda, bodies: list[int], within: float = 0.01) -> bool:
    """Whether a link of the arm (not its base) is within ``within`` of one of ``bodies``."""
    pb, c = robot.pb, robot.client
    for body in bodies:
        for pt in pb.getClosestPoints(robot.id, body, within, physicsClientId=c):
            if pt[3] >= 0:
                return True
    return False


def _perturb_posture(robot: Panda, q: Array, pose: Array, obstacles: list[int]) -> Array:
    """Move the arm along its self-motion (the same hand pose) until a joint is PERTURB_MARGIN from its limit.

    Both ways along the self-motion are tried, stopping before a link would come within
    1 cm of the scene (``obstacles``: the table, the door, the floor); the one that gets
    closer to a limit is kept.
    """
    best, best_margin = q, float(robot.margin(q).min())
    for sign in (1.0, -1.0):
        cur = _self_motion_walk(robot, q, pose, obstacles, sign)
        m = float(robot.margin(cur).min())
        if m < best_margin:
            best, best_margin = cur, m
    robot.reset(best, 0.0)
    return best


def _self_motion_walk(robot: Panda, q: Array, pose: Array, obstacles: list[int], sign: float) -> Array:
    """Walk one way (``sign``) along the self-motion from ``q``: the last posture before a stop."""
    cur = q.copy()
    prev = sign * robot.self_motion(cur, np.zeros(2))
    for _ in range(200):
        if float(robot.margin(cur).min()) <= PERTURB_MARGIN:
            break
        n = robot.self_motion(cur, np.zeros(2))
        n = n if float(n @ prev) >= 0 else -n  # keep going the same way
        nxt, ep, er = robot.solve_ik(pose, cur + 0.05 * n, rest=cur + 0.05 * n, iterations=60)
        if ep > 1e-3 or er > 1e-2 or float(np.linalg.norm(nxt - cur)) < 1e-4:
            break
        if _touches(robot, obstacles):  # solve_ik left the arm at nxt
            break
        prev, cur = n, nxt
    return cur
