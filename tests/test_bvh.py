"""BVH reader: channel orders, degrees, end sites, units, FK, keypoints, bad files."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from casretarget.base.errors import CasretargetError, DataError
from casretarget.io.bvh import keypoints_from_bvh, read_bvh, read_bvh_file
from casretarget.io.keypoints import KEYPOINTS
from casretarget.io.readers import read_motion

# Root with positions listed after rotations, a ZXY joint, a YZX joint and end sites.
SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 5 5 5
  CHANNELS 6 Zrotation Xposition Yposition Zposition Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -40 0
      CHANNELS 3 Yrotation Zrotation Xrotation
      End Site
      {
        OFFSET 0 -40 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 90 0 0 0   0 0 0   0 0 0
30 1 90 2 45 10   20 -30 40   -15 25 60
"""


def _rot(axis: str, deg: float) -> np.ndarray:
    """Elementary rotation matrix, written out (independent of scipy)."""
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return {
        "X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def test_fk_matches_hand_composition(tmp_path):
    """Channels in any order, degrees, intrinsic composition in channel order, root placed
    at its position channels (offset ignored), end site carried by its parent."""
    p = tmp_path / "small.bvh"
    p.write_text(SMALL)
    b = read_bvh_file(p)
    assert b.names == ["Hips", "LeftUpLeg", "LeftLeg", "LeftLeg_end"]
    pos, rot = b.forward_kinematics(0.01)
    r0 = _rot("Z", 30) @ _rot("X", 45) @ _rot("Y", 10)
    r1 = r0 @ _rot("Z", 20) @ _rot("X", -30) @ _rot("Y", 40)
    r2 = r1 @ _rot("Y", -15) @ _rot("Z", 25) @ _rot("X", 60)
    p0 = np.array([1, 90, 2]) * 0.01
    p1 = p0 + r0 @ np.array([0.10, 0, 0])
    p2 = p1 + r1 @ np.array([0, -0.40, 0])
    p3 = p2 + r2 @ np.array([0, -0.40, 0])
    np.testing.assert_allclose(pos[1], [p0, p1, p2, p3], atol=1e-12)
    np.testing.assert_allclose(rot[1, 2], r2, atol=1e-12)
    np.testing.assert_allclose(pos[0, 3], [0.1, 0.1, 0.0], atol=1e-12)  # rest: straight down
    m = read_motion(p)  # registered extension; no foot: extent 80 units, as inch 2.0 m
    assert m.meta["units"] == "inch" and m.marker_names == b.names  # (cm: 0.8 m) ~ 1.7 m
    np.testing.assert_allclose(m.time, [0.0, 0.5])


BAD = [
    ("", "file is empty"),
    ("HIERARCHY\nROOT Hips\n{\n", "no 'MOTION' line"),
    (
        SMALL.replace("Zrotation Xrotation Yrotation", "Zrotation Xrotation Wrotation"),
        "unknown channel 'Wrotation'",
    ),
    (SMALL.replace("Frames: 2", "Frames: 3"), "Frames: 3 but the file has 2 frame rows"),
    (SMALL.replace("-15 25 60", "-15 25"), "11 values, expected 12"),
    (SMALL.replace("OFFSET 10 0 0", "OFFSET 10 x 0"), "cannot read 'x' as a number"),
    (SMALL.replace("Frame Time: 0.5", "Frame Time: 0"), "Frame Time: must be > 0 s"),
    (SMALL.replace("  }\n}\nMOTION", "}\nMOTION"), "file ends early"),
    (SMALL.replace("JOINT LeftLeg", "JOINT LeftUpLeg"), "duplicate joint name 'LeftUpLeg'"),
]


@pytest.mark.parametrize("text,message", BAD)
def test_bad_files_one_line_errors(tmp_path, text, message):
    p = tmp_path / "bad.bvh"
    p.write_text(text)
    with pytest.raises(DataError) as e:
        read_bvh(p)
    assert message in str(e.value) and "\n" not in str(e.value) and str(p) in str(e.value)


@st.composite
def bvh_text(draw):
    lines = SMALL.splitlines()
    for _ in range(draw(st.integers(0, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["drop", "dup", "junk", "cell", "swap"]))
        if op == "drop":
            del lines[i]
        elif op == "dup":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "junk":
            lines[i] = draw(st.text(max_size=20))
        else:
            cells = lines[i].split() or [""]
            cells[draw(st.integers(0, len(cells) - 1))] = draw(
                st.one_of(
                    st.sampled_from(["nan", "inf", "1e999", "{", "}", "-", "7", "JOINT", "End"]),
                    st.text(max_size=5),
                )
            )
            lines[i] = " ".join(cells)
    text = "\n".join(lines) + "\n"
    if draw(st.integers(0, 3)) == 0:
        text = text[: draw(st.integers(0, len(text)))]
    return text


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=st.one_of(bvh_text(), st.text(max_size=200)))
def test_read_bvh_raises_only_project_errors(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("bvh") / "x.bvh"
    p.write_text(text, encoding="utf-8", errors="surrogatepass")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            m = read_bvh(p)
        except CasretargetError as e:
            assert "\n" not in str(e)
            return
    assert np.all(np.isfinite(m.markers)) and m.n_frames >= 1


WALK = "pymo_walk_bvh/AV_8Walk_Meredith_HVHA_Rep1.bvh"


@pytest.fixture(scope="module")
def walk(mocap_dir):
    return read_bvh_file(mocap_dir / WALK)


def test_real_walk_bones_rigid_and_units(walk):
    """1064 frames at 120 Hz, inches; every bone keeps its rest length in every frame."""
    assert walk.frames.shape == (1064, 72) and walk.frame_time == pytest.approx(1 / 120, 1e-3)
    m = read_bvh(walk.path)
    assert m.meta["units"] == "inch"
    for k, j in enumerate(walk.joints):
        if j.parent < 0:
            continue
        d = np.linalg.norm(m.markers[:, k] - m.markers[:, j.parent], axis=1)
        np.testing.assert_allclose(d, np.linalg.norm(j.offset) * 0.0254, atol=1e-9)


def test_real_walk_keypoints_feet_reach_floor(walk):
    """Walking: each foot stops (stance) at every step, >= 6 times, and at each stance its
    lowest point (heel or toe) lies within 2 cm of one common floor plane; legs keep their
    length; the head stays 1.2-1.6 m above the floor; the walk starts along +x (the
    subject's initial facing)."""
    k = keypoints_from_bvh(walk)
    p = dict(zip(KEYPOINTS, k.markers.transpose(1, 0, 2), strict=True))
    dt = k.time[1] - k.time[0]
    floor_pts = []
    for s in "lr":
        low = np.minimum(p[f"toe_{s}"][:, 2], p[f"heel_{s}"][:, 2])
        speed = np.linalg.norm(np.gradient(p[f"ankle_{s}"][:, :2], dt, axis=0), axis=1)
        idx = np.flatnonzero(speed < 0.3)  # [m/s]
        stances = [r for r in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if len(r) >= 10]
        assert len(stances) >= 6
        for r in stances:
            i = r[np.argmin(low[r])]
            floor_pts.append([*p[f"ankle_{s}"][i, :2], low[i]])
        leg = np.linalg.norm(p[f"hip_{s}"] - p[f"knee_{s}"], axis=1) + np.linalg.norm(
            p[f"knee_{s}"] - p[f"ankle_{s}"], axis=1
        )
        np.testing.assert_allclose(leg, 0.0254 * (16.7874 + 15.4942), atol=1e-6)
    fp = np.array(floor_pts)
    a = np.c_[fp[:, :2], np.ones(len(fp))]
    plane, *_ = np.linalg.lstsq(a, fp[:, 2], rcond=None)
    assert np.max(np.abs(a @ plane - fp[:, 2])) < 0.02
    assert np.hypot(*plane[:2]) < 0.02  # floor level within about 1 deg
    assert 1.2 < np.median(p["neck"][:, 2]) - plane[2] < 1.6
    d = p["pelvis"][60] - p["pelvis"][0]  # first 0.5 s (the path then curves: a figure 8)
    assert d[0] > 0.3 and abs(d[1]) < d[0]
    assert k.meta["keypoints"]["set"] == "bvh"


def test_missing_leg_joint_is_named(tmp_path):
    p = tmp_path / "noleg.bvh"
    p.write_text(SMALL.replace("LeftLeg", "LeftShin2").replace("LeftUpLeg", "RightUpLeg"))
    with pytest.raises(
        DataError, match=r"no joint for keypoint hip_l \(tried LeftUpLeg, LeftThigh"
    ):
        keypoints_from_bvh(p)


SQUAT_HIERARCHY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Neck
    {
      OFFSET 0 40 -4
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 20 0
      }
    }
    JOINT LeftArm
    {
      OFFSET 18 36 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftForeArm
      {
        OFFSET 0 -28 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT LeftHand
        {
          OFFSET 0 -25 0
          CHANNELS 3 Zrotation Xrotation Yrotation
        }
      }
    }
    JOINT RightArm
    {
      OFFSET -18 36 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT RightForeArm
      {
        OFFSET 0 -28 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT RightHand
        {
          OFFSET 0 -25 0
          CHANNELS 3 Zrotation Xrotation Yrotation
        }
      }
    }
  }
