"""Readers on small files written here: units, gaps, separators, malformed headers."""

from __future__ import annotations

import numpy as np
import pytest

from casretarget.base.errors import DataError, DataWarning
from casretarget.io.readers import read_c3d, read_mot, read_motion, read_trc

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
    with pytest.warns(DataWarning, match="nRows=3 but the file has 2"):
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
    with pytest.raises(DataError, match=r"\.bvh.*\.c3d.*\.mot.*\.sto.*\.trc"):
        read_motion(write(tmp_path, "a.fbx", ""))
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
    from casretarget.base import data_paths

    monkeypatch.setenv(data_paths.ENV_VAR, str(tmp_path))
    assert data_paths.mocap_dir() == tmp_path.resolve()
    monkeypatch.setenv(data_paths.ENV_VAR, str(tmp_path / "absent"))
    assert data_paths.mocap_dir() is None


# --- bad files: clear errors naming file and line, or a warning and masked samples


@pytest.mark.parametrize("reader, name", [(read_mot, "e.mot"), (read_trc, "e.trc")])
@pytest.mark.parametrize("text", ["", "\n\n  \n"])
def test_empty_file(tmp_path, reader, name, text):
    p = write(tmp_path, name, text)
    with pytest.raises(DataError, match=rf"{p}: file is empty"):
        reader(p)


def test_mot_truncated_in_header_or_before_data(tmp_path):
    p = write(tmp_path, "t.mot", "Coordinates\nversion=1\ninDeg")
    with pytest.raises(DataError, match=rf"{p}:3: no 'endheader'.*truncated"):
        read_mot(p)
    p = write(tmp_path, "t.mot", "inDegrees=no\nendheader\ntime\ta\n")
    with pytest.raises(DataError, match=rf"{p}:3: no data rows"):
        read_mot(p)


def test_mot_truncated_last_row_dropped_with_warning(tmp_path):
    text = MOT_HEADER.format(deg="no") + "time a b c\n0 1 2 3\n0.01 1 2 3\n0.02 1 2"
    with pytest.warns(DataWarning) as w:
        m = read_mot(write(tmp_path, "t.mot", text))
    msgs = [str(x.message) for x in w]
    assert any("line 10: last row has 3 of 4 values (file truncated?); dropped" in x for x in msgs)
    assert any("line 3: header says nRows=3 but the file has 2 complete" in x for x in msgs)
    assert m.n_frames == 2 and m.meta["warnings"] == msgs


def test_mot_short_row_in_the_middle_is_an_error(tmp_path):
    text = MOT_HEADER.format(deg="no") + "time a b c\n0 1 2 3\n0.01 1 2\n0.02 1 2 3\n"
    p = write(tmp_path, "t.mot", text)
    with pytest.raises(DataError, match=rf"{p}:9: 3 values, expected 4"):
        read_mot(p)


def test_mot_nan_only_column_masked_with_warning(tmp_path):
    text = "inDegrees=no\nendheader\ntime\ta\tb\n0\t1\t\n0.01\t2\tnan\n0.02\t3\t\n"
    with pytest.warns(DataWarning, match=r"1 coordinate\(s\) without any sample.*: b; kept"):
        m = read_mot(write(tmp_path, "n.mot", text))
    assert not m.mask[:, 1].any() and m.mask[:, 0].all()
    assert "without any sample" in m.meta["warnings"][0]


def test_mot_infinite_values_masked_with_warning(tmp_path):
    text = "inDegrees=no\nendheader\ntime a b\n0 1 2\n0.01 inf 2\n0.02 3 -inf\n"
    with pytest.warns(DataWarning, match=r"line 5: 2 infinite value\(s\) in coordinate\(s\) a, b"):
        m = read_mot(write(tmp_path, "i.mot", text))
    assert m.mask.tolist() == [[True, True], [False, True], [True, False]]


@pytest.mark.parametrize(
    "rows, line",
    [("0 1\n0.02 1\n0.01 1\n", 6), ("0 1\n0.01 1\n0.01 1\n", 6), ("0.5 1\n0 1\n", 5)],
)
def test_mot_time_not_increasing_names_the_lines(tmp_path, rows, line):
    p = write(tmp_path, "t.mot", "inDegrees=no\nendheader\ntime a\n" + rows)
    with pytest.raises(DataError, match=rf"{p}:{line}: time .* is not after .* on line {line - 1}"):
        read_mot(p)


