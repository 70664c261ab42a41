"""Planned torques and sole wrenches by inverse dynamics (check/feedforward.py): physics.

* At rest the inverse-dynamics plan is the quasi-static one, and its centre of pressure is
  the CoM's ground projection.
* In motion the planned sole wrenches obey Newton-Euler of the whole robot, checked against
  Pinocchio's CoM acceleration and centroidal momentum rate (independent of the RNEA used).
* The CoP formula against hand-computed cases; the MuJoCo check's new agreement metrics.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import ConfigError
from casretarget.base.trajectory import Trajectory
from casretarget.check.feedforward import (
    centre_of_pressure,
    configurations,
    plan_feedforward,
    velocities,
)
from casretarget.check.simulate import SimulationOptions, simulate, static_torques
from casretarget.config.settings import Simulation
from casretarget.robots.model import load_robot


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


def sway(robot, amplitude=0.15, period=1.0, n=101) -> Trajectory:
    """A squat-like sway the robot can do: both legs bend alike (a spline), the base placed
    so that the left sole stays at its standing pose (the right one then stays too, the
    robot being symmetric): real accelerations, feet still, as a plan would be."""
    t = np.linspace(0.0, 2.0, n)
    joints = np.tile(robot.standing[7:], (n, 1))
    for name, sign in (("hip_pitch", -1), ("knee", 2), ("ankle_pitch", -1)):
        for side in ("left", "right"):
            j = robot.joint_index(f"{side}_{name}_joint")
            joints[:, j] += sign * amplitude * (1 - np.cos(2 * np.pi * t / period))
    spline = UniformCubicBSpline(0.0, 2.0, 30)
    coef = spline.fit(t, joints, np.ones_like(joints))
    joints = spline.evaluate(coef, t)
    model, data = robot.model, robot.model.createData()
    sole = robot.frame_id(robot.soles["left"].frame)
    pin.framesForwardKinematics(model, data, robot.standing)
    target = data.oMf[sole].copy()
    pos, quat = np.zeros((n, 3)), np.zeros((n, 4))
    for k in range(n):
        q = np.r_[0, 0, 0, 0, 0, 0, 1, joints[k]]
        pin.framesForwardKinematics(model, data, q)
        base = target * data.oMf[sole].inverse()
        pos[k], quat[k] = base.translation, pin.Quaternion(base.rotation).coeffs()
    return Trajectory(t, pos, quat, joints, list(robot.joint_names), spline, coef)


def test_at_rest_the_plan_is_quasi_static_and_the_cop_is_under_the_com(g1):
    q = g1.standing
    tr = Trajectory(
        np.array([0.0, 1.0]),
        np.tile(q[:3], (2, 1)),
        np.tile(q[3:7], (2, 1)),
        np.tile(q[7:], (2, 1)),
        list(g1.joint_names),
    )
    plan = plan_feedforward(g1, tr)
    np.testing.assert_allclose(plan.torques, static_torques(g1, tr), atol=1e-9)
    com = pin.centerOfMass(g1.model, g1.model.createData(), q)
    np.testing.assert_allclose(plan.cop, np.tile(com[:2], (2, 1)), atol=1e-9)
    mass = pin.computeTotalMass(g1.model)
    assert plan.wrenches[:, :, 2].sum(1) == pytest.approx([mass * 9.81] * 2, rel=1e-3)


def test_planned_wrenches_obey_newton_euler(g1):
    """Sum of sole forces = m (c'' - g); sum of moments about the CoM = rate of the
    centroidal angular momentum (Pinocchio's own, from q, v, a)."""
    tr = sway(g1)
    plan = plan_feedforward(g1, tr)
    q = configurations(g1, tr)
    v, a = velocities(g1, tr, q)
    model, data = g1.model, g1.model.createData()
    mass = pin.computeTotalMass(model)
    gravity = model.gravity.linear
    for k in range(5, len(q) - 5, 7):
        pin.centerOfMass(model, data, q[k], v[k], a[k])
        c, acc = data.com[0].copy(), data.acom[0].copy()
        dh = pin.computeCentroidalMomentumTimeVariation(model, data, q[k], v[k], a[k])
        f = plan.wrenches[k, :, :3]
        m = plan.wrenches[k, :, 3:]
        np.testing.assert_allclose(f.sum(0), mass * (acc - gravity), atol=1e-8)
        moment = (np.cross(plan.sole_pos[k] - c, f) + m).sum(0)
        np.testing.assert_allclose(moment, dh.angular, atol=1e-8)
    # the motion's accelerations move the planned CoP away from the CoM projection
    com = np.array([pin.centerOfMass(model, data, qk)[:2] for qk in q])
    assert np.abs(plan.cop - com).max() > 5e-3


def test_joint_velocities_come_from_the_spline_derivatives(g1):
    tr = sway(g1)
    q = configurations(g1, tr)
    v, a = velocities(g1, tr, q)
    np.testing.assert_allclose(v[:, 6:], tr.joints_at(tr.time, 1), atol=1e-12)
    np.testing.assert_allclose(a[:, 6:], tr.joints_at(tr.time, 2), atol=1e-12)
    # base by central differences: the soles, held still by the plan, get (almost) no
    # velocity from it while the base moves at decimetres per second
    model, data = g1.model, g1.model.createData()
    sole = [g1.frame_id(g1.soles[s].frame) for s in ("left", "right")]
    worst, base_speed = 0.0, 0.0
    for k in range(1, len(q) - 1):
        pin.forwardKinematics(model, data, q[k], v[k])
        pin.updateFramePlacements(model, data)
        for f in sole:
            vf = pin.getFrameVelocity(model, data, f, pin.LOCAL_WORLD_ALIGNED)
            worst = max(worst, float(np.abs(vf.vector).max()))
        base_speed = max(base_speed, float(np.linalg.norm(v[k, :3])))
    assert base_speed > 0.1
    assert worst < 0.01 * base_speed


def test_centre_of_pressure_by_hand():
    pos = np.array([[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]])
    w = np.zeros((2, 6))
    w[0, 2], w[1, 2] = 300.0, 100.0  # vertical forces only: CoP = force-weighted mean
    cop, foot = centre_of_pressure(w, pos)
    np.testing.assert_allclose(cop, [0.0, 0.05])
    np.testing.assert_allclose(foot, pos[:, :2])
    w[0, 4] = -3.0  # a moment m_y = -3 N m on the left sole moves its CoP +1 cm in x
    cop, foot = centre_of_pressure(w, pos)
    np.testing.assert_allclose(foot[0], [0.01, 0.1])
    np.testing.assert_allclose(cop, [0.0075, 0.05])
    w[1, 2] = 0.0  # an unloaded sole has no CoP
    assert np.isnan(centre_of_pressure(w, pos)[1][1]).all()


def test_unknown_mode_lists_the_valid_ones(g1):
    with pytest.raises(ConfigError, match="valid: gravity, inverse_dynamics, none"):
        plan_feedforward(g1, sway(g1), "fancy")
    with pytest.raises(ConfigError, match="simulation.feedforward"):
        Simulation.from_dict({"feedforward": "fancy"})
    assert Simulation.from_dict({"feedforward": "none"}).feedforward == "none"
    assert Simulation.from_dict(None).feedforward == "inverse_dynamics"
    assert SimulationOptions().feedforward == Simulation().feedforward


def test_inverse_dynamics_feedforward_makes_the_simulation_agree_with_the_plan(g1):
    """A fast squat (0.2 rad, 1 s): with the quasi-static feed-forward the simulated CoP
    reaches the sole edge; with the plan's inverse dynamics the servos need a quarter of the
    position error and the CoP stays where the plan puts it, centimetres inside.

    Measured (MuJoCo 4.1): tracking 0.5 / 2.1 / 9.6 mrad, CoP prediction error 11 / 25 /
    52 mm, min CoP margin 40 / 0 / 0 mm (inverse dynamics / gravity / none).
    """
    tr = sway(g1, amplitude=0.2, period=1.0)
    res = {
        mode: simulate(g1, tr, hold_s=0.2, options=SimulationOptions(feedforward=mode)).metrics
        for mode in ("inverse_dynamics", "gravity", "none")
    }
    for m in res.values():
        assert not m["fell"]
        assert m["cop_prediction_rmse_m"] is not None and m["min_foot_cop_margin_m"] is not None
    ind, grav, none = res["inverse_dynamics"], res["gravity"], res["none"]
    assert ind["tracking_rmse_rad"] < 0.4 * grav["tracking_rmse_rad"] < none["tracking_rmse_rad"]
    assert ind["cop_prediction_rmse_m"] < 0.6 * grav["cop_prediction_rmse_m"]
    assert grav["cop_prediction_rmse_m"] < none["cop_prediction_rmse_m"]
    assert ind["torque_prediction_rmse_nm"] < 0.6 * grav["torque_prediction_rmse_nm"]
    assert ind["min_cop_margin_m"] > 0.02 > 0.005 > grav["min_cop_margin_m"]


def test_settle_and_hold_get_the_static_torques_and_cop_not_the_end_dynamics(g1):
    """Before t0 and after the end the robot is at rest: the feed-forward and the planned
    torques and CoP are the held posture's quasi-static ones, not the inverse dynamics of
    the first / last sample (which carries the motion's acceleration: held through the
    settle, it tilted the sit-to-stand's trunk by 3.4 deg before t0 and made it fall; as the
    planned CoP of the hold it was most of the deep squat's CoP prediction error)."""
    from casretarget.check.simulate import _planned

    tr = sway(g1, amplitude=0.2, period=1.0)
    plan = plan_feedforward(g1, tr, "inverse_dynamics")
    static = plan_feedforward(g1, tr, "gravity")
    np.testing.assert_allclose(static.torques, static_torques(g1, tr), atol=1e-12)
    t = np.array([tr.time[0] - 0.2, tr.time[0], 0.5 * (tr.time[0] + tr.time[-1]),
                  tr.time[-1], tr.time[-1] + 0.3])  # fmt: skip
    for field in ("torques", "cop"):
        moving, held = getattr(plan, field), getattr(static, field)
        out = _planned(tr, plan, static, t, field)
        np.testing.assert_allclose(out[0], held[0], atol=1e-9)
        np.testing.assert_allclose(out[-1], held[-1], atol=1e-9)
        np.testing.assert_allclose(out[1], moving[0], atol=1e-9)
        np.testing.assert_allclose(out[3], moving[-1], atol=1e-9)
    assert np.abs(plan.torques[0] - static.torques[0]).max() > 0.5  # the case that mattered
    assert np.abs(plan.cop[-1] - static.cop[-1]).max() > 0.005  # [m]
    grav = _planned(tr, static, static, t, "torques")
    np.testing.assert_allclose(grav[[0, 1, 3, 4]], static.torques[[0, 0, -1, -1]], atol=1e-9)
