"""A door with a hinge and a turning lever handle, fitted to a task's targets and written as URDF.

A door task's first target is the grasp on the lever of the closed door, its last the
grasp after the lever was turned and the door pulled open (thesis §5.2). With the door
vertical (hinged about the skill frame's z) and the lever turning about the door's
normal — the grasp's approach axis — those two frames determine the door:

* **Angles.** ``R_F R_Gᵀ = R_z(φ) R_n(β)``: the lever turns by β about the normal n, then
  the door by φ about the hinge. ``R_n(β)`` fixes n, so ``R_F R_Gᵀ n = R_z(φ) n`` gives φ
  from n's horizontal turn; β is the remaining turn ``R_z(φ)ᵀ R_F R_Gᵀ`` about n.
* **Hinge and lever.** The grasp G lies on the lever, L along ℓ (across the fingers, in
  the door plane) from the pivot; the hinge axis passes through ``G + s·d``, d horizontal
  in the door plane. Turning the lever about its pivot and the door about its hinge moves
  G to ``p_F = p_G + s (I − R_z) d + L R_z (R_n − I) ℓ``: three equations, linear in
  (s, L), solved by least squares; the residual says how well the targets fit a door.

:func:`door_urdf` writes the door: a fixed frame, the leaf on a revolute hinge (opening
by +angle, stopped at 0: the closed door cannot move the wrong way), and the lever on a
revolute joint about the normal. The lever is 2 mm thicker than the demonstrated grasp
opening, so that fingers commanded to that opening squeeze it (a hand grasps by force, not by position).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lieskill.errors import SimError

__all__ = ["DoorGeometry", "door_urdf", "fit_door"]

Array = NDArray[np.float64]

UP = np.array([0.0, 0.0, 1.0])
LEVER_DEPTH = 0.04  # along the normal (m): a flat bar
LEVER_OVERHANG = 0.04  # past the grasp point (m)
LEAF_THICKNESS = 0.04
STANDOFF = 0.06  # the lever's centre line in front of the leaf's face (m)
SQUEEZE = 0.002  # the lever is this much thicker than the grasp opening (m)


@dataclass(frozen=True)
class DoorGeometry:
    """A door fitted to a task's grasp and final targets (world frame, m and rad).

    Attributes:
        grasp: the grasp point on the lever of the closed door (the first target's position).
        normal: the door's unit normal, toward the robot (minus the grasp's approach axis).
        lateral: d, the horizontal unit vector in the door plane.
        lever_dir: ℓ, the lever's unit direction in the door plane (across the fingers).
        hinge_offset: s: the hinge axis passes through ``grasp + s·lateral``.
        lever_length: L: the grasp is ``L·lever_dir`` from the lever's pivot.
        open_angle: the demonstrated opening |φ| (rad).
        open_sign: the door opens by +open_angle about ``open_sign × z``.
        twist_angle: the demonstrated lever turn |β| (rad).
        twist_sign: the lever turns by +twist_angle about ``twist_sign × normal``.
        lever_thickness: across the fingers (m).
        residual: the position fit's residual (m).
    """

    grasp: Array
    normal: Array
    lateral: Array
    lever_dir: Array
    hinge_offset: float
    lever_length: float
    open_angle: float
    open_sign: float
    twist_angle: float
    twist_sign: float
    lever_thickness: float
    residual: float

    @property
    def hinge_point(self) -> Array:
        """A point of the hinge axis at the grasp's height."""
        out: Array = self.grasp + self.hinge_offset * self.lateral
        return out

    @property
    def pivot(self) -> Array:
        """The lever's pivot (closed door)."""
        out: Array = self.grasp - self.lever_length * self.lever_dir
        return out

    @property
    def hinge_axis(self) -> Array:
        """The unit axis the door opens about (positive angles open it)."""
        out: Array = self.open_sign * UP
        return out

    @property
    def handle_axis(self) -> Array:
        """The unit axis the lever turns about (positive angles unlatch it)."""
        out: Array = self.twist_sign * self.normal
        return out

    @property
    def width(self) -> float:
        """The leaf's width: hinge to the lever's far end past the pivot, plus 10 cm."""
        return float(abs(self.hinge_offset + self.lever_length * float(self.lever_dir @ self.lateral))) + 0.10

    def grasp_at(self, door_angle: float, twist: float) -> Array:
        """Where the grasp point is with the door open by ``door_angle`` and the lever turned by ``twist``."""
        rt = Rotation.from_rotvec(twist * self.handle_axis)
        rd = Rotation.from_rotvec(door_angle * self.hinge_axis)
        turned = self.pivot + rt.apply(self.grasp - self.pivot)
        out: Array = self.hinge_point + rd.apply(turned - self.hinge_point)
        return out

    def to_dict(self) -> dict[str, object]:
        """The geometry for ``sim.json``."""
        return {
            "hinge_point": self.hinge_point.tolist(),
            "hinge_axis": self.hinge_axis.tolist(),
            "handle_pivot": self.pivot.tolist(),
            "handle_axis": self.handle_axis.tolist(),
            "lever_length_m": abs(self.lever_length),
            "hinge_to_grasp_m": abs(self.hinge_offset),
            "leaf_width_m": self.width,
            "lever_thickness_m": self.lever_thickness,
            "demonstrated_open_deg": math.degrees(self.open_angle),
            "demonstrated_twist_deg": math.degrees(self.twist_angle),
            "fit_residual_m": self.residual,
        }


