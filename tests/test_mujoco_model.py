"""The MuJoCo model matches the Pinocchio model: masses, CoM, foot frames, sole geometry."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from casretarget.robots.model import SIDES, load_robot
from casretarget.robots.mujoco_model import build_mujoco_model

ROBOTS = ["g1", "talos"]


def _random_q(robot, rng) -> np.ndarray:
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    joints = rng.uniform(robot.q_min, robot.q_max)
    return robot.configuration(rng.uniform(-1, 1, 3), quat, joints)


@pytest.fixture(scope="module", params=ROBOTS)
def pair(request):
    robot = load_robot(request.param)
    return robot, build_mujoco_model(robot)


def test_structure(pair):
    robot, mr = pair
    m = mr.model
    assert m.nu == robot.n_joints
    assert m.nq == robot.model.nq and m.nv == robot.model.nv
    np.testing.assert_array_equal(mr.actuator_ids, np.arange(robot.n_joints))
    assert mr.root_qpos_adr == 0 and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    for i, name in enumerate(robot.joint_names):
        assert m.joint(name).qposadr[0] == mr.qpos_adr[i]
        assert m.actuator(mr.actuator_ids[i]).name == name
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], robot.gains[:, 0])
    np.testing.assert_allclose(-m.actuator_biasprm[:, 2], robot.gains[:, 1])
    np.testing.assert_allclose(m.actuator_forcerange[:, 1], robot.effort_max)
    assert np.all(m.actuator_forcelimited)
    total = sum(inertia.mass for inertia in robot.model.inertias)
    assert m.body_subtreemass[0] == pytest.approx(total, rel=1e-12)
    # Feet-only collisions: foot geoms (primitives) and the floor, nothing else.
    collide = set(np.nonzero(m.geom_contype | m.geom_conaffinity)[0].tolist())
    feet = {g for s in SIDES for g in mr.foot_geom_ids[s]}
    assert collide == feet | {mr.floor_geom_id}
    for s in SIDES:
        assert mr.foot_geom_ids[s]
        for g in mr.foot_geom_ids[s]:
            assert m.geom_bodyid[g] == mr.foot_body_ids[s]
            assert m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH
            assert m.geom_friction[g, 0] == pytest.approx(1.0)
    # The model is cached.
    assert build_mujoco_model(robot) is mr


def test_com_and_feet_match_pinocchio(pair):
    robot, mr = pair
    m = mr.model
    d = mujoco.MjData(m)
    pdata = robot.model.createData()
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = _random_q(robot, rng)
        mr.pin_to_mj_qpos(q, d.qpos)
        np.testing.assert_allclose(mr.mj_to_pin_q(d.qpos), q)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        com = pin.centerOfMass(robot.model, pdata, q)
        np.testing.assert_allclose(d.subtree_com[mr.root_body_id], com, atol=1e-9, rtol=0)
        pin.framesForwardKinematics(robot.model, pdata, q)
        for s in SIDES:
            sole = robot.soles[s]
            foot = pdata.oMf[robot.model.getFrameId(sole.link)]
            b = mr.foot_body_ids[s]
            np.testing.assert_allclose(d.xpos[b], foot.translation, atol=1e-9)
            np.testing.assert_allclose(d.xmat[b].reshape(3, 3), foot.rotation, atol=1e-9)
            torso = pdata.oMf[robot.model.getFrameId(robot.torso_frame)]
            np.testing.assert_allclose(d.xpos[mr.torso_body_id], torso.translation, atol=1e-9)
            # Foot geoms seen from the sole frame: bottoms on the sole plane, inside its length.
            oMs = pdata.oMf[robot.model.getFrameId(sole.frame)]
            for g in mr.foot_geom_ids[s]:
                p = oMs.actInv(d.geom_xpos[g].copy())
                if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
                    assert p[2] == pytest.approx(m.geom_size[g, 0], abs=1e-9)
                    assert abs(p[0]) <= sole.length / 2 + 1e-9
                else:
                    assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
                    np.testing.assert_allclose(p, [0, 0, m.geom_size[g, 2]], atol=1e-9)
                    assert 2 * m.geom_size[g, 0] == pytest.approx(sole.length)
                    assert 2 * m.geom_size[g, 1] == pytest.approx(sole.width)


def test_standing_soles_on_floor(pair):
    """At ``robot.standing`` every foot geom's bottom is on z = 0 (within 1 mm: TALOS's
    half-sitting soles have 0.1 deg of roll)."""
    robot, mr = pair
    m = mr.model
    d = mujoco.MjData(m)
    mr.pin_to_mj_qpos(robot.standing, d.qpos)
    mujoco.mj_kinematics(m, d)
    signs = np.array([[x, y, -1] for x in (-1, 1) for y in (-1, 1)], float)
    bottoms = []
    for s in SIDES:
        for g in mr.foot_geom_ids[s]:
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
                bottoms.append(d.geom_xpos[g, 2] - m.geom_size[g, 0])
            else:
                pts = d.geom_xpos[g] + (signs * m.geom_size[g]) @ d.geom_xmat[g].reshape(3, 3).T
                bottoms.extend(pts[:, 2])
    assert min(bottoms) == pytest.approx(0, abs=1e-3)
    assert max(bottoms) == pytest.approx(0, abs=1e-3)


@pytest.mark.parametrize("robot_name", ["g1", "talos"])
def test_foot_and_floor_contacts_are_stiff(robot_name):
    """Foot and floor geoms use a 5 ms contact time constant, critically damped (MuJoCo's 20 ms
    default let the soles creep 5 mm on the G1 squat; 8 ms: 1.8 mm, 5 ms: 0.9 mm), and it is
    at least 2 timesteps (MuJoCo's stability rule). The expected value is written here, not
    imported from the module under test, so a changed constant fails this test."""
    mr = load_robot(robot_name).mujoco()
    m = mr.model
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    for g in [floor, *(g for s in SIDES for g in mr.foot_geom_ids[s])]:
        np.testing.assert_allclose(m.geom_solref[g], [0.005, 1.0])
        assert m.geom_solref[g, 0] >= 2 * m.opt.timestep
