"""The planned-vs-simulated CoP gap split into model and execution (check/agreement.py).

* A "simulation" that executes the plan exactly: both parts vanish, the orientation error
  too; a base turned by a known angle is reported as that angle.
* A real MuJoCo run of a fast squat: Pinocchio's inverse dynamics of the simulated motion
  reproduces MuJoCo's CoP to millimetres (the model share), the triangle inequality between
  the three RMS values holds, and the inverse-dynamics feed-forward shrinks the execution
  share.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_feedforward import sway

from casretarget.check.agreement import AGREEMENT_KEYS, cop_gap
from casretarget.check.feedforward import plan_feedforward
from casretarget.check.simulate import SimulationOptions, simulate
from casretarget.robots.model import load_robot


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


def exact_execution(robot, plan, turn_deg: float = 0.0):
    """A stand-in for a SimulationResult whose motion is the plan (base turned about z by
    ``turn_deg``) and whose CoP is the plan's: what a perfect execution would log."""
    cop = plan_feedforward(robot, plan, "inverse_dynamics").cop
    quat = Rotation.from_euler("z", turn_deg, degrees=True) * Rotation.from_quat(plan.base_quat)
    return SimpleNamespace(
        time=plan.time, counted=np.ones(len(plan.time), bool), base_pos=plan.base_pos,
        base_quat=quat.as_quat(), joints=plan.spline.evaluate(plan.coefficients, plan.time),
        joint_names=plan.joint_names, cop_xy=cop, cop_plan=cop,
    )  # fmt: skip


def test_an_exact_execution_has_no_gap(g1):
    plan = sway(g1, amplitude=0.1, period=1.0)
    out = cop_gap(g1, exact_execution(g1, plan), plan)
    assert set(out) == set(AGREEMENT_KEYS)
    assert out["max_base_orientation_error_deg"] < 1e-6
    assert out["cop_execution_rmse_m"] < 2e-3  # joint derivatives by differences, not spline
    assert out["cop_model_rmse_m"] == pytest.approx(out["cop_execution_rmse_m"], abs=1e-12)


def test_a_turned_base_is_reported_as_its_angle(g1):
    plan = sway(g1, amplitude=0.1, period=1.0)
    out = cop_gap(g1, exact_execution(g1, plan, turn_deg=2.0), plan)
    assert out["max_base_orientation_error_deg"] == pytest.approx(2.0, abs=1e-9)


def test_too_few_samples_give_none(g1):
    plan = sway(g1, n=101)
    sim = exact_execution(g1, plan)
    sim.counted = np.zeros(len(plan.time), bool)
    sim.counted[:5] = True
    assert cop_gap(g1, sim, plan) == dict.fromkeys(AGREEMENT_KEYS)


def test_mujoco_and_pinocchio_agree_on_the_simulated_motion(g1):
    """Measured (squat 0.15 rad in 1 s): model share 0.16 / 0.21 mm, execution share 3.9 /
    14.3 mm (inverse-dynamics / gravity feed-forward). At 0.2 rad the left sole unloads for
    a few samples at the bottom (62 N against 184 N on the right) and those contact
    transients, which 10 ms differences cannot follow, raise the model share to 10 mm."""
    plan = sway(g1, amplitude=0.15, period=1.0)
    res = {
        mode: simulate(g1, plan, hold_s=0.2, options=SimulationOptions(feedforward=mode)).metrics
        for mode in ("inverse_dynamics", "gravity")
    }
    for m in res.values():
        assert m["cop_model_rmse_m"] < 1e-3
        # RMS triangle inequality (nearly the same samples: the ends are left out here)
        gap = abs(m["cop_prediction_rmse_m"] - m["cop_execution_rmse_m"])
        assert gap <= m["cop_model_rmse_m"] + 1e-3
    assert (
        res["inverse_dynamics"]["cop_execution_rmse_m"]
        < 0.5 * res["gravity"]["cop_execution_rmse_m"]
    )
