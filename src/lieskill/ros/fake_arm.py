"""A simulated end effector for the fake robot node, free of ROS.

It does what a robot's Cartesian controller does with the skill node's commands:
a twist is integrated (body twists in the end-effector frame by ``x·exp(Δt·ξ)``,
base-frame twists by ``p + Δt·v``, ``exp(Δt·ω̂)R``) until a newer command
arrives or ``command_timeout`` passes without one (then it stands still, as a
driver's watchdog does); a waypoint is reached at its stamp (moving along the
straight line and the slerp from where the arm is), then the arm stands; gripper commands are positions,
reached at once. A push adds a displacement spread over its duration (0: a jump).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from lieskill.ros import geometry as G

__all__ = ["FakeArm", "Push"]

Array = G.Array


class Push(NamedTuple):
    """A displacement of the end effector.

    Attributes:
        offset: ``[dx, dy, dz]`` in the base frame (m).
        start: when it begins (s).
        duration: over how long it is spread (s; 0: at once).
    """

    offset: Array
    start: float
    duration: float


class FakeArm:
    """An ideal Cartesian arm: it moves exactly as commanded.

    Args:
        pose: the start pose ``[x, y, z, qx, qy, qz, qw]``.
        gripper: the start gripper values.
        command_timeout: a twist older than this (s) is treated as zero.
    """

    def __init__(self, pose: ArrayLike, gripper: ArrayLike = (), command_timeout: float = 0.1) -> None:
        p = np.asarray(pose, dtype=np.float64).reshape(7)
        if not G.is_valid_pose(p):
            raise ValueError(f"the start pose {p.tolist()} is not a pose")
        self.pose = np.concatenate([p[:3], p[3:] / np.linalg.norm(p[3:])])
        self.gripper = np.asarray(gripper, dtype=np.float64).reshape(-1).copy()
        self.command_timeout = float(command_timeout)
        self._twist: Array | None = None
        self._twist_frame = "base"
        self._twist_time = -np.inf
        self._waypoint: tuple[Array, float] | None = None
        self._pushes: list[Push] = []
        self._t: float | None = None
        self.moving_commands = 0

    def command_twist(self, twist: ArrayLike, frame: str, now: float) -> None:
        """A twist ``[v, ω]`` in the ``body`` (end-effector) or the ``base`` frame; cancels a waypoint."""
        if frame not in ("body", "base"):
            raise ValueError(f"a twist frame is 'body' or 'base', got {frame!r}")
        t = np.asarray(twist, dtype=np.float64).reshape(6)
        if not np.isfinite(t).all():
            t = np.zeros(6)  # a driver refuses a non-finite command
        self._twist, self._twist_frame, self._twist_time = t, frame, now
        self._waypoint = None
        if np.any(t != 0):
            self.moving_commands += 1

    def command_waypoint(self, pose: ArrayLike, stamp: float) -> None:
        """Be at ``pose`` at time ``stamp``; cancels a twist."""
        p = np.asarray(pose, dtype=np.float64).reshape(7)
        if not G.is_valid_pose(p):
            return
        self._waypoint = (np.concatenate([p[:3], p[3:] / np.linalg.norm(p[3:])]), float(stamp))
        self._twist = None
        d, a = G.pose_distance(p, self.pose)
        if d > 1e-9 or a > 1e-9:
            self.moving_commands += 1

    def command_gripper(self, values: ArrayLike) -> None:
        """Gripper positions (reached at once); ignored unless finite and of the gripper's size."""
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        if v.shape == self.gripper.shape and np.isfinite(v).all():
            self.gripper = v.copy()

    def push(self, offset: ArrayLike, start: float, duration: float) -> None:
        """Displace the end effector by ``offset`` (base frame, m) over ``duration`` from ``start``."""
        self._pushes.append(
            Push(np.asarray(offset, dtype=np.float64).reshape(3), float(start), float(duration))
        )

    def advance(self, now: float) -> Array:
        """Move to time ``now`` and return the pose."""
        if self._t is None:
            self._t = now
        dt = max(now - self._t, 0.0)
        t0, self._t = self._t, now
        if dt > 0:
            if self._twist is not None and now - self._twist_time <= self.command_timeout:
                step = G.step_body if self._twist_frame == "body" else G.step_base
                self.pose = step(self.pose, self._twist, dt)
            elif self._waypoint is not None:
                wp, stamp = self._waypoint
                s = 1.0 if stamp <= now else min(1.0, dt / (stamp - t0))
                self.pose = np.concatenate(
                    [self.pose[:3] + s * (wp[:3] - self.pose[:3]), G.slerp(self.pose[3:], wp[3:], s)]
                )
                if s >= 1.0:
                    self._waypoint = None  # reached: stand where it is (a push then stays)
        keep = []
        for p in self._pushes:
            if p.duration <= 0:
                if now >= p.start:
                    self.pose[:3] += p.offset
                    continue
            else:
                a = min(max((t0 - p.start) / p.duration, 0.0), 1.0)
                b = min(max((now - p.start) / p.duration, 0.0), 1.0)
                self.pose[:3] += (b - a) * p.offset
                if b >= 1.0:
                    continue
            keep.append(p)
        self._pushes = keep
        out: Array = self.pose.copy()
        return out
