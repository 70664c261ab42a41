"""Readers on small files written here: units, gaps, separators, malformed headers."""

from __future__ import annotations

import warnings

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


# --- exact values, meta and messages (issue #19: mutation testing of io/readers.py)


def messages(record):
    return [str(x.message) for x in record]


def error(reader, p, **kw):
    """The one-line message of the DataError that reading ``p`` raises."""
    with pytest.raises(DataError) as e:
        reader(p, **kw)
    return str(e.value)


def test_text_file_bad_bytes_replaced_and_read_errors(tmp_path, monkeypatch):
    from pathlib import Path

    p = tmp_path / "latin1.mot"
    p.write_bytes(b"comment=caf\xe9\ninDegrees=no\nendheader\ntime a\n0 1\n")
    assert read_mot(p).meta["header"] == {"comment": "caf\ufffd", "inDegrees": "no"}
    p.write_bytes(b"inDegrees=no\nendheader\ntime a\n\x00\n\x00\n")
    assert error(read_mot, p) == f"{p}:4: binary data (NUL byte) in a text motion file"

    def denied(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "read_text", denied)
    assert error(read_mot, p) == f"{p}: cannot read: Permission denied"


def test_mot_meta_header_blank_line_and_tab_names(tmp_path):
    text = (
        "Coordinates\nversion=1\nnrows=5\ncomment=a=b\ninDegrees=yes\nendheader\n\n"
        "time\tknee angle\tpelvis_tx\t\n0\t90\t1\n0.01\t45\t2\n"
    )
    p = write(tmp_path, "m.mot", text)
    with pytest.warns(DataWarning) as w:
        m = read_mot(p)
    warned = [
        f"{p}: line 3: header says nRows=5 but the file has 2 complete data rows (file truncated?)"
    ]
    assert messages(w) == warned
    assert m.coordinate_names == ["knee angle", "pelvis_tx"] and m.source == str(p)
    np.testing.assert_allclose(m.coordinates, [[np.pi / 2, 1.0], [np.pi / 4, 2.0]])
    np.testing.assert_allclose(m.time, [0.0, 0.01])
    assert m.meta == {
        "format": "mot",
        "frame": "opensim",
        "in_degrees": True,
        "header": {"version": "1", "nrows": "5", "comment": "a=b", "inDegrees": "yes"},
        "n_rows_header": 5,
        "warnings": warned,
    }


def test_mot_more_rows_than_header_says_and_time_only(tmp_path):
    p = write(tmp_path, "m.mot", "nRows=1\ninDegrees=no\nendheader\ntime a_tx\n0 1\n0.5 2\n")
    m = read_mot(p)
    assert m.meta["n_rows_header"] == 1 and "warnings" not in m.meta
    for deg in ("yes", "no"):
        p = write(tmp_path, "t.mot", f"inDegrees={deg}\nendheader\ntime\n0\n0.01\n")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            m = read_mot(p)
        assert m.coordinate_names == [] and m.coordinates.shape == (2, 0)
        assert m.n_frames == 2 and "warnings" not in m.meta


