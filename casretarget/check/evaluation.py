"""Constraint residuals of a trajectory, recomputed with numeric Pinocchio.

Nothing here reads solver output: the report's ``max_violation`` and the residual time series
come from the output trajectory alone, so they check the solver rather than repeat it.
:func:`sample_trajectory` computes the numeric kinematics once; each constraint term
(:mod:`casretarget.smoothing.constraints`) turns them into its residual columns
(:meth:`~casretarget.smoothing.constraints.ConstraintTerm.measure`) and its ``max_violation``
entries, so a new term brings its own columns.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pinocchio as pin

from casretarget.base.geometry import convex_hull
from casretarget.base.trajectory import Trajectory
from casretarget.check.feedforward import velocities
from casretarget.robots.model import SIDES, Robot, contact_free_joints
from casretarget.robots.statics import sole_jacobians, split_wrenches
from casretarget.smoothing.constraints import Samples, build_terms

# Column order of residuals.csv and key order of max_violation as written before the terms
# measured themselves (file and report stability); columns of newer terms follow these.
COLUMN_ORDER = (
    *(f"{k}_{s}" for s in SIDES for k in ("foot_tilt", "foot_height", "foot_slip", "foot_yaw")),
    "static_torque_ratio",
    "com_margin",
    "zmp_margin",
    "joint_limit_margin",
    "joint_velocity_margin",
)
VIOLATION_ORDER = (
    "joint_limit_rad",
    "joint_velocity_rad_s",
    "foot_tilt_rad",
    "foot_height_m",
    "foot_slip_m",
    "com_outside_support_m",
    "foot_yaw_rad",
    "com_min_margin_m",
    "static_torque_ratio",
    "zmp_outside_support_m",
    "zmp_min_margin_m",
    "zmp_undefined_samples",
)
# max_violation entries that are not largest violations: a flat table that prefixes every
# entry with ``max_`` (peers.csv, solvers.csv) also gets them under these names.
NAMED_COLUMNS = {
    "com_min_margin_m": "min_com_margin_m",
    "zmp_min_margin_m": "min_zmp_margin_m",
    "zmp_undefined_samples": "zmp_undefined_samples",
}


def ordered(d: dict, order: tuple[str, ...]) -> dict:
    """``d`` with the keys starting with an entry of ``order`` first, in that order."""

    def rank(k: str) -> int:
        return next((i for i, o in enumerate(order) if k.startswith(o)), len(order))

    return {k: d[k] for k in sorted(d, key=rank)}


def sample_trajectory(robot: Robot, traj: Trajectory) -> Samples:
    """Numeric kinematics of every sample: sole placements, CoM, support hull, gravity, the
    quasi-static and the inverse-dynamics torques and sole wrenches."""
    model, data = robot.model, robot.model.createData()
    fids = {s: robot.frame_id(robot.soles[s].frame) for s in SIDES}
    qs = traj.configurations()
    qs[:, 3:7] /= np.linalg.norm(qs[:, 3:7], axis=1, keepdims=True)
    n = len(qs)
    rot = {s: np.zeros((n, 3, 3)) for s in SIDES}
    pos = {s: np.zeros((n, 3)) for s in SIDES}
    coms, hulls = np.zeros((n, 3)), []
    support, dynamic = np.zeros((n, robot.n_joints)), np.zeros((n, robot.n_joints))
    wrenches, static_wrenches = np.zeros((n, 2, 6)), np.zeros((n, 2, 6))
    need_gravity = bool(contact_free_joints(robot))
    gravity = np.zeros((n, model.nv if need_gravity else 0))
    vel, acc = velocities(robot, traj, qs)
    for k, q in enumerate(qs):
        pin.framesForwardKinematics(model, data, q)
        coms[k] = pin.centerOfMass(model, data, q)
        g = pin.computeGeneralizedGravity(model, data, q)
        if need_gravity:
            gravity[k] = g
        jac = sole_jacobians(robot, data, q)
        support[k], static_wrenches[k], _ = split_wrenches(robot, data, q, g, 10.0, jac)
        tau = pin.rnea(model, data, q, vel[k], acc[k])
        dynamic[k], wrenches[k], _ = split_wrenches(robot, data, q, tau, 10.0, jac)
        corners = []
        for s in SIDES:
            m = data.oMf[fids[s]]
            rot[s][k], pos[s][k] = m.rotation, m.translation
            corners.append((m.rotation @ robot.soles[s].corners().T).T[:, :2] + m.translation[:2])
        hulls.append(convex_hull(np.vstack(corners)))
    qj = traj.joints
    v = traj.joints_at(traj.time, 1) if traj.n_frames > 1 else np.zeros_like(qj)
    if traj.spline is not None and traj.coefficients is not None:
        a = traj.joints_at(traj.time, 2)
    elif traj.n_frames > 2:  # a sampled motion (a peer's): by finite differences
        a = np.gradient(v, traj.time, axis=0)
    else:
        a = np.zeros_like(qj)
    return Samples(
        robot, np.asarray(traj.time), rot, pos, coms, hulls, gravity, qj, v, support, a,
        np.asarray(traj.base_pos, float), np.asarray(traj.base_quat, float), dynamic,
        wrenches, static_wrenches,
    )  # fmt: skip


def residual_series(robot: Robot, traj: Trajectory) -> pd.DataFrame:
    """Per-sample residuals of a trajectory: ``time`` and every registered term's columns.

    Columns (see each term's ``measure``): per side ``foot_tilt_<side>_rad`` (angle between
    sole z axis and vertical), ``foot_height_<side>_m`` (sole centre height),
    ``foot_slip_<side>_m`` (horizontal distance of the sole centre from its first sample),
    ``foot_yaw_<side>_rad`` (yaw change from the first sample); ``static_torque_ratio``
    (largest gravity torque / effort limit of the contact-free joints), ``com_margin_m``
    (signed distance of the CoM ground projection to the convex hull of both sole
    rectangles, positive inside), ``zmp_margin_m`` (cart-table ZMP from central differences
    of the CoM, signed distance to the support hull; NaN at the end samples),
    ``joint_limit_margin_rad`` (smallest distance to a position limit, negative outside) and
    ``joint_velocity_margin_rad_s`` (smallest distance to a velocity limit).
    """
    samples = sample_trajectory(robot, traj)
    cols: dict = {}
    for term in build_terms(robot):
        cols.update(term.measure(samples))
    return pd.DataFrame({"time": traj.time, **ordered(cols, COLUMN_ORDER)})


def max_violation(robot: Robot, traj: Trajectory, res: pd.DataFrame | None = None) -> dict:
    """The report's ``max_violation`` block (recomputed from the trajectory).

    Returns:
        ``joint_limit_rad``, ``joint_velocity_rad_s`` (excess beyond the limits, 0 if none),
        ``foot_tilt_rad``, ``foot_height_m``, ``foot_slip_m`` (largest over both feet and all
        samples), ``com_outside_support_m`` (largest distance of the CoM projection outside
        the support polygon, 0 if always inside), plus ``foot_yaw_rad``,
        ``com_min_margin_m`` (signed minimum), ``static_torque_ratio``,
        ``zmp_outside_support_m``, ``zmp_min_margin_m`` (over the samples where the ZMP is
        defined; None if none is) and ``zmp_undefined_samples`` (samples whose vertical
        support force is too small for a ZMP; see each term's ``violation``).
    """
    res = residual_series(robot, traj) if res is None else res
    out: dict = {}
    for term in build_terms(robot):
        out.update(term.violation(res))
    return ordered(out, VIOLATION_ORDER)


def violation_columns(mv: dict) -> dict:
    """``max_violation`` as flat table columns: every entry as ``max_<key>`` (the columns of
    earlier tables; ``max_zmp_undefined_samples`` excepted, it is new) plus the signed minima
    and counts under names that say what they are (:data:`NAMED_COLUMNS`:
    ``min_com_margin_m``, ``min_zmp_margin_m``, ``zmp_undefined_samples``)."""
    out = {f"max_{k}": v for k, v in mv.items() if k != "zmp_undefined_samples"}
    out.update({name: mv[k] for k, name in NAMED_COLUMNS.items() if k in mv})
    return out
