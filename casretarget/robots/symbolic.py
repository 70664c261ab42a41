"""Symbolic kinematics in CasADi SX, traced from a numeric ``pinocchio.Model``.

``pip install pin`` ships no ``pinocchio.casadi``, so this module rebuilds what retargeting
needs from the model's numeric data (parents, joint placements, joint types/axes, inertias):
frame placements, the total centre of mass, frame velocities, inverse dynamics (recursive
Newton-Euler, :meth:`SymbolicKinematics.rnea`) and the centroidal momentum with its rate
(:meth:`SymbolicKinematics.centroidal`). Supported joints:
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


def _act_inv_motion(R, p, v, w):
    """Motion (v, w) of a parent frame expressed in a child placed at (R, p) in it."""
    return ca.mtimes(R.T, v - ca.cross(p, w)), ca.mtimes(R.T, w)


def _act_force(R, p, f, n):
    """Force (f, n) of a child placed at (R, p) expressed in the parent frame."""
    f2 = ca.mtimes(R, f)
    return f2, ca.mtimes(R, n) + ca.cross(p, f2)


def _cross_motion(v1, w1, v2, w2):
    """Spatial motion cross product ``(v1, w1) x (v2, w2)``."""
    return ca.cross(w1, v2) + ca.cross(v1, w2), ca.cross(w1, w2)


def _cross_force(v, w, f, n):
    """Spatial force cross product ``(v, w) x* (f, n)``."""
    return ca.cross(w, f), ca.cross(w, n) + ca.cross(v, f)


def _inertia_times(inertia: pin.Inertia, v, w):
    """Spatial momentum ``I (v, w)`` of a body inertia in its joint frame (Pinocchio's form)."""
    m, c = float(inertia.mass), ca.DM(np.asarray(inertia.lever))
    f = m * (v - ca.cross(c, w))
    return f, ca.mtimes(ca.DM(np.asarray(inertia.inertia)), w) + ca.cross(c, f)


def model_name(model: pin.Model, j: int) -> str:
    """Name of joint ``j``."""
    return model.names[j]


def _unaligned_axis(jm) -> np.ndarray:
    """Axis of a revolute/prismatic *unaligned* joint (the generic ``JointModel`` variant has
    no ``axis``: the concrete model from ``extract()`` has; iCub's joints are unaligned)."""
    return np.asarray(jm.extract().axis, float)


def _joint_motion(jm, qi: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(R, p) of a 1-DoF joint's motion for its coordinate ``qi``.

    Unbounded revolute joints (``JointModelRUBX``..: two coordinates, cos and sin) are not
    1-DoF in q and are refused with the other unsupported types (found by a test over every
    joint type: the former name check looked for "Unbounded", which their names lack).
    """
    name = jm.shortname()
    if jm.nq != 1 or jm.nv != 1:
        name = f"{name} (nq={jm.nq}, nv={jm.nv})"
    elif name.startswith("JointModelR") and name[-1] in _AXES:
        return rotation_about(_AXES[name[-1]], qi), ca.SX.zeros(3)
    if name == "JointModelRevoluteUnaligned":
        return rotation_about(_unaligned_axis(jm), qi), ca.SX.zeros(3)
    if name.startswith("JointModelP") and name[-1] in _AXES:
        return ca.SX.eye(3), ca.DM(_AXES[name[-1]]) * qi
    if name == "JointModelPrismaticUnaligned":
        return ca.SX.eye(3), ca.DM(_unaligned_axis(jm)) * qi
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

    def frame_jacobian(self, base_R, base_p, q_joints, frame: str) -> ca.SX:
        """Jacobian (6, nv) of a frame's velocity ``[v; omega]`` (world axes, at the frame
        origin) with respect to the generalized velocity: ``pinocchio.computeFrameJacobian``
        with ``LOCAL_WORLD_ALIGNED`` (the free-flyer's velocity in the base frame).

        Args: as :meth:`trace` (``frame``: one frame name).
        """
        fr, world = self._world_chain(base_R, base_p, q_joints, frame)
        return self._chain_jacobian(fr, world)[0]

    def _chain_jacobian(self, fr, world) -> tuple[ca.SX, ca.SX]:
        """:meth:`frame_jacobian` and the frame's origin [m] from :meth:`_world_chain`."""
        model = self.model
        base_R, base_p = world[1]
        chain = [j for j in world if j > 1]
        rj, pj = world[fr.parentJoint]
        p_f = pj + ca.mtimes(rj, ca.DM(fr.placement.translation))
        jac = ca.SX.zeros(6, model.nv)
        r = p_f - base_p  # base: v_f = R v_b + (R w_b) x r, omega_f = R w_b
        jac[0:3, 0:3] = base_R
        jac[0:3, 3:6] = -ca.mtimes(ca.skew(r), base_R)
        jac[3:6, 3:6] = base_R
        for j in chain:
            lin, ang = (ca.mtimes(world[j][0], ca.DM(x)) for x in self._subspace(j))
            k = model.joints[j].idx_v
            jac[0:3, k] = lin + ca.cross(ang, p_f - world[j][1])
            jac[3:6, k] = ang
        return jac, p_f

    def static_torques(
        self, base_R, base_p, q_joints, frames: list[str], moment_weight: float = 10.0
    ) -> tuple[ca.SX, ca.SX]:
        """Quasi-static joint torques with the weight carried by the given contact frames.

        ``g = RNEA(q, 0, 0)``; the contact wrenches ``w`` (world axes at each frame origin)
        of minimum weighted norm (moments weighted ``moment_weight`` times forces) that
        produce the six floating-base rows ``g_b = sum_i J_ib^T w_i``; then
        ``tau = g_j - sum_i J_ij^T w_i``. The numeric twin is
        :func:`casretarget.robots.statics.split_wrenches` (the MuJoCo check's feed-forward).

        Returns:
            ``(tau (N_J,), w (6 n_frames,))`` [N m], [N, N m].
        """
        zero = ca.SX.zeros(self.model.nv)
        g = self.rnea(base_R, base_p, q_joints, zero, zero)
        return self._split(base_R, base_p, q_joints, g, frames, moment_weight)

    def _world_chain(self, base_R, base_p, q_joints, frame: str):
        """World placement ``(R, p)`` of every joint from the base to ``frame``'s parent."""
        model = self.model
        fr = model.frames[self._fid(frame)]
        chain = []
        j = fr.parentJoint
        while j > 1:
            chain.append(j)
            j = model.parents[j]
        world = {1: (base_R, base_p)}
        for j in reversed(chain):
            rp, pp = world[model.parents[j]]
            rl, pl = self._local(j, q_joints[model.joints[j].idx_q - 7])
            world[j] = (ca.mtimes(rp, rl), pp + ca.mtimes(rp, pl))
        return fr, world

    def stance_motion(self, base_R, base_p, q_joints, dq, ddq, stance: str):
        """Generalised velocity and acceleration (nv,) of a motion whose joints move with
        ``dq``, ``ddq`` while the frame ``stance`` stays still (a sole flat on the ground):
        the base's twist and acceleration follow from ``J_f v = 0`` and
        ``J_f a + Jdot_f v = 0`` (``J_f`` in ``LOCAL_WORLD_ALIGNED``; its base block is
        inverted in closed form).

        Why: the floating base is a free pose per sample with no derivative of its own; with
        the feet fixed, the joints' spline derivatives determine its motion.

        Args:
            base_R, base_p, q_joints: As :meth:`trace`.
            dq: Joint rates (N_J,) [rad/s].
            ddq: Joint accelerations (N_J,) [rad/s^2].
            stance: The frame held still.

        Returns:
            ``(v, a)`` (nv,) each, in Pinocchio's free-flyer convention (see :meth:`rnea`).
        """
        return self._stance_motion(base_R, base_p, q_joints, dq, ddq, stance)[:2]

    def _stance_motion(self, base_R, base_p, q_joints, dq, ddq, stance: str):
        """:meth:`stance_motion` and the stance frame's Jacobian (built once, reused)."""
        fr, world = self._world_chain(base_R, base_p, q_joints, stance)
        jac, p_f = self._chain_jacobian(fr, world)
        rj = world[fr.parentJoint][0]
        r = p_f - base_p

        def base_solve(x):  # J_fb^-1 x, J_fb = [[R, -[r]x R], [0, R]]
            return ca.vertcat(
                ca.mtimes(base_R.T, x[0:3] + ca.cross(r, x[3:6])), ca.mtimes(base_R.T, x[3:6])
            )

        v = ca.vertcat(base_solve(-ca.mtimes(jac[:, 6:], dq)), dq)
        zero = ca.SX.zeros(self.model.nv)
        _, vel, acc = self._body_motions(base_R, base_p, q_joints, v, zero, gravity=False)
        j = fr.parentJoint
        pl = ca.DM(fr.placement.translation)
        (vv, vw), (av, aw) = vel[j], acc[j]
        v_point = vv + ca.cross(vw, pl)  # classical: spatial at the point + omega x v
        drift_local = av + ca.cross(aw, pl) + ca.cross(vw, v_point)
        drift = ca.vertcat(ca.mtimes(rj, drift_local), ca.mtimes(rj, aw))
        a = ca.vertcat(base_solve(-ca.mtimes(jac[:, 6:], ddq) - drift), ddq)
        return v, a, jac

    def dynamic_torques(
        self, base_R, base_p, q_joints, dq, ddq, stance: str, frames: list[str],
        moment_weight: float = 10.0,
    ) -> tuple[ca.SX, ca.SX]:  # fmt: skip
        """Joint torques of a motion on fixed soles: ``tau = RNEA(q, v, a)`` with the base's
        motion from :meth:`stance_motion`, its six base rows carried by the contact wrenches
        of minimum weighted norm at ``frames`` (as :meth:`static_torques`, which is this at
        rest), ``tau_j - sum_i J_ij^T w_i``. The numeric twin: ``pinocchio.rnea`` and
        :func:`casretarget.robots.statics.split_wrenches`.

        Returns:
            ``(tau (N_J,), w (6 n_frames,))`` [N m], [N, N m] (world axes, about each frame's
            origin).
        """
        v, a, jac_stance = self._stance_motion(base_R, base_p, q_joints, dq, ddq, stance)
        tau = self.rnea(base_R, base_p, q_joints, v, a)
        return self._split(base_R, base_p, q_joints, tau, frames, moment_weight,
                           {stance: jac_stance})  # fmt: skip

    def _split(self, base_R, base_p, q_joints, tau, frames, moment_weight, known=None):
        """Minimum-norm contact wrenches carrying ``tau``'s base rows; the joint torques
        (``known``: frame Jacobians already built, by frame name)."""
        known = known or {}
        jac = [known[f] if f in known else self.frame_jacobian(base_R, base_p, q_joints, f)
               for f in frames]  # fmt: skip
        # min |D^-1/2 w| with D = diag(1, 1, 1, mw^-2, ..): moments cost mw times forces
        d = ca.DM(np.tile(np.r_[1, 1, 1, [moment_weight**-2.0] * 3], len(frames)))
        am = ca.horzcat(*[jc[:, 0:6].T for jc in jac])  # (6, 6 n)
        ad = am * ca.repmat(d.T, 6, 1)
        w = d * ca.mtimes(am.T, ca.solve(ca.mtimes(ad, am.T), tau[0:6]))
        out = tau[6:]
        for i, jc in enumerate(jac):
            out = out - ca.mtimes(jc[:, 6:].T, w[6 * i : 6 * i + 6])
        return out, w

    def _axis(self, j: int) -> np.ndarray:
        jm = self.model.joints[j]
        name = jm.shortname()
        if name.startswith("JointModelR") and name[-1] in _AXES:
            return _AXES[name[-1]]
        if name == "JointModelRevoluteUnaligned":
            return _unaligned_axis(jm)
        raise RobotError(
            f"static torque needs a revolute joint, {model_name(self.model, j)} is {name}"
        )

    def _subspace(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Motion subspace (linear, angular) of 1-DoF joint j in its own frame."""
        name = self.model.joints[j].shortname()
        if name.startswith("JointModelP"):
            axis = _AXES[name[-1]] if name[-1] in _AXES else _unaligned_axis(self.model.joints[j])
            return axis, np.zeros(3)
        return np.zeros(3), self._axis(j)

    def _body_motions(self, base_R, base_p, q_joints, v, a, gravity: bool):
        """Forward pass of RNEA: per joint (R, p) in parent, velocity and acceleration."""
        model = self.model
        ag = -np.asarray(model.gravity.linear) if gravity else np.zeros(3)
        vel = {0: (ca.SX.zeros(3), ca.SX.zeros(3))}
        acc = {0: (ca.DM(ag), ca.SX.zeros(3))}
        place = {1: (base_R, base_p)}
        a0v, a0w = _act_inv_motion(base_R, base_p, *acc[0])
        vel[1] = (v[0:3], v[3:6])
        acc[1] = (a0v + a[0:3], a0w + a[3:6])
        for j in range(2, model.njoints):
            par, k = model.parents[j], model.joints[j].idx_v
            R, p = self._local(j, q_joints[model.joints[j].idx_q - 7])
            place[j] = (R, p)
            sv, sw = (ca.DM(x) for x in self._subspace(j))
            pv, pw = _act_inv_motion(R, p, *vel[par])
            vj = (pv + sv * v[k], pw + sw * v[k])
            av, aw = _act_inv_motion(R, p, *acc[par])
            cv, cw = _cross_motion(vj[0], vj[1], sv * v[k], sw * v[k])
            vel[j], acc[j] = vj, (av + sv * a[k] + cv, aw + sw * a[k] + cw)
        return place, vel, acc

    def _body_forces(self, vel, acc) -> dict:
        """Per-body spatial force ``I a + v x* I v`` in its joint frame."""
        out = {}
        for j in range(1, self.model.njoints):
            iv = _inertia_times(self.model.inertias[j], *vel[j])
            ia = _inertia_times(self.model.inertias[j], *acc[j])
            cf, cn = _cross_force(vel[j][0], vel[j][1], *iv)
            out[j] = (ia[0] + cf, ia[1] + cn)
        return out

    def rnea(self, base_R, base_p, q_joints, v, a) -> ca.SX:
        """Generalised forces ``tau = M(q) a + C(q, v) v + g(q)`` (nv,), as ``pinocchio.rnea``.

        Args:
            base_R: Root rotation (3x3, world from base).
            base_p: Root position [m] (3,).
            q_joints: Actuated joint coordinates (N_J,) [rad or m].
            v: Generalised velocity (nv,): base linear [m/s] and angular [rad/s] velocity in
                the base frame (Pinocchio's free-flyer convention), then joint rates.
            a: Generalised acceleration (nv,), same convention.

        Returns:
            ``tau`` (nv,): base wrench (force [N], moment [N m]) in the base frame, then joint
            torques [N m] (forces [N] for prismatic joints).
        """
        model = self.model
        place, vel, acc = self._body_motions(base_R, base_p, q_joints, v, a, gravity=True)
        force = self._body_forces(vel, acc)
        tau = [ca.SX.zeros(1)] * model.nv
        for j in range(model.njoints - 1, 1, -1):
            sv, sw = self._subspace(j)
            f, n = force[j]
            tau[model.joints[j].idx_v] = ca.dot(ca.DM(sv), f) + ca.dot(ca.DM(sw), n)
            R, p = place[j]
            pf, pn = _act_force(R, p, f, n)
            par = model.parents[j]
            force[par] = (force[par][0] + pf, force[par][1] + pn)
        return ca.vertcat(force[1][0], force[1][1], *tau[6:])

    def centroidal(self, base_R, base_p, q_joints, v, a) -> tuple[ca.SX, ca.SX]:
        """Centroidal momentum and rate (``pinocchio.computeCentroidalMomentumTimeVariation``).

        Args: as :meth:`rnea`.

        Returns:
            ``(h_g, dh_g)``, each (6,): linear momentum [kg m/s] and angular momentum about the
            CoM [kg m^2/s] in world axes, and their time derivatives (no gravity).
        """
        model = self.model
        place, vel, acc = self._body_motions(base_R, base_p, q_joints, v, a, gravity=False)
        force = self._body_forces(vel, acc)
        mom = {j: _inertia_times(model.inertias[j], *vel[j]) for j in range(1, model.njoints)}
        for j in range(model.njoints - 1, 1, -1):  # sum subtrees into the root frame
            par = model.parents[j]
            R, p = place[j]
            for d in (mom, force):
                f, n = _act_force(R, p, d[j][0], d[j][1])
                d[par] = (d[par][0] + f, d[par][1] + n)
        _, com = self.trace(base_R, base_p, q_joints, [])
        out = []
        for f, n in (mom[1], force[1]):
            fw, nw = _act_force(base_R, base_p, f, n)  # world axes, about the world origin
            out.append(ca.vertcat(fw, nw - ca.cross(com, fw)))
        return out[0], out[1]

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
