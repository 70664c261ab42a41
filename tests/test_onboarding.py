"""``robot init``: chain detection, soles, the standing-posture search, the written YAML."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from casretarget.base.errors import RobotError
from casretarget.base.trajectory import Trajectory
from casretarget.check.simulate import simulate
from casretarget.robots.model import SIDES, example_robot_data_dir, load_robot
from casretarget.robots.onboarding import guess_robot, write_robot_yaml

ERD = example_robot_data_dir()
URDFS = {
    "g1": ERD / "g1_description/urdf/g1_29dof_rev_1_0.urdf",
    "talos": ERD / "talos_data/robots/talos_reduced_box.urdf",
    "romeo": ERD / "romeo_description/urdf/romeo.urdf",
    "icub": ERD / "icub_description/robots/icub_reduced.urdf",
}


def _guess(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Pinocchio's note on package dirs
        return guess_robot(URDFS[name])


@pytest.fixture(scope="module")
def g1_onboarded(tmp_path_factory):
    ob = _guess("g1")
    path = write_robot_yaml(ob, tmp_path_factory.mktemp("robot") / "g1_init.yaml")
    return ob, load_robot(str(path))


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_chains_feet_and_torso_match_the_hand_written_configs(name):
    ob = _guess(name)
    hand = load_robot(name)
    assert ob.feet == {s: hand.soles[s].link for s in SIDES}
    assert ob.torso == hand.torso_frame
    names = [hand.model.names[j] for j in (ob.legs["left"].middle, ob.arms["left"].middle)]
    assert names == (
        ["left_knee_joint", "left_elbow_joint"]
        if name == "g1"
        else ["leg_left_4_joint", "arm_left_4_joint"]
    )


def test_sole_of_a_box_foot_is_the_box_bottom():
    """TALOS's feet are 0.21 x 0.13 m boxes: the guessed sole is their bottom face."""
    ob = _guess("talos")
    hand = load_robot("talos")
    for s in SIDES:
        assert ob.soles[s]["length"] == pytest.approx(hand.soles[s].length, abs=1e-6)
        assert ob.soles[s]["width"] == pytest.approx(hand.soles[s].width, abs=1e-6)
        np.testing.assert_allclose(
            ob.soles[s]["origin"], hand.soles[s].placement.translation, atol=1e-5
        )


def test_standing_search_gives_flat_level_feet_and_the_com_over_them(g1_onboarded):
    _, robot = g1_onboarded
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.standing)
    soles = {s: data.oMf[robot.frame_id(robot.soles[s].frame)] for s in SIDES}
    for m in soles.values():
        assert np.linalg.norm(pin.log3(m.rotation)) < 1e-3  # flat [rad]
        assert abs(m.translation[2]) < 1e-3  # on the ground [m]
    mid = (soles["left"].translation + soles["right"].translation) / 2
    com = pin.centerOfMass(robot.model, data, robot.standing)
    assert np.linalg.norm(com[:2] - mid[:2]) < 5e-3
    knee = robot.standing[7 + robot.joint_index("left_knee_joint")]
    assert 0.15 < knee < 0.35  # bent, as a humanoid stands


def test_onboarded_robot_stands_in_mujoco(g1_onboarded):
    _, robot = g1_onboarded
    q = robot.standing
    traj = Trajectory(
        np.array([0.0, 1.0]),
        np.tile(q[:3], (2, 1)),
        np.tile(q[3:7], (2, 1)),
        np.tile(q[7:], (2, 1)),
        list(robot.joint_names),
    )
    res = simulate(robot, traj, hold_s=0.5)
    assert res.metrics["fell"] is False
    assert res.metrics["base_drift_m"] < 0.01
    assert res.metrics["min_cop_margin_m"] > 0.01  # the CoP well inside: it really stands


def test_yaml_of_a_mesh_footed_robot_loads_and_stands_on_its_soles(tmp_path):
    """Romeo: collision meshes only (DAE, through coal), effort limits 0 (flagged)."""
    ob = _guess("romeo")
    assert any("placeholders" in n for n in ob.notes)
    text = (write_robot_yaml(ob, tmp_path / "romeo.yaml")).read_text()
    assert "urdf: example-robot-data://romeo_description/urdf/romeo.urdf" in text
    assert text.count("# guess") >= 6
    robot = load_robot(str(tmp_path / "romeo.yaml"))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.standing)
    for s in SIDES:
        assert abs(data.oMf[robot.frame_id(robot.soles[s].frame)].translation[2]) < 1e-3
        assert 0.15 < ob.soles[s]["length"] < 0.3 and 0.06 < ob.soles[s]["width"] < 0.15
    kp = dict(ob.gains)
    assert kp["LKneePitch"][0] > 10 * kp["LWristYaw"][0]  # a knee carries the body


def test_impossible_guess_is_a_clear_error(tmp_path):
    with pytest.raises(RobotError, match="not aligned with the world.*soles"):
        _guess("icub")
    with pytest.raises(RobotError, match="does not exist"):
        guess_robot(Path(tmp_path / "missing.urdf"))


def test_cli_robot_init_writes_a_loadable_file_and_refuses_to_overwrite(tmp_path, capsys):
    from casretarget.cli import main

    out = tmp_path / "g1_init.yaml"
    assert main(["robot", "init", str(URDFS["talos"]), "--out", str(out), "--name", "t"]) == 0
    assert "guess: left leg" in capsys.readouterr().out
    assert load_robot(str(out)).name == "t"
    assert main(["robot", "init", str(URDFS["talos"]), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err


def test_robot_init_takes_the_uris_robot_yamls_use(tmp_path):
    """``example-robot-data://`` (as g1.yaml writes it) names the same URDF as its path; an
    unknown package is a one-line error naming it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ob = guess_robot("example-robot-data://g1_description/urdf/g1_29dof_rev_1_0.urdf")
    ref = _guess("g1")
    assert ob.urdf == ref.urdf and ob.feet == ref.feet and ob.soles == ref.soles
    with pytest.raises(RobotError, match="'no_such_pkg' is not installed"):
        guess_robot("python://no_such_pkg/robot.urdf")


def test_sole_of_point_contacts_is_inside_their_hull():
    """G1 stands on four spheres (a trapezoid): the guessed sole is the hand-written one
    (full length, the narrow end's width), not the bounding box that overstates support."""
    ob = _guess("g1")
    hand = load_robot("g1")
    for s in SIDES:
        assert ob.soles[s]["length"] == pytest.approx(hand.soles[s].length, abs=1e-6)
        assert ob.soles[s]["width"] == pytest.approx(hand.soles[s].width, abs=1e-6)
        np.testing.assert_allclose(
            ob.soles[s]["origin"], hand.soles[s].placement.translation, atol=1e-5
        )


def test_shipped_jvrc1_stands_in_mujoco():
    """JVRC-1 (COLLADA meshes: MuJoCo drops them and stands it on boxes under its soles)."""
    robot = load_robot("jvrc1")
    q = robot.standing
    traj = Trajectory(
        np.array([0.0, 1.0]),
        np.tile(q[:3], (2, 1)),
        np.tile(q[3:7], (2, 1)),
        np.tile(q[7:], (2, 1)),
        list(robot.joint_names),
    )
    res = simulate(robot, traj, hold_s=0.5)
    assert res.metrics["fell"] is False
    assert res.metrics["min_cop_margin_m"] > 0.03  # measured 63 mm
    assert res.metrics["max_foot_slip_m"] < 1e-3
