"""SX inverse dynamics and centroidal momentum against Pinocchio (to 1e-9).

The tracer's RNEA and centroidal momentum are the symbolic layer for whole-body torque and
contact-wrench constraints (issue: dynamic feasibility); ``pip install pin`` ships no
``pinocchio.casadi``, so they are checked here against numeric Pinocchio on random states.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from casretarget.robots.model import load_robot
from casretarget.robots.symbolic import SymbolicKinematics, quat_to_rot


def _functions(model: pin.Model):
    kin = SymbolicKinematics(model)
    q = ca.SX.sym("q", model.nq)
    v = ca.SX.sym("v", model.nv)
    a = ca.SX.sym("a", model.nv)
    R = quat_to_rot(q[3:7])
    tau = kin.rnea(R, q[0:3], q[7:], v, a)
    h, dh = kin.centroidal(R, q[0:3], q[7:], v, a)
    return ca.Function("rnea", [q, v, a], [tau]), ca.Function("cm", [q, v, a], [h, dh])


def _random_state(model: pin.Model, rng: np.random.Generator):
    q = pin.randomConfiguration(
        model, -np.ones(model.nq) * 1.0 + 0 * model.lowerPositionLimit, np.ones(model.nq)
    )
    q[3:7] = rng.normal(size=4)
    q[3:7] /= np.linalg.norm(q[3:7])
    return q, rng.normal(size=model.nv), rng.normal(size=model.nv) * 3


@pytest.mark.parametrize("robot_name", ["g1", "talos"])
def test_rnea_and_centroidal_match_pinocchio(robot_name):
    model = load_robot(robot_name).model
    data = model.createData()
    f_rnea, f_cm = _functions(model)
    rng = np.random.default_rng(0)
    for _ in range(3):
        q, v, a = _random_state(model, rng)
        tau_ref = pin.rnea(model, data, q, v, a)
        np.testing.assert_allclose(np.array(f_rnea(q, v, a)).ravel(), tau_ref, atol=1e-9)
        pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
        h, dh = (np.array(x).ravel() for x in f_cm(q, v, a))
        np.testing.assert_allclose(h, data.hg.vector, atol=1e-9)
        np.testing.assert_allclose(dh, data.dhg.vector, atol=1e-9)


def test_static_rnea_is_gravity_and_newton_euler_holds():
    """At rest tau = g(q); the base wrench equals the rate of momentum minus gravity."""
    model = load_robot("g1").model
    data = model.createData()
    f_rnea, f_cm = _functions(model)
    q = load_robot("g1").standing
    zero = np.zeros(model.nv)
    np.testing.assert_allclose(
        np.array(f_rnea(q, zero, zero)).ravel(),
        pin.computeGeneralizedGravity(model, data, q),
        atol=1e-9,
    )
    # Newton: the base force (world axes) = m (c_ddot - g) = d/dt (linear momentum) - m g
    rng = np.random.default_rng(1)
    v, a = rng.normal(size=model.nv), rng.normal(size=model.nv)
    tau = np.array(f_rnea(q, v, a)).ravel()
    _, dh = (np.array(x).ravel() for x in f_cm(q, v, a))
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    mass = sum(model.inertias[j].mass for j in range(model.njoints))
    np.testing.assert_allclose(R @ tau[:3], dh[:3] - mass * model.gravity.linear, atol=1e-8)


def test_unaligned_joints_match_pinocchio():
    """iCub's joints are ``RevoluteUnaligned``: kinematics and dynamics of the tracer still
    equal Pinocchio's (the generic JointModel has no ``axis``: a bug until this test)."""
    from casretarget.robots.model import example_robot_data_dir

    urdf = example_robot_data_dir() / "icub_description/robots/icub_reduced.urdf"
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    assert any("Unaligned" in model.joints[j].shortname() for j in range(2, model.njoints))
    data = model.createData()
    f_rnea, f_cm = _functions(model)
    q, v, a = _random_state(model, np.random.default_rng(2))
    np.testing.assert_allclose(
        np.array(f_rnea(q, v, a)).ravel(), pin.rnea(model, data, q, v, a), atol=1e-9
    )
    kin = SymbolicKinematics(model)
    qs = ca.SX.sym("q", model.nq)
    _, com = kin.forward(qs, [])
    np.testing.assert_allclose(
        np.array(ca.Function("c", [qs], [com])(q)).ravel(),
        pin.centerOfMass(model, data, q),
        atol=1e-9,
    )
