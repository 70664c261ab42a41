"""What the plan asks of the robot: joint torques and sole wrenches by inverse dynamics.

For each sample of a trajectory, the whole-body inverse dynamics
``tau = RNEA(q, v, a)`` (Pinocchio; joint velocities and accelerations from the spline's
analytic derivatives, the base's from central differences of its poses) must be produced by
the joint torques and the two sole wrenches: the six floating-base rows are
``tau_b = J_lb^T w_l + J_rb^T w_r`` and the joint rows give
``tau_j = RNEA_j - J_lj^T w_l - J_rj^T w_r``. The split between the feet is the one of
minimum weighted norm (moments weighted ``moment_weight`` times forces:
:func:`casretarget.robots.statics.split_wrenches`), as the quasi-static gravity feed-forward
has always used; with ``v = a = 0`` both are the same.

From the wrenches come the planned centre of pressure of each sole and of the whole support
(where the horizontal moment about a ground point vanishes): what the MuJoCo check compares
with the simulated one (:mod:`casretarget.check.simulate`: ``cop_prediction_rmse_m``,
``torque_prediction_rmse_nm``), and what the servos get as feed-forward
(``simulation.feedforward``: ``inverse_dynamics``, ``gravity`` or ``none``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from casretarget.base.errors import ConfigError, DataError, unknown_name
from casretarget.base.trajectory import Trajectory
from casretarget.config.settings import FEEDFORWARD_MODES
from casretarget.robots.model import Robot
from casretarget.robots.statics import split_wrenches


@dataclass
class Feedforward:
    """Planned torques and sole wrenches per sample.

    Attributes:
        time: Sample times (N_T,) [s].
        torques: Joint torques (N_T, N_J) in robot joint order [N m].
        wrenches: Sole wrenches (N_T, 2, 6), ``[f (N), m (N m)]`` in world axes about each
            sole frame's origin, left then right.
        sole_pos: Sole frame origins (N_T, 2, 3) [m].
        cop: Planned centre of pressure of the whole support on the ground (N_T, 2) [m]
            (NaN where the total normal force is not positive).
        foot_cop: Planned centre of pressure of each sole (N_T, 2, 2) [m] (NaN where that
            sole's normal force is not positive).
    """

    time: np.ndarray
    torques: np.ndarray
    wrenches: np.ndarray
    sole_pos: np.ndarray
    cop: np.ndarray
    foot_cop: np.ndarray


def check_mode(mode: str, where: str = "simulation.feedforward") -> str:
    """``mode`` if it is one of :data:`FEEDFORWARD_MODES`, else a ConfigError listing them."""
    if mode not in FEEDFORWARD_MODES:
        raise ConfigError(unknown_name(where, mode, FEEDFORWARD_MODES))
    return mode


def joint_columns(robot: Robot, trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Trajectory column of each robot joint (-1: not in the trajectory) and the mask of
    those present.

    Raises:
        DataError: The trajectory names joints the robot does not have.
    """
    unknown = [n for n in trajectory.joint_names if n not in robot.joint_names]
    if unknown:
        raise DataError(
            f"trajectory joints {unknown} are not joints of robot {robot.name} "
            f"(valid: {', '.join(robot.joint_names)})"
        )
    names = trajectory.joint_names
    idx = np.array([names.index(n) if n in names else -1 for n in robot.joint_names])
    return idx, idx >= 0


def configurations(robot: Robot, trajectory: Trajectory) -> np.ndarray:
    """Pinocchio configurations (N_T, nq); robot joints the trajectory lacks at standing."""
    idx, have = joint_columns(robot, trajectory)
    q = np.tile(robot.standing, (trajectory.n_frames, 1))
    q[:, :3] = trajectory.base_pos
    q[:, 3:7] = [b / np.linalg.norm(b) for b in trajectory.base_quat]  # row by row: bit-exact
    q[:, 7:][:, have] = trajectory.joints[:, idx[have]]
    return q


def velocities(robot: Robot, trajectory: Trajectory, q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Generalized velocities and accelerations (N_T, nv) of the sampled trajectory.

    Joints from the spline's derivatives when there is one (else finite differences), the
    base from central differences of the poses in Pinocchio's local convention
    (``pin.difference``); one-sided at the ends. A single sample is at rest.
    """
    n, nv = len(q), robot.model.nv
    v, a = np.zeros((n, nv)), np.zeros((n, nv))
    if n < 2:
        return v, a
    t = trajectory.time
    for k in range(n):
        i, j = max(k - 1, 0), min(k + 1, n - 1)
        v[k, :6] = pin.difference(robot.model, q[i], q[j])[:6] / (t[j] - t[i])
    a[:, :6] = np.gradient(v[:, :6], t, axis=0)
    idx, have = joint_columns(robot, trajectory)
    v[:, 6:][:, have] = trajectory.joints_at(t, 1)[:, idx[have]]
    if trajectory.spline is not None and trajectory.coefficients is not None:
        a[:, 6:][:, have] = trajectory.joints_at(t, 2)[:, idx[have]]
    else:
        a[:, 6:] = np.gradient(v[:, 6:], t, axis=0)
    return v, a


def centre_of_pressure(wrenches: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total and per-sole CoP on the ground plane z = 0 of wrenches about ``pos``.

    Args:
        wrenches: (..., 2, 6) ``[f, m]`` about the sole origins, world axes.
        pos: (..., 2, 3) sole origins [m].

    Returns:
        ``(cop (..., 2), foot_cop (..., 2, 2))`` [m]; NaN where the normal force is <= 0.
    """
    f, m = wrenches[..., :3], wrenches[..., 3:]
    moment = np.cross(pos, f) + m  # about the world origin
    fz = f[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        foot = np.stack([-moment[..., 1] / fz, moment[..., 0] / fz], -1)
        total = moment.sum(-2)
        fz_t = fz.sum(-1)
        cop = np.stack([-total[..., 1] / fz_t, total[..., 0] / fz_t], -1)
    foot[fz <= 0] = np.nan
    cop[fz_t <= 0] = np.nan
    return cop, foot


def plan_feedforward(
    robot: Robot, trajectory: Trajectory, mode: str = "inverse_dynamics", moment_weight=10.0
) -> Feedforward:
    """Torques and sole wrenches of ``trajectory`` (see the module docstring).

    Args:
        robot: The robot.
        trajectory: Base pose + joints per sample (joints matched by name).
        mode: ``inverse_dynamics`` (RNEA with the motion's velocities and accelerations) or
            ``gravity`` (the same with ``v = a = 0``: the quasi-static torques); ``none``
            returns zero torques and the inverse-dynamics wrenches.
        moment_weight: Weight of the sole moments against the forces in the split [m^-1].
    """
    check_mode(mode)
    model, data = robot.model, robot.model.createData()
    q = configurations(robot, trajectory)
    v, a = velocities(robot, trajectory, q) if mode != "gravity" else (None, None)
    n = len(q)
    torques, wrenches, pos = np.zeros((n, robot.n_joints)), np.zeros((n, 2, 6)), np.zeros((n, 2, 3))
    for k in range(n):
        if mode == "gravity":  # g(q) = RNEA(q, 0, 0), by Pinocchio's own routine
            tau = pin.computeGeneralizedGravity(model, data, q[k])
        else:
            assert v is not None and a is not None
            tau = pin.rnea(model, data, q[k], v[k], a[k])
        pin.updateFramePlacements(model, data)
        torques[k], wrenches[k], pos[k] = split_wrenches(robot, data, q[k], tau, moment_weight)
    if mode == "none":
        torques[:] = 0.0
    cop, foot = centre_of_pressure(wrenches, pos)
    return Feedforward(np.asarray(trajectory.time, float), torques, wrenches, pos, cop, foot)


__all__ = [
    "FEEDFORWARD_MODES",
    "Feedforward",
    "centre_of_pressure",
    "check_mode",
    "joint_columns",
    "plan_feedforward",
]
