"""Symbolic kinematics in CasADi SX, traced from a numeric ``pinocchio.Model``.

``pip install pin`` ships no ``pinocchio.casadi``, so this module rebuilds what retargeting
needs from the model's numeric data (parents, joint placements, joint types/axes, inertias):
frame placements, the total centre of mass and frame velocities. Supported joints:
free-flyer (root), revolute (RX/RY/RZ, unaligned), prismatic (PX/PY/PZ, unaligned); fixed
URDF joints are Pinocchio frames and come for free. The CoM is summed backward in local
frames, as Pinocchio does, which keeps the expressions small.

Configuration convention (Pinocchio's): ``q = [x y z qx qy qz qw q_1 .. q_NJ]``. The NLP uses
:meth:`SymbolicKinematics.trace` directly with a base rotation matrix of its own choice.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from casretarget.base.errors import RobotError, unknown_name

_AXES = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}


def rotation_about(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation matrix about a unit axis (Rodrigues), symbolic angle [rad]."""
    c, s = ca.cos(angle), ca.sin(angle)
    k = ca.DM(axis)
    kx = ca.skew(k)
    return ca.DM.eye(3) + s * kx + (1 - c) * ca.mtimes(kx, kx)


def quat_to_rot(qxyzw: ca.SX) -> ca.SX:
    """Rotation matrix of a unit quaternion ``[qx, qy, qz, qw]``."""
    x, y, z, w = qxyzw[0], qxyzw[1], qxyzw[2], qxyzw[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        ca.horzcat(2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        ca.horzcat(2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def rpy_to_rot(rpy: ca.SX) -> ca.SX:
    """Rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` of ``rpy = [roll, pitch, yaw]`` [rad]."""
    return ca.mtimes(
        [
            rotation_about(_AXES["Z"], rpy[2]),
            rotation_about(_AXES["Y"], rpy[1]),
            rotation_about(_AXES["X"], rpy[0]),
        ]
    )


def model_name(model: pin.Model, j: int) -> str:
    """Name of joint ``j``."""
    return model.names[j]


def _joint_motion(jm, qi: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(R, p) of a 1-DoF joint's motion for its coordinate ``qi``."""
    name = jm.shortname()
    if name.startswith("JointModelR") and name[-1] in _AXES and "Unbounded" not in name:
        return rotation_about(_AXES[name[-1]], qi), ca.SX.zeros(3)
    if name == "JointModelRevoluteUnaligned":
        return rotation_about(np.asarray(jm.axis), qi), ca.SX.zeros(3)
    if name.startswith("JointModelP") and name[-1] in _AXES:
        return ca.SX.eye(3), ca.DM(_AXES[name[-1]]) * qi
    if name == "JointModelPrismaticUnaligned":
        return ca.SX.eye(3), ca.DM(np.asarray(jm.axis)) * qi
    raise RobotError(
        f"joint type {name} is not supported by casretarget.robots.symbolic "
        "(valid: free-flyer root, revolute, prismatic, fixed)"
    )


class SymbolicKinematics:
    """CasADi SX forward kinematics and CoM of a Pinocchio model with a free-flyer root.

    Args:
        model: Pinocchio model whose joint 1 is a free-flyer and others are 1-DoF.
    """

    def __init__(self, model: pin.Model) -> None:
        if model.joints[1].shortname() != "JointModelFreeFlyer":
            raise RobotError("SymbolicKinematics needs a free-flyer root joint")
        self.model = model
        self.nq, self.nv = model.nq, model.nv
        self.n_joints = model.nq - 7
        # Subtree masses for the backward CoM sum.
        self._mass = np.array([model.inertias[j].mass for j in range(model.njoints)])
        self._subtree_mass = self._mass.copy()
        for j in range(model.njoints - 1, 0, -1):
            self._subtree_mass[model.parents[j]] += self._subtree_mass[j]
        self.total_mass = float(self._subtree_mass[1])

    def frame_names(self) -> list[str]:
        """All frame names of the model."""
        return [f.name for f in self.model.frames]

    def _fid(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise RobotError(unknown_name("frame", name, self.frame_names()))
        return self.model.getFrameId(name)

    def _local(self, j: int, qj: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Placement of joint j in its parent joint frame for joint coordinate qj."""
        m = self.model.jointPlacements[j]
        rj, pj = _joint_motion(self.model.joints[j], qj)
        return ca.mtimes(ca.DM(m.rotation), rj), ca.DM(m.translation) + ca.mtimes(
            ca.DM(m.rotation), pj
        )

    def trace(
        self,
        base_R: ca.SX,
        base_p: ca.SX,
        q_joints: ca.SX,
        frames: list[str],
        torque_joints: tuple[int, ...] = (),
    ):
        """Trace placements of the given frames and the CoM.

        Args:
            base_R: Root rotation (3x3, world from base).
            base_p: Root position [m] (3,).
            q_joints: Actuated joint coordinates [rad or m] (N_J,), Pinocchio order.
            frames: Frame names wanted.

            torque_joints: Joint ids whose static gravity torque is wanted (see below).

        Returns:
            ``(placements, com)``: dict frame -> (R 3x3, p 3x1), and the CoM [m] (3,). With
            ``torque_joints``, ``(placements, com, torques)`` where ``torques[j]`` is the
            torque [N m] joint j must exert to hold its subtree against gravity (valid for
            joints whose subtree carries no contact, e.g. waist and arms).
        """
        model = self.model
        needed = set()
        for j in [model.frames[self._fid(f)].parentJoint for f in frames] + list(torque_joints):
            while j > 0:
                needed.add(j)
                j = model.parents[j]
        local = {
            j: self._local(j, q_joints[model.joints[j].idx_q - 7]) for j in range(2, model.njoints)
        }
        world = {0: (ca.SX.eye(3), ca.SX.zeros(3)), 1: (base_R, base_p)}
        for j in sorted(needed - {1}):
            rp, pp = world[model.parents[j]]
            rl, pl = local[j]
            world[j] = (ca.mtimes(rp, rl), pp + ca.mtimes(rp, pl))
        out = {}
        for f in frames:
            fr = model.frames[self._fid(f)]
            rj, pj = world[fr.parentJoint]
            out[f] = (
                ca.mtimes(rj, ca.DM(fr.placement.rotation)),
                pj + ca.mtimes(rj, ca.DM(fr.placement.translation)),
            )
        # Backward CoM: h_j = sum over subtree of m_k * c_k expressed in frame j.
        h = {j: ca.DM(self._mass[j] * model.inertias[j].lever) for j in range(model.njoints)}
        for j in range(model.njoints - 1, 1, -1):
            rl, pl = local[j]
            par = model.parents[j]
            h[par] = h[par] + ca.mtimes(rl, h[j]) + self._subtree_mass[j] * pl
        com = base_p + ca.mtimes(base_R, h[1]) / self.total_mass
        if not torque_joints:
            return out, com
        g_world = ca.DM(np.asarray(model.gravity.linear))
        torques = {}
        for j in torque_joints:
            axis = self._axis(j)
            rj = world[j][0]
            # Joint j's own frame is after its motion: world[j]; h[j] is the subtree's
            # mass-weighted position in that frame; gravity wrench moment about the origin.
            g_local = ca.mtimes(rj.T, g_world)
            torques[j] = -ca.dot(ca.DM(axis), ca.cross(h[j], g_local))
        return out, com, torques

    def _axis(self, j: int) -> np.ndarray:
        jm = self.model.joints[j]
        name = jm.shortname()
        if name.startswith("JointModelR") and name[-1] in _AXES:
            return _AXES[name[-1]]
        if name == "JointModelRevoluteUnaligned":
            return np.asarray(jm.axis)
        raise RobotError(
            f"static torque needs a revolute joint, {model_name(self.model, j)} is {name}"
        )

    def forward(self, q: ca.SX, frames: list[str]):
        """:meth:`trace` for a Pinocchio configuration ``q`` (nq,) with unit quaternion."""
        return self.trace(quat_to_rot(q[3:7]), q[0:3], q[7:], frames)

    def function(self, frames: list[str], name: str = "kinematics") -> ca.Function:
        """SX function ``q -> (p_f1, R_f1, ..., com)`` (R as 3x3)."""
        q = ca.SX.sym("q", self.nq)
        pl, com = self.forward(q, frames)
        outs, names = [], []
        for f in frames:
            outs += [pl[f][1], pl[f][0]]
            names += [f"p_{f}", f"R_{f}"]
        return ca.Function(name, [q], [*outs, com], ["q"], [*names, "com"])

    def frame_velocity(self, q: ca.SX, qdot: ca.SX, frame: str) -> tuple[ca.SX, ca.SX]:
        """Linear and angular velocity of a frame in world axes for ``q̇`` = dq/dt.

        Args:
            q: Configuration (nq,).
            qdot: Time derivative of the configuration vector (nq,) (quaternion rates).
            frame: Frame name.

        Returns:
            ``(v [m/s], omega [rad/s])``, both in world axes at the frame origin.
        """
        pl, _ = self.forward(q, [frame])
        r, p = pl[frame]
        v = ca.jtimes(p, q, qdot)
        rdot = ca.reshape(ca.jtimes(ca.vec(r), q, qdot), 3, 3)
        w = ca.mtimes(rdot, r.T)
        return v, ca.vertcat(w[2, 1], w[0, 2], w[1, 0])
