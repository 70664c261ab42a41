"""Automatic slow-down: the smallest time scaling at which a mapped motion is dynamically feasible.

Slowing a motion down by a factor ``s`` (``q_s(t) = q(t / s)``) divides every velocity by
``s`` and every acceleration (joint and base, including the velocity-product terms) by
``s^2``. So, with ``tau_1`` the inverse-dynamics torques and ``dh_1`` the rate of centroidal
momentum at ``s = 1``:

* joint speeds: ``|q_dot| / s``;
* torques of joints whose subtree holds no foot (waist, arms, head; their torque is exact
  without knowing the contact forces): ``tau(s) = g + (tau_1 - g) / s^2``;
* the zero-moment point on the ground, from the total contact wrench
  ``f = dL_1 / s^2 - m g`` and its moment about the CoM ``n = dK_1 / s^2``:
  ``p_x = c_x - (n_y + c_z f_x) / f_z``, ``p_y = c_y + (n_x - c_z f_y) / f_z``.

Criteria (the limits the constrained smoothing enforces, applied to the measured motion so
that the constraints need not distort it): joint speeds within ``velocity_ratio`` of their
limits; the dynamic part of the foot-free torques within the headroom the static torque
leaves (``torque_ratio`` x effort - |g|, at least :data:`MIN_HEADROOM_RATIO` x effort); the
ZMP within ``com_margin_m - zmp_margin_m`` of the CoM projection, so that with the CoM
``com_margin_m`` inside the support (the smoothing's balance constraint) the ZMP stays
``zmp_margin_m`` inside. Measured (G1, OpenCap squat at real speed, 2.42 s): the largest
ZMP-CoM offset is 14.6 cm at s = 1, 3.1 cm at 2, 1.4 cm at 3 (it falls as 1/s^2).

The motion is the measured one, smoothed by the problem's B-spline basis (least squares,
analytic joint derivatives). The floating base follows the measured pelvis scaled to the
robot (:func:`~casretarget.robots.joint_map.pelvis_base`; derivatives by central
differences of the smoothed pose); without a measured pelvis, the left sole is held at its
standing pose (the NLP's gauge): ``J_sole v = 0``, ``J_sole a + J_dot_sole v = 0``. (Holding
the sole with the measured ankle angles swings the whole body about the foot: on the same
squat it gave ZMP offsets of tens of centimetres.) The factor is scanned upward from 1 on a
grid of ``step`` (default 0.05).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.robots.model import Robot, contact_free_joints

GRAVITY = 9.81  # [m/s^2]
# Least torque headroom left to the dynamics where the static torque is already near or over
# the limit (the smoothing must lower it anyway; without a floor no factor could pass) [-].
MIN_HEADROOM_RATIO = 0.1


@dataclass
class SlowdownChoice:
    """The factor chosen by :func:`automatic_slowdown`.

    Attributes:
        factor: Time scaling used (>= 1) [-].
        feasible: Whether every criterion holds at ``factor`` (False: capped at the maximum).
        limiting: The criterion that decided the factor (``joint_velocity:<joint>``,
            ``torque:<joint>``, ``zmp``, or ``none`` when 1 already works).
        required: Smallest grid factor per criterion (``joint_velocity``, ``torque``,
            ``zmp``) [-]; NaN where no grid factor satisfies it.
        max_zmp_offset_m: Largest ZMP distance from the CoM projection at ``factor`` [m].
    """

    factor: float
    feasible: bool
    limiting: str
    required: dict = field(default_factory=dict)
    max_zmp_offset_m: float = float("nan")

    def to_dict(self) -> dict:
        """For ``report.json`` → ``input.slowdown_auto``."""
        return {
            "factor": self.factor,
            "feasible": self.feasible,
            "limiting": self.limiting,
            "required": dict(self.required),
            "max_zmp_offset_m": self.max_zmp_offset_m,
        }


@dataclass
class _Dynamics:
    """Per-sample quantities of the motion at unit speed."""

    qdot: np.ndarray  # (N, N_J) [rad/s]
    tau_g: np.ndarray  # (N, N_J) gravity torques [N m]
    tau_1: np.ndarray  # (N, N_J) inverse-dynamics torques at s = 1 [N m]
    com: np.ndarray  # (N, 3) [m]
    dh_1: np.ndarray  # (N, 6) rate of centroidal momentum at s = 1
    mass: float  # [kg]


def _joint_splines(
    time: np.ndarray, joints: np.ndarray, weights: np.ndarray, n_basis: int, rest: bool = False
):
    spline = UniformCubicBSpline(float(time[0]), float(time[-1]), n_basis)
    coef = spline.fit(time, joints, weights=np.where(weights > 0, 1.0, 0.0), rest_at_ends=rest)
    return [spline.evaluate(coef, time, d) for d in (0, 1, 2)]


def _anchored_state(robot: Robot, data, qj, vj, aj, sole_id: int, sole_st: pin.SE3):
    """Configuration, velocity, acceleration with the left sole fixed at its standing pose."""
    model = robot.model
    q = np.concatenate([[0, 0, 0, 0, 0, 0, 1.0], qj])
    pin.framesForwardKinematics(model, data, q)
    base = sole_st * data.oMf[sole_id].inverse()  # world <- base
    q[:3], q[3:7] = base.translation, pin.Quaternion(base.rotation).coeffs()
    jac = pin.computeFrameJacobian(model, data, q, sole_id, pin.LOCAL)
    jb, jj = jac[:, :6], jac[:, 6:]
    v = np.concatenate([-np.linalg.solve(jb, jj @ vj), vj])
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    drift = pin.getFrameAcceleration(model, data, sole_id, pin.LOCAL).vector
    a = np.concatenate([-np.linalg.solve(jb, jj @ aj + drift), aj])
    return q, v, a


def _base_states(time: np.ndarray, base: np.ndarray, n_basis: int, rest: bool = False):
    """Smoothed base pose (N, 7) and its Pinocchio velocity/acceleration (N, 6) each."""
    spline = UniformCubicBSpline(float(time[0]), float(time[-1]), n_basis)
    coef = spline.fit(time, base, rest_at_ends=rest)
    pose, rate = spline.evaluate(coef, time), spline.evaluate(coef, time, 1)
    rot = Rotation.from_euler("xyz", pose[:, 3:]).as_matrix()
    n = len(time)
    v = np.zeros((n, 6))
    for k in range(n):
        k0, k1 = max(k - 1, 0), min(k + 1, n - 1)
        v[k, :3] = rot[k].T @ rate[k, :3]  # free-flyer velocity is in the base frame
        v[k, 3:] = pin.log3(rot[k0].T @ rot[k1]) / (time[k1] - time[k0])
    a = np.gradient(v, time, axis=0)  # free-flyer: a = d/dt of the local-frame velocity
    quat = Rotation.from_matrix(rot).as_quat()
    return np.hstack([pose[:, :3], quat]), v, a


def _dynamics(
    robot: Robot, time, joints, weights, n_basis: int, base=None, rest: bool = False
) -> _Dynamics:
    model, data = robot.model, robot.model.createData()
    qj, vj, aj = _joint_splines(time, joints, weights, n_basis, rest)
    qj = np.clip(qj, robot.q_min, robot.q_max)
    if base is not None:
        pose, vb, ab = _base_states(time, base, n_basis, rest)
    sole_id = robot.frame_id(robot.soles["left"].frame)
    pin.framesForwardKinematics(model, data, robot.standing)
    sole_st = data.oMf[sole_id].copy()
    n, nj = qj.shape
    out = _Dynamics(
        vj, np.zeros((n, nj)), np.zeros((n, nj)), np.zeros((n, 3)), np.zeros((n, 6)), 0.0
    )
    for k in range(n):
        if base is None:
            q, v, a = _anchored_state(robot, data, qj[k], vj[k], aj[k], sole_id, sole_st)
        else:
            q = np.concatenate([pose[k], qj[k]])
            v, a = np.concatenate([vb[k], vj[k]]), np.concatenate([ab[k], aj[k]])
        out.tau_g[k] = pin.computeGeneralizedGravity(model, data, q)[6:]
        out.tau_1[k] = pin.rnea(model, data, q, v, a)[6:]
        pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
        out.dh_1[k] = data.dhg.vector
        out.com[k] = pin.centerOfMass(model, data, q)
    out.mass = float(sum(model.inertias[j].mass for j in range(model.njoints)))
    return out


def zmp(dyn: _Dynamics, s: float) -> np.ndarray:
    """Zero-moment point on the ground (N, 2) [m] at time scaling ``s``."""
    f = dyn.dh_1[:, :3] / s**2 + np.array([0.0, 0.0, dyn.mass * GRAVITY])
    n = dyn.dh_1[:, 3:] / s**2
    c = dyn.com
    fz = np.where(np.abs(f[:, 2]) > 1e-9, f[:, 2], np.nan)
    px = c[:, 0] - (n[:, 1] + c[:, 2] * f[:, 0]) / fz
    py = c[:, 1] + (n[:, 0] - c[:, 2] * f[:, 1]) / fz
    return np.stack([px, py], axis=1)


def zmp_offset(dyn: _Dynamics, s: float) -> np.ndarray:
    """Distance of the ZMP from the CoM's ground projection (N,) [m] at time scaling ``s``."""
    return np.linalg.norm(zmp(dyn, s) - dyn.com[:, :2], axis=1)


