"""Parameters and ground truth of the door example (see :mod:`.door`)."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["DoorDemoTruth", "DoorParams", "DoorTruth"]


@dataclass(frozen=True)
class DoorParams:
    """Geometry, variability and sensor model of the door demonstrations (``base_link``).

    Attributes:
        hinge_point: A point on the hinge axis (at handle height), m.
        hinge_axis: Unit axis; the door opens by a positive rotation about it.
        handle_pivot: The lever's pivot with the door closed, m.
        handle_axis: Unit axis of the lever (door normal, towards the robot);
            the twist is a positive rotation about it (the lever end goes down).
        lever_offset_m: Grasp point's distance from the pivot along +y (towards the hinge).
        twist_deg: Handle twist needed to unlatch.
        door_angle_deg: Door opening angle at the end of the pull.
        gripper_open_m: Opening reached during the approach.
        gripper_grasp_m: Opening when closed on the lever (its thickness).
        start_distance_m: Range of the start's distance from the grasp pose.
        start_angle_deg: Range of the start orientation's angle from the grasp orientation.
        sigma_pos_m: Sensor noise, position (standard deviation per axis).
        sigma_rot_deg: Sensor noise, rotation (standard deviation per axis).
        sigma_gripper_m: Gripper encoder noise (then quantised to 0.1 mm).
        stamp_jitter_s: Header stamp jitter (standard deviation).
        motive_from_base_translation: ``base_link`` origin in Motive's frame, m.
    """

    hinge_point: tuple[float, float, float] = (0.90, 0.55, 1.00)
    hinge_axis: tuple[float, float, float] = (0.0, 0.0, -1.0)
    handle_pivot: tuple[float, float, float] = (0.90, -0.20, 1.00)
    handle_axis: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    lever_offset_m: float = 0.06
    twist_deg: float = 40.0
    door_angle_deg: float = 40.0
    gripper_open_m: float = 0.08
    gripper_grasp_m: float = 0.02
    start_distance_m: tuple[float, float] = (0.25, 0.45)
    start_angle_deg: tuple[float, float] = (10.0, 40.0)
    sigma_pos_m: float = 0.0005
    sigma_rot_deg: float = 0.3
    sigma_gripper_m: float = 0.0002
    stamp_jitter_s: float = 0.0002
    motive_from_base_translation: tuple[float, float, float] = (-0.50, 0.0, 0.30)


@dataclass(frozen=True)
class DoorDemoTruth:
    """What one door demonstration did (times from its first sample, s).

    ``t_segment_s`` (= ``t_reach_s``) is where skill 1 (approach, gripper
    opening) ends and skill 2 (grasp, twist, pull) begins.
    """

    name: str
    file: str
    n_samples: int
    start_stamp_ns: int
    duration_s: float
    t_motion_start_s: float
    t_open_start_s: float
    t_open_end_s: float
    t_reach_s: float
    t_segment_s: float
    t_close_start_s: float
    t_close_end_s: float
    t_twist_start_s: float
    t_twist_end_s: float
    t_pull_start_s: float
    t_pull_end_s: float
    start_position: tuple[float, float, float]
    start_quat_xyzw: tuple[float, float, float, float]
    start_gripper_m: float
    grasp_nudge_m: tuple[float, float, float]
    occlusions: list[tuple[int, int]] = field(default_factory=list)


@dataclass(frozen=True)
class DoorTruth:
    """Ground truth of a door set (positions in ``base_link``, m; quaternions xyzw).

    ``grasp_*`` is skill 1's target (the gripper on the untwisted lever of the
    closed door); ``final_*`` skill 2's target (twisted lever, door open).
    ``door_radius_m`` is the handle pivot's distance from the hinge axis,
    ``grasp_radius_m`` the grasp point's at the end of the pull.
    """

    example: str
    conventions: str
    seed: int
    rate_hz: int
    noise: bool
    fmt: str
    frames: dict[str, str]
    topics: dict[str, str]
    gripper_joint: str
    hinge_point: tuple[float, float, float]
    hinge_axis: tuple[float, float, float]
    handle_pivot: tuple[float, float, float]
    handle_axis: tuple[float, float, float]
    lever_offset_m: float
    door_radius_m: float
    grasp_radius_m: float
    twist_deg: float
    door_angle_deg: float
    grasp_position: tuple[float, float, float]
    grasp_quat_xyzw: tuple[float, float, float, float]
    final_position: tuple[float, float, float]
    final_quat_xyzw: tuple[float, float, float, float]
    gripper_open_m: float
    gripper_grasp_m: float
    world_from_base: dict[str, list[float]]
    motive_from_base: dict[str, list[float]]
    motive_rigid_body: str
    sigma_pos_m: float
    sigma_rot_deg: float
    demos: list[DoorDemoTruth] = field(default_factory=list)