@pytest.mark.parametrize(
    "text, expected",
    [
        ("inDegrees=no\nendheader\n", "3: no column-name line after 'endheader'"),
        ("inDegrees=no\nendheader\n\n  \n", "3: no column-name line after 'endheader'"),
        ("inDegrees=yes\nendheader\nt a\n0 1\n", "3: first column must be 'time', got 't'"),
        ("inDegrees=yes\nendheader\ntime a b a\n0 1 2 3\n", "3: duplicate column names ['a']"),
        (
            "version=1\nendheader\ntime a\n0 1\n",
            "2: header has no inDegrees=yes|no line; pass in_degrees=",
        ),
        (
            "inDegrees=maybe\nendheader\ntime a\n0 1\n",
            "1: unknown inDegrees value 'maybe' (valid: no, yes); expected yes or no",
        ),
        (
            "version=1\ninDegrees=yes\ntime a\n0 1\n",
            "4: no 'endheader' line found (OpenSim .mot/.sto; file truncated in the header?)",
        ),
        ("inDegrees=yes\nendheader\ntime a\n0 1\n0.1 x\n", "5: a: cannot read 'x' as a number"),
        ("inDegrees=no\nendheader\ntime\ta\n0\t1\n\t2\n", "5: time is missing or not finite"),
        (
            "inDegrees=no\nendheader\ntime a\n0 1\n0.1 2 3\n",
            "5: 3 values, expected 2 (one per column name)",
        ),
        ("inDegrees=no\nendheader\ntime a\n\n", "3: no data rows after the column names"),
        (
            "inDegrees=no\nendheader\ntime a\n0 1\n0.02 1\n0.01 1\n",
            "6: time 0.01 s is not after 0.02 s on line 5 (time must be strictly increasing)",
        ),
    ],
)
def test_mot_error_messages_exact(tmp_path, text, expected):
    p = write(tmp_path, "bad.mot", text)
    assert error(read_mot, p) == f"{p}:{expected}"


def test_mot_infinite_values_message_lists_five_columns(tmp_path):
    for n, listed in [(5, "a, b, c, d, e"), (6, "a, b, c, d, e ...")]:
        names = "abcdef"[:n]
        text = "inDegrees=no\nendheader\ntime " + " ".join(names)
        text += "\n0 " + " ".join(["inf"] * n) + "\n0.01 " + " ".join(["0.5"] * n) + "\n"
        p = write(tmp_path, f"i{n}.mot", text)
        with pytest.warns(DataWarning) as w:
            m = read_mot(p)
        assert messages(w) == [
            f"{p}: line 4: {n} infinite value(s) in coordinate(s) {listed}; masked as missing"
        ]
        assert np.isnan(m.coordinates[0]).all() and (m.coordinates[1] == 0.5).all()


def test_mot_empty_columns_message_lists_eight(tmp_path):
    for n, listed in [
        (8, "c0, c1, c2, c3, c4, c5, c6, c7"),
        (9, "c0, c1, c2, c3, c4, c5, c6, c7 ..."),
    ]:
        names = [f"c{k}" for k in range(n)]
        text = "inDegrees=no\nendheader\n" + "\t".join(["time", *names]) + "\n"
        text += "0" + "\t" * n + "\n0.01" + "\t" * n + "\n"
        p = write(tmp_path, f"e{n}.mot", text)
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            m = read_mot(p)
        assert [x.category for x in w] == [DataWarning]  # no RuntimeWarning (all-NaN max)
        assert messages(w) == [
            f"{p}: {n} coordinate(s) without any sample (all missing): {listed}; kept, masked"
        ]
        assert not m.mask.any() and m.meta["warnings"] == messages(w)


