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


def every_joint_type_model() -> pin.Model:
    """Free-flyer root, then one joint of each type the tracer supports (revolute X/Y/Z,
    prismatic X/Y/Z, unaligned revolute and prismatic), each carrying an off-centre body and
    a frame. G1 and TALOS have revolute joints only: this is where prismatic and unaligned
    joints are checked (mutation testing found them unchecked)."""
    model = pin.Model()
    parent = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    axis_u = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    joints = [
        pin.JointModelRX(), pin.JointModelPY(), pin.JointModelRZ(), pin.JointModelPX(),
        pin.JointModelRY(), pin.JointModelPZ(), pin.JointModelRevoluteUnaligned(*axis_u),
        pin.JointModelPrismaticUnaligned(*axis_u[::-1]),
    ]  # fmt: skip
    rng = np.random.default_rng(3)
    model.appendBodyToJoint(parent, random_inertia(rng), pin.SE3.Identity())
    for i, jm in enumerate(joints):
        placement = pin.SE3(pin.rpy.rpyToMatrix(*rng.normal(size=3)), rng.normal(size=3) * 0.2)
        parent = model.addJoint(parent, jm, placement, f"j{i}")
        model.appendBodyToJoint(parent, random_inertia(rng), pin.SE3.Identity())
        add_frame(model, f"b{i}", parent)
    return model


def random_inertia(rng) -> pin.Inertia:
    """A body of 0.5-2 kg, its CoM up to 10 cm off the joint, a positive definite inertia."""
    a = rng.normal(size=(3, 3)) * 0.05
    return pin.Inertia(rng.uniform(0.5, 2.0), rng.normal(size=3) * 0.1, a @ a.T + 1e-3 * np.eye(3))


def add_frame(model: pin.Model, name: str, joint: int) -> None:
    model.addFrame(pin.Frame(name, joint, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))


def test_every_supported_joint_type_matches_pinocchio():
    model = every_joint_type_model()
    data = model.createData()
    kin = SymbolicKinematics(model)
    frames = [f"b{i}" for i in range(8)]
    fk = kin.function(frames)
    f_rnea, f_cm = _functions(model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        q[3:7] = rng.normal(size=4)
        q[3:7] /= np.linalg.norm(q[3:7])
        v, a = rng.normal(size=model.nv), rng.normal(size=model.nv)
        pin.framesForwardKinematics(model, data, q)
        out = fk(q)
        for i, name in enumerate(frames):
            m = data.oMf[model.getFrameId(name)]
            np.testing.assert_allclose(np.array(out[2 * i]).ravel(), m.translation, atol=1e-9)
            np.testing.assert_allclose(np.array(out[2 * i + 1]), m.rotation, atol=1e-9)
        np.testing.assert_allclose(
            np.array(out[-1]).ravel(), pin.centerOfMass(model, data, q), atol=1e-9
        )
        np.testing.assert_allclose(
            np.array(f_rnea(q, v, a)).ravel(), pin.rnea(model, data, q, v, a), atol=1e-9
        )
        pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
        h, dh = (np.array(x).ravel() for x in f_cm(q, v, a))
        np.testing.assert_allclose(h, data.hg.vector, atol=1e-9)
        np.testing.assert_allclose(dh, data.dhg.vector, atol=1e-9)


@pytest.mark.parametrize(
    "joint", [pin.JointModelRUBX(), pin.JointModelSpherical(), pin.JointModelPlanar()]
)
def test_unsupported_joint_types_are_named_with_the_valid_ones(joint):
    from casretarget.base.errors import RobotError

    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    rng = np.random.default_rng(0)
    model.appendBodyToJoint(root, random_inertia(rng), pin.SE3.Identity())
    j = model.addJoint(root, joint, pin.SE3.Identity(), "bad")
    model.appendBodyToJoint(j, random_inertia(rng), pin.SE3.Identity())
    add_frame(model, "b", j)
    with pytest.raises(RobotError) as e:
        SymbolicKinematics(model).function(["b"])
    msg = str(e.value)
    assert msg.startswith(f"joint type {joint.shortname()} (nq={joint.nq}, nv={joint.nv}) is not")
    assert msg.endswith(" (valid: free-flyer root, revolute, prismatic, fixed)")


def test_tracer_api_names_masses_and_errors():
    """What callers rely on besides the numbers: sizes, total mass, function and I/O names,
    and one-line errors naming what is wrong (mutation testing found these unchecked)."""
    from casretarget.base.errors import RobotError

    model = every_joint_type_model()
    kin = SymbolicKinematics(model)
    assert kin.n_joints == model.nq - 7 == 8
    assert kin.total_mass == pytest.approx(pin.computeTotalMass(model), rel=1e-12)
    fn = kin.function(["b0", "b7"])
    assert fn.name() == "kinematics"
    assert fn.name_in() == ["q"]
    assert fn.name_out() == ["p_b0", "R_b0", "p_b7", "R_b7", "com"]
    assert kin.function(["b1"], name="k2").name() == "k2"
    with pytest.raises(RobotError, match=r"unknown frame 'nope' \(valid: .*b0.*\)"):
        kin.function(["nope"])
    # static torque is defined for revolute joints only: the prismatic j1 is named
    q = ca.SX.sym("q", model.nq)
    with pytest.raises(RobotError, match=r"static torque needs a revolute joint, .*j1.* is "):
        kin.trace(quat_to_rot(q[3:7]), q[:3], q[7:], ["b1"], torque_joints=(3,))
    fixed_root = pin.Model()
    j = fixed_root.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "hinge")
    fixed_root.appendBodyToJoint(j, random_inertia(np.random.default_rng(0)), pin.SE3.Identity())
    with pytest.raises(RobotError) as e:
        SymbolicKinematics(fixed_root)
    assert str(e.value) == "SymbolicKinematics needs a free-flyer root joint"


