"""The independent evaluation (check/evaluation.py) against hand-made trajectories.

Every value is computed here a second way (Pinocchio directly, or by construction: a base
raised, slid or tilted by a known amount), so the evaluation that decides "within
tolerance" in every report is checked on the numbers, the column order and the key order.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from casretarget.base.trajectory import Trajectory
from casretarget.check.evaluation import (
    COLUMN_ORDER,
    NAMED_COLUMNS,
    VIOLATION_ORDER,
    max_violation,
    ordered,
    residual_series,
    sample_trajectory,
    violation_columns,
)
from casretarget.robots.model import SIDES, contact_free_joints, load_robot
from casretarget.robots.statics import static_joint_torques


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


def standing(robot, n=5, dz=0.0, dx_last=0.0, roll=0.0) -> Trajectory:
    """The standing posture for ``n`` samples over 0.4 s; the base raised by ``dz`` [m],
    the last sample slid by ``dx_last`` [m] along x, every sample rolled by ``roll`` [rad]
    about the base (so the soles tilt by ``roll``)."""
    q = robot.standing
    t = np.linspace(0.0, 0.4, n)
    pos = np.tile(q[:3], (n, 1))
    pos[:, 2] += dz
    pos[-1, 0] += dx_last
    quat = pin.Quaternion(pin.Quaternion(q[3:7]).matrix() @ pin.utils.rpyToMatrix(roll, 0, 0))
    return Trajectory(
        t, pos, np.tile(quat.coeffs(), (n, 1)), np.tile(q[7:], (n, 1)), list(robot.joint_names)
    )


def sole_heights(robot, q) -> dict:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return {s: data.oMf[robot.frame_id(robot.soles[s].frame)].translation[2] for s in SIDES}


def test_columns_come_in_the_documented_order(g1):
    res = residual_series(g1, standing(g1))
    cols = list(res.columns)
    assert cols[0] == "time"
    known = [c for c in cols[1:] if any(c.startswith(o) for o in COLUMN_ORDER)]
    ranks = [next(i for i, o in enumerate(COLUMN_ORDER) if c.startswith(o)) for c in known]
    assert ranks == sorted(ranks) and cols[1 : 1 + len(known)] == known
    units = (("foot_tilt", "rad"), ("foot_height", "m"), ("foot_slip", "m"), ("foot_yaw", "rad"))
    assert cols[1:5] == [f"{k}_left_{u}" for k, u in units]
    assert "leg_torque_ratio" in cols  # newer terms follow the documented ones
    mv = max_violation(g1, standing(g1))
    assert list(mv)[: len(VIOLATION_ORDER)] == list(VIOLATION_ORDER)


def test_standing_values_by_pinocchio(g1):
    """Heights are the soles' own, nothing slips, yaws or tilts; torque ratios are the
    Pinocchio gravity torques over the effort limits; the CoM is inside."""
    res = residual_series(g1, standing(g1))
    h = sole_heights(g1, g1.standing)
    for s in SIDES:
        np.testing.assert_allclose(res[f"foot_height_{s}_m"], h[s], atol=1e-12)
        np.testing.assert_allclose(res[f"foot_slip_{s}_m"], 0.0, atol=1e-12)
        np.testing.assert_allclose(res[f"foot_yaw_{s}_rad"], 0.0, atol=1e-12)
    g = pin.computeGeneralizedGravity(g1.model, g1.model.createData(), g1.standing)
    free = [g1.joint_index(j) for j in contact_free_joints(g1)]
    want = np.max(np.abs(g[6:][free]) / g1.effort_max[free])
    np.testing.assert_allclose(res["static_torque_ratio"], want, rtol=1e-12)
    legs = [i for i in range(g1.n_joints) if i not in free]
    tau = static_joint_torques(g1, g1.standing)
    np.testing.assert_allclose(
        res["leg_torque_ratio"], np.max(np.abs(tau[legs]) / g1.effort_max[legs]), rtol=1e-9
    )
    assert (res["com_margin_m"] > 0.02).all()
    assert np.isnan(res["zmp_margin_m"].iloc[0]) and np.isnan(res["zmp_margin_m"].iloc[-1])
    np.testing.assert_allclose(res["joint_velocity_margin_rad_s"], np.min(g1.v_max), rtol=1e-9)


def test_known_lift_slide_and_tilt_are_measured_exactly(g1):
    base = residual_series(g1, standing(g1))
    res = residual_series(g1, standing(g1, dz=0.004, dx_last=0.003, roll=0.01))
    for s in SIDES:  # a roll about the base moves the soles: compare with their own FK
        np.testing.assert_allclose(res[f"foot_tilt_{s}_rad"], 0.01, atol=1e-9)
    tr = standing(g1, dz=0.004, roll=0.0)
    lifted = residual_series(g1, tr)
    for s in SIDES:
        np.testing.assert_allclose(
            lifted[f"foot_height_{s}_m"], base[f"foot_height_{s}_m"] + 0.004, atol=1e-12
        )
    slid = residual_series(g1, standing(g1, dx_last=0.003))
    for s in SIDES:
        np.testing.assert_allclose(slid[f"foot_slip_{s}_m"].iloc[-1], 0.003, atol=1e-12)
        np.testing.assert_allclose(slid[f"foot_slip_{s}_m"].iloc[:-1], 0.0, atol=1e-12)
    mv = max_violation(g1, standing(g1, dx_last=0.003))
    assert mv["foot_slip_m"] == pytest.approx(0.003, abs=1e-12)
    assert mv["foot_tilt_rad"] == pytest.approx(0.0, abs=1e-12)
    assert mv["com_outside_support_m"] == 0.0 and mv["com_min_margin_m"] > 0.02


def test_samples_hold_the_support_hull_and_the_com(g1):
    tr = standing(g1, n=3)
    s = sample_trajectory(g1, tr)
    data = g1.model.createData()
    com = pin.centerOfMass(g1.model, data, g1.standing)
    np.testing.assert_allclose(s.com, np.tile(com, (3, 1)), atol=1e-12)
    hull = s.support[0]
    assert hull.shape[1] == 2 and len(hull) >= 4
    corners = np.vstack(
        [
            (s.rotations[side][0] @ g1.soles[side].corners().T).T[:, :2] + s.positions[side][0, :2]
            for side in SIDES
        ]
    )
    assert hull[:, 0].min() == pytest.approx(corners[:, 0].min())
    assert hull[:, 1].max() == pytest.approx(corners[:, 1].max())
    assert s.support_torques is not None and s.support_torques.shape == (3, g1.n_joints)


def test_violation_columns_and_ordered():
    mv = {"foot_slip_m": 0.1, "com_min_margin_m": 0.03, "zmp_undefined_samples": 2}
    cols = violation_columns(mv)
    assert cols == {
        "max_foot_slip_m": 0.1,
        "max_com_min_margin_m": 0.03,
        "min_com_margin_m": 0.03,
        "zmp_undefined_samples": 2,
    }
    assert set(NAMED_COLUMNS) == {"com_min_margin_m", "zmp_min_margin_m", "zmp_undefined_samples"}
    d = {"z_new": 1, "b_x": 2, "a_y": 3, "a": 4}
    assert list(ordered(d, ("a", "b"))) == ["a_y", "a", "b_x", "z_new"]


def test_quaternions_are_normalised_before_kinematics(g1):
    tr = standing(g1, roll=0.02)
    scaled = Trajectory(tr.time, tr.base_pos, 2.0 * tr.base_quat, tr.joints, tr.joint_names)
    a, b = residual_series(g1, tr), residual_series(g1, scaled)
    cols = [c for c in a.columns if c != "zmp_margin_m"]
    np.testing.assert_allclose(b[cols].to_numpy(), a[cols].to_numpy(), atol=1e-12)


@pytest.mark.parametrize("n", [2, 3])
def test_joint_speed_margin_of_a_moving_trajectory(g1, n):
    """Joints moving at a known constant speed: the margin is the smallest v_max - |v|."""
    tr = standing(g1, n=n)
    speed = 0.5 * g1.v_max  # [rad/s], every joint
    joints = tr.joints + np.outer(tr.time, speed)
    moving = Trajectory(tr.time, tr.base_pos, tr.base_quat, joints, tr.joint_names)
    res = residual_series(g1, moving)
    np.testing.assert_allclose(res["joint_velocity_margin_rad_s"], np.min(0.5 * g1.v_max))


def test_a_single_sample_is_at_rest(g1):
    tr = standing(g1, n=1)
    res = residual_series(g1, tr)
    assert len(res) == 1
    np.testing.assert_allclose(res["joint_velocity_margin_rad_s"], np.min(g1.v_max))


def test_max_violation_reads_a_given_residual_table(g1):
    tr = standing(g1)
    res = residual_series(g1, tr)
    res["foot_slip_left_m"] = 0.25
    assert max_violation(g1, tr, res)["foot_slip_m"] == 0.25
    assert max_violation(g1, tr)["foot_slip_m"] == pytest.approx(0.0, abs=1e-12)