def test_mot_radians_check_message_and_limit(tmp_path):
    for n, listed in [(5, "a, b, c, d, e"), (6, "a, b, c, d, e ...")]:
        names = "abcdef"[:n]
        text = "inDegrees=no\nendheader\ntime " + " ".join(names) + " f_tx\n"
        text += "0 " + " ".join(["7"] * n) + " 100\n"
        p = write(tmp_path, f"r{n}.mot", text)
        with pytest.warns(DataWarning) as w:
            read_mot(p)
        assert messages(w) == [
            f"{p}: line 1: inDegrees=no but {listed} exceed 6.28 rad: are the values degrees?"
        ]
    p = write(tmp_path, "o.mot", "version=1\nendheader\ntime a b\n0 7 1\n")
    with pytest.warns(DataWarning) as w:
        m = read_mot(p, in_degrees=False)  # no inDegrees line: the warning names 'endheader'
    assert messages(w) == [
        f"{p}: line 2: inDegrees=no but a exceed 6.28 rad: are the values degrees?"
    ]
    assert m.meta["in_degrees"] is False
    p = write(tmp_path, "f.mot", f"inDegrees=no\nendheader\ntime a\n0 {2 * np.pi!r}\n0.1 -1\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # exactly one full turn is plausible: no warning
        m = read_mot(p)
    assert m.coordinates[0, 0] == 2 * np.pi


TRC_HEAD = "PathFileType\t4\t(X/Y/Z)\tx.trc\n"


def test_trc_meta_header_and_first_row_on_line_6(tmp_path):
    text = (
        TRC_HEAD
        + "DataRate\tCamera Rate\tNumFrames\tNumMarkers\tUnits\t\n"
        + "100\t\t120 Hz\t5\t2\tmm\textra\n"
        + "Frame#\tTime\tL Knee\t\t\tM1\t\t\n"
        + "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
        + "1\t0\t1000\t2000\t3000\t4\t5\t6\n"
        + "2\t0.01\t1\t2\t3\t4\t5\t6\n"
    )
    p = write(tmp_path, "m.trc", text)
    with pytest.warns(DataWarning) as w:
        m = read_trc(p)
    warned = [
        f"{p}: line 3: header says NumFrames=5 but the file has 2 data rows (file truncated?)"
    ]
    assert messages(w) == warned
    assert m.marker_names == ["L Knee", "M1"] and m.source == str(p)
    np.testing.assert_allclose(m.time, [0.0, 0.01])
    np.testing.assert_allclose(m.markers[0], [[1, 2, 3], [0.004, 0.005, 0.006]])
    header = {"DataRate": "100", "Camera Rate": "120 Hz", "NumFrames": "5"}
    header |= {"NumMarkers": "2", "Units": "mm"}
    assert m.meta == {
        "format": "trc",
        "frame": "opensim",
        "units": "mm",
        "data_rate_hz": 100.0,
        "header": header,
        "warnings": warned,
    }


def test_trc_spaces_in_header_lines_tabs_in_rows(tmp_path):
    text = (
        "PathFileType 4 (X/Y/Z) x.trc\n"
        + "DataRate CameraRate NumMarkers Units\n"
        + "0.5\t0.5\t1\tcm\n"
        + "Frame# Time M0\n"
        + "\t\tX1\tY1\tZ1\n"
        + "1\t0\t1\t2\t3\n"
        + "2\t2\t4\t5\n"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no NumFrames key: nothing to compare
        m = read_trc(write(tmp_path, "s.trc", text))
    assert m.meta["data_rate_hz"] == 0.5 and m.meta["units"] == "cm" and "warnings" not in m.meta
    np.testing.assert_allclose(m.markers[:, 0], [[0.01, 0.02, 0.03], [0.04, 0.05, np.nan]])


def test_trc_zero_markers(tmp_path):
    text = TRC_HEAD + "DataRate\tNumMarkers\tUnits\n60\t0\tm\nFrame#\tTime\n\n1\t0\n2\t0.5\n"
    m = read_trc(write(tmp_path, "z.trc", text))
    assert m.marker_names == [] and m.markers.shape == (2, 0, 3) and m.n_frames == 2


def test_trc_last_row_without_final_newline(tmp_path):
    head = trc_text("m", "\t", [["1", "0", "1", "2", "3", "4", "5", "6"]])
    for last, marker1 in [("4\t5\t6", [4, 5, 6]), ("4\t5\t", [4, 5, np.nan])]:
        p = write(tmp_path, "n.trc", head + "2\t0.01\t1\t2\t3\t" + last)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            m = read_trc(p)  # the last row is complete: kept
        assert m.n_frames == 2
        np.testing.assert_allclose(m.markers[1], [[1, 2, 3], marker1])
    p = tmp_path / "cr.trc"  # old Mac line ends (read as "\n"): the file ends with one
    p.write_bytes((head + "2\t0.01\t1\t2\t3\r").replace("\n", "\r").encode())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = read_trc(p)
    assert m.n_frames == 2 and np.isnan(m.markers[1, 1]).all()


def test_trc_row_with_frame_and_time_only_is_all_missing(tmp_path):
    rows = [["1", "0", "1", "2", "3", "4", "5", "6"], ["2", "0.01"], ["3", "0.02", "1", "2", "3"]]
    m = read_trc(write(tmp_path, "f.trc", trc_text("m", "\t", rows)))
    assert m.marker_mask.tolist() == [[True, True], [False, False], [True, False]]


def test_trc_infinite_marker_masked_with_warning(tmp_path):
    rows = [
        ["1", "0", "1", "2", "3", "4", "5", "6"],
        ["2", "0.01", "1", "2", "3", "4", "-inf", "6"],
    ]
    p = write(tmp_path, "i.trc", trc_text("mm", "\t", rows))
    with pytest.warns(DataWarning) as w:
        m = read_trc(p)
    assert messages(w) == [f"{p}: line 8: 1 infinite value(s) in marker(s) M1; masked as missing"]
    np.testing.assert_allclose(m.markers[1, 1], [0.004, np.nan, 0.006])  # only the value
    assert m.marker_mask.tolist() == [[True, True], [True, False]]


def trc_lines(n_markers=2, units="mm"):
    names = "\t".join(f"M{i}\t\t" for i in range(n_markers))
    xyz = "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(n_markers))
    return [
        TRC_HEAD.rstrip("\n"),
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits",
        f"100\t100\t1\t{n_markers}\t{units}",
        f"Frame#\tTime\t{names}",
        f"\t\t{xyz}",
        "1\t0\t1\t2\t3\t4\t5\t6",
    ]


def _set(k, v):
    def f(lines):
        lines[k] = v
        return lines

    return f


MARKERS_2 = "(frame, time, 3 x 2 markers)"


@pytest.mark.parametrize(
    "mutate, expected",
    [
        (lambda x: x[:5], "5: no data rows after the header"),
        (lambda x: x[:4], "4: a .trc needs 5 header lines, file ends early"),
        (_set(0, "X" * 50), f"1: expected 'PathFileType ...', got {'X' * 40!r}"),
        (_set(2, "100\t100\t1\t2"), "3: 4 header values for 5 keys on line 2"),
        (
            _set(1, "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnitz"),
            "2: header key 'Units' missing (found: DataRate, CameraRate, NumFrames, NumMarkers, "
            "Unitz)",
        ),
        (_set(1, ""), "2: header key 'DataRate' missing (found: none)"),
        (_set(3, "Time\tM0\t\t\tM1"), "4: expected 'Frame#  Time  <marker names>'"),
        (_set(3, "Frame#\tTime\tM0\t\t\tM0"), "4: duplicate marker names ['M0']"),
        (
            lambda x: [*x[:2], "100\t100\t1\t3\tmm", "Frame#\tTime\tM0\t\t\tM1\t\t\tM0", *x[4:]],
            "4: duplicate marker names ['M0']",
        ),
        (_set(3, "Frame#\tTime\tM0"), "4: 1 marker names but NumMarkers=2 on line 3"),
        (_set(2, "0.0\t100\t1\t2\tmm"), "3: DataRate=0.0, expected a rate > 0 [Hz]"),
        (_set(2, "x\t100\t1\t2\tmm"), "3: NumMarkers/DataRate are not numbers"),
        (_set(2, "100\t100\t1\t2\tft"), "3: unknown Units 'ft' (valid: cm, m, mm)"),
        (lambda x: [*x, "2", "3\t0.2\t1\t2\t3"], "7: row has no frame number and time"),
        (lambda x: [*x, "2\tabc\t1"], "7: Time: cannot read 'abc' as a number"),
        (lambda x: [*x, "2\t0.1\t1\tabc"], "7: marker: cannot read 'abc' as a number"),
        (lambda x: [*x, "2\t\t1\t2\t3\t4\t5\t6"], "7: time is missing or not finite"),
        (
            lambda x: [*x, "2\t0.1\t1\t2\t3\t4\t5\t6\t7"],
            f"7: 9 cells, expected at most 8 {MARKERS_2}",
        ),
    ],
)
def test_trc_error_messages_exact(tmp_path, mutate, expected):
    p = write(tmp_path, "bad.trc", "\n".join(mutate(trc_lines())) + "\n")
    assert error(read_trc, p) == f"{p}:{expected}"


def test_text_file_is_utf8_whatever_the_locale(tmp_path):
    import os
    import subprocess
    import sys

    p = tmp_path / "u.mot"
    p.write_bytes("inDegrees=no\nendheader\ntime\tgenou_\u00e9\n0\t1\n".encode())
    assert read_mot(p).coordinate_names == ["genou_\u00e9"]
    env = {**os.environ, "LC_ALL": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}
    env["PYTHONPATH"] = os.pathsep.join(sys.path)  # the same casretarget as this process
    code = "import sys; from casretarget.io.readers import read_mot; "
    code += "print(ascii(read_mot(sys.argv[1]).coordinate_names))"
    run = subprocess.run([sys.executable, "-c", code, str(p)], env=env, capture_output=True)
    assert run.returncode == 0, run.stderr.decode(errors="replace")
    assert run.stdout.decode().strip() == ascii(["genou_\u00e9"])  # ASCII locale: still UTF-8


BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  End Site
  {
    OFFSET 0 10 0
  }
}
MOTION
Frames: 2
Frame Time: 0.01
0 0 0 0 0 0
1 0 0 0 0 0
"""


def test_read_motion_bvh(tmp_path):
    from casretarget.io.readers import read_bvh

    p = write(tmp_path, "t.bvh", BVH)
    for m in (read_motion(p), read_bvh(p)):
        assert m.marker_names == ["Hips", "Hips_end"] and m.meta["format"] == "bvh"
        np.testing.assert_allclose(m.time, [0.0, 0.01])


def test_read_motion_unknown_extension_message(tmp_path):
    valid = "(valid: .bvh, .c3d, .mot, .sto, .trc)"
    p = write(tmp_path, "a.fbx", "x")
    assert error(read_motion, p) == f"{p}: unknown motion file extension '.fbx' {valid}"
    p = write(tmp_path, "noext", "x")
    assert error(read_motion, p) == f"{p}: unknown motion file extension '(none)' {valid}"
    p = write(tmp_path, "UP.TRC", "\n".join(trc_lines()) + "\n")
    assert read_motion(p).meta["format"] == "trc"


# --- C3D: files written with ezc3d, and a stand-in for ezc3d for what it cannot write


def c3d_file(path, units=None, rate=50.0, labels=("A", "B"), pts=None):
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    if units is not None:
        c.add_parameter("POINT", "UNITS", [units])
    if pts is None:
        pts = np.ones((4, len(labels), 2))
        pts[:3, :, 0] = [[1.0, 4.0], [2.0, 5.0], [3.0, 6.0]]
    c["data"]["points"] = pts
    c.write(str(path))
    return path


@pytest.mark.parametrize(
    "units, scale, read_as",
    [(None, 1e-3, "mm"), (" ", 1e-3, "mm"), ("m", 1.0, "m"), ("CM", 1e-2, "cm")],
)
def test_c3d_units(tmp_path, units, scale, read_as):
    p = c3d_file(tmp_path / "u.c3d", units=units)
    m = read_c3d(p)
    np.testing.assert_allclose(m.markers[0], np.array([[1, 2, 3], [4, 5, 6]]) * scale)
    assert m.meta == {
        "format": "c3d",
        "frame": "c3d",
        "units": read_as,
        "data_rate_hz": 50.0,
        "first_frame": 0,
    }
    assert m.source == str(p) and m.marker_names == ["A", "B"]
    np.testing.assert_allclose(m.time, [0.0, 0.02])


def test_c3d_errors(tmp_path):
    p = c3d_file(tmp_path / "u.c3d", units="inch")
    assert error(read_c3d, p) == f"{p}: POINT:UNITS: unknown unit 'inch' (valid: cm, m, mm)"
    p = tmp_path / "missing.c3d"
    assert error(read_c3d, p) == f"{p}: file does not exist"


class FakeEzc3d:
    """Stands in for the ``ezc3d`` module: ``c3d(path)`` returns the given dictionary."""

    def __init__(self, content):
        self.content = content

    def c3d(self, path):
        return self.content


def fake_c3d(monkeypatch, tmp_path, point, pts, meta_points=None, frame_rate=25.0, first=7):
    import sys

    data = {"points": pts}
    if meta_points is not None:
        data["meta_points"] = meta_points
    content = {
        "parameters": {} if point is None else {"POINT": point},
        "data": data,
        "header": {"points": {"frame_rate": frame_rate, "first_frame": first}},
    }
    monkeypatch.setitem(sys.modules, "ezc3d", FakeEzc3d(content))
    return write(tmp_path, "fake.c3d", "x")


def test_c3d_defaults_without_point_parameters(tmp_path, monkeypatch):
    pts = np.ones((4, 2, 3))
    p = fake_c3d(monkeypatch, tmp_path, None, pts)
    m = read_c3d(p)
    assert m.marker_names == ["point0", "point1"] and m.meta["units"] == "mm"
    assert m.meta["data_rate_hz"] == 25.0 and m.meta["first_frame"] == 7
    np.testing.assert_allclose(m.time, [0, 0.04, 0.08])
    np.testing.assert_allclose(m.markers, 1e-3)
    p = fake_c3d(monkeypatch, tmp_path, {"LABELS": {}, "UNITS": {}, "RATE": {}}, pts)
    m = read_c3d(p)
    assert m.marker_names == ["point0", "point1"] and m.meta["data_rate_hz"] == 25.0
    p = fake_c3d(monkeypatch, tmp_path, {"UNITS": {"value": []}}, pts)
    assert read_c3d(p).meta["units"] == "mm"


def test_c3d_rate_parameter_labels_and_residuals(tmp_path, monkeypatch):
    pts = np.ones((4, 3, 2))
    res = np.zeros((1, 3, 2))
    res[0, 2, 1] = -1.0  # a negative residual: missing, whatever the coordinates say
    point = {"LABELS": {"value": ["A"]}, "UNITS": {"value": ["m"]}, "RATE": {"value": [0.5]}}
    p = fake_c3d(monkeypatch, tmp_path, point, pts, {"residuals": res})
    m = read_c3d(p)
    assert m.marker_names == ["A", "point1", "point2"] and m.meta["data_rate_hz"] == 0.5
    assert m.marker_mask.tolist() == [[True] * 3, [True, True, False]]
    np.testing.assert_allclose(m.time, [0, 2])
    point["RATE"] = {"value": [0.0]}
    p = fake_c3d(monkeypatch, tmp_path, point, pts)
    assert error(read_c3d, p) == f"{p}: POINT:RATE is 0.0, expected > 0"
    p = fake_c3d(monkeypatch, tmp_path, {}, np.ones((4, 0, 2)))
    assert error(read_c3d, p) == f"{p}: no 3-D points in the file"
    p = fake_c3d(monkeypatch, tmp_path, {}, np.ones((4, 1, 2)), {})
    assert read_c3d(p).marker_names == ["point0"]


def test_c3d_real_squat(mocap_dir):
    m = read_c3d(mocap_dir / "dart_squat_c3d/squat.c3d")
    assert m.meta["format"] == "c3d" and m.meta["units"] == "mm"
    assert m.meta["data_rate_hz"] == 120.0 and len(m.marker_names) == 53
    assert m.markers.shape == (m.n_frames, 53, 3) and not m.marker_mask.all()
    assert np.nanmax(np.abs(m.markers)) < 5.0  # metres, not mm
