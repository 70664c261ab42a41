"""Motion operations: resampling, time scaling, cropping, frames, repetitions."""

from __future__ import annotations

import numpy as np
import pytest

from casretarget.base.errors import DataError
from casretarget.base.motion import Motion
from casretarget.io.motion_ops import (
    crop,
    opensim_to_robot_frame,
    resample,
    split_repetitions,
    time_scale,
)
from casretarget.io.synthetic import synthetic_squat


def ramp(n=11, dt=0.1, gap=None):
    t = np.arange(n) * dt
    c = np.stack([t * 2.0, -t], axis=1)
    if gap is not None:
        c[gap, 0] = np.nan
    mk = np.zeros((n, 1, 3))
    mk[:, 0, 0] = t
    return Motion(
        time=t,
        coordinate_names=["a", "b"],
        coordinates=c,
        marker_names=["m"],
        markers=mk,
        source="ramp",
        landmark_time=0.5,
    )


def test_motion_basics_and_errors():
    m = ramp()
    assert m.n_frames == 11 and m.rate_hz == pytest.approx(10.0)
    with pytest.raises(DataError, match=r"unknown coordinate 'c' \(valid: a, b\)"):
        m.coordinate("c")
    with pytest.raises(DataError, match="shape"):
        Motion(time=[0, 1], coordinate_names=["a"], coordinates=np.zeros((3, 1)))


def test_resample_linear_and_nan_aware():
    m = resample(ramp(gap=5), 0.025)
    assert m.n_frames == 41 and m.time[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(m.coordinate("b"), -m.time, atol=1e-12)
    a = m.coordinate("a")
    t = m.time
    bad = (t > 0.4 + 1e-9) & (t < 0.6 - 1e-9)
    assert np.isnan(a[bad]).all()  # neighbours of the gap at t = 0.5
    np.testing.assert_allclose(a[~bad], 2 * t[~bad], atol=1e-12)  # incl. exactly t = 0.4, 0.6
    np.testing.assert_allclose(m.markers[:, 0, 0], t, atol=1e-12)
    assert m.landmark_time == 0.5 and m.meta["resampled_dt"] == 0.025
    with pytest.raises(DataError):
        resample(ramp(), 0.0)


def test_time_scale():
    m = time_scale(ramp(), 2.0)
    assert m.duration == pytest.approx(2.0) and m.rate_hz == pytest.approx(5.0)
    assert m.landmark_time == pytest.approx(1.0)
    np.testing.assert_array_equal(m.coordinates, ramp().coordinates)
    assert time_scale(m, 0.25).meta["time_scale"] == pytest.approx(0.5)


def test_crop():
    m = crop(ramp(), 0.3, 0.7)
    assert m.time[0] == pytest.approx(0.3) and m.time[-1] == pytest.approx(0.7) and m.n_frames == 5
    assert m.landmark_time == 0.5
    r = crop(ramp(), 0.6, 1.0, rebase=True)
    assert r.time[0] == 0.0 and r.landmark_time is None
    assert r.meta["time_offset"] == pytest.approx(0.6)
    with pytest.raises(DataError, match="no sample"):
        crop(ramp(), 2.0, 3.0)


def test_opensim_to_robot_frame():
    c = np.array([[1.0, 2.0, 3.0, 0.4]])
    m = Motion(
        time=[0.0],
        coordinate_names=["pelvis_tx", "pelvis_ty", "pelvis_tz", "knee_angle_r"],
        coordinates=c,
        marker_names=["m"],
        markers=np.array([[[1.0, 2.0, 3.0]]]),
        meta={"frame": "opensim"},
    )
    r = opensim_to_robot_frame(m)
    # OpenSim X forward, Y up, Z right -> robot x forward, y left, z up.
    np.testing.assert_allclose(r.markers[0, 0], [1.0, -3.0, 2.0])
    np.testing.assert_allclose(r.coordinates[0], [1.0, -3.0, 2.0, 0.4])
    assert r.meta["frame"] == "robot"
    with pytest.raises(DataError, match="opensim"):
        opensim_to_robot_frame(r)


def test_split_repetitions_synthetic_three():
    m = synthetic_squat(duration=6.0, rate_hz=100.0, depth_deg=80.0, n_reps=3)
    m.coordinates[250:255, m.coordinate_index("knee_angle_r")] = np.nan  # gap in rep 2
    reps = split_repetitions(m, "knee_angle_r", min_prominence=np.radians(30))
    assert len(reps) == 3
    for k, r in enumerate(reps):
        assert r.time[0] == 0.0 and r.meta["repetition"] == k
        assert r.meta["source"] == "synthetic:squat"
        # Peak knee flexion at the landmark, standing (near 0) at both ends.
        i = int(np.argmin(np.abs(r.time - r.landmark_time)))
        assert r.coordinate("knee_angle_r")[i] == pytest.approx(np.radians(80), abs=1e-3)
        assert r.landmark_time == pytest.approx(1.0, abs=0.02)
        assert r.coordinate("knee_angle_r")[[0, -1]].max() < np.radians(1)
    assert reps[1].meta["time_offset"] == pytest.approx(2.0, abs=0.02)
    assert split_repetitions(m, min_prominence=np.radians(90)) == []


def test_synthetic_squat_is_labelled_and_plausible():
    m = synthetic_squat()
    assert m.source == "synthetic:squat" and m.meta["synthetic"] is True
    assert "not measured" in m.meta["description"]
    assert m.n_frames == 401 and m.rate_hz == pytest.approx(100.0)
    k = m.coordinate("knee_angle_r")
    i = int(np.argmax(k))
    assert m.time[i] == pytest.approx(m.landmark_time) and np.degrees(k[i]) == pytest.approx(70)
    # Flat feet, sagittal: thigh angle from vertical = knee - ankle; hip = thigh + pelvis tilt.
    thigh = k - m.coordinate("ankle_angle_r")
    np.testing.assert_allclose(
        m.coordinate("hip_flexion_r"), thigh - m.coordinate("pelvis_tilt"), atol=1e-12
    )
    assert np.all(np.abs(np.diff(k)) < 0.02)  # smooth at 100 Hz
