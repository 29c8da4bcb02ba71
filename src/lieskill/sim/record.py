"""What a simulation run recorded (:class:`SimRun`), with its contact events and cycle plane."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lieskill.runtime import Task
from lieskill.sim.door import DoorGeometry
from lieskill.sim.options import Push, SimOptions
from lieskill.sim.scene import BasePlacement, Table

__all__ = ["ContactEvent", "CyclePlane", "RunPlan", "SimRun", "StepRecord"]

Array = NDArray[np.float64]


@dataclass
class ContactEvent:
    """A contact between the arm and something, from its first to its last control step.

    Attributes:
        kind: ``grasp`` (a finger on the door's lever), ``self`` (two links of the arm) or
            ``collision`` (anything else: the table, the door's leaf, the floor).
        robot_link: the arm's link.
        other: the other body (``table``, ``door``, ``floor``, ``pedestal``, ``panda``).
        other_link: the other body's link (name).
        start_s: first step in contact.
        end_s: last step in contact.
        peak_force_n: the largest normal force.
    """

    kind: str
    robot_link: str
    other: str
    other_link: str
    start_s: float
    end_s: float
    peak_force_n: float

    def to_dict(self) -> dict[str, Any]:
        """For ``sim.json``."""
        return {
            "kind": self.kind,
            "robot_link": self.robot_link,
            "other": self.other,
            "other_link": self.other_link,
            "start_s": round(self.start_s, 4),
            "end_s": round(self.end_s, 4),
            "peak_force_n": round(self.peak_force_n, 3),
        }


@dataclass(frozen=True)
class CyclePlane:
    """A limit cycle's plane in the world.

    Attributes:
        centre: a point of the plane (the cycle's centre).
        normal: unit normal (up).
        axes: the in-plane unit axes (2 × 3).
        radii: the cycle's semi-axes (m).
        source: ``demos`` (the plane fitted to the demos' cycles, recorded in the artifact)
            or ``commanded`` (fitted to the commanded motion's last cycle).
    """

    centre: Array
    normal: Array
    axes: Array
    radii: tuple[float, float]
    source: str


@dataclass
class StepRecord:
    """What a run records at every control step, one row per step.

    Attributes:
        q: the arm's joints (rad).
        qd: their velocities (rad/s).
        tau: the joint torques applied (N m, after the limits).
        qd_cmd: the commanded joint velocities.
        state: the state the skill was asked at (the hand's pose, the commanded gripper).
        gripper_cmd: the commanded gripper opening (NaN without a gripper).
        opening: the fingers' measured opening (m).
        sigma_min: the Jacobian's smallest singular value.
        vscale: the velocity-limit factor of the command (1: none).
        door_angle: the door's hinge angle (rad; NaN without a door).
        handle_angle: its lever's angle (rad).
        links: the arm's link positions (11 × 3).
        limited: whether the joint-limit safety bound changed the command.
        torque_saturated: whether a torque reached its limit.
        push_on: whether a push acted.
        latched: whether the door's latch held.
        active: the task's active skill.
    """

    q: Array
    qd: Array
    tau: Array
    qd_cmd: Array
    state: Array
    gripper_cmd: Array
    opening: Array
    sigma_min: Array
    vscale: Array
    door_angle: Array
    handle_angle: Array
    links: Array
    limited: NDArray[np.bool_]
    torque_saturated: NDArray[np.bool_]
    push_on: NDArray[np.bool_]
    latched: NDArray[np.bool_]
    active: NDArray[np.int64]

    @classmethod
    def empty(cls, rows: int, gripper_dims: int) -> StepRecord:
        """``rows`` rows of zeros (the velocity scale 1, the door's angles NaN)."""
        return cls(
            q=np.zeros((rows, 7)),
            qd=np.zeros((rows, 7)),
            tau=np.zeros((rows, 7)),
            qd_cmd=np.zeros((rows, 7)),
            state=np.zeros((rows, 7 + gripper_dims)),
            gripper_cmd=np.zeros(rows),
            opening=np.zeros(rows),
            sigma_min=np.zeros(rows),
            vscale=np.ones(rows),
            door_angle=np.full(rows, np.nan),
            handle_angle=np.full(rows, np.nan),
            links=np.zeros((rows, 11, 3)),
            limited=np.zeros(rows, dtype=bool),
            torque_saturated=np.zeros(rows, dtype=bool),
            push_on=np.zeros(rows, dtype=bool),
            latched=np.zeros(rows, dtype=bool),
            active=np.zeros(rows, dtype=np.int64),
        )

    def head(self, n: int) -> dict[str, Any]:
        """Every record's first ``n`` rows, by name (the steps a run ran)."""
        return {f.name: getattr(self, f.name)[:n] for f in fields(StepRecord)}


@dataclass
class SimRun(StepRecord):
    """What a run recorded, one row per control step (``t = k · dt``): its :class:`StepRecord` and more."""

    name: str
    kind: str
    skills: list[str]
    targets: list[Array]
    is_cycle: bool
    gripper_dims: int
    options: SimOptions
    dt: float
    physics_dt: float
    t: Array
    commanded: Array
    commanded_active: NDArray[np.int64]
    contacts: list[ContactEvent]
    pushes: list[Push]
    base: BasePlacement
    start_posture: Array
    start_pose: Array
    comfort: Array
    lower: Array
    upper: Array
    velocity_max: Array
    torque_max: Array
    joint_names: list[str]
    scene: str
    door: DoorGeometry | None
    door_urdf: str | None
    table: Table | None
    plane: CyclePlane | None
    frames: list[NDArray[np.uint8]] = field(default_factory=list)
    frame_times: list[float] = field(default_factory=list)
    wall_s: float = 0.0
    refused: str | None = None
    warnings: list[str] = field(default_factory=list)
    switches: list[tuple[str, float]] = field(default_factory=list)
    after_push: list[Array] = field(default_factory=list)


@dataclass
class RunPlan:
    """What a run executes, fixed before its world is built.

    Attributes:
        task: the policy as a task (a skill: a one-skill task).
        kind: ``skill`` or ``task`` (what was loaded).
        options: the run's options.
        dt: the control period (s).
        substeps: physics steps per control step.
        start_pose: the start pose (perturbed when asked).
        gripper0: the start's gripper values.
        commanded: the commanded motion, one state per control step.
        commanded_active: its active skill per state.
        plane: a limit cycle's plane, else None.
        warnings: what the run will report as warnings (appended to as it goes).
    """

    task: Task
    kind: str
    options: SimOptions
    dt: float
    substeps: int
    start_pose: Array
    gripper0: Array
    commanded: Array
    commanded_active: NDArray[np.int64]
    plane: CyclePlane | None
    warnings: list[str]

    @property
    def physics_dt(self) -> float:
        """The physics step (s)."""
        return self.dt / self.substeps

    @property
    def gripper_dims(self) -> int:
        """The last skill's gripper values."""
        return self.task.skills[-1].gripper_dims

    @property
    def steps(self) -> int:
        """Control steps of the run (its states: one more)."""
        return len(self.commanded) - 1
