"""SX kinematics traced from the Pinocchio model vs numeric Pinocchio."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from casretarget.robots.model import load_robot
from casretarget.robots.symbolic import SymbolicKinematics


def _random_q(model, rng):
    lo = np.r_[-np.ones(3), -np.ones(4), model.lowerPositionLimit[7:]]
    hi = np.r_[np.ones(3), np.ones(4), model.upperPositionLimit[7:]]
    q = rng.uniform(lo, hi)
    q[3:7] /= np.linalg.norm(q[3:7])
    return q


@pytest.fixture(scope="module", params=["g1", "talos"])
def setup(request):
    robot = load_robot(request.param)
    kin = SymbolicKinematics(robot.model)
    frames = [f.name for f in robot.model.frames]
    return robot, kin, frames, kin.function(frames)


def test_placements_and_com_match_pinocchio(setup):
    robot, kin, frames, fn = setup
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(0)
    worst_p = worst_r = worst_c = 0.0
    for _ in range(200):
        q = _random_q(model, rng)
        pin.framesForwardKinematics(model, data, q)
        com = pin.centerOfMass(model, data, q)
        out = fn(q)
        for i in range(len(frames)):
            worst_p = max(
                worst_p, np.abs(np.array(out[2 * i]).ravel() - data.oMf[i].translation).max()
            )
            worst_r = max(worst_r, np.abs(np.array(out[2 * i + 1]) - data.oMf[i].rotation).max())
        worst_c = max(worst_c, np.abs(np.array(out[-1]).ravel() - com).max())
    assert worst_p < 1e-9 and worst_r < 1e-9 and worst_c < 1e-9


def test_jacobians_match_pinocchio_and_finite_differences(setup):
    robot, kin, frames, _ = setup
    model, data = robot.model, robot.model.createData()
    sole = robot.soles["left"].frame
    q_sym = ca.SX.sym("q", model.nq)
    pl, com = kin.forward(q_sym, [sole])
    jac = ca.Function(
        "j", [q_sym], [ca.jacobian(pl[sole][1], q_sym), ca.jacobian(com, q_sym), pl[sole][1], com]
    )
    fid = robot.frame_id(sole)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = _random_q(model, rng)
        jp, jc, _, _ = (np.array(v) for v in jac(q))
        # Joint columns = Pinocchio's frame Jacobian (world-aligned) and CoM Jacobian.
        j_pin = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        assert np.abs(jp[:, 7:] - j_pin[:3, 6:]).max() < 1e-7
        jc_pin = pin.jacobianCenterOfMass(model, data, q)
        assert np.abs(jc[:, 7:] - jc_pin[:, 6:]).max() < 1e-7
        # All columns (incl. quaternion) vs central finite differences.
        e = 1e-6
        for k in range(model.nq):
            dq = np.zeros(model.nq)
            dq[k] = e
            fd_p = (np.array(jac(q + dq)[2]) - np.array(jac(q - dq)[2])).ravel() / (2 * e)
            fd_c = (np.array(jac(q + dq)[3]) - np.array(jac(q - dq)[3])).ravel() / (2 * e)
            assert np.abs(fd_p - jp[:, k]).max() < 1e-7
            assert np.abs(fd_c - jc[:, k]).max() < 1e-7


def test_frame_velocity_matches_pinocchio(setup):
    robot, kin, _, _ = setup
    model, data = robot.model, robot.model.createData()
    frame = robot.soles["right"].frame
    q_s, qd_s = ca.SX.sym("q", model.nq), ca.SX.sym("qd", model.nq)
    v_s, w_s = kin.frame_velocity(q_s, qd_s, frame)
    fn = ca.Function("v", [q_s, qd_s], [v_s, w_s])
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = _random_q(model, rng)
        v = rng.normal(size=model.nv)
        e = 1e-6
        qdot = (pin.integrate(model, q, v * e) - pin.integrate(model, q, -v * e)) / (2 * e)
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        ref = pin.getFrameVelocity(model, data, robot.frame_id(frame), pin.LOCAL_WORLD_ALIGNED)
        lin, ang = (np.array(x).ravel() for x in fn(q, qdot))
        assert np.abs(lin - ref.linear).max() < 1e-6
        assert np.abs(ang - ref.angular).max() < 1e-6


def test_pinocchio_casadi_if_available(setup):
    """Where Pinocchio is built with CasADi (conda's pinocchio; the PyPI ``pin`` wheels are
    not, so this skips there), its symbolic CoM and frame placements equal the SX tracer's
    to 1e-12 at random configurations."""
    cpin = pytest.importorskip(
        "pinocchio.casadi", reason="pinocchio.casadi is not in the pin wheels"
    )
    robot, kin, frames, fn = setup
    cmodel = cpin.Model(robot.model)
    cdata = cmodel.createData()
    qs = ca.SX.sym("q", robot.model.nq)
    cpin.framesForwardKinematics(cmodel, cdata, qs)
    com = cpin.centerOfMass(cmodel, cdata, qs)
    ref = ca.Function("ref", [qs], [com, *(cdata.oMf[i].translation for i in range(len(frames)))])
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = _random_q(robot.model, rng)
        out, expect = fn(q), ref(q)
        np.testing.assert_allclose(
            np.array(out[-1]).ravel(), np.array(expect[0]).ravel(), atol=1e-12
        )
        for i in range(len(frames)):
            np.testing.assert_allclose(
                np.array(out[2 * i]).ravel(), np.array(expect[1 + i]).ravel(), atol=1e-12
            )


def test_static_gravity_torques_match_pinocchio(setup):
    """Contact-free joints (waist, arms): torque = Pinocchio's generalized gravity."""
    from casretarget.robots.symbolic import quat_to_rot
    from casretarget.smoothing.constraints import contact_free_joints

    robot, kin, _, _ = setup
    model, data = robot.model, robot.model.createData()
    names = contact_free_joints(robot)
    assert names and not any("knee" in n or "leg" in n for n in names)
    ids = tuple(model.getJointId(n) for n in names)
    q = ca.SX.sym("q", model.nq)
    _, _, tq = kin.trace(quat_to_rot(q[3:7]), q[:3], q[7:], [], ids)
    fn = ca.Function("tau", [q], [ca.vertcat(*[tq[j] for j in ids])])
    rng = np.random.default_rng(4)
    for _ in range(20):
        qq = _random_q(model, rng)
        g = pin.computeGeneralizedGravity(model, data, qq)
        ref = np.array([g[model.joints[j].idx_v] for j in ids])
        assert np.abs(np.array(fn(qq)).ravel() - ref).max() < 1e-9


def test_rpy_to_rot_matches_pinocchio():
    """The NLP's base orientation [roll, pitch, yaw] -> R, as pinocchio.rpy.rpyToMatrix
    (R = Rz(yaw) Ry(pitch) Rx(roll)) and scipy's extrinsic 'xyz'."""
    from scipy.spatial.transform import Rotation

    from casretarget.robots.symbolic import rpy_to_rot

    x = ca.SX.sym("x", 3)
    fn = ca.Function("r", [x], [rpy_to_rot(x)])
    rng = np.random.default_rng(4)
    for rpy in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        r = np.array(fn(rpy))
        np.testing.assert_allclose(r, pin.rpy.rpyToMatrix(*rpy), atol=1e-12)
        np.testing.assert_allclose(r, Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-12)
