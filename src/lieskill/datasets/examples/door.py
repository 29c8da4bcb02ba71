"""The door example (thesis §5.2): open the gripper on the way, grasp, twist, pull.

A lever handle sits on a door whose vertical hinge is ``radius`` (0.75 m) from
the handle's pivot. Each demonstration starts at rest 25–45 cm in front of the
handle with the gripper closed and a tilted orientation, then

1. opens the gripper while moving (minimum-jerk) to the grasp pose on the
   lever, arriving along the tool axis (arrival = ``t_reach_s``, the cut
   between the two skills);
2. hovers briefly and closes the gripper onto the lever (the hand nudges the
   lever by at most ~1.5 mm);
3. twists the lever about the handle axis by ``twist_deg``;
4. pulls the door open by ``door_angle_deg`` about the hinge, the gripper
   following the handle's arc; then holds.

Two file formats share the same motions for a given seed:

* ``fmt="bag"``: ROS1 bags. ``/tf_static`` holds ``world → base_link`` and
  ``base_link → camera_link``; ``/tf`` holds ``base_link → arm_link`` (a torso
  yaw joint) and ``arm_link → gripper_link``, so the end-effector pose in
  ``base_link`` is ``T_base_arm · T_arm_gripper``. ``/joint_states`` holds
  ``torso_joint``, ``arm_joint_1..6`` and ``gripper_finger_joint`` (opening in
  m). The arm joint values are smooth stand-ins, not a real arm's inverse
  kinematics; the torso and gripper values match the TF and ground truth.
* ``fmt="motive"``: OptiTrack Motive 1.23 CSVs of the rigid body ``gripper``
  (pivot and axes = ``gripper_link``) in Motive's Y-up global frame, with
  short occlusions. ``ground_truth.motive_from_base`` maps ``base_link`` into
  it; the gripper opening is not in these files.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from ._door_motion import (
    ARM_MOUNT,
    MARKERS,
    MOTIVE_EPOCH,
    MOTIVE_R,
    DoorKinematics,
    SynthDemo,
    as_quat4,
    as_vec3,
    synthesise,
)
from ._motion import quat_continuous
from .base import GROUND_TRUTH_FILE, DemoTrajectory, ExampleSet, prepare_target, write_json
from .door_spec import DoorDemoTruth, DoorParams, DoorTruth
from .motive import MotiveTake, write_motive_csv
from .writers import JointStates, StaticTransform, TfTrack, write_tf_bag_ros1

__all__ = ["DoorDemoTruth", "DoorParams", "DoorTruth", "door_trajectories", "generate_door"]

_CONVENTIONS = (
    "positions in m in base_link; quaternions xyzw; demo times in s from the demo's first "
    "sample (start_stamp_ns; Motive frame k is at k/rate_hz); the door opens by +door_angle "
    "about hinge_axis through hinge_point, the lever twists by +twist about handle_axis "
    "through handle_pivot; Motive position = R(motive_from_base)·p + translation"
)

_WORLD_FROM_BASE = StaticTransform(
    "world",
    "base_link",
    (1.20, -0.40, 0.0),
    (0.0, 0.0, float(np.sin(np.pi / 12)), float(np.cos(np.pi / 12))),
)
_CAMERA = StaticTransform(
    "base_link",
    "camera_link",
    (0.10, 0.0, 1.25),
    (0.0, float(np.sin(0.2)), 0.0, float(np.cos(0.2))),
)


def _truth(
    p: DoorParams, door: DoorKinematics, seed: int, rate_hz: int, noise: bool, fmt: str
) -> DoorTruth:
    phi = np.array([np.deg2rad(p.door_angle_deg)])
    beta = np.array([np.deg2rad(p.twist_deg)])
    final_p, final_r = door.pose(phi, beta, np.zeros(3))
    final_q = np.asarray(final_r.as_quat(), dtype=np.float64)[0]  # type: ignore[attr-defined]
    grasp_q = np.asarray(door.grasp_rot.as_quat(), dtype=np.float64)
    if np.dot(final_q, grasp_q) < 0.0:
        final_q = -final_q
    radial = door.pivot - door.hinge
    radial -= np.dot(radial, door.hinge_axis) * door.hinge_axis
    g_rad = final_p[0] - door.hinge
    g_rad -= np.dot(g_rad, door.hinge_axis) * door.hinge_axis
    motive_q = Rotation.from_matrix(MOTIVE_R).as_quat(canonical=True)
    return DoorTruth(
        example="door",
        conventions=_CONVENTIONS,
        seed=seed,
        rate_hz=rate_hz,
        noise=noise,
        fmt=fmt,
        frames={"world": "world", "base": "base_link", "arm": "arm_link", "ee": "gripper_link"},
        topics={"tf": "/tf", "tf_static": "/tf_static", "joint_states": "/joint_states"},
        gripper_joint="gripper_finger_joint",
        hinge_point=p.hinge_point,
        hinge_axis=as_vec3(door.hinge_axis),
        handle_pivot=p.handle_pivot,
        handle_axis=as_vec3(door.handle_axis),
        lever_offset_m=p.lever_offset_m,
        door_radius_m=float(np.linalg.norm(radial)),
        grasp_radius_m=float(np.linalg.norm(g_rad)),
        twist_deg=p.twist_deg,
        door_angle_deg=p.door_angle_deg,
        grasp_position=as_vec3(door.grasp),
        grasp_quat_xyzw=as_quat4(grasp_q),
        final_position=as_vec3(final_p[0]),
        final_quat_xyzw=as_quat4(final_q),
        gripper_open_m=p.gripper_open_m,
        gripper_grasp_m=p.gripper_grasp_m,
        world_from_base={
            "translation": list(_WORLD_FROM_BASE.translation),
            "quat_xyzw": list(_WORLD_FROM_BASE.quat),
        },
        motive_from_base={
            "translation": list(p.motive_from_base_translation),
            "quat_xyzw": [float(x) for x in motive_q],
        },
        motive_rigid_body="gripper",
        sigma_pos_m=p.sigma_pos_m if noise else 0.0,
        sigma_rot_deg=p.sigma_rot_deg if noise else 0.0,
    )


def door_trajectories(
    n_demos: int = 15,
    seed: int = 0,
    rate_hz: int = 100,
    noise: bool = True,
    fmt: Literal["bag", "motive"] = "bag",
    params: DoorParams | None = None,
) -> tuple[list[DemoTrajectory], DoorTruth]:
    """Synthesise door demonstrations in memory (what :func:`generate_door` writes).

    Poses are the gripper's in ``base_link`` whatever ``fmt``; ``fmt`` selects the
    sampling (jittered stamps for bags, exact frame times for Motive) and the
    occlusions (Motive only; listed per demo in the ground truth).

    Args:
        n_demos: Number of demonstrations.
        seed: Seed; demo ``i``'s motion depends only on ``(seed, i)``, whatever ``fmt``.
        rate_hz: Sample rate.
        noise: Add sensor noise and stamp jitter (the human variability stays).
        fmt: ``"bag"`` or ``"motive"``.
        params: Geometry and variability; defaults to :class:`DoorParams()`.

    Returns:
        The trajectories and the ground truth.
    """
    p = params or DoorParams()
    door = DoorKinematics(p)
    truth = _truth(p, door, seed, rate_hz, noise, fmt)
    demos = [synthesise(p, door, seed, i, rate_hz, noise, fmt) for i in range(n_demos)]
    truth.demos.extend(d.truth for d in demos)
    return [d.traj for d in demos], truth


def _write_bag(path: Path, demo: SynthDemo) -> None:
    traj = demo.traj
    assert traj.gripper is not None  # door demos always carry the gripper
    r_arm = Rotation.from_rotvec(demo.torso[:, None] * np.array([0.0, 0.0, 1.0]))
    arm_q = quat_continuous(np.asarray(r_arm.as_quat(), dtype=np.float64))
    arm_t = np.broadcast_to(ARM_MOUNT, traj.position.shape)
    # gripper in arm_link: T_base_arm⁻¹ · T_base_gripper (the recorded, noisy pose)
    rel_t = r_arm.inv().apply(traj.position - ARM_MOUNT)
    rel_q = quat_continuous(
        np.asarray((r_arm.inv() * Rotation.from_quat(traj.quat)).as_quat(), dtype=np.float64)
    )
    joints = JointStates(
        stamps_ns=traj.stamps_ns,
        names=["torso_joint", *(f"arm_joint_{k}" for k in range(1, 7)), "gripper_finger_joint"],
        position=np.column_stack([demo.torso, demo.arm_joints, traj.gripper]),
        velocity=np.column_stack([demo.torso_velocity, demo.arm_velocity, demo.gripper_velocity]),
    )
    write_tf_bag_ros1(
        path,
        traj.stamps_ns,
        [_WORLD_FROM_BASE, _CAMERA],
        [
            TfTrack("base_link", "arm_link", np.ascontiguousarray(arm_t), arm_q),
            TfTrack("arm_link", "gripper_link", np.asarray(rel_t, dtype=np.float64), rel_q),
        ],
        joints,
    )


def _write_motive(path: Path, demo: SynthDemo, p: DoorParams, rate_hz: int, index: int) -> None:
    traj = demo.traj
    r_mb = Rotation.from_matrix(MOTIVE_R)
    t_mb = np.asarray(p.motive_from_base_translation)
    body_r = r_mb * Rotation.from_quat(traj.quat)
    body_q = quat_continuous(np.asarray(body_r.as_quat(), dtype=np.float64))
    body_q *= 1.0 if body_q[0, 3] >= 0.0 else -1.0  # start in the w ≥ 0 hemisphere
    body_p = r_mb.apply(traj.position) + t_mb
    rng = np.random.default_rng([index, 7])
    markers = body_p[:, None, :] + np.stack([body_r.apply(m) for m in MARKERS], axis=1)
    markers = markers + rng.normal(0.0, 0.0002, size=markers.shape)
    take = MotiveTake(
        take_name=traj.name,
        start_time=MOTIVE_EPOCH + dt.timedelta(seconds=90 * index),
        rate_hz=rate_hz,
        body_name="gripper",
        body_id=1,
        position=body_p,
        quat=body_q,
        mean_error=np.abs(rng.normal(0.00035, 0.0001, size=body_p.shape[0])),
        markers=markers,
        body_lost=demo.body_lost,
        marker_lost=demo.marker_lost,
    )
    write_motive_csv(path, take)


def generate_door(
    out_dir: Path,
    n_demos: int = 15,
    seed: int = 0,
    fmt: Literal["bag", "motive"] = "bag",
    rate_hz: int = 100,
    noise: bool = True,
    params: DoorParams | None = None,
    overwrite: bool = False,
) -> ExampleSet:
    """Write the door demonstrations (ROS1 bags or Motive CSVs) plus ``ground_truth.json``.

    Same arguments, same bytes (no wall-clock time is written).

    Args:
        out_dir: Directory to write into (created if missing).
        n_demos: Number of demonstrations.
        seed: Seed; demo ``i``'s motion depends only on ``(seed, i)``, whatever ``fmt``.
        fmt: ``"bag"`` (ROS1, TF tree + joint states) or ``"motive"`` (OptiTrack CSV).
        rate_hz: Sample rate (TF, joint states, Motive frames).
        noise: Add sensor noise, stamp jitter and (Motive) occlusions.
        params: Geometry and variability; defaults to :class:`DoorParams()`.
        overwrite: Replace existing demo files and ground truth of the same names.

    Returns:
        The files, the ground truth and the trajectories.

    Raises:
        FileExistsError: A target exists and ``overwrite`` is false.
        ValueError: ``fmt`` is not ``"bag"`` or ``"motive"``.
    """
    if fmt not in ("bag", "motive"):
        msg = f"fmt={fmt!r} is not a door example format; use 'bag' or 'motive'"
        raise ValueError(msg)
    p = params or DoorParams()
    door = DoorKinematics(p)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    truth = _truth(p, door, seed, rate_hz, noise, fmt)
    files: list[Path] = []
    trajectories: list[DemoTrajectory] = []
    for i in range(n_demos):
        demo = synthesise(p, door, seed, i, rate_hz, noise, fmt)
        path = out_dir / demo.truth.file
        prepare_target(path, overwrite)
        if fmt == "bag":
            _write_bag(path, demo)
        else:
            _write_motive(path, demo, p, rate_hz, i)
        files.append(path)
        trajectories.append(demo.traj)
        truth.demos.append(demo.truth)
    gt_path = out_dir / GROUND_TRUTH_FILE
    prepare_target(gt_path, overwrite)
    write_json(gt_path, truth)
    return ExampleSet("door", files, truth, gt_path, trajectories)
