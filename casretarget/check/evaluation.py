"""Constraint residuals of a trajectory, recomputed with numeric Pinocchio.

Nothing here reads solver output: the report's ``max_violation`` and the residual time series
come from the output trajectory alone, so they check the solver rather than repeat it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pinocchio as pin

from casretarget.base.geometry import convex_hull, polygon_margin
from casretarget.base.trajectory import Trajectory
from casretarget.robots.model import SIDES, Robot
from casretarget.smoothing.constraints import contact_free_joints


def residual_series(robot: Robot, traj: Trajectory) -> pd.DataFrame:
    """Per-sample residuals of a trajectory.

    Columns: ``time``; per side ``foot_tilt_<side>_rad`` (angle between sole z axis and
    vertical), ``foot_height_<side>_m`` (sole centre height), ``foot_slip_<side>_m``
    (horizontal distance of the sole centre from its first sample), ``foot_yaw_<side>_rad``
    (yaw change from the first sample); ``com_margin_m`` (signed distance of the CoM ground
    projection to the convex hull of both sole rectangles, positive inside),
    ``joint_limit_margin_rad`` (smallest distance to a position limit, negative outside) and
    ``joint_velocity_margin_rad_s`` (smallest distance to a velocity limit) and
    ``static_torque_ratio`` (largest gravity torque / effort limit of the contact-free joints),
    ``zmp_margin_m`` (cart-table ZMP from central differences of the CoM, signed distance to
    the support hull; NaN at the end samples).
    """
    model, data = robot.model, robot.model.createData()
    fids = {s: robot.frame_id(robot.soles[s].frame) for s in SIDES}
    qs = traj.configurations()
    n = len(qs)
    out = {"time": traj.time}
    cols = {
        f"{k}_{s}_{u}": np.zeros(n)
        for s in SIDES
        for k, u in (
            ("foot_tilt", "rad"),
            ("foot_height", "m"),
            ("foot_slip", "m"),
            ("foot_yaw", "rad"),
        )
    }
    com_margin = np.zeros(n)
    coms = np.zeros((n, 3))
    hulls = []
    static_torque_ratio = np.zeros(n)
    free = [model.joints[model.getJointId(j)].idx_v for j in contact_free_joints(robot)]
    free_lim = robot.effort_max[[v - 6 for v in free]]
    first = {}
    for k, q in enumerate(qs):
        q = q.copy()
        q[3:7] /= np.linalg.norm(q[3:7])
        pin.framesForwardKinematics(model, data, q)
        com = pin.centerOfMass(model, data, q)
        if free:
            g = pin.computeGeneralizedGravity(model, data, q)
            static_torque_ratio[k] = np.max(np.abs(g[free]) / free_lim)
        corners = []
        for s in SIDES:
            m = data.oMf[fids[s]]
            r, p = m.rotation, m.translation
            yaw = np.arctan2(r[1, 0], r[0, 0])
            if k == 0:
                first[s] = (p.copy(), yaw)
            cols[f"foot_tilt_{s}_rad"][k] = np.arccos(np.clip(r[2, 2], -1, 1))
            cols[f"foot_height_{s}_m"][k] = p[2]
            cols[f"foot_slip_{s}_m"][k] = np.linalg.norm(p[:2] - first[s][0][:2])
            cols[f"foot_yaw_{s}_rad"][k] = np.angle(np.exp(1j * (yaw - first[s][1])))
            corners.append((r @ robot.soles[s].corners().T).T[:, :2] + p[:2])
        hulls.append(convex_hull(np.vstack(corners)))
        coms[k] = com
        com_margin[k] = polygon_margin(com[:2], hulls[-1])
    out.update(cols)
    out["static_torque_ratio"] = static_torque_ratio
    out["com_margin_m"] = com_margin
    zmp_margin = np.full(n, np.nan)
    if n >= 3:
        dt = np.diff(traj.time)
        acc = np.zeros_like(coms)
        acc[1:-1] = (coms[2:] - 2 * coms[1:-1] + coms[:-2]) / (dt[1:, None] * dt[:-1, None])
        zmp = coms[:, :2] - coms[:, 2:3] * acc[:, :2] / (acc[:, 2:3] + 9.81)
        for k in range(1, n - 1):
            zmp_margin[k] = polygon_margin(zmp[k], hulls[k])
    out["zmp_margin_m"] = zmp_margin
    qj = traj.joints
    out["joint_limit_margin_rad"] = np.min(np.minimum(qj - robot.q_min, robot.q_max - qj), axis=1)
    v = traj.joints_at(traj.time, 1) if traj.n_frames > 1 else np.zeros_like(qj)
    out["joint_velocity_margin_rad_s"] = np.min(robot.v_max - np.abs(v), axis=1)
    return pd.DataFrame(out)


def max_violation(robot: Robot, traj: Trajectory, res: pd.DataFrame | None = None) -> dict:
    """The report's ``max_violation`` block (recomputed from the trajectory).

    Returns:
        ``joint_limit_rad``, ``joint_velocity_rad_s`` (excess beyond the limits, 0 if none),
        ``foot_tilt_rad``, ``foot_height_m``, ``foot_slip_m`` (largest over both feet and all
        samples), ``com_outside_support_m`` (largest distance of the CoM projection outside
        the support polygon, 0 if always inside), plus ``foot_yaw_rad`` and
        ``com_min_margin_m``.
    """
    res = residual_series(robot, traj) if res is None else res

    def worst(prefix: str) -> float:
        return float(np.max([np.abs(res[c]).max() for c in res.columns if c.startswith(prefix)]))

    return {
        "joint_limit_rad": float(max(0.0, -res["joint_limit_margin_rad"].min())),
        "joint_velocity_rad_s": float(max(0.0, -res["joint_velocity_margin_rad_s"].min())),
        "foot_tilt_rad": worst("foot_tilt"),
        "foot_height_m": worst("foot_height"),
        "foot_slip_m": worst("foot_slip"),
        "com_outside_support_m": float(max(0.0, -res["com_margin_m"].min())),
        "foot_yaw_rad": worst("foot_yaw"),
        "com_min_margin_m": float(res["com_margin_m"].min()),
        "static_torque_ratio": float(res["static_torque_ratio"].max()),
        "zmp_outside_support_m": float(max(0.0, -np.nanmin(res["zmp_margin_m"])))
        if np.isfinite(res["zmp_margin_m"]).any()
        else 0.0,
        "zmp_min_margin_m": float(np.nanmin(res["zmp_margin_m"]))
        if np.isfinite(res["zmp_margin_m"]).any()
        else None,
    }
