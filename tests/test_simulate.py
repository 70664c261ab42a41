"""MuJoCo physics check: standing stays up, an unbalanced lean falls, metrics are sane."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from casretarget.base.trajectory import Trajectory
from casretarget.check.simulate import (
    METRIC_KEYS,
    convex_hull,
    polygon_margin,
    simulate,
    simulate_result_dir,
)
from casretarget.robots.model import SIDES, load_robot

ROBOTS = ["g1", "talos"]
# Bounds of the standing check [m, m, m, rad]: measured values (MuJoCo 3.3, 2 ms step, 5 ms
# foot contacts) times about 3-4, so that a regression shows. Measured (slip, lift, drift,
# tracking): G1 9.4e-7, 4.8e-9, 1.5e-4, 1.2e-5; TALOS 2.3e-5, 1.6e-6, 1.8e-3, 2.2e-4. With
# MuJoCo's default 20 ms contacts they grow to G1 1.5e-5, 0, 8.7e-4, 6.7e-5 and TALOS 1.7e-4,
# 5.8e-6, 2.1e-3, 2.1e-4: the slip bounds fail on both robots, drift and tracking on G1.
STANDING_BOUNDS = {
    "g1": {
        "max_foot_slip_m": 4e-6,
        "max_foot_lift_m": 1e-6,
        "base_drift_m": 4e-4,
        "tracking_rmse_rad": 3e-5,
    },
    "talos": {
        "max_foot_slip_m": 8e-5,
        "max_foot_lift_m": 1e-5,
        "base_drift_m": 4e-3,
        "tracking_rmse_rad": 5e-4,
    },
}
ANKLE_PITCH = {"g1": "{}_ankle_pitch_joint", "talos": "leg_{}_5_joint"}


def constant_trajectory(robot, q, duration=2.0) -> Trajectory:
    t = np.array([0.0, duration])
    return Trajectory(
        t,
        np.tile(q[:3], (2, 1)),
        np.tile(q[3:7], (2, 1)),
        np.tile(q[7:], (2, 1)),
        list(robot.joint_names),
    )


def leaning_posture(robot, angle: float) -> np.ndarray:
    """Standing posture rotated forward about the ankles by ``angle``, soles kept flat."""
    q = robot.standing.copy()
    q[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0.0, angle, 0.0)).coeffs()
    for side in SIDES:
        q[7 + robot.joint_index(ANKLE_PITCH[robot.name].format(side))] -= angle
    return q


@pytest.fixture(scope="module", params=ROBOTS)
def standing(request):
    robot = load_robot(request.param)
    return robot, simulate(robot, constant_trajectory(robot, robot.standing), hold_s=0.5)


def test_standing_does_not_fall(standing):
    robot, res = standing
    m = res.metrics
    assert tuple(m) == METRIC_KEYS
    json.dumps(m)  # public contract: JSON-serialisable
    assert m["fell"] is False and m["fell_reason"] is None and m["fell_time_s"] is None
    assert m["duration_s"] == pytest.approx(2.5)
    for key, bound in STANDING_BOUNDS[robot.name].items():
        assert 0 <= m[key] < bound, (key, m[key])
    # Standing CoP sits well inside the soles (measured G1 74 mm, TALOS 99 mm from the edge).
    assert m["min_cop_margin_m"] > 0.05
    # Gravity torques of standing: measured 21 % (G1) and 25 % (TALOS) of the effort limits.
    assert 0.1 < m["max_torque_ratio"] < 0.4
    assert m["real_time_factor"] > 1.0
    assert res.in_contact[res.counted].all()
    # Normal forces carry the weight once settled.
    weight = 9.81 * sum(i.mass for i in robot.model.inertias)
    assert res.foot_force[-1].sum() == pytest.approx(weight, rel=0.05)


def test_time_series_shapes(standing):
    robot, res = standing
    n, nj = len(res.time), robot.n_joints
    assert n == pytest.approx((0.3 + 2.0 + 0.5) / 0.01, abs=1)
    assert np.all(np.diff(res.time) > 0) and res.time[0] < 0  # settle has negative times
    assert res.joints.shape == res.joints_ref.shape == res.torques.shape == (n, nj)
    assert res.base_pos.shape == res.base_ref.shape == (n, 3)
    assert res.base_quat.shape == (n, 4)
    np.testing.assert_allclose(np.linalg.norm(res.base_quat, axis=1), 1.0)
    assert res.cop_xy.shape == res.com_xy.shape == (n, 2)
    assert res.sole_corners.shape == (n, 2, 4, 2) and len(res.support_polygon) == n
    sim = res.to_trajectory()
    assert sim.time[0] == pytest.approx(0.0) and sim.joint_names == robot.joint_names
    assert sim.joints.shape == (len(sim.time), nj)
    # The CoM of a stable standing robot projects inside its support polygon.
    i = n - 1
    assert polygon_margin(res.com_xy[i], res.support_polygon[i]) > 0


def test_start_touches_ground_without_drop():
    robot = load_robot("g1")
    q = robot.standing.copy()
    q[2] += 0.2  # trajectory base too high: simulate puts the feet on the ground
    res = simulate(robot, constant_trajectory(robot, q, 0.5), hold_s=0.0)
    assert res.metrics["fell"] is False
    # Measured: base 0.03 mm below the standing height, slip 9.4e-7 m (20 ms contacts:
    # 0.07 mm and 1.5e-5 m).
    assert res.base_pos[0, 2] == pytest.approx(robot.standing[2], abs=1e-3)
    assert res.metrics["max_foot_slip_m"] < STANDING_BOUNDS["g1"]["max_foot_slip_m"]


@pytest.mark.parametrize("name", ROBOTS)
def test_unbalanced_lean_falls(name):
    robot = load_robot(name)
    q = leaning_posture(robot, np.radians(20))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    # Precondition: soles flat (TALOS's half-sitting has 0.1 deg of roll) and the CoM
    # projection far outside the support polygon.
    corners = []
    for s in SIDES:
        oMs = data.oMf[robot.model.getFrameId(robot.soles[s].frame)]
        np.testing.assert_allclose(oMs.rotation, np.eye(3), atol=5e-3)
        corners.append((oMs.translation + robot.soles[s].corners() @ oMs.rotation.T)[:, :2])
    com = pin.centerOfMass(robot.model, data, q)
    assert polygon_margin(com[:2], convex_hull(np.vstack(corners))) < -0.05
    res = simulate(robot, constant_trajectory(robot, q, 1.5), hold_s=0.5)
    m = res.metrics
    assert m["fell"] is True
    assert "tilt" in m["fell_reason"] or "height" in m["fell_reason"]
    assert m["fell_time_s"] is not None and m["fell_time_s"] < 1.5
    assert tuple(m) == METRIC_KEYS
    json.dumps(m)


def test_result_dir_roundtrip(tmp_path):
    robot = load_robot("talos")
    traj = constant_trajectory(robot, robot.standing, 0.5)
    traj.save(tmp_path)
    res = simulate_result_dir(robot, tmp_path)
    assert res.metrics["fell"] is False
    assert res.metrics["duration_s"] == pytest.approx(1.5)


def test_polygon_helpers():
    square = convex_hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]))
    assert len(square) == 4
    assert polygon_margin([0.5, 0.5], square) == pytest.approx(0.5)
    assert polygon_margin([0.9, 0.5], square) == pytest.approx(0.1)
    assert polygon_margin([2.0, 0.5], square) == pytest.approx(-1.0)
    assert polygon_margin([2.0, 2.0], square) == pytest.approx(-np.sqrt(2))
    assert polygon_margin([0.5, 1.0], square) == pytest.approx(0.0)


# Metrics recorded with the single-function `simulate` (before it was split into set-up,
# stepping, logging, fall detection and metrics), MuJoCo 4.1.0: the split must reproduce
# them to the last digit (the time series hashed the same too).
RECORDED_MUJOCO = "4.1.0"
RECORDED = {
    "g1_stand": {
        "fell": False,
        "fell_reason": None,
        "fell_time_s": None,
        "duration_s": 0.8,
        "base_drift_m": 0.00015043672268173945,
        "max_foot_slip_m": 9.370187542333273e-07,
        "max_foot_lift_m": 4.784136649338411e-09,
        "tracking_rmse_rad": 1.698971309953435e-05,
        "max_torque_ratio": 0.21034423032834257,
        "min_cop_margin_m": 0.07405026008223589,
    },
    "g1_lean": {
        "fell": True,
        "fell_reason": "torso tilted 31.1 deg away from the commanded torso orientation "
        "(> 30 deg) at t=0.27 s",
        "fell_time_s": 0.27,
        "duration_s": 0.27,
        "base_drift_m": 0.38845993675167345,
        "max_foot_slip_m": 0.01628613861837806,
        "max_foot_lift_m": 0.03774985840097112,
        "tracking_rmse_rad": 0.016996062662053057,
        "max_torque_ratio": 1.0,
        "min_cop_margin_m": -0.003000597200996602,
    },
}


@pytest.mark.parametrize("case", sorted(RECORDED))
def test_metrics_match_recorded_values(case):
    """Standing (0.5 s + 0.3 s hold) and a 0.35 rad lean (falls) give the recorded metrics."""
    import mujoco

    robot = load_robot("g1")
    if case == "g1_stand":
        res = simulate(robot, constant_trajectory(robot, robot.standing, 0.5), hold_s=0.3)
    else:
        q = leaning_posture(robot, 0.35)
        res = simulate(robot, constant_trajectory(robot, q, 1.0), hold_s=0.5)
    assert tuple(res.metrics) == METRIC_KEYS
    want = RECORDED[case]
    got = {k: res.metrics[k] for k in want}  # the plan-agreement keys came later
    if mujoco.__version__ == RECORDED_MUJOCO:
        assert got == want
    else:  # another MuJoCo build may differ in the last digits
        assert {k: v for k, v in got.items() if not isinstance(v, float)} == {
            k: v for k, v in want.items() if not isinstance(v, float)
        }
        for k, v in want.items():
            if isinstance(v, float):
                assert got[k] == pytest.approx(v, rel=1e-6, abs=1e-12), k
