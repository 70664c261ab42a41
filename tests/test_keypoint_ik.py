"""Keypoint IK: recovering a robot's own postures, residuals, limits, masking, schema."""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest

from casretarget.base.errors import ConfigError
from casretarget.config.problem import problem_from_dict
from casretarget.io.keypoints import KEYPOINTS, keypoint_motion, keypoints_from_markers
from casretarget.io.motion_ops import crop, resample
from casretarget.io.readers import read_motion
from casretarget.robots.keypoint_ik import (
    _IkModel,
    fit_keypoints,
    human_scale,
    keypoint_targets,
    keypoints_to_joints,
)
from casretarget.robots.model import load_robot


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


PITCH_JOINTS = {  # amplitude [rad] of a smooth move from the standing posture
    "left_hip_pitch_joint": -0.9,
    "left_knee_joint": 1.1,
    "left_ankle_pitch_joint": -0.3,
    "right_hip_pitch_joint": -0.4,
    "right_knee_joint": 0.6,
    "waist_pitch_joint": 0.25,
    "left_shoulder_pitch_joint": -0.6,
    "right_elbow_joint": -0.5,
}


def _robot_keypoints(robot, qs: np.ndarray) -> np.ndarray:
    """Keypoints of the robot's own keypoint frames (N, K, 3), as a human motion has them."""
    ik = _IkModel(robot, keypoint_targets(robot))
    out = np.full((len(qs), len(KEYPOINTS), 3), np.nan)
    for i, q in enumerate(qs):
        p = ik.points(q)
        rot = ik.data.oMf[ik.ids["pelvis"]].rotation
        p["pelvis_front"] = p["pelvis"] + 0.1 * rot[:, 0]
        p["pelvis_back"] = p["pelvis"] - 0.1 * rot[:, 0]
        for k, v in p.items():
            out[i, KEYPOINTS.index(k)] = v
    return out


def _posture_sweep(robot, n: int = 25) -> np.ndarray:
    qs = np.tile(robot.standing, (n, 1))
    s = np.sin(np.linspace(0, np.pi, n)) ** 2
    for jn, amp in PITCH_JOINTS.items():
        qs[:, 7 + robot.joint_index(jn)] += amp * s
    return qs


def test_recovers_the_robots_own_postures(g1):
    """Keypoints made by the robot's FK are fitted to 1 mm, with scale 1 and the joints
    that moved recovered (an independent check of Jacobians and solver): legs and waist to
    0.015 rad, arms (direction weight 0.3 only, against the 1e-3 posture pull) to 0.05."""
    qs = _posture_sweep(g1)
    m = keypoint_motion(np.arange(len(qs)) * 0.02, _robot_keypoints(g1, qs), "robot")
    fit = fit_keypoints(m, g1)
    assert fit.scale == pytest.approx(1.0, abs=1e-9)
    assert fit.valid.all()
    assert max(fit.fit_rmse_m.values()) < 1e-3
    for jn in PITCH_JOINTS:
        j = 7 + g1.joint_index(jn)
        tol = 0.05 if ("shoulder" in jn or "elbow" in jn) else 0.015
        np.testing.assert_allclose(fit.q[:, j], qs[:, j], atol=tol, err_msg=jn)
    np.testing.assert_allclose(fit.q[:, :3], qs[:, :3], atol=2e-3)  # base position


def test_jacobian_of_the_residual_by_finite_differences(g1):
    """The stacked residual's Jacobian (positions, directions, pelvis rotation) matches
    central differences along random tangent directions."""
    from casretarget.robots.keypoint_ik import _residuals

    targets = keypoint_targets(g1)
    ik = _IkModel(g1, targets)
    rng = np.random.default_rng(0)
    q = pin.integrate(ik.model, g1.standing, 0.2 * rng.standard_normal(ik.model.nv))
    tgt = {k: rng.standard_normal(3) for k in targets}
    dirs = {k: v / np.linalg.norm(v) for k, v in tgt.items()}
    rot_t = pin.utils.rpyToMatrix(0.1, -0.2, 0.3)
    args = (tgt, dirs, rot_t, targets, dict.fromkeys(targets, True), (ik.ids["pelvis"], 0.3))
    r0, jac = _residuals(ik, q, *args)
    for _ in range(3):
        v = rng.standard_normal(ik.model.nv)
        h = 1e-6
        rp, _ = _residuals(ik, pin.integrate(ik.model, q, h * v), *args)
        rm, _ = _residuals(ik, pin.integrate(ik.model, q, -h * v), *args)
        np.testing.assert_allclose((rp - rm) / (2 * h), jac @ v, atol=1e-5)


@pytest.fixture(scope="module")
def expert_fit(mocap_dir, g1):
    m = read_motion(mocap_dir / "opencap_lab_expert1/squats1.trc")
    k = resample(crop(keypoints_from_markers(m), 0.0, 2.5, rebase=True), 0.02)
    mapped, fit = keypoints_to_joints(k, g1)
    return k, mapped, fit


def test_real_squat_within_limits_and_knees_follow(expert_fit, g1):
    """Real markers: joints within limits, legs fitted to 6 cm, robot knee flexion within
    0.2 rad of the human's (computed from the keypoints) at every frame."""
    k, mapped, fit = expert_fit
    q = fit.q[:, 7:]
    assert np.all(q >= g1.q_min - 1e-9) and np.all(q <= g1.q_max + 1e-9)
    assert mapped.limit_violations(g1) == []
    for kp in ("hip_l", "knee_r", "ankle_l", "toe_r"):
        assert fit.fit_rmse_m[kp] < 0.06
    for side, c in (("left", "knee_angle_l"), ("right", "knee_angle_r")):
        err = mapped.joint(f"{side}_knee_joint") - k.coordinate(c)
        assert np.nanmax(np.abs(err)) < 0.2
    assert np.nanmax(k.coordinates) > 1.2  # it is a squat
    assert 0.7 < fit.scale < 0.85  # G1 leg 0.61 m, expert1 0.78 m