def _rz(phi: float) -> Array:
    out: Array = Rotation.from_rotvec(phi * UP).as_matrix()
    return out


def fit_door(grasp_pose: Array, final_pose: Array, grasp_opening: float | None) -> DoorGeometry:
    """Fit the door to a task's grasp (first target) and final (last target) poses (module doc).

    Args:
        grasp_pose: ``[x, y, z, qx, qy, qz, qw]`` of the grasp on the closed door's lever.
        final_pose: the same after the lever turned and the door opened.
        grasp_opening: the fingers' opening on the lever (m; ``None``: 2 cm).

    Returns:
        The :class:`DoorGeometry`.

    Raises:
        SimError: the targets do not describe a door (approach not horizontal, no turn of
            the door, a hinge closer than 15 cm, or a fit residual over 3 cm).
    """
    g = np.asarray(grasp_pose, dtype=np.float64)
    f = np.asarray(final_pose, dtype=np.float64)
    RG = Rotation.from_quat(g[3:7]).as_matrix()
    RF = Rotation.from_quat(f[3:7]).as_matrix()
    approach = RG[:, 2]
    n = -approach.copy()
    n[2] = 0.0
    if np.linalg.norm(n) < 0.5:
        raise SimError(
            "the task's first target approaches from above or below (its z axis is "
            f"{np.round(approach, 2).tolist()}); a door scene needs a horizontal approach: use --scene none"
        )
    n /= np.linalg.norm(n)
    d = np.cross(UP, n)
    fingers = RG[:, 1] - (RG[:, 1] @ n) * n
    if np.linalg.norm(fingers) < 0.3:
        raise SimError("the task's grasp closes its fingers along the door's normal; no lever fits it")
    fingers /= np.linalg.norm(fingers)
    lever = np.cross(n, fingers)
    M = RF @ RG.T
    mn = M @ n
    phi = math.atan2(float(np.cross(n, mn) @ UP), float(n @ mn))
    Rn = _rz(phi).T @ M
    u = np.cross(n, d)  # ⟂ n
    ru = Rn @ u
    beta = math.atan2(float(ru @ np.cross(n, u)), float(ru @ u))
    Rb = Rotation.from_rotvec(beta * n).as_matrix()
    Rz = _rz(phi)
    A = np.stack([(np.eye(3) - Rz) @ d, Rz @ (Rb - np.eye(3)) @ lever], axis=1)
    b = f[:3] - g[:3]
    (s, L), *_ = np.linalg.lstsq(A, b, rcond=None)
    residual = float(np.linalg.norm(A @ np.array([s, L]) - b))
    if abs(phi) < math.radians(5):
        raise SimError(
            f"the task's targets turn the door by only {math.degrees(abs(phi)):.1f}° about the vertical; "
            "a door scene needs a task that opens one: use --scene none"
        )
    if abs(s) < 0.15 or residual > 0.03:
        raise SimError(
            f"the task's targets fit no door (hinge {abs(s):.2f} m from the grasp, residual "
            f"{1000 * residual:.0f} mm); use --scene none"
        )
    thick = (0.02 if grasp_opening is None else float(grasp_opening)) + SQUEEZE
    return DoorGeometry(
        grasp=g[:3].copy(),
        normal=n,
        lateral=d,
        lever_dir=lever,
        hinge_offset=float(s),
        lever_length=float(L),
        open_angle=abs(phi),
        open_sign=1.0 if phi >= 0 else -1.0,
        twist_angle=abs(beta),
        twist_sign=1.0 if beta >= 0 else -1.0,
        lever_thickness=max(thick, 0.005),
        residual=residual,
    )


def _v(a: Array) -> str:
    return " ".join(f"{float(x):.6f}" for x in a)


def _box(name: str, size: Array, xyz: Array, rpy: Array, rgba: str, collide: bool = True) -> str:
    geo = f"<geometry><box size='{_v(size)}'/></geometry>"
    org = f"<origin xyz='{_v(xyz)}' rpy='{_v(rpy)}'/>"
    col = f"<collision name='{name}'>{org}{geo}</collision>" if collide else ""
    return (
        f"<visual name='{name}'>{org}{geo}<material name='{name}_m'><color rgba='{rgba}'/></material>"
        "</visual>" + col
    )


def _inertial(mass: float, size: Array, xyz: Array) -> str:
    x, y, z = (float(v) for v in size)
    ixx, iyy, izz = (mass / 12 * (y * y + z * z), mass / 12 * (x * x + z * z), mass / 12 * (x * x + y * y))
    return (
        f"<inertial><origin xyz='{_v(xyz)}'/><mass value='{mass}'/>"
        f"<inertia ixx='{ixx:.6g}' ixy='0' ixz='0' iyy='{iyy:.6g}' iyz='0' izz='{izz:.6g}'/></inertial>"
    )


