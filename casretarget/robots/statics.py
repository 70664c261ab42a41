"""Quasi-static contact statics: the sole wrenches that carry the robot, numerically.

The floating base is unactuated, so the six base rows of any generalized force ``tau`` must
come from the contacts: ``tau_b = sum_i J_ib^T w_i``. With two soles the split is not unique;
the one used everywhere in casretarget (the MuJoCo check's feed-forward, the plan's
inverse dynamics, the ``leg_torque`` constraint and its measure) is the split of minimum
weighted norm, moments weighted ``moment_weight`` times forces. Its symbolic twin is
:meth:`casretarget.robots.symbolic.SymbolicKinematics.static_torques` (equal to 1e-11).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from casretarget.robots.model import SIDES, Robot


def sole_jacobians(robot: Robot, data, q: np.ndarray) -> list[np.ndarray]:
    """Frame Jacobians (6, nv) of both soles, ``LOCAL_WORLD_ALIGNED`` (frame placements of
    ``data`` updated for ``q``)."""
    fids = [robot.frame_id(robot.soles[s].frame) for s in SIDES]
    return [pin.computeFrameJacobian(robot.model, data, q, f, pin.LOCAL_WORLD_ALIGNED)
            for f in fids]  # fmt: skip


def split_wrenches(
    robot: Robot, data, q: np.ndarray, tau: np.ndarray, moment_weight: float,
    jacobians: list[np.ndarray] | None = None,
):  # fmt: skip
    """Sole wrenches of minimum weighted norm producing the base rows of ``tau``.

    Args:
        robot: The robot.
        data: Pinocchio data (its frame placements are updated for ``q``).
        q: Configuration (nq,).
        tau: Generalized force to carry (nv,), e.g. ``g(q)`` or ``RNEA(q, v, a)``.
        moment_weight: Weight of the sole moments against the forces [m^-1].
        jacobians: :func:`sole_jacobians` at ``q`` if already computed (``data``'s frame
            placements then current).

    Returns:
        ``(joint torques (N_J,), wrenches (2, 6) [f, m] in world axes about each sole frame
        origin, sole origins (2, 3))``.
    """
    fids = [robot.frame_id(robot.soles[s].frame) for s in SIDES]
    jac = jacobians if jacobians is not None else sole_jacobians(robot, data, q)
    d_inv = np.diag(1.0 / np.r_[1, 1, 1, [moment_weight] * 3, 1, 1, 1, [moment_weight] * 3])
    a = np.hstack([j[:, :6].T for j in jac]) @ d_inv
    w = d_inv @ np.linalg.lstsq(a, tau[:6], rcond=None)[0]
    tau_j = tau[6:] - jac[0][:, 6:].T @ w[:6] - jac[1][:, 6:].T @ w[6:]
    pos = np.array([data.oMf[f].translation for f in fids])
    return tau_j, w.reshape(2, 6), pos


def static_joint_torques(robot: Robot, q: np.ndarray, moment_weight: float = 10.0) -> np.ndarray:
    """Joint torques (N_J,) holding configuration ``q`` on both soles against gravity [N m]."""
    data = robot.model.createData()
    g = pin.computeGeneralizedGravity(robot.model, data, q)
    return split_wrenches(robot, data, q, g, moment_weight)[0]


__all__ = ["sole_jacobians", "split_wrenches", "static_joint_torques"]
