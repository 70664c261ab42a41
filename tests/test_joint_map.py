"""Joint maps: loading, validation, weights, limits, and directions checked by FK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from casretarget.base.errors import ConfigError
from casretarget.base.motion import Motion
from casretarget.io.synthetic import OPENSIM_COORDINATES, synthetic_squat
from casretarget.robots.joint_map import JointMap, builtin_joint_maps
from casretarget.robots.model import load_robot

# Points used to judge directions: joint origins (oMi) per robot and side.
POINTS = {
    "g1": {
        "knee": "{s}_knee_joint",
        "ankle": "{s}_ankle_pitch_joint",
        "shoulder": "{s}_shoulder_yaw_joint",
        "elbow": "{s}_elbow_joint",
        "hand": "{s}_wrist_yaw_joint",
    },
    "talos": {
        "knee": "leg_{s}_4_joint",
        "ankle": "leg_{s}_5_joint",
        "shoulder": "arm_{s}_2_joint",
        "elbow": "arm_{s}_4_joint",
        "hand": "arm_{s}_6_joint",
    },
    "jvrc1": {
        "knee": "{S}_KNEE",
        "ankle": "{S}_ANKLE_R",
        "shoulder": "{S}_SHOULDER_Y",
        "elbow": "{S}_ELBOW_P",
        "hand": "{S}_WRIST_Y",
    },
}
SIDE = {"r": "right", "l": "left"}
ROBOTS = [("g1", "g1_opensim"), ("talos", "talos_opensim"), ("jvrc1", "jvrc1_opensim")]


def one_coordinate(values: dict[str, float]) -> Motion:
    """Two identical frames: all OpenSim coordinates 0 except ``values`` [rad, m]."""
    c = np.zeros((2, len(OPENSIM_COORDINATES)))
    for name, v in values.items():
        c[:, OPENSIM_COORDINATES.index(name)] = v
    return Motion(time=[0.0, 0.01], coordinate_names=OPENSIM_COORDINATES, coordinates=c)


class Pose:
    """FK of the mapped frame 0 with the base at the origin, axes aligned."""

    def __init__(self, robot_name: str, map_name: str, values: dict[str, float]):
        self.robot = load_robot(robot_name)
        self.name = robot_name
        mm = JointMap.load(map_name).apply(one_coordinate(values), self.robot)
        m = self.robot.model
        self.data = m.createData()
        q = self.robot.configuration([0, 0, 0], [0, 0, 0, 1], mm.joints[0])
        pin.forwardKinematics(m, self.data, q)
        pin.updateFramePlacements(m, self.data)

    def p(self, point: str, side: str) -> np.ndarray:
        jn = POINTS[self.name][point].format(s=SIDE[side], S=side.upper())
        return self.data.oMi[self.robot.model.getJointId(jn)].translation.copy()

    def frame(self, name: str) -> pin.SE3:
        return self.data.oMf[self.robot.frame_id(name)]

    def sole(self, side: str) -> pin.SE3:
        return self.frame(f"{SIDE[side]}_sole")

    def torso(self) -> np.ndarray:
        return self.frame(self.robot.torso_frame).rotation.copy()


@pytest.fixture(scope="module", params=ROBOTS, ids=[r for r, _ in ROBOTS])
def rm(request):
    return request.param


def test_builtin_maps_listed():
    assert {"g1_opensim", "talos_opensim", "jvrc1_opensim"} <= set(builtin_joint_maps())


@pytest.mark.parametrize("side", ["r", "l"])
def test_hip_flexion_brings_thigh_forward(rm, side):
    base = Pose(*rm, {})
    flex = Pose(*rm, {f"hip_flexion_{side}": 0.5})
    assert flex.p("knee", side)[0] - base.p("knee", side)[0] > 0.05


@pytest.mark.parametrize("side", ["r", "l"])
def test_knee_flexion_moves_foot_back(rm, side):
    base = Pose(*rm, {})
    bent = Pose(*rm, {f"knee_angle_{side}": 0.5})
    assert bent.p("ankle", side)[0] - base.p("ankle", side)[0] < -0.05
    # Feet fixed: with hip = knee - ankle (flat foot), the knee point is ahead of the ankle.
    squat = Pose(
        *rm,
        {f"knee_angle_{side}": 1.0, f"ankle_angle_{side}": 0.4, f"hip_flexion_{side}": 0.6},
    )
    sole = squat.sole(side)
    knee_in_sole = sole.actInv(squat.p("knee", side))
    ankle_in_sole = sole.actInv(squat.p("ankle", side))
    assert knee_in_sole[0] - ankle_in_sole[0] > 0.05
    assert abs(sole.rotation[2, 2] - 1.0) < 1e-4  # foot flat (TALOS holds ankle roll -0.002)


@pytest.mark.parametrize("side", ["r", "l"])
def test_ankle_dorsiflexion_tilts_shank_forward(rm, side):
    base = Pose(*rm, {})
    dorsi = Pose(*rm, {f"ankle_angle_{side}": 0.3})

    def knee_in_sole(pose):
        return pose.sole(side).actInv(pose.p("knee", side))

    assert knee_in_sole(dorsi)[0] - knee_in_sole(base)[0] > 0.05


@pytest.mark.parametrize("side", ["r", "l"])
def test_hip_adduction_moves_leg_to_midline(rm, side):
    base = Pose(*rm, {})
    add = Pose(*rm, {f"hip_adduction_{side}": 0.3})
    medial = 1.0 if side == "r" else -1.0
    assert medial * (add.p("ankle", side)[1] - base.p("ankle", side)[1]) > 0.1


@pytest.mark.parametrize("side", ["r", "l"])
def test_hip_internal_rotation_turns_toes_in(rm, side):
    rot = Pose(*rm, {f"hip_rotation_{side}": 0.3})
    toe_dir_y = rot.sole(side).rotation[1, 0]
    medial = 1.0 if side == "r" else -1.0
    assert medial * toe_dir_y > 0.2


def test_lumbar_extension_tilts_trunk_back(rm):
    base = Pose(*rm, {})
    ext = Pose(*rm, {"lumbar_extension": 0.2})
    assert ext.torso()[0, 2] - base.torso()[0, 2] < -0.1  # torso z axis leans to -x


def test_lumbar_rotation_turns_trunk_left(rm):
    rot = Pose(*rm, {"lumbar_rotation": 0.3})
    assert rot.torso()[1, 0] > 0.2  # torso x axis turns to +y (left)


def test_lumbar_bending_tilts_trunk_right_g1():
    bend = Pose("g1", "g1_opensim", {"lumbar_bending": 0.3})
    assert bend.torso()[1, 2] < -0.2  # OpenSim lumbar_bending > 0 bends to the right (-y)


@pytest.mark.parametrize("side", ["r", "l"])
def test_arm_flexion_brings_arm_forward_g1(side):
    base = Pose("g1", "g1_opensim", {})
    flex = Pose("g1", "g1_opensim", {f"arm_flex_{side}": 0.8})
    assert flex.p("hand", side)[0] - base.p("hand", side)[0] > 0.1
    assert flex.p("hand", side)[2] > base.p("hand", side)[2]


def test_talos_arm_flexion_not_linear():
    """TALOS arm_1 (z) sits 0.136 m medial of the arm: turning it swings the whole arm about
    the torso, so shoulder flexion of a hanging arm has no linear map and is held."""
    robot = load_robot("talos")
    data = robot.model.createData()
    q = robot.configuration([0, 0, 0], [0, 0, 0, 1], np.zeros(robot.n_joints))
    q[7 + robot.joint_index("arm_right_1_joint")] = 1.0
    pin.forwardKinematics(robot.model, data, q)
    shoulder = data.oMi[robot.model.getJointId("arm_right_2_joint")].translation
    assert shoulder[0] > 0.1  # the shoulder itself moves forward
    assert "arm_flex_r" not in JointMap.load("talos_opensim").sources


@pytest.mark.parametrize("side", ["r", "l"])
def test_arm_adduction_moves_arm_to_midline(rm, side):
    base = Pose(*rm, {})
    abd = Pose(*rm, {f"arm_add_{side}": -0.5})
    assert abs(abd.p("hand", side)[1]) - abs(base.p("hand", side)[1]) > 0.05


# Long axes of upper arm (pointing to the elbow) and forearm (pointing to the hand):
# (joint, column of its rotation, sign). G1: humeral yaw axis z, wrist roll axis x.
ARM_AXES = {
    "g1": (("{s}_shoulder_yaw_joint", 2, -1.0), ("{s}_wrist_roll_joint", 0, 1.0)),
    "talos": (("arm_{s}_3_joint", 2, -1.0), ("arm_{s}_5_joint", 2, -1.0)),
    "jvrc1": (("{S}_SHOULDER_Y", 2, -1.0), ("{S}_ELBOW_Y", 2, -1.0)),
}


def elbow_flexion(pose, side):
    """Angle between the upper-arm and forearm long axes [rad] (0 = straight)."""
    axes = []
    for jn, col, sign in ARM_AXES[pose.name]:
        jid = pose.robot.model.getJointId(jn.format(s=SIDE[side], S=side.upper()))
        axes.append(sign * pose.data.oMi[jid].rotation[:, col])
    return float(np.arccos(np.clip(axes[0] @ axes[1], -1, 1)))


@pytest.mark.parametrize("side", ["r", "l"])
def test_elbow_zero_is_straight_and_flexion_bends(rm, side):
    base = Pose(*rm, {})
    assert elbow_flexion(base, side) < np.radians(3)  # OpenSim elbow_flex = 0: straight
    bent = Pose(*rm, {f"elbow_flex_{side}": 1.2})
    assert elbow_flexion(bent, side) == pytest.approx(1.2, abs=np.radians(3))
    assert bent.p("hand", side)[0] - base.p("hand", side)[0] > 0.1  # forearm forward


@pytest.mark.parametrize("side", ["r", "l"])
def test_arm_internal_rotation_moves_forearm_to_midline(rm, side):
    bent = Pose(*rm, {f"elbow_flex_{side}": 1.5})
    rot = Pose(*rm, {f"elbow_flex_{side}": 1.5, f"arm_rot_{side}": 0.4})
    medial = 1.0 if side == "r" else -1.0
    assert medial * (rot.p("hand", side)[1] - bent.p("hand", side)[1]) > 0.03


def test_squat_lowers_pelvis_and_stays_within_limits(rm):
    robot = load_robot(rm[0])
    m = synthetic_squat(depth_deg=70.0)
    mm = JointMap.load(rm[1]).apply(m, robot)
    k = int(np.argmin(np.abs(m.time - m.landmark_time)))
    assert mm.pelvis[k, 2] < mm.pelvis[0, 2] - 0.1  # z up in the robot frame
    assert mm.pelvis[k, 0] < mm.pelvis[0, 0]  # hips move back
    assert mm.limit_violations(robot) == []
    knee = {"g1": "right_knee_joint", "talos": "leg_right_4_joint", "jvrc1": "R_KNEE"}[rm[0]]
    j = robot.joint_names.index(knee)
    assert 0 < mm.joints[k, j] < robot.q_max[j] - 1.0


# -- loading, validation, weights ---------------------------------------------------------


def write_map(tmp_path, text: str):
    p = tmp_path / "m.yaml"
    p.write_text(text)
    return p


def test_unknown_builtin_lists_choices():
    with pytest.raises(ConfigError, match="g1_opensim"):
        JointMap.load("nope")


def test_unknown_robot_joint_names_file_and_lists_joints(tmp_path):
    p = write_map(tmp_path, "joints:\n  right_knee: {source: knee_angle_r}\n")
    jm = JointMap.load(p)
    with pytest.raises(ConfigError) as e:
        jm.apply(synthetic_squat(), load_robot("g1"))
    msg = str(e.value)
    assert str(p) in msg and "right_knee" in msg and "right_knee_joint" in msg


def test_unknown_source_lists_coordinates(tmp_path):
    p = write_map(tmp_path, "joints:\n  right_knee_joint: {source: knee_r}\n")
    with pytest.raises(ConfigError) as e:
        JointMap.load(p).apply(synthetic_squat(), load_robot("g1"))
    msg = str(e.value)
    assert str(p) in msg and "knee_r" in msg and "knee_angle_r" in msg


@pytest.mark.parametrize(
    "spec, needle",
    [
        ("{source: knee_angle_r, sign: 2}", "sign"),
        ("{source: knee_angle_r, value: 0.1}", "exactly one"),
        ("{source: knee_angle_r, gain: 1}", "gain"),
        ("{value: abc}", "number"),
        ("{}", "exactly one"),
    ],
)
def test_malformed_rules(tmp_path, spec, needle):
    p = write_map(tmp_path, f"joints:\n  right_knee_joint: {spec}\n")
    with pytest.raises(ConfigError, match=needle) as e:
        JointMap.load(p)
    assert str(p) in str(e.value) and "right_knee_joint" in str(e.value)


def test_map_for_other_robot_and_fixed_value_outside_limits(tmp_path):
    with pytest.raises(ConfigError, match="robot 'g1'"):
        JointMap.load("g1_opensim").apply(synthetic_squat(), load_robot("talos"))
    p = write_map(tmp_path, "joints:\n  right_knee_joint: {value: 5.0}\n")
    with pytest.raises(ConfigError, match="outside the limits"):
        JointMap.load(p).apply(synthetic_squat(), load_robot("g1"))


def test_values_weights_held_joints_and_violations(tmp_path):
    p = write_map(
        tmp_path,
        "held_weight: 0.05\njoints:\n"
        "  right_knee_joint: {source: knee_angle_r, scale: 2.0, offset: 0.1}\n"
        "  left_knee_joint: {value: 0.4}\n"
        "  right_ankle_pitch_joint: {source: ankle_angle_r, sign: -1, weight: 0.5}\n",
    )
    robot = load_robot("g1")
    m = synthetic_squat(duration=1.0, rate_hz=10.0)
    m.coordinates[3, m.coordinate_index("knee_angle_r")] = np.nan
    m.coordinates[:, m.coordinate_index("ankle_angle_r")] = 1.0  # beyond -0.873 once negated
    mm = JointMap.load(p).apply(m, robot)
    jk = robot.joint_names.index("right_knee_joint")
    ja = robot.joint_names.index("right_ankle_pitch_joint")
    jl = robot.joint_names.index("left_knee_joint")
    jh = robot.joint_names.index("waist_yaw_joint")
    np.testing.assert_allclose(mm.joints[5, jk], 0.1 + 2.0 * m.coordinate("knee_angle_r")[5])
    assert np.isnan(mm.joints[3, jk]) and mm.weights[3, jk] == 0.0 and mm.weights[4, jk] == 1
    assert np.all(mm.joints[:, jl] == 0.4) and np.all(mm.weights[:, jl] == 0.05)
    assert np.all(mm.joints[:, jh] == robot.standing[7 + jh]) and mm.weights[0, jh] == 0.05
    assert np.all(mm.weights[:, ja] == 0.5)
    assert mm.mapped[jk] and mm.mapped[ja] and not mm.mapped[jl] and not mm.mapped[jh]
    v = {d["joint"]: d for d in mm.limit_violations(robot)}
    assert set(v) == {"right_ankle_pitch_joint"}
    assert v["right_ankle_pitch_joint"]["n_samples"] == m.n_frames
    assert v["right_ankle_pitch_joint"]["max_excess_rad"] == pytest.approx(1.0 - 0.8727, 1e-3)
    assert v["right_ankle_pitch_joint"]["first_time_s"] == 0.0
    assert v["right_ankle_pitch_joint"]["limit"] == "min"