def _joint(
    name: str,
    links: tuple[str, str],
    xyz: str,
    axis: str,
    upper: float,
    effort: int,
    velocity: int,
    damping: float,
) -> str:
    """A revolute joint of ``links`` (parent, child) from 0 to ``upper`` (rad), placed at ``xyz``."""
    parent, child = links
    return (
        f"  <joint name='{name}' type='revolute'>\n"
        f"    <parent link='{parent}'/><child link='{child}'/>\n"
        f"    <origin xyz='{xyz}' rpy='0 0 0'/>\n"
        f"    <axis xyz='{axis}'/>\n"
        f"    <limit lower='0' upper='{upper:.6f}' effort='{effort}' velocity='{velocity}'/>\n"
        f"    <dynamics damping='{damping}' friction='0.0'/>\n"
        "  </joint>"
    )


def door_frame(door: DoorGeometry) -> tuple[Array, Array]:
    """The door model's frame in the world: origin on the hinge axis at the grasp's height.

    Axes: x the normal (toward the robot), y = z × x (the door plane's horizontal), z up.

    Returns:
        ``(origin, quaternion xyzw)``.
    """
    R = np.stack([door.normal, np.cross(UP, door.normal), UP], axis=1)
    return door.hinge_point.copy(), Rotation.from_matrix(R).as_quat()


def door_urdf(door: DoorGeometry, floor_z: float = 0.0) -> str:
    """The door as URDF, in the frame of :func:`door_frame` (load it there).

    Links: ``frame`` (fixed: the hinge post and the stop), ``leaf`` on the revolute
    ``hinge`` (limits 0 … 100°, positive opens), ``lever`` on the revolute ``handle`` about
    the normal at the pivot (limits 0 … demonstrated turn + 20°, positive unlatches).

    Args:
        door: the fitted geometry.
        floor_z: the floor's height in the world (the leaf ends 1 cm above it).
    """
    origin, quat = door_frame(door)
    R = Rotation.from_quat(quat).as_matrix()
    to_local = R.T
    pivot = to_local @ (door.pivot - origin)
    grasp = to_local @ (door.grasp - origin)
    lever_dir = to_local @ (math.copysign(1.0, door.lever_length) * door.lever_dir)  # pivot → grasp
    # the leaf spans y from the hinge (0) past the pivot
    far = float(pivot[1]) + math.copysign(0.10, float(pivot[1]))
    y0, y1 = sorted((0.0, far))
    bottom = float(floor_z - origin[2]) + 0.01
    top = max(float(grasp[2]) + 1.0, bottom + 0.5)
    face = -STANDOFF  # the leaf's face toward the robot (x)
    leaf_size = np.array([LEAF_THICKNESS, y1 - y0, top - bottom])
    leaf_c = np.array([face - LEAF_THICKNESS / 2, (y0 + y1) / 2, (top + bottom) / 2])
    hinge_sign = float(door.hinge_axis @ UP)
    twist_axis = to_local @ door.handle_axis
    lever_len = abs(door.lever_length) + LEVER_OVERHANG + 0.01
    yaw = math.atan2(float(lever_dir[2]), float(lever_dir[1]))  # lever in the local y-z plane
    lever_c = lever_dir * (lever_len / 2 - 0.01)
    lever_size = np.array([LEVER_DEPTH, lever_len, door.lever_thickness])
    spindle_size = np.array([STANDOFF, 0.02, 0.02])
    twist_lim = door.twist_angle + math.radians(20)
    post = np.array([0.03, 0.03, top - bottom])
    post_c = np.array([face - 0.06, 0.0, (top + bottom) / 2])
    return f"""<?xml version='1.0'?>
<!-- generated by lieskill.sim.door: a door fitted to a task's targets -->
<robot name='lieskill_door'>
  <link name='frame'>
    {_inertial(0.0, post, np.zeros(3))}
    {_box("post", post, post_c, np.zeros(3), "0.35 0.3 0.25 1", False)}
  </link>
  <link name='leaf'>
    {_inertial(8.0, leaf_size, leaf_c)}
    {_box("leaf", leaf_size, leaf_c, np.zeros(3), "0.76 0.6 0.42 1")}
  </link>
{_joint("hinge", ("frame", "leaf"), "0 0 0", f"0 0 {hinge_sign:.1f}", math.radians(100), 1000, 3, 2.0)}
  <link name='lever'>
    {_inertial(0.3, lever_size, lever_c)}
    {_box("spindle", spindle_size, np.array([-STANDOFF / 2, 0.0, 0.0]), np.zeros(3), "0.6 0.6 0.62 1")}
    {_box("lever", lever_size, lever_c, np.array([yaw, 0.0, 0.0]), "0.8 0.8 0.82 1")}
  </link>
{_joint("handle", ("leaf", "lever"), _v(pivot), _v(twist_axis), twist_lim, 100, 5, 0.05)}
</robot>
"""
