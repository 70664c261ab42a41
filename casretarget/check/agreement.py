"""Where the gap between the planned and the simulated centre of pressure comes from.

The MuJoCo check compares the plan's CoP (inverse dynamics of the plan,
:mod:`casretarget.check.feedforward`) with the simulated one (``cop_prediction_rmse_m``).
That gap has two possible sources, and they call for different remedies:

* the **model**: Pinocchio's rigid-body dynamics with the min-norm sole split against
  MuJoCo's contact solver, measured by the inverse dynamics of the *simulated* motion (its
  logged base and joints, velocities and accelerations by differences) against the simulated
  CoP: ``cop_model_rmse_m``;
* the **execution**: the simulated motion is not the planned one (servo errors, soles that
  settle flat where the plan tilts them within its tolerance), measured by the inverse
  dynamics of the simulated motion against the plan's CoP: ``cop_execution_rmse_m``, with the
  largest planned-vs-simulated base orientation error ``max_base_orientation_error_deg``.

By the triangle inequality ``|prediction - execution| <= model`` (RMS over the same samples).
Measured on ``g1_squat_opencap`` (interior point, gravity / inverse-dynamics feed-forward):
prediction 18.6 / 13.7 mm, model 0.7 / 0.6 mm, execution 18.6 / 13.7 mm; the plan tilts the
left sole by 0.50 deg (RMS: the whole motion on its 0.5 deg tolerance), the simulation
keeps it at 0.10 deg, and the base is up to 1.7 deg off its planned orientation. So on the
real squats a better dynamic model in the plan (contact wrenches) cannot by itself close
the gap; the executed motion must come closer to the plan
(``results/bench/cop_gap.md``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from casretarget.base.trajectory import Trajectory
from casretarget.check.feedforward import plan_feedforward
from casretarget.robots.model import Robot

__all__ = ["AGREEMENT_KEYS", "cop_gap"]

AGREEMENT_KEYS = ("cop_model_rmse_m", "cop_execution_rmse_m", "max_base_orientation_error_deg")
# Samples left out at each end of the counted span: the differences that give the simulated
# motion's velocities and accelerations are one-sided there.
EDGE = 2


def _rms(err: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1)))) if len(err) else None


def cop_gap(robot: Robot, sim, plan: Trajectory) -> dict:
    """Split the planned-vs-simulated CoP gap into its model and execution parts.

    Args:
        robot: The robot.
        sim: A :class:`~casretarget.check.simulate.SimulationResult` of ``plan``.
        plan: The simulated trajectory (the plan).

    Returns:
        :data:`AGREEMENT_KEYS`: ``cop_model_rmse_m`` and ``cop_execution_rmse_m`` [m] over the
        counted samples (the ends left out, see :data:`EDGE`) where every CoP exists, and
        ``max_base_orientation_error_deg`` [deg] over the counted samples; None without data.
    """
    idx = np.flatnonzero(sim.counted)
    out: dict = dict.fromkeys(AGREEMENT_KEYS)
    if len(idx) < 2 * EDGE + 3:
        return out
    t = sim.time[idx]
    planned = Rotation.from_quat(plan.base_at(t)[1])  # slerp, held outside its span
    rot_err = planned.inv() * Rotation.from_quat(sim.base_quat[idx])
    out["max_base_orientation_error_deg"] = float(np.degrees(rot_err.magnitude().max()))
    executed = Trajectory(
        t.copy(), sim.base_pos[idx], sim.base_quat[idx], sim.joints[idx], list(sim.joint_names)
    )
    cop_exec = plan_feedforward(robot, executed, "inverse_dynamics").cop
    inner = slice(EDGE, len(idx) - EDGE)
    cop_sim, cop_plan, cop_exec = sim.cop_xy[idx][inner], sim.cop_plan[idx][inner], cop_exec[inner]
    ok = np.isfinite(cop_sim).all(1) & np.isfinite(cop_plan).all(1) & np.isfinite(cop_exec).all(1)
    out["cop_model_rmse_m"] = _rms(cop_sim[ok] - cop_exec[ok])
    out["cop_execution_rmse_m"] = _rms(cop_exec[ok] - cop_plan[ok])
    return out
