"""Outcome metrics of a simulated motion, from its logged series alone (pure numpy).

Kept apart from :mod:`casretarget.check.simulate` (which runs MuJoCo and logs) so that each
metric can be tested, and mutation-tested, on small hand-made series in milliseconds.
"""

from __future__ import annotations

import numpy as np

__all__ = ["OUTCOME_KEYS", "max_anchored_slip", "outcome_metrics", "prediction_metrics"]

#: keys of :func:`outcome_metrics`, in ``report.json`` order
OUTCOME_KEYS = (
    "fell", "fell_reason", "fell_time_s", "duration_s", "base_drift_m", "max_foot_slip_m",
    "max_foot_lift_m", "tracking_rmse_rad", "max_torque_ratio", "min_cop_margin_m",
    "real_time_factor",
)  # fmt: skip


def max_anchored_slip(sole_xy: np.ndarray, contact: np.ndarray) -> float:
    """Largest horizontal distance of each sole from where its current contact began [m].

    Args:
        sole_xy: (N, 2 soles, 2) sole positions x y [m].
        contact: (N, 2) whether each sole touches the ground; a new contact re-anchors.
    """
    slip = 0.0
    for k in range(sole_xy.shape[1]):
        anchor = None
        for j in range(sole_xy.shape[0]):
            if contact[j, k]:
                if anchor is None:
                    anchor = sole_xy[j, k]
                slip = max(slip, float(np.linalg.norm(sole_xy[j, k] - anchor)))
            else:
                anchor = None
    return slip


def _finite_min(values: np.ndarray) -> float | None:
    v = values[np.isfinite(values)]
    return float(v.min()) if len(v) else None


def outcome_metrics(
    series: dict,
    counted: np.ndarray,
    t_log: np.ndarray,
    q_ref: np.ndarray,
    base_ref: np.ndarray,
    peak: np.ndarray,
    effort_max: np.ndarray,
    fell_reason: str | None,
    fell_time: float | None,
    rtf: float,
) -> dict:
    """Fell, drift, slip, lift, tracking, torque and CoP metrics over the counted samples.

    Args:
        series: Logged series: ``base_pos`` (N, 3) [m], ``sole_pos`` (N, 2, 3) [m],
            ``in_contact`` (N, 2), ``joints`` (N, N_J) [rad], ``cop_margin`` (N,) [m].
        counted: (N,) samples the metrics cover (tracking and hold, until a fall).
        t_log: (N,) times [s].
        q_ref: (N, N_J) commanded joints [rad].
        base_ref: (N, >= 2) planned base positions [m].
        peak: (N_J,) largest absolute actuator torque [N m].
        effort_max: (N_J,) effort limits [N m].
        fell_reason: Why the robot fell, or None.
        fell_time: When [s], or None.
        rtf: Real-time factor of the simulation.

    Returns:
        ``fell``, ``fell_reason``, ``fell_time_s``, ``duration_s`` [s], ``base_drift_m``,
        ``max_foot_slip_m``, ``max_foot_lift_m`` (of the sole above its height at the first
        counted sample, >= 0), ``tracking_rmse_rad``, ``max_torque_ratio`` (peak / effort,
        all joints), ``min_cop_margin_m`` (None where the CoP never existed),
        ``real_time_factor``; the distances are None when no sample is counted.
    """
    idx = np.nonzero(counted)[0]
    out = {
        "fell": fell_reason is not None,
        "fell_reason": fell_reason,
        "fell_time_s": None if fell_time is None else float(fell_time),
        "max_torque_ratio": float(np.max(peak / effort_max)) if len(peak) else 0.0,
        "real_time_factor": float(rtf),
    }
    if len(idx) == 0:
        keys = ("base_drift_m", "max_foot_slip_m", "max_foot_lift_m", "tracking_rmse_rad",
                "min_cop_margin_m")  # fmt: skip
        out.update(duration_s=0.0, **dict.fromkeys(keys))
        return {k: out[k] for k in OUTCOME_KEYS}
    sole = series["sole_pos"][idx]
    drift = np.linalg.norm(series["base_pos"][idx, :2] - base_ref[idx, :2], axis=1).max()
    lift = float((sole[:, :, 2] - sole[0, :, 2]).max())
    err = series["joints"][idx] - q_ref[idx]
    out.update({
        "duration_s": float(t_log[idx[-1]] - t_log[idx[0]]),
        "base_drift_m": float(drift),
        "max_foot_slip_m": max_anchored_slip(sole[:, :, :2], series["in_contact"][idx]),
        "max_foot_lift_m": max(lift, 0.0),
        "tracking_rmse_rad": float(np.sqrt(np.mean(err**2))),
        "min_cop_margin_m": _finite_min(series["cop_margin"][idx]),
    })  # fmt: skip
    return {k: out[k] for k in OUTCOME_KEYS}


def prediction_metrics(
    series: dict, counted: np.ndarray, cop_plan: np.ndarray, tau_plan: np.ndarray
) -> dict:
    """How far the simulation departs from what the plan predicts (inverse dynamics).

    Args:
        series: Logged ``cop_xy`` (N, 2) [m] (NaN without load), ``torques`` (N, N_J)
            [N m], ``foot_cop_margin`` (N,) [m].
        counted: (N,) samples covered.
        cop_plan: (N, 2) planned centre of pressure [m] (NaN where undefined).
        tau_plan: (N, N_J) planned joint torques [N m].

    Returns:
        ``cop_prediction_rmse_m``: RMS distance between simulated and planned CoP where both
        exist; ``torque_prediction_rmse_nm``: RMS of simulated minus planned torque (all
        joints); ``min_foot_cop_margin_m``: smallest distance of a loaded sole's own CoP
        inside its own sole (negative: outside, the foot rolls); each None without data.
    """
    idx = np.nonzero(counted)[0]
    cop_sim, cop_p = series["cop_xy"][idx], cop_plan[idx]
    ok = np.isfinite(cop_sim).all(1) & np.isfinite(cop_p).all(1)
    err = np.linalg.norm(cop_sim[ok] - cop_p[ok], axis=1)
    dtau = series["torques"][idx] - tau_plan[idx]
    return {
        "cop_prediction_rmse_m": float(np.sqrt(np.mean(err**2))) if len(err) else None,
        "torque_prediction_rmse_nm": float(np.sqrt(np.mean(dtau**2))) if dtau.size else None,
        "min_foot_cop_margin_m": _finite_min(series["foot_cop_margin"][idx]),
    }
