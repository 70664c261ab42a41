"""The real recordings in ../shared/data/mocap (see SOURCES.md there); skipped if absent."""

from __future__ import annotations

import numpy as np
import pytest

from casretarget.io.motion_ops import split_repetitions
from casretarget.io.readers import read_motion
from casretarget.robots.joint_map import JointMap
from casretarget.robots.model import load_robot

pytestmark = pytest.mark.data

# (file, frames, rate [Hz], coordinates, markers, units) as listed in SOURCES.md / parsed.
TABLE = [
    ("opencap_lab_expert1/squats1.mot", 1302, 100, 35, 0, None),
    ("opencap_lab_expert1/squatsAsym1.mot", 1318, 100, 35, 0, None),
    ("opencap_lab_expert1/squats1.trc", 1302, 100, 0, 51, "mm"),
    ("opencap_lab_subject4/squats1_ik.mot", 1346, 100, 33, 0, None),
    ("opencap_lab_subject4/squats1.trc", 1346, 100, 0, 51, "m"),
    ("opencap_video_squat/squats1_videoAndMocap.mot", 801, 100, 35, 0, None),
    ("addbio_uploads_misc/DLS01_ik.mot", 2122, 200, 35, 0, None),
    ("addbio_uploads_misc/DLS01.trc", 2122, 200, 0, 46, "m"),
    ("addbio_uploads_misc/markers_Squat2.trc", 460, 100, 0, 61, "m"),
    ("dart_squat_c3d/squat.c3d", 2539, 120, 0, 53, "mm"),
]

# (file, signal, repetitions)
REPS = [
    ("opencap_lab_expert1/squats1.mot", "knee_angle_r", 5),
    ("opencap_lab_expert1/squats1.mot", "knee_angle_l", 5),
    ("opencap_lab_expert1/squatsAsym1.mot", "knee_angle_r", 5),
    ("opencap_lab_expert1/squatsAsym1.mot", "knee_angle_l", 5),
    ("opencap_lab_subject4/squats1_ik.mot", "knee_angle_r", 5),
    ("opencap_lab_subject4/squatsAsym1_ik.mot", "knee_angle_r", 5),
    ("opencap_lab_subject4/squatsAsym1_ik.mot", "knee_angle_l", 5),
    ("opencap_video_squat/squats1_videoAndMocap.mot", "knee_angle_r", 5),
    ("addbio_uploads_misc/DLS01_ik.mot", "knee_angle_r", 5),
    ("opencap_lab_expert1/STS1.mot", "knee_angle_r", 4),
]


@pytest.fixture(scope="module")
def load(mocap_dir):
    cache = {}

    def get(rel):
        if rel not in cache:
            cache[rel] = read_motion(mocap_dir / rel)
        return cache[rel]

    return get


def test_every_file_loads(mocap_dir):
    files = sorted(p for ext in ("*.mot", "*.trc", "*.c3d") for p in mocap_dir.rglob(ext))
    assert len(files) >= 30
    for p in files:
        m = read_motion(p)
        assert m.n_frames > 100, p
        assert np.isfinite(m.rate_hz), p
        if m.coordinate_names:
            assert m.mask.mean() > 0.99, p
        if m.marker_names:
            assert m.marker_mask.mean() > 0.9, p
            # Markers in metres: a person fits in a few metres of lab.
            assert np.nanmax(np.abs(m.markers)) < 10.0, p


@pytest.mark.parametrize("rel, frames, rate, n_coord, n_mark, units", TABLE)
def test_table(load, rel, frames, rate, n_coord, n_mark, units):
    m = load(rel)
    assert m.n_frames == frames
    assert m.rate_hz == pytest.approx(rate, rel=1e-3)
    assert len(m.coordinate_names) == n_coord and len(m.marker_names) == n_mark
    if units:
        assert m.meta["units"] == units


def test_units_converted(load):
    e = load("opencap_lab_expert1/squats1.mot")  # degrees in the file
    s = load("opencap_lab_subject4/squats1_ik.mot")  # radians in the file
    assert e.meta["in_degrees"] and not s.meta["in_degrees"]
    # SOURCES.md: knee flexion R 0-105 deg (expert1), 4-99 deg (subject4).
    assert np.degrees(np.nanmax(e.coordinate("knee_angle_r"))) == pytest.approx(105, abs=1.5)
    assert np.degrees(np.nanmax(s.coordinate("knee_angle_r"))) == pytest.approx(99, abs=1.5)
    for m in (e, s):  # pelvis height in metres, not converted
        assert 0.4 < np.nanmin(m.coordinate("pelvis_ty")) < np.nanmax(m.coordinate("pelvis_ty"))
        assert np.nanmax(m.coordinate("pelvis_ty")) < 1.2
    mm = load("opencap_lab_expert1/squats1.trc")
    m_ = load("opencap_lab_subject4/squats1.trc")
    for m in (mm, m_):  # Y up: markers span ~0 to ~1.8 m in height
        assert 1.2 < np.nanmax(m.markers[..., 1]) < 2.0
    c3d = load("dart_squat_c3d/squat.c3d")
    assert 0 < np.isnan(c3d.markers).mean() < 0.1  # some gaps, kept as NaN


@pytest.mark.parametrize("rel, signal, n", REPS)
def test_repetitions(load, rel, signal, n):
    reps = split_repetitions(load(rel), signal)
    assert len(reps) == n
    for r in reps:
        assert r.time[0] == 0.0 and 0 < r.landmark_time < r.duration
        i = int(np.argmin(np.abs(r.time - r.landmark_time)))
        assert r.coordinate(signal)[i] == pytest.approx(np.nanmax(r.coordinate(signal)))


@pytest.mark.parametrize("robot_name, map_name", [("g1", "g1_opensim"), ("talos", "talos_opensim")])
def test_expert1_squats_mapped(load, robot_name, map_name):
    robot = load_robot(robot_name)
    jm = JointMap.load(map_name)
    reps = split_repetitions(load("opencap_lab_expert1/squats1.mot"))
    assert len(reps) == 5
    knees = [
        robot.joint_names.index(n)
        for n in (
            ("left_knee_joint", "right_knee_joint")
            if robot_name == "g1"
            else ("leg_left_4_joint", "leg_right_4_joint")
        )
    ]
    for rep in reps:
        mm = jm.apply(rep, robot)
        assert mm.landmark_time == rep.landmark_time
        viol = {v["joint"]: v for v in mm.limit_violations(robot)}
        for j in knees:
            peak = np.nanmax(mm.joints[:, j])
            assert np.radians(90) < peak  # deep squats: knees beyond 90 deg
            inside = robot.q_min[j] <= np.nanmin(mm.joints[:, j]) and peak <= robot.q_max[j]
            assert inside or robot.joint_names[j] in viol
        # The pelvis goes down by more than 0.25 m in the robot frame (z up).
        assert np.nanmax(mm.pelvis[:, 2]) - np.nanmin(mm.pelvis[:, 2]) > 0.25
        k = int(np.argmin(np.abs(mm.time - mm.landmark_time)))
        assert mm.pelvis[k, 2] < mm.pelvis[0, 2] - 0.25