def test_fit_rmse_matches_achieved_positions(expert_fit):
    """``fit_rmse_m`` is the RMS distance between the robot's frames and the targets."""
    _, _, fit = expert_fit
    j = fit.names.index("knee_l")
    d = np.linalg.norm(fit.achieved[:, j] - fit.targets[:, j], axis=1)
    assert fit.fit_rmse_m["knee_l"] == pytest.approx(np.sqrt(np.mean(d**2)), rel=1e-12)


def test_frames_without_legs_are_masked(g1):
    qs = _posture_sweep(g1, n=10)
    pts = _robot_keypoints(g1, qs)
    pts[4, KEYPOINTS.index("hip_r")] = np.nan
    pts[5, KEYPOINTS.index("neck")] = np.nan  # not required: frame kept
    mapped, fit = keypoints_to_joints(keypoint_motion(np.arange(10) * 0.02, pts), g1)
    assert not fit.valid[4] and fit.valid[5] and fit.valid.sum() == 9
    assert np.isnan(mapped.joints[4]).all() and (mapped.weights[4] == 0).all()
    assert np.isfinite(mapped.joints[5]).all()
    held = ~fit.driven
    assert held.any() and (mapped.weights[5, held] == pytest.approx(0.1))


def test_scale_is_leg_ratio(g1):
    qs = _posture_sweep(g1, n=3)
    pts = _robot_keypoints(g1, qs)
    m = keypoint_motion(np.arange(3) * 0.02, 2.0 * pts)
    ik = _IkModel(g1, keypoint_targets(g1))
    assert human_scale(m, ik.points(g1.standing)) == pytest.approx(0.5, rel=1e-9)


def test_robot_config_errors(g1):
    bad = copy.copy(g1)
    bad.config = {**g1.config, "keypoints": None}
    with pytest.raises(ConfigError, match="robot g1: keypoints: the robot config has no"):
        keypoint_targets(bad)
    bad.config = {**g1.config, "keypoints": {"knee_l": {"frame": "no_such_link"}}}
    with pytest.raises(ConfigError, match=r"keypoints.knee_l.frame: unknown frame 'no_such_link'"):
        keypoint_targets(bad)
    bad.config = {**g1.config, "keypoints": {"kne_l": {"frame": "pelvis"}}}
    with pytest.raises(ConfigError, match=r"unknown keypoint 'kne_l' \(valid: .*knee_l"):
        keypoint_targets(bad)
    kp = dict(g1.config["keypoints"])
    kp.pop("ankle_r")
    bad.config = {**g1.config, "keypoints": kp}
    with pytest.raises(ConfigError, match="needs keypoint 'ankle_r'"):
        keypoint_targets(bad)


BASE = {"name": "k", "robot": "g1", "input": {"file": "mocap:x.trc", "keypoints": "auto"}}


@pytest.mark.parametrize(
    "inp,message",
    [
        ({"file": "a.trc", "keypoints": "vicon"}, r"input.keypoints: unknown marker set 'vicon'"),
        ({"file": "a.mot", "keypoints": "auto"}, r"input.keypoints: needs input.file with mark"),
        (
            {"file": "a.trc", "keypoints": "auto", "joint_map": "g1_opensim"},
            "give either input.keypoints or input.joint_map",
        ),
        ({"file": "a.trc", "keypoints": "none.yaml"}, "marker set none.yaml does not exist"),
        ({"file": "a.trc"}, "missing field 'input.joint_map'"),
    ],
)
def test_problem_schema_keypoints(inp, message):
    with pytest.raises(ConfigError, match=message) as e:
        problem_from_dict({**BASE, "input": inp})
    assert "\n" not in str(e.value)


def test_problem_schema_accepts_keypoints():
    p = problem_from_dict({**BASE, "input": {"file": "a.c3d", "keypoints": "cmu"}})
    assert p.input.keypoints == "cmu" and p.input.joint_map == ""


def test_pipeline_keypoint_problem_short(mocap_dir, tmp_path, capsys):
    """A cropped marker problem runs through prepare_input and a quick unconstrained
    smoothing; the report carries input.keypoints {set, scale, fit_rmse_m}."""
    from casretarget.pipeline import prepare_input, report_dict, smooth

    raw = {
        "name": "kp",
        "robot": "g1",
        "input": {
            "file": str(mocap_dir / "opencap_lab_expert1/squats1.trc"),
            "keypoints": "auto",
            "repetition": 1,
            "crop_s": [0.2, 1.2],
        },
        "dt": 0.04,
        "n_basis": 8,
    }
    problem = problem_from_dict(raw)
    robot = load_robot("g1")
    mapped, motion = prepare_input(problem, robot)
    assert "marker set opencap (auto)" in capsys.readouterr().err
    assert mapped.n_frames == 26 and motion.meta["frame"] == "robot"
    # the prepared motion's markers are the IK targets: scaled, around the robot
    assert np.nanmax(motion.markers[:, :, 2]) < 1.3  # G1-sized (the human is 1.7 m)
    r = smooth(problem, solver="unconstrained", mapped=mapped, robot=robot, motion=motion)
    rep = report_dict(r)
    kp = rep["input"]["keypoints"]
    assert kp["set"] == "opencap" and 0.7 < kp["scale"] < 0.85
    assert set(kp["fit_rmse_m"]) >= {"hip_l", "knee_r", "ankle_l"}
    assert rep["input"]["joint_map"] is None