%LEGS%}
"""
LEG = """  JOINT {Side}UpLeg
  {
    OFFSET {x} -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT {Side}Leg
    {
      OFFSET 0 -42 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT {Side}Foot
      {
        OFFSET 0 -40 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT {Side}ToeBase
        {
          OFFSET 0 -6 13
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          {
            OFFSET 0 0 5
          }
        }
      }
    }
  }
"""


def write_squat_bvh(path, n_reps: int = 2, rate: float = 50.0, depth: float = 1.3):
    """A BVH squat in cm, Y up, facing +Z (X = left): knee flexion ``depth sin^2``, hips
    flexed by half of it, feet flat and fixed. Returns (time [s], knee flexion [rad])."""
    legs = "".join(
        LEG.replace("{Side}", s).replace("{x}", x) for s, x in (("Left", "9"), ("Right", "-9"))
    )
    text = SQUAT_HIERARCHY.replace("%LEGS%", legs)
    t = np.arange(int(n_reps * 2.0 * rate) + 1) / rate
    knee = depth * np.sin(np.pi * t / 2.0) ** 2
    hip = knee / 2
    # ankle at 8 cm above the floor, straight below the hip joint's x
    up = 42 * np.cos(hip) + 40 * np.cos(hip - knee)
    fwd = 42 * np.sin(hip) + 40 * np.sin(hip - knee)
    rows = []
    for k in range(t.size):
        h, kn = np.rad2deg(hip[k]), np.rad2deg(knee[k])
        root = [0.0, 8.0 + up[k] + 5.0, -fwd[k], 0, 0, 0]
        # rotation about X (left) by -a moves a down-pointing segment forward (+Z)
        leg = [0, -h, 0, 0, kn, 0, 0, h - kn, 0, 0, 0, 0]
        arms = [0, -30, 0, 0, -20, 0, 0, 0, 0] * 2
        rows.append(root + [0, 0, 0] + [0, 0, 0] + arms + leg + leg)
    body = "\n".join(" ".join(f"{v:.6f}" for v in r) for r in rows)
    path.write_text(f"{text}MOTION\nFrames: {t.size}\nFrame Time: {1 / rate:.6f}\n{body}\n")
    return t, knee


def test_bvh_squat_through_the_pipeline_input(tmp_path):
    """A BVH squat written here goes through input.keypoints (repetition split on the
    keypoint knee flexion) and the G1 keypoint IK: knee flexion from the BVH's FK equals
    the written angle, the robot's knees follow it within 0.15 rad."""
    from casretarget.config.problem import problem_from_dict
    from casretarget.pipeline import prepare_input
    from casretarget.robots.model import load_robot

    path = tmp_path / "squat.bvh"
    t, knee = write_squat_bvh(path)
    k = keypoints_from_bvh(path)
    assert k.meta["units"] == "cm"
    np.testing.assert_allclose(k.coordinate("knee_angle_l"), knee, atol=1e-6)  # 6 decimals
    heel = k.markers[:, KEYPOINTS.index("heel_l")]
    np.testing.assert_allclose(heel - heel[0], 0.0, atol=1e-6)  # feet fixed
    raw = {
        "name": "bvh",
        "robot": "g1",
        "input": {"file": str(path), "keypoints": "auto", "repetition": 2},
        "dt": 0.04,
        "n_basis": 8,
    }
    problem = problem_from_dict(raw)
    robot = load_robot("g1")
    mapped, motion = prepare_input(problem, robot)
    assert motion.meta["repetition"] == 1 and 1.5 < motion.duration < 2.5
    for side, c in (("left", "knee_angle_l"), ("right", "knee_angle_r")):
        err = mapped.joint(f"{side}_knee_joint") - motion.coordinate(c)
        assert np.max(np.abs(err)) < 0.15
    assert np.max(motion.coordinate("knee_angle_r")) == pytest.approx(1.3, abs=0.02)