def automatic_slowdown(
    robot: Robot,
    time: np.ndarray,
    joints: np.ndarray,
    weights: np.ndarray,
    n_basis: int,
    base: np.ndarray | None = None,
    velocity_ratio: float = 0.9,
    torque_ratio: float = 0.9,
    com_margin_m: float = 0.02,
    zmp_margin_m: float = 0.005,
    step: float = 0.05,
    max_factor: float = 4.0,
    rest_at_ends: bool = False,
) -> SlowdownChoice:
    """Smallest factor ``s >= 1`` (on a grid of ``step``) at which the motion is feasible.

    Args:
        robot: The robot.
        time: Sample times of the mapped motion at unit speed (N,) [s].
        joints: Mapped joint targets (N, N_J) [rad] (NaN = missing).
        weights: Tracking weights (N, N_J); 0 = missing sample.
        n_basis: B-spline basis size of the problem (used for the smoothing fit).
        base: Measured base ``[x y z roll pitch yaw]`` (N, 6) [m, rad], e.g. from
            :func:`~casretarget.robots.joint_map.pelvis_base`; ``None``: left sole held.
        velocity_ratio: Allowed fraction of the joint speed limits [-].
        torque_ratio: Allowed fraction of the effort limits (foot-free joints) [-].
        com_margin_m: CoM margin inside the support that the smoothing enforces [m].
        zmp_margin_m: ZMP margin inside the support wanted on top of it [m].
        step: Grid step of the factor [-].
        max_factor: Largest factor tried [-].
        rest_at_ends: Fit the splines with zero velocity and acceleration at the ends, as
            the smoothing's :class:`~casretarget.smoothing.constraints.RestAtEnds` makes the
            plan start and end. Why: a free least-squares fit has its largest accelerations
            at the two end samples (an end effect of the fit, not of the motion): on
            g1_squat_video the ZMP offset at s = 2 was 1.72 m at sample 0 against 0.09 m at
            the 95th percentile; with the ends at rest the largest is mid-motion (sample 50
            of 150) and falls as 1 / s^2 (0.56 m at s = 1, 0.027 m at s = 4).

    Returns:
        The :class:`SlowdownChoice`.
    """
    dyn = _dynamics(robot, np.asarray(time, float), joints, weights, n_basis, base, rest_at_ends)
    grid = 1.0 + step * np.arange(int(round((max_factor - 1.0) / step)) + 1)
    free = np.isin(robot.joint_names, contact_free_joints(robot))
    headroom = np.maximum(
        torque_ratio * robot.effort_max - np.abs(dyn.tau_g), MIN_HEADROOM_RATIO * robot.effort_max
    )[:, free]
    tau_dyn = np.abs(dyn.tau_1 - dyn.tau_g)[:, free]
    allowed_offset = max(com_margin_m - zmp_margin_m, 0.0)
    ok: dict[str, list[bool]] = {"joint_velocity": [], "torque": [], "zmp": []}
    for s in grid:
        ok["joint_velocity"].append(
            bool(np.all(np.abs(dyn.qdot) / s <= velocity_ratio * robot.v_max + 1e-12))
        )
        ok["torque"].append(bool(np.all(tau_dyn / s**2 <= headroom + 1e-9)))
        ok["zmp"].append(bool(np.all(zmp_offset(dyn, s) <= allowed_offset + 1e-12)))
    return _choose(grid, ok, dyn, robot)


def _choose(grid, ok: dict, dyn: _Dynamics, robot: Robot) -> SlowdownChoice:
    required = {
        k: round(float(grid[np.argmax(v)]), 6) if any(v) else float("nan") for k, v in ok.items()
    }
    both = np.logical_and.reduce([np.array(v) for v in ok.values()])
    feasible = bool(both.any())
    s = round(float(grid[np.argmax(both)] if feasible else grid[-1]), 6)
    limiting = "none"
    if s > grid[0] or not feasible:
        k = max(required, key=lambda key: np.inf if np.isnan(required[key]) else required[key])
        limiting = k
        if k == "joint_velocity":
            ratio = np.nanmax(np.abs(dyn.qdot), axis=0) / robot.v_max
            limiting += ":" + robot.joint_names[int(np.argmax(ratio))]
    offset = float(np.nanmax(zmp_offset(dyn, s)))
    return SlowdownChoice(s, feasible, limiting, required, offset)