def test_mot_units_header(tmp_path):
    p = write(tmp_path, "u.mot", "version=1\ninDegrees=radians\nendheader\ntime a\n0 1\n")
    with pytest.raises(DataError, match=rf"{p}:2: unknown inDegrees value 'radians'.*yes or no"):
        read_mot(p)
    m = read_mot(write(tmp_path, "u.mot", "indegrees = YES\nendheader\ntime a\n0 90\n"))
    np.testing.assert_allclose(m.coordinate("a"), [np.pi / 2])
    text = "inDegrees=no\nendheader\ntime knee_angle_r pelvis_tx\n0 5 10\n0.01 95 10\n"
    with pytest.warns(DataWarning, match=r"line 1: inDegrees=no but knee_angle_r exceed"):
        read_mot(write(tmp_path, "d.mot", text))  # pelvis_tx is metres: not suspicious


def test_mot_binary_garbage(tmp_path):
    p = tmp_path / "b.mot"
    p.write_bytes(b"inDegrees=no\nendheader\n\x00\x01\x02")
    with pytest.raises(DataError, match=rf"{p}:3: binary data"):
        read_mot(p)


def test_trc_truncated_nan_marker_and_time(tmp_path):
    rows = [
        ["1", "0.00", "1", "2", "3", "", "", ""],
        ["2", "0.01", "1", "2", "3", "", "", ""],
        ["3", "0.02", "1", "2"],
    ]
    text = trc_text("m", "\t", rows).rstrip("\n")  # cut mid-row, no final newline
    with pytest.warns(DataWarning) as w:
        m = read_trc(write(tmp_path, "t.trc", text))
    msgs = " / ".join(str(x.message) for x in w)
    assert "line 9: last row has 4 of 8 cells and no final newline" in msgs
    assert "1 marker(s) without any sample (all missing): M1" in msgs
    assert "NumFrames=" not in msgs  # header says 2 frames
    assert m.n_frames == 2 and not m.marker_mask[:, 1].any()
    rows = [["1", "0.01", "1", "2", "3"], ["2", "0.00", "1", "2", "3"]]
    p = write(tmp_path, "t.trc", trc_text("m", "\t", rows))
    with pytest.raises(DataError, match=rf"{p}:8: time 0 s is not after 0.01 s on line 7"):
        read_trc(p)


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda t: t.replace("100\t100\t2", "0\t100\t2"), "DataRate=0"),
        (lambda t: t.replace("100\t100\t2", "inf\t100\t2"), "DataRate=inf"),
        (lambda t: t.replace("\t2\tmm", "\tinf\tmm"), "NumMarkers/DataRate are not numbers"),
        (
            lambda t: t.replace("\tmm\n", "\tinches\n"),
            r"unknown Units 'inches' \(valid: cm, m, mm\)",
        ),
    ],
)
def test_trc_bad_header_values(tmp_path, mutate, needle):
    rows = [["1", "0.00", "1", "2", "3", "10", "20", "30"]]
    p = write(tmp_path, "h.trc", mutate(trc_text("mm", "\t", rows)))
    with pytest.raises(DataError, match=needle) as e:
        read_trc(p)
    assert f"{p}:3:" in str(e.value)


def test_cli_shows_reader_warnings_and_reports_them(tmp_path, capsys):
    import json

    import yaml

    from casretarget.cli import main
    from casretarget.io.synthetic import synthetic_squat

    m = synthetic_squat(duration=1.0, rate_hz=50.0, depth_deg=40.0)
    lines = ["inDegrees=no", "endheader", "\t".join(["time", *m.coordinate_names])]
    for t, row in zip(m.time, m.coordinates, strict=True):
        cells = [f"{v:.8g}" for v in row]
        cells[m.coordinate_index("ankle_angle_l")] = ""  # a column without samples
        lines.append("\t".join([f"{t:.6f}", *cells]))
    (tmp_path / "m.mot").write_text("\n".join(lines) + "\n")
    problem = {
        "name": "masked",
        "robot": "g1",
        "input": {"file": "m.mot", "joint_map": "g1_opensim"},
        "dt": 0.05,
        "n_basis": 5,
        "solver": "unconstrained",
    }
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(problem))
    out = tmp_path / "out"
    assert (
        main(["run", str(tmp_path / "p.yaml"), "--out", str(out), "--no-sim", "--no-record"]) == 0
    )
    err = capsys.readouterr().err
    assert "casretarget: warning: " in err and "ankle_angle_l; kept, masked" in err
    assert "Traceback" not in err
    rep = json.loads((out / "report.json").read_text())
    assert any("ankle_angle_l" in w for w in rep["input"]["warnings"])
