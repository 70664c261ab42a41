"""Readers on small files written here: units, gaps, separators, malformed headers."""

from __future__ import annotations

import numpy as np
import pytest

from casretarget.errors import DataError
from casretarget.readers import read_c3d, read_mot, read_motion, read_trc

MOT_HEADER = "Coordinates\nversion=1\nnRows=3\nnColumns=4\ninDegrees={deg}\nendheader\n"


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_mot_degrees_tabs(tmp_path):
    p = write(
        tmp_path,
        "a.mot",
        MOT_HEADER.format(deg="yes")
        + "time\tknee_angle_r\tpelvis_ty\tpelvis_tilt\n"
        + "0.00\t90\t0.9\t-10\n0.01\t\t0.8\t-20\n0.02\t45\t0.7\t-30\t\n",
    )
    m = read_mot(p)
    assert m.coordinate_names == ["knee_angle_r", "pelvis_ty", "pelvis_tilt"]
    np.testing.assert_allclose(m.coordinate("knee_angle_r")[[0, 2]], [np.pi / 2, np.pi / 4])
    assert np.isnan(m.coordinate("knee_angle_r")[1])  # blank cell = missing
    np.testing.assert_allclose(m.coordinate("pelvis_ty"), [0.9, 0.8, 0.7])  # never converted
    np.testing.assert_allclose(m.coordinate("pelvis_tilt"), np.radians([-10, -20, -30]))
    assert m.mask.tolist() == [[True] * 3, [False, True, True], [True] * 3]
    assert m.rate_hz == pytest.approx(100.0) and m.n_frames == 3
    assert m.meta["frame"] == "opensim" and m.meta["in_degrees"]


def test_mot_radians_spaces(tmp_path):
    p = write(
        tmp_path,
        "a.sto",
        MOT_HEADER.format(deg="no") + "time knee_angle_r pelvis_tx\n0 1.0 0.5\n0.005 nan 0.6\n",
    )
    m = read_motion(p)
    np.testing.assert_allclose(m.coordinate("knee_angle_r")[0], 1.0)
    assert np.isnan(m.coordinate("knee_angle_r")[1])
    assert m.rate_hz == pytest.approx(200.0)


@pytest.mark.parametrize(
    "text, line, needle",
    [
        ("version=1\ninDegrees=yes\ntime a\n0 1\n", 4, "endheader"),
        ("version=1\nendheader\ntime a\n0 1\n", 2, "inDegrees"),
        ("inDegrees=yes\nendheader\nt a\n0 1\n", 3, "time"),
        ("inDegrees=yes\nendheader\ntime a\n0 1\n0.1 2 3\n", 5, "3 values"),
        ("inDegrees=yes\nendheader\ntime a\n0 1\n0.1 x\n", 5, "'x'"),
        ("inDegrees=maybe\nendheader\ntime a\n0 1\n", None, "yes or no"),
    ],
)
def test_mot_malformed(tmp_path, text, line, needle):
    p = write(tmp_path, "bad.mot", text)
    with pytest.raises(DataError, match=needle) as e:
        read_mot(p)
    assert str(p) in str(e.value)
    if line is not None:
        assert f"{p}:{line}:" in str(e.value)


def test_mot_time_not_increasing(tmp_path):
    p = write(tmp_path, "t.mot", "inDegrees=no\nendheader\ntime a\n0 1\n0 2\n")
    with pytest.raises(DataError, match="strictly increasing"):
        read_mot(p)


def trc_text(units="mm", sep="\t", rows=None, n_markers=2):
    names = sep.join(f"M{i}{sep}{sep}" if sep == "\t" else f"M{i}" for i in range(n_markers))
    xyz = sep.join(f"X{i + 1}{sep}Y{i + 1}{sep}Z{i + 1}" for i in range(n_markers))
    head = (
        f"PathFileType{sep}4{sep}(X/Y/Z){sep}x.trc\n"
        f"DataRate{sep}CameraRate{sep}NumFrames{sep}NumMarkers{sep}Units\n"
        f"100{sep}100{sep}2{sep}{n_markers}{sep}{units}\n"
        f"Frame#{sep}Time{sep}{names}\n"
        f"{sep}{sep}{xyz}\n\n"
    )
    return head + "\n".join(sep.join(r) for r in rows) + "\n"


