"""Keypoints from markers: set recognition, joint-centre rules, gaps, real recordings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from casretarget.base.errors import ConfigError, DataError
from casretarget.base.motion import Motion
from casretarget.io.keypoints import (
    KEYPOINTS,
    builtin_marker_set,
    harrington_hip_centres,
    keypoints_from_markers,
    knee_flexion,
    marker_set_from_dict,
    recognise_marker_set,
)
from casretarget.io.readers import read_motion

PIG = {  # a standing Plug-in-Gait subject, robot-like frame (x fwd, y left, z up) [m]
    "LASI": [0.10, 0.12, 0.95],
    "RASI": [0.10, -0.12, 0.95],
    "LPSI": [-0.08, 0.05, 0.97],
    "RPSI": [-0.08, -0.05, 0.97],
    "LKNE": [0.0, 0.14, 0.50],
    "RKNE": [0.0, -0.14, 0.50],
    "LANK": [0.0, 0.13, 0.08],
    "RANK": [0.0, -0.13, 0.08],
    "LHEE": [-0.05, 0.10, 0.03],
    "RHEE": [-0.05, -0.10, 0.03],
    "LTOE": [0.15, 0.11, 0.02],
    "RTOE": [0.15, -0.11, 0.02],
    "C7": [-0.06, 0.0, 1.45],
    "LSHO": [0.0, 0.18, 1.42],
    "RSHO": [0.0, -0.18, 1.42],
}


def _motion(markers: dict, n: int = 5, rot: np.ndarray | None = None, prefix: str = "") -> Motion:
    names = list(markers)
    pts = np.array([markers[k] for k in names], float)
    if rot is not None:
        pts = pts @ rot.T
    return Motion(
        time=np.arange(n) * 0.01,
        marker_names=[prefix + k for k in names],
        markers=np.repeat(pts[None], n, axis=0),
        source="test",
    )


def _kp(m: Motion, name: str) -> np.ndarray:
    return m.markers[:, KEYPOINTS.index(name)]


def test_harrington_regression_by_hand():
    """Hip centre of an axis-aligned pelvis equals the published formula evaluated by hand."""
    asis_l, asis_r = np.array([[0.0, 0.12, 1.0]]), np.array([[0.0, -0.12, 1.0]])
    psis_l, psis_r = np.array([[-0.15, 0.05, 1.0]]), np.array([[-0.15, -0.05, 1.0]])
    h = harrington_hip_centres(asis_l, asis_r, psis_l, psis_r)
    pw, pd = 240.0, 150.0  # [mm]
    expect_l = np.array([-0.24 * pd - 9.9, 0.33 * pw + 7.3, -0.30 * pw - 10.9]) / 1000
    np.testing.assert_allclose(h["hip_l"][0] - [0, 0, 1.0], expect_l, atol=1e-12)
    expect_r = expect_l * [1, -1, 1]
    np.testing.assert_allclose(h["hip_r"][0] - [0, 0, 1.0], expect_r, atol=1e-12)


def test_keypoints_invariant_to_lab_frame():
    """Any lab rotation with a coordinate-axis vertical (OpenSim Y up, yaw) and a
    subject prefix give the same robot-frame keypoints."""
    ref = keypoints_from_markers(_motion(PIG), "auto")
    lab = Rotation.from_euler("zx", [37.0, 90.0], degrees=True).as_matrix()  # z up -> y up
    other = keypoints_from_markers(_motion(PIG, rot=lab, prefix="Subj:"), "auto")
    assert other.meta["keypoints"]["set"] == "plug_in_gait"
    assert other.meta["frame"] == "robot"
    # Same shape up to a translation (the frame keeps the lab origin).
    a = ref.markers - _kp(ref, "pelvis")[:, None]
    b = other.markers - _kp(other, "pelvis")[:, None]
    np.testing.assert_allclose(a, b, atol=1e-9)
    # z is up, x forward: toes in front of heels, head above feet.
    assert np.all(_kp(ref, "toe_l")[:, 0] > _kp(ref, "heel_l")[:, 0])
    assert np.all(_kp(ref, "neck")[:, 2] > _kp(ref, "ankle_l")[:, 2] + 1.0)
    # Lone lateral markers moved medially by the default offsets.
    np.testing.assert_allclose(_kp(ref, "knee_l")[0, 1] - _kp(ref, "pelvis")[0, 1], 0.09, atol=1e-9)
    np.testing.assert_allclose(
        _kp(ref, "ankle_r")[0, 1] - _kp(ref, "pelvis")[0, 1], -0.095, atol=1e-9
    )


def test_knee_flexion_known_angle():
    """A leg bent by a known angle gives that knee flexion."""
    for ang in np.deg2rad([0.0, 30.0, 90.0, 120.0]):
        hip, knee = np.array([[0, 0, 1.0]]), np.array([[0, 0, 0.6]])
        ankle = knee + 0.4 * np.array([[-np.sin(ang), 0, -np.cos(ang)]])
        np.testing.assert_allclose(knee_flexion(hip, knee, ankle), [ang], atol=1e-9)


def test_gaps_stay_masked():
    m = _motion(PIG, n=6)
    m.markers[2, m.marker_names.index("LKNE")] = np.nan
    m.markers[4, m.marker_names.index("RASI")] = np.nan
    k = keypoints_from_markers(m, "plug_in_gait")
    bad = np.isnan(k.markers).any(axis=2)
    assert bad[2, KEYPOINTS.index("knee_l")] and not bad[2, KEYPOINTS.index("knee_r")]
    assert np.isnan(k.coordinate("knee_angle_l")[2]) and np.isfinite(
        k.coordinate("knee_angle_r")[2]
    )
    # a missing ASIS removes the pelvis frame: hips (regression) and medial offsets
    assert bad[4, KEYPOINTS.index("hip_l")] and bad[4, KEYPOINTS.index("knee_r")]
    assert not bad[[0, 1, 3, 5], : KEYPOINTS.index("elbow_l")].any()  # no elbow markers here


def test_unknown_set_lists_needed_markers():
    m = _motion({"A": [0, 0, 0], "B": [0, 0, 1]})
    with pytest.raises(DataError) as e:
        keypoints_from_markers(m, "auto")
    msg = str(e.value)
    assert "\n" not in msg and "match no known marker set" in msg
    for name in ("opencap lacks", "plug_in_gait lacks LASI", "cmu lacks LFWT", "r.ASIS"):
        assert name in msg
    with pytest.raises(ConfigError, match="unknown marker set 'vicon'.*valid: cmu, opencap"):
        keypoints_from_markers(m, "vicon")
    with pytest.raises(DataError, match="marker set cmu needs markers LFWT"):
        keypoints_from_markers(_motion(PIG), "cmu")


def test_user_marker_set_file(tmp_path):
    cfg = {
        "pelvis": {"asis": ["LASI", "RASI"], "psis": ["LPSI", "RPSI"]},
        "keypoints": {
            "knee_{s}": {"markers": ["{S}KNE"], "medial_m": 0.0},
            "neck": {"markers": ["C7"]},
        },
    }
    ms = marker_set_from_dict(cfg, "mine")
    k = keypoints_from_markers(_motion(PIG), ms)
    assert k.meta["keypoints"]["set"] == "mine"
    np.testing.assert_allclose(_kp(k, "knee_l")[0, 1] - _kp(k, "pelvis")[0, 1], 0.14, atol=1e-9)
    assert np.isnan(_kp(k, "toe_l")).all()  # not defined by the set: masked
    with pytest.raises(ConfigError, match=r"keypoints.*unknown keypoint 'kne_l'"):
        marker_set_from_dict({**cfg, "keypoints": {"kne_l": {"markers": ["X"]}}}, "bad")
    with pytest.raises(ConfigError, match=r"pelvis.asis: must be \[left marker, right marker\]"):
        marker_set_from_dict({**cfg, "pelvis": {"asis": ["LASI"], "psis": ["A", "B"]}}, "bad")


REAL = [
    ("opencap_lab_expert1/squats1.trc", "opencap"),
    ("opencap_lab_subject4/squats1.trc", "opencap"),
    ("addbio_uploads_misc/DLS01.trc", "opencap"),
    ("addbio_uploads_misc/markers_Squat2.trc", "plug_in_gait"),
    ("dart_squat_c3d/squat.c3d", "cmu"),
]


@pytest.mark.parametrize("rel,expected", REAL)
def test_real_marker_sets(mocap_dir, rel, expected):
    """Each real recording is recognised; segment lengths are human and nearly constant."""
    m = read_motion(mocap_dir / rel)
    k = keypoints_from_markers(m, "auto")
    assert k.meta["keypoints"]["set"] == expected
    for a, b in (("hip_l", "knee_l"), ("knee_r", "ankle_r")):
        d = np.linalg.norm(_kp(k, a) - _kp(k, b), axis=1)
        assert 0.3 < np.nanmedian(d) < 0.5
        assert (
            np.nanpercentile(d, 95) - np.nanpercentile(d, 5) < 0.08
        )  # skin markers slide: expert1's lateral knee marker moves 6 cm
    # Squats: both knees bend beyond 60 deg.
    assert np.nanmax(k.coordinates, axis=0).min() > np.deg2rad(60)


def test_real_regression_near_measured_hjc(mocap_dir):
    """OpenCap files give a hip-centre marker: the regression lies within 4 cm of it."""
    m = read_motion(mocap_dir / "opencap_lab_expert1/squats1.trc")
    g = m.marker
    h = harrington_hip_centres(g("L.ASIS"), g("r.ASIS"), g("L.PSIS"), g("r.PSIS"))
    assert np.nanmax(np.linalg.norm(h["hip_l"] - g("L_HJC"), axis=1)) < 0.04
    assert np.nanmax(np.linalg.norm(h["hip_r"] - g("R_HJC"), axis=1)) < 0.04


def test_real_knee_flexion_matches_mot(mocap_dir):
    """Peak knee flexion from the keypoints is within 0.15 rad of the expert IK (.mot)."""
    k = keypoints_from_markers(read_motion(mocap_dir / "opencap_lab_expert1/squats1.trc"))
    mot = read_motion(mocap_dir / "opencap_lab_expert1/squats1.mot")
    for c in ("knee_angle_r", "knee_angle_l"):
        assert abs(np.nanmax(k.coordinate(c)) - np.nanmax(mot.coordinate(c))) < 0.15


def test_builtin_sets_recognised_from_their_own_required_markers():
    for name in ("opencap", "plug_in_gait", "cmu"):
        assert recognise_marker_set(builtin_marker_set(name).required()).name == name


_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(),
    st.text(max_size=6),
    st.sampled_from(["LASI", "{S}KNE", "{s}_knee", "knee_l", "knee_{s}", "markers", "asis"]),
)
_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3),
        st.dictionaries(
            st.sampled_from(
                [
                    "pelvis",
                    "keypoints",
                    "asis",
                    "psis",
                    "markers",
                    "medial_m",
                    "knee_{s}",
                    "neck",
                    "hip_l",
                    "x",
                ]
            ),
            inner,
            max_size=4,
        ),
    ),
    max_leaves=10,
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cfg=_values)
def test_marker_set_files_raise_only_config_errors(cfg):
    """Any YAML content gives a marker set or a one-line ConfigError."""
    try:
        marker_set_from_dict(cfg, "fuzz")
    except ConfigError as e:
        assert "\n" not in str(e)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    labels=st.lists(
        st.sampled_from(sorted(PIG) + ["X", "Sub:LKNE", "Sub:LASI"]), min_size=1, unique=True
    ),
    nan_rows=st.lists(st.integers(0, 4), max_size=4),
)
def test_any_marker_subset_gives_keypoints_or_one_line_error(labels, nan_rows):
    """Subsets of the Plug-in-Gait markers (some prefixed, some frames missing): keypoints
    with NaN where markers miss, or a one-line DataError naming the missing markers."""
    pts = np.array([PIG.get(k.split(":")[-1], [0.0, 0.0, 0.5]) for k in labels], float)
    m = Motion(
        time=np.arange(5) * 0.01,
        marker_names=labels,
        markers=np.repeat(pts[None], 5, axis=0),
        source="test",
    )
    for r in nan_rows:
        if labels:
            m.markers[r, r % len(labels)] = np.nan
    try:
        k = keypoints_from_markers(m, "auto")
    except DataError as e:
        assert "\n" not in str(e)
        return
    assert k.markers.shape == (5, len(KEYPOINTS), 3)
    assert not np.isinf(k.markers).any()