@pytest.mark.parametrize("robot_name", ["g1", "talos"])
def test_frame_jacobian_and_support_statics_match_pinocchio(robot_name):
    """The tracer's sole Jacobian = computeFrameJacobian (LOCAL_WORLD_ALIGNED); its
    quasi-static torques with both soles carrying the weight = the numeric min-norm split
    (robots/statics.py, the MuJoCo check's feed-forward), and they are statics: the base
    rows balance, the soles carry the weight."""
    from casretarget.robots.statics import split_wrenches

    robot = load_robot(robot_name)
    model, data = robot.model, robot.model.createData()
    kin = SymbolicKinematics(model)
    q = ca.SX.sym("q", model.nq)
    rot = quat_to_rot(q[3:7])
    soles = [robot.soles[s].frame for s in ("left", "right")]
    jac = ca.Function("j", [q], [kin.frame_jacobian(rot, q[:3], q[7:], f) for f in soles])
    statics = ca.Function("s", [q], list(kin.static_torques(rot, q[:3], q[7:], soles)))
    rng = np.random.default_rng(2)
    mass = pin.computeTotalMass(model)
    for _ in range(3):
        qq, _, _ = _random_state(model, rng)
        for f, jf in zip(soles, jac(qq), strict=True):
            ref = pin.computeFrameJacobian(
                model, data, qq, robot.frame_id(f), pin.LOCAL_WORLD_ALIGNED
            )
            np.testing.assert_allclose(np.array(jf), ref, atol=1e-9)
        g = pin.computeGeneralizedGravity(model, data, qq)
        tau_ref, w_ref, _ = split_wrenches(robot, data, qq, g, 10.0)
        tau, w = (np.array(x).ravel() for x in statics(qq))
        np.testing.assert_allclose(tau, tau_ref, atol=1e-8)
        np.testing.assert_allclose(w, w_ref.ravel(), atol=1e-8)
        assert w[2] + w[8] == pytest.approx(mass * 9.81, rel=1e-9)  # the soles carry the weight


@pytest.mark.parametrize("robot_name", ["g1", "talos"])
def test_stance_motion_and_dynamic_torques_match_pinocchio(robot_name):
    """The base motion that keeps the left sole still (velocity and classical acceleration
    zero in Pinocchio, to 1e-9), and the dynamic joint torques on both soles (``pin.rnea``
    of that motion, split by :func:`~casretarget.robots.statics.split_wrenches`), against
    the SX tracer at random joint rates and accelerations; at rest they are the static ones."""
    from casretarget.robots.statics import split_wrenches

    robot = load_robot(robot_name)
    model, data = robot.model, robot.model.createData()
    kin = SymbolicKinematics(model)
    frames = [robot.soles[s].frame for s in ("left", "right")]
    fid = model.getFrameId(frames[0])
    nj = robot.n_joints
    q, dq, ddq = ca.SX.sym("q", model.nq), ca.SX.sym("dq", nj), ca.SX.sym("ddq", nj)
    rot = quat_to_rot(q[3:7])
    v, a = kin.stance_motion(rot, q[0:3], q[7:], dq, ddq, frames[0])
    tau, w = kin.dynamic_torques(rot, q[0:3], q[7:], dq, ddq, frames[0], frames)
    tau_s, w_s = kin.static_torques(rot, q[0:3], q[7:], frames)
    f = ca.Function("dyn", [q, dq, ddq], [v, a, tau, w, tau_s])
    rng = np.random.default_rng(3)
    for _ in range(3):
        qn, _, _ = _random_state(model, rng)
        dqn, ddqn = rng.normal(size=nj), 3 * rng.normal(size=nj)
        vs, as_, ts, ws, tss = (np.array(x).ravel() for x in f(qn, dqn, ddqn))
        jac = pin.computeFrameJacobian(model, data, qn, fid, pin.LOCAL_WORLD_ALIGNED)
        v_ref = np.r_[-np.linalg.solve(jac[:, :6], jac[:, 6:] @ dqn), dqn]
        pin.forwardKinematics(model, data, qn, v_ref, np.zeros(model.nv))
        drift = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        a_ref = np.r_[-np.linalg.solve(jac[:, :6], jac[:, 6:] @ ddqn + drift.vector), ddqn]
        np.testing.assert_allclose(vs, v_ref, atol=1e-9)
        np.testing.assert_allclose(as_, a_ref, atol=1e-9)
        pin.forwardKinematics(model, data, qn, vs, as_)
        pin.updateFramePlacements(model, data)
        still_v = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        still_a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        assert np.abs(still_v).max() <= 1e-9 and np.abs(still_a.vector).max() <= 1e-9
        tau_ref = pin.rnea(model, data, qn, v_ref, a_ref)
        tj_ref, w_ref, _ = split_wrenches(robot, data, qn, tau_ref, 10.0)
        np.testing.assert_allclose(ts, tj_ref, atol=1e-9 * max(1.0, np.abs(tj_ref).max()))
        np.testing.assert_allclose(ws, w_ref.ravel(), atol=1e-9 * max(1.0, np.abs(w_ref).max()))
        rest = np.array(f(qn, 0 * dqn, 0 * ddqn)[2]).ravel()  # at rest: the static torques
        np.testing.assert_allclose(rest, tss, atol=1e-9 * max(1.0, np.abs(tss).max()))