def test_trc_mm_tabs_gaps(tmp_path):
    rows = [
        ["1", "0.00", "1000", "2000", "3000", "10", "20", "30", ""],
        ["2", "0.01", "", "", "", "11", "21", "31"],
        ["3", "0.02", "1000", "2000", "3000"],  # trailing marker missing
    ]
    m = read_trc(write(tmp_path, "a.trc", trc_text("mm", "\t", rows)))
    assert m.marker_names == ["M0", "M1"]
    np.testing.assert_allclose(m.markers[0], [[1, 2, 3], [0.01, 0.02, 0.03]])
    assert np.isnan(m.markers[1, 0]).all() and np.isnan(m.markers[2, 1]).all()
    assert m.marker_mask.tolist() == [[True, True], [False, True], [True, False]]
    assert m.meta["units"] == "mm" and m.meta["data_rate_hz"] == 100.0
    np.testing.assert_allclose(m.marker("M1")[1], [0.011, 0.021, 0.031])


def test_trc_m_spaces(tmp_path):
    rows = [["1", "0", "1", "2", "3", "4", "5", "6"], ["2", "0.01", "1", "2", "3", "4", "5", "7"]]
    m = read_motion(write(tmp_path, "a.trc", trc_text("m", " ", rows)))
    np.testing.assert_allclose(m.markers[1, 1], [4, 5, 7])


@pytest.mark.parametrize(
    "mutate, line, needle",
    [
        (lambda t: t.replace("\tmm\n", "\tinch\n"), 3, "Units"),
        (lambda t: t.replace("Units", "Unitz"), 2, "Units"),
        (lambda t: t.replace("\t2\tmm", "\t3\tmm"), 4, "NumMarkers=3"),
        (lambda t: t.replace("PathFileType", "Hello"), 1, "PathFileType"),
        (lambda t: t.replace("\t20\t", "\tabc\t"), 7, "'abc'"),
        (lambda t: t.replace("\t30\t", "\t30\t1\t2\t"), 7, "cells"),
    ],
)
def test_trc_malformed(tmp_path, mutate, line, needle):
    rows = [["1", "0.00", "1", "2", "3", "10", "20", "30", ""]]
    p = write(tmp_path, "bad.trc", mutate(trc_text("mm", "\t", rows)))
    with pytest.raises(DataError, match=needle) as e:
        read_trc(p)
    assert f"{p}:{line}:" in str(e.value)


def test_unknown_extension_lists_valid(tmp_path):
    with pytest.raises(DataError, match=r"\.c3d.*\.mot.*\.sto.*\.trc"):
        read_motion(write(tmp_path, "a.bvh", ""))
    with pytest.raises(DataError, match="does not exist"):
        read_motion(tmp_path / "missing.mot")


def test_c3d_roundtrip(tmp_path):
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [50.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("A", "B")
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, 2, 3))
    pts[:3, 0, :] = np.array([[100.0], [200.0], [300.0]])
    pts[:3, 1, 1] = 0.0  # all-zero point = missing
    c["data"]["points"] = pts
    c.add_parameter("POINT", "UNITS", ["mm"])
    p = tmp_path / "t.c3d"
    c.write(str(p))
    m = read_c3d(p)
    assert m.marker_names == ["A", "B"] and m.n_frames == 3
    assert m.rate_hz == pytest.approx(50.0) and m.meta["units"] == "mm"
    np.testing.assert_allclose(m.markers[:, 0], [[0.1, 0.2, 0.3]] * 3)
    assert np.isnan(m.markers[1, 1]).all() and m.marker_mask[:, 1].tolist() == [True, False, True]
    bad = write(tmp_path, "bad.c3d", "not a c3d")
    with pytest.raises(DataError, match="bad.c3d"):
        read_c3d(bad)


def test_mocap_dir_env_override(tmp_path, monkeypatch):
    from casretarget import data_paths

    monkeypatch.setenv(data_paths.ENV_VAR, str(tmp_path))
    assert data_paths.mocap_dir() == tmp_path.resolve()
    monkeypatch.setenv(data_paths.ENV_VAR, str(tmp_path / "absent"))
    assert data_paths.mocap_dir() is None
