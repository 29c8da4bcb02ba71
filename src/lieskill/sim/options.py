"""What a simulation run is asked to do: :class:`SimOptions` and its :class:`PushSpec`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from lieskill.errors import SimError
from lieskill.sim.control import ControllerGains

__all__ = ["ROBOTS", "SCENES", "Push", "PushSpec", "SimOptions"]

Array = NDArray[np.float64]

ROBOTS = ("panda",)
SCENES = ("auto", "none", "table", "door")
Scene = Literal["auto", "none", "table", "door"]


@dataclass(frozen=True)
class PushSpec:
    """External pushes on the end effector, as asked for.

    A push is a constant force (and, when asked for, a torque) on the tool centre point
    for ``duration_s``. Its size defaults to the report's push (``push_m``: 15 % of the
    demos' extent): the force that moves a free hand that far against the controller's
    velocity loop in ``duration_s`` (:func:`lieskill.sim.loop.push_acceleration`,
    :func:`lieskill.sim.loop.point_mass`). A push on a hand is a force: the hand turns
    as the arm's dynamics make it, so the torque is 0 unless ``torque_nm`` is given.

    Attributes:
        count: how many pushes (0: none).
        first_s: the first push's onset (s), as given (``None``: ``default_s``).
        default_s: the report's push time (s; ``None``: a third of the run); in a task at
            most half the first skill's commanded time (the push hits the free motion).
        every_s: the time between onsets.
        duration_s: how long each push lasts.
        force_n: the force's size (N; ``None``: from ``push_m``).
        torque_nm: the torque's size (N m; ``None``: no torque), about a random axis.
        direction: the force's direction (``None``: random from the seed, never downward).
        push_m: the displacement a default push aims at (m).
        push_rad: the report's push rotation (rad; recorded, not applied: see above).
    """

    count: int = 0
    first_s: float | None = None
    default_s: float | None = None
    every_s: float = 4.0
    duration_s: float = 0.2
    force_n: float | None = None
    torque_nm: float | None = None
    direction: tuple[float, float, float] | None = None
    push_m: float = 0.05
    push_rad: float = 0.2

    def __post_init__(self) -> None:
        for name in ("every_s", "duration_s", "push_m", "push_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise SimError(f"push {name.replace('_', ' ')} must be a finite positive number, got {v!r}")
        if self.count < 0 or self.count > 100:
            raise SimError(f"--pushes must be 0 … 100, got {self.count}")
        for name in ("first_s", "default_s", "force_n", "torque_nm"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise SimError(f"push {name.replace('_', ' ')} must be a finite number ≥ 0, got {v!r}")
        if self.direction is not None:
            d = np.asarray(self.direction, dtype=np.float64)
            if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) < 1e-9:
                raise SimError(f"--push-direction needs 3 finite numbers, not all 0, got {self.direction!r}")


@dataclass(frozen=True)
class Push:
    """One push as executed.

    Attributes:
        start_s: onset (s).
        duration_s: length (s).
        force: the force on the tool centre point (N, world).
        torque: the torque (N m, world).
    """

    start_s: float
    duration_s: float
    force: Array
    torque: Array

    @property
    def end_s(self) -> float:
        """When the push stops."""
        return self.start_s + self.duration_s


@dataclass(frozen=True)
class SimOptions:
    """One simulation run.

    Attributes:
        robot: the arm (``panda``).
        duration_s: simulated seconds (``None``: a cycle 20 s; a point skill or task until its
            commanded motion has arrived, plus 2 s, at most 60 s).
        rate_hz: the control rate (one skill query per step).
        physics_hz: the physics rate (the torque loop runs at it).
        seed: seed of every random choice (push directions, the perturbed start).
        nullspace: add the nullspace posture term.
        start: the start pose ``[x, y, z, qx, qy, qz, qw]`` (``None``: the first target, moved
            back 20 cm along its approach axis and 5 cm aside, turned by 0.2 rad).
        start_gripper: the start's gripper opening (``None``: the last target's).
        perturb: perturb the start: the pose by the report's perturbed-start size, and the
            arm's posture along its self-motion toward a joint limit.
        perturb_m: the pose perturbation's size (m).
        perturb_rad: its rotation (rad).
        pushes: the pushes.
        base: the arm's base ``(x, y, z, yaw)`` (``None``: searched, see :mod:`.scene`).
        scene: ``auto`` (a table under a cycle, a door for a task whose targets fit one),
            ``none``, ``table`` or ``door``.
        gains: the controller's gains.
        frames: animation frames to render (0: none).
        frame_size: the frames' width and height (pixels).
    """

    robot: str = "panda"
    duration_s: float | None = None
    rate_hz: float = 100.0
    physics_hz: float = 500.0
    seed: int = 0
    nullspace: bool = True
    start: tuple[float, ...] | None = None
    start_gripper: float | None = None
    perturb: bool = False
    perturb_m: float = 0.05
    perturb_rad: float = 0.3
    pushes: PushSpec = field(default_factory=PushSpec)
    base: tuple[float, float, float, float] | None = None
    scene: Scene = "auto"
    gains: ControllerGains = field(default_factory=ControllerGains)
    frames: int = 60
    frame_size: tuple[int, int] = (320, 240)

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise SimError(f"--robot {self.robot!r} is not simulated; robots: {', '.join(ROBOTS)}")
        if self.scene not in SCENES:
            raise SimError(f"--scene {self.scene!r} is unknown; scenes: {', '.join(SCENES)}")
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and 0 < self.duration_s <= 600
        ):
            raise SimError(f"--duration must be in (0, 600] s, got {self.duration_s!r}")
        if not (math.isfinite(self.rate_hz) and 10 <= self.rate_hz <= 1000):
            raise SimError(f"--rate must be 10 … 1000 Hz, got {self.rate_hz!r}")
        if not (
            math.isfinite(self.physics_hz) and self.physics_hz >= self.rate_hz and self.physics_hz <= 5000
        ):
            raise SimError(
                f"the physics rate must be ≥ the control rate and ≤ 5000 Hz, got {self.physics_hz!r}"
            )
        if not 0 <= self.seed < 2**32:
            raise SimError(f"--seed must be 0 … 2^32 − 1, got {self.seed}")
        if self.frames < 0 or self.frames > 1000:
            raise SimError(f"--frames must be 0 … 1000, got {self.frames}")
        w, h = self.frame_size
        if not (16 <= w <= 1920 and 16 <= h <= 1080):
            raise SimError(f"frame size must be 16…1920 × 16…1080 pixels, got {w}×{h}")
        for name in ("perturb_m", "perturb_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise SimError(f"{name} must be a finite number ≥ 0, got {v!r}")
        if self.start is not None:
            s = np.asarray(self.start, dtype=np.float64)
            if s.shape not in ((7,),) or not np.isfinite(s).all() or np.linalg.norm(s[3:7]) < 1e-6:
                raise SimError(
                    "--start needs x,y,z,qx,qy,qz,qw (7 finite numbers, a non-zero quaternion), "
                    f"got {self.start!r}"
                )
        if self.base is not None and (len(self.base) != 4 or not np.isfinite(self.base).all()):
            raise SimError(f"--base needs x,y,z,yaw (4 finite numbers), got {self.base!r}")
        if self.start_gripper is not None and not math.isfinite(self.start_gripper):
            raise SimError(f"--start-gripper must be finite, got {self.start_gripper!r}")
