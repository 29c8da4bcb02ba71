"""The Franka Emika Panda of ``pybullet_data`` (7 revolute joints, two fingers), torque-controlled.

Joint limits, velocity limits and torque limits are the URDF's (the Panda's data sheet:
87 Nm for joints 1–4, 12 Nm for 5–7; 2.175 and 2.61 rad/s). The tool centre point is
``panda_grasptarget``, 10.5 cm in front of the hand between the finger pads, with z the
approach axis and y the axis the fingers close along — the convention of the skills'
end-effector frame. The gripper value of an SE3 × R skill is the opening between the
fingers in metres (each finger moves half of it; the hand opens 0–8 cm).
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from lieskill.errors import SimError
from lieskill.sim.bullet import bullet_data
from lieskill.sim.control import ControllerGains, dls_step, joint_limit_margin

__all__ = ["Panda", "pose_error"]

Array = NDArray[np.float64]


def pose_error(target: Array, pose: Array) -> Array:
    """Spatial pose error ``[p* − p, log(R* Rᵀ)]`` (world frame) of two ``[x, y, z, qx, qy, qz, qw]``."""
    r = Rotation.from_quat(target[3:7]) * Rotation.from_quat(pose[3:7]).inv()
    out: Array = np.concatenate([target[:3] - pose[:3], r.as_rotvec()])
    return out


class Panda:
    """A Panda loaded into a PyBullet client, with its motors off (torques are applied each step).

    Args:
        pb: the ``pybullet`` module.
        client: the physics client id.
        base_position: the base's position in the world (m).
        base_yaw: the base's rotation about the world z axis (rad).
    """

    ARM = (0, 1, 2, 3, 4, 5, 6)
    FINGERS = (9, 10)
    TCP = 11
    RIGID_PAIRS = ((6, 8), (6, 9), (6, 10), (7, 8))
    MAX_OPENING = 0.08
    FINGER_FORCE = 70.0
    FINGER_SPEED = 0.2

    def __init__(self, pb: ModuleType, client: int, base_position: Array, base_yaw: float) -> None:
        self.pb = pb
        self.client = client
        self.base_position = np.asarray(base_position, dtype=np.float64)
        self.base_yaw = float(base_yaw)
        quat = Rotation.from_rotvec([0.0, 0.0, self.base_yaw]).as_quat()
        self._base_R = Rotation.from_quat(quat).as_matrix()
        # the URDF's inertia tensors are placeholders (0.1 kg m² for every link, a finger as a
        # 3 m rod): PyBullet computes them from the collision meshes and the URDF's masses instead
        flags = pb.URDF_USE_SELF_COLLISION
        try:
            self.id = pb.loadURDF(
                f"{bullet_data()}/franka_panda/panda.urdf",
                self.base_position.tolist(),
                quat.tolist(),
                useFixedBase=True,
                flags=flags,
                physicsClientId=client,
            )
        except pb.error as exc:
            raise SimError(f"cannot load the Panda from pybullet_data ({exc}); reinstall pybullet") from None
        info = [pb.getJointInfo(self.id, j, physicsClientId=client) for j in self.ARM]
        self.lower = np.array([i[8] for i in info], dtype=np.float64)
        self.upper = np.array([i[9] for i in info], dtype=np.float64)
        self.torque_max = np.array([i[10] for i in info], dtype=np.float64)
        self.velocity_max = np.array([i[11] for i in info], dtype=np.float64)
        self.joint_names = [i[1].decode() for i in info]
        self.link_names = {-1: "panda_link0"} | {
            j: pb.getJointInfo(self.id, j, physicsClientId=client)[12].decode()
            for j in range(pb.getNumJoints(self.id, physicsClientId=client))
        }
        #: the comfortable posture of the nullspace term: the middle of every joint's range
        self.comfort = 0.5 * (self.lower + self.upper)
        for link in range(-1, pb.getNumJoints(self.id, physicsClientId=client)):
            pb.changeDynamics(self.id, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=client)
        for f in self.FINGERS:
            pb.changeDynamics(self.id, f, lateralFriction=1.5, spinningFriction=0.05, physicsClientId=client)
        # link 7 and the hand are bolted together (through the fixed link 8) and their
        # collision meshes overlap: PyBullet would push them apart with huge internal forces
        for a, b in self.RIGID_PAIRS:
            pb.setCollisionFilterPair(self.id, self.id, a, b, 0, physicsClientId=client)
        # the Franka hand moves both fingers by one motor: they stay symmetric (a gear of
        # ratio −1 between them, as in PyBullet's own Panda examples), so a hand closing on
        # an off-centre handle centres on it instead of pushing it with one finger
        gear = pb.createConstraint(
            self.id, 9, self.id, 10, pb.JOINT_GEAR, [1, 0, 0], [0, 0, 0], [0, 0, 0], physicsClientId=client
        )
        pb.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=500, physicsClientId=client)
        # torque control: the default velocity motors must be off
        pb.setJointMotorControlArray(
            self.id, list(self.ARM), pb.VELOCITY_CONTROL, forces=[0.0] * 7, physicsClientId=client
        )

    # ------------------------------------------------------------------ state
    def move_base(self, position: Array, yaw: float) -> None:
        """Put the (fixed) base elsewhere: at ``position``, turned by ``yaw`` about z."""
        self.base_position = np.asarray(position, dtype=np.float64)
        self.base_yaw = float(yaw)
        quat = Rotation.from_rotvec([0.0, 0.0, self.base_yaw]).as_quat()
        self._base_R = Rotation.from_quat(quat).as_matrix()
        self.pb.resetBasePositionAndOrientation(
            self.id, self.base_position.tolist(), quat.tolist(), physicsClientId=self.client
        )

    def reset(self, q: Array, opening: float) -> None:
        """Put the arm at rest at ``q`` with the fingers ``opening`` apart."""
        pb, c = self.pb, self.client
        for j, v in zip(self.ARM, q, strict=True):
            pb.resetJointState(self.id, j, float(v), 0.0, physicsClientId=c)
        half = float(np.clip(opening, 0.0, self.MAX_OPENING)) / 2
        for f in self.FINGERS:
            pb.resetJointState(self.id, f, half, 0.0, physicsClientId=c)

    def joints(self) -> tuple[Array, Array, Array, Array]:
        """Measured arm positions and velocities (7,), and finger positions and velocities (2,)."""
        js = self.pb.getJointStates(self.id, [*self.ARM, *self.FINGERS], physicsClientId=self.client)
        pos = np.array([s[0] for s in js], dtype=np.float64)
        vel = np.array([s[1] for s in js], dtype=np.float64)
        return pos[:7], vel[:7], pos[7:], vel[7:]

    def tcp_pose(self) -> Array:
        """The tool centre point's pose ``[x, y, z, qx, qy, qz, qw]`` in the world."""
        ls = self.pb.getLinkState(
            self.id, self.TCP, computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.array([*ls[4], *ls[5]], dtype=np.float64)

    def tcp_velocity(self) -> Array:
        """The tool centre point's spatial velocity ``[v, ω]`` in the world."""
        ls = self.pb.getLinkState(
            self.id,
            self.TCP,
            computeLinkVelocity=True,
            computeForwardKinematics=True,
            physicsClientId=self.client,
        )
        return np.array([*ls[6], *ls[7]], dtype=np.float64)

    def _all(self, q: Array, fingers: Array) -> list[float]:
        return [*map(float, q), *map(float, fingers)]

    def jacobian(self, q: Array, fingers: Array) -> Array:
        """The 6 × 7 geometric Jacobian of the tool centre point (rows [v; ω], world frame).

        PyBullet returns a fixed-base arm's Jacobian in the base's frame; it is rotated into
        the world's here (``tests/sim/test_panda.py`` checks it against finite differences).
        """
        z = [0.0] * 9
        jl, ja = self.pb.calculateJacobian(
            self.id, self.TCP, [0.0, 0.0, 0.0], self._all(q, fingers), z, z, physicsClientId=self.client
        )
        R = self._base_R
        return np.vstack([R @ np.asarray(jl)[:, :7], R @ np.asarray(ja)[:, :7]])

    def mass_matrix(self, q: Array, fingers: Array) -> Array:
        """The arm's 7 × 7 joint-space inertia M(q)."""
        m = self.pb.calculateMassMatrix(self.id, self._all(q, fingers), physicsClientId=self.client)
        return np.asarray(m, dtype=np.float64)[:7, :7]

    def inverse_dynamics(self, q: Array, qd: Array, qdd: Array, fingers: Array, fingers_qd: Array) -> Array:
        """Joint torques ``M(q) q̈ + C(q, q̇) q̇ + g(q)`` of the arm (7,)."""
        tau = self.pb.calculateInverseDynamics(
            self.id,
            self._all(q, fingers),
            self._all(qd, fingers_qd),
            [*map(float, qdd), 0.0, 0.0],
            physicsClientId=self.client,
        )
        return np.asarray(tau, dtype=np.float64)[:7]

    def command(self, tau: Array, opening: float) -> None:
        """Apply arm torques (clipped to the torque limits) and a finger opening (position, ≤ 20 N each)."""
        pb, c = self.pb, self.client
        tau = np.clip(tau, -self.torque_max, self.torque_max)
        pb.setJointMotorControlArray(
            self.id, list(self.ARM), pb.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=c
        )
        half = float(np.clip(opening, 0.0, self.MAX_OPENING)) / 2
        for f in self.FINGERS:
            pb.setJointMotorControl2(
                self.id,
                f,
                pb.POSITION_CONTROL,
                targetPosition=half,
                force=self.FINGER_FORCE,
                maxVelocity=self.FINGER_SPEED,
                physicsClientId=c,
            )

    def margin(self, q: Array) -> Array:
        """Each joint's distance from its nearer limit (rad)."""
        return joint_limit_margin(q, self.lower, self.upper)

    def link_positions(self) -> Array:
        """World positions of the base and of every link frame (for drawing the arm)."""
        pb, c = self.pb, self.client
        pts = [self.base_position]
        for j in (*self.ARM, 7, 8, self.TCP):
            pts.append(
                np.array(pb.getLinkState(self.id, j, computeForwardKinematics=True, physicsClientId=c)[4])
            )
        return np.array(pts, dtype=np.float64)

    # ------------------------------------------------------------------ inverse kinematics
    def solve_ik(
        self,
        pose: Array,
        q_init: Array,
        rest: Array | None = None,
        iterations: int = 200,
        tol: float = 1e-5,
    ) -> tuple[Array, float, float]:
        """Joint positions reaching ``pose`` (damped Newton steps with the nullspace term toward ``rest``).

        The arm is left at the solution (the caller resets it when it needs another state).

        Args:
            pose: the tool centre point's pose ``[x, y, z, qx, qy, qz, qw]`` (world).
            q_init: the first guess.
            rest: the posture the self-motion is pulled toward (default: :attr:`comfort`).
            iterations: at most this many steps.
            tol: stop when the error's norm is below this.

        Returns:
            ``(q, position error m, rotation error rad)``.
        """
        rest = self.comfort if rest is None else rest
        gains = ControllerGains(nullspace_gain=0.5, limit_gain=1.0, velocity_fraction=1.0)
        q = np.clip(np.asarray(q_init, dtype=np.float64), self.lower + 1e-3, self.upper - 1e-3)
        fingers = np.zeros(2)
        history: list[float] = []
        for _ in range(iterations):
            self.reset(q, 0.0)
            e = float(np.linalg.norm(err := pose_error(pose, self.tcp_pose())))
            if e < tol:
                break
            history.append(e)
            if len(history) > 15 and e > 0.99 * history[-15]:
                break  # no progress: out of reach (or a local minimum)
            J = self.jacobian(q, fingers)
            step = dls_step(J, err, q, self.lower, self.upper, np.full(7, 0.3), rest, gains, nullspace=True)
            q = np.clip(q + step.qd, self.lower + 1e-4, self.upper - 1e-4)
        self.reset(q, 0.0)
        err = pose_error(pose, self.tcp_pose())
        return q, float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))

    def self_motion(self, q: Array, fingers: Array) -> Array:
        """The unit joint-space direction that moves the arm without moving the hand (null space of J)."""
        _, _, vt = np.linalg.svd(self.jacobian(q, fingers))
        out: Array = vt[-1] / np.linalg.norm(vt[-1])
        return out
