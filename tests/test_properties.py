"""Property-based tests of the readers and the problem loader.

1. Fuzzing: no input makes them raise anything but the project's own errors
   (:class:`~casretarget.base.errors.CasretargetError`). The generated files mix well-formed
   pieces with broken ones (missing cells, junk, truncation at any byte); most of these end
   at the first checks ("file is empty", "needs 5 header lines", "not a mapping").
2. Deep branches: ``mot_case`` / ``trc_case`` / ``problem_case`` build inputs that pass the
   first checks and carry one chosen flaw (duplicate column or marker names, unknown
   ``inDegrees``, infinite values, DataRate <= 0, unknown units, unknown joint maps, missing
   input files, ``crop_s`` with t1 <= t0, ...). Each test asserts that flaw's outcome (the
   error naming the file and field, or the warning) and, for loads that succeed, the values
   read back (times, angles in radians, markers in metres, problem fields).
   ``test_*_strategy_reaches_every_branch`` draws every flaw on purpose.

Example counts are modest to keep the suite fast; no timing assertions (``deadline=None``).
"""

from __future__ import annotations

import copy
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from casretarget.base.errors import CasretargetError, ConfigError
from casretarget.base.motion import Motion
from casretarget.config.problem import load_problem, problem_from_dict
from casretarget.fpca.config import fpca_config_from_dict, load_fpca_config
from casretarget.io.readers import read_mot, read_trc

SETTINGS = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

junk = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.sampled_from(["", " ", "nan", "NaN", "inf", "-inf", "1e999", "abc", "-", "1_0", "²"]),
    st.text(max_size=6),
)
names = st.one_of(
    st.sampled_from(["knee_angle_r", "pelvis_tx", "pelvis_tilt", "time", "a", "M1"]),
    st.text(st.characters(blacklist_categories=["Cs", "Zs", "Cc"]), min_size=1, max_size=8),
)
numbers = st.floats(-1e4, 1e4, allow_nan=False).map(lambda x: f"{x:.6g}")


@st.composite
def corrupted(draw, lines: list[str], sep: str) -> str:
    """Join ``lines`` after 0-3 random corruptions (a line dropped, duplicated, swapped or
    replaced, a cell replaced by junk, another separator) and maybe a truncation."""
    lines = list(lines)
    for _ in range(draw(st.integers(0, 3))):
        if not lines:
            break
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["drop", "dup", "swap", "junk_line", "junk_cell", "sep"]))
        if op == "drop":
            del lines[i]
        elif op == "dup":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "junk_line":
            lines[i] = draw(st.text(max_size=30))
        elif op == "junk_cell":
            c = lines[i].split(sep)
            c[draw(st.integers(0, len(c) - 1))] = draw(junk)
            lines[i] = sep.join(c)
        else:
            lines[i] = lines[i].replace(sep, draw(st.sampled_from(["\t", " ", ",", ""])))
    text = "\n".join(lines) + draw(st.sampled_from(["", "\n", "\r\n"]))
    if draw(st.integers(0, 3)) == 0:
        text = text[: draw(st.integers(0, len(text)))]
    return text


def _rows(draw, n: int, width: int, dt: float) -> list[list[str]]:
    return [[f"{k * dt:.6g}", *(draw(numbers) for _ in range(width))] for k in range(n)]


@st.composite
def mot_text(draw):
    sep = draw(st.sampled_from(["\t", " "]))
    cols = draw(
        st.lists(names, min_size=0, max_size=4, unique=True).filter(lambda c: "time" not in c)
    )
    n = draw(st.integers(1, 6))
    header = [
        "Coordinates",
        "version=1",
        f"nRows={draw(st.sampled_from([n, n + 3]))}",
        f"nColumns={len(cols) + 1}",
        f"inDegrees={draw(st.sampled_from(['yes', 'no']))}",
        "endheader",
    ]
    rows = [sep.join(r) for r in _rows(draw, n, len(cols), 0.01)]
    return draw(corrupted([*header, sep.join(["time", *cols]), *rows], sep))


@st.composite
def trc_text(draw):
    sep = draw(st.sampled_from(["\t", " "]))
    markers = draw(st.lists(names, min_size=0, max_size=3, unique=True))
    n = draw(st.integers(1, 5))
    units = draw(st.sampled_from(["mm", "m", "cm"]))
    head = [
        sep.join(["PathFileType", "4", "(X/Y/Z)", "x.trc"]),
        sep.join(["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units"]),
        sep.join(["100", "100", str(draw(st.sampled_from([n, n + 2]))), str(len(markers)), units]),
        sep.join(["Frame#", "Time", *markers]),
        sep.join(f"X{i}{sep}Y{i}{sep}Z{i}" for i in range(len(markers))),
    ]
    rows = [
        sep.join([str(k + 1), *r]) for k, r in enumerate(_rows(draw, n, 3 * len(markers), 0.01))
    ]
    return draw(corrupted([*head, *rows], sep))


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("properties")


def _check_reader(reader, path, text: str) -> None:
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            m = reader(path)
        except CasretargetError:
            return
    assert isinstance(m, Motion)
    assert m.n_frames >= 1 and np.all(np.diff(m.time) > 0)
    assert m.coordinates.shape == (m.n_frames, len(m.coordinate_names))
    assert m.markers.shape == (m.n_frames, len(m.marker_names), 3)
    assert not np.isinf(m.coordinates).any() and not np.isinf(m.markers).any()


@SETTINGS
@given(text=st.one_of(mot_text(), st.text(max_size=200)))
def test_read_mot_raises_only_project_errors(scratch, text):
    _check_reader(read_mot, scratch / "x.mot", text)


@SETTINGS
@given(text=st.one_of(trc_text(), st.text(max_size=200)))
def test_read_trc_raises_only_project_errors(scratch, text):
    _check_reader(read_trc, scratch / "x.trc", text)


# --- problem files

GOOD: dict[str, Any] = {
    "name": "p",
    "robot": "g1",
    "input": {
        "synthetic": {"kind": "squat", "duration_s": 1.0, "depth_deg": 40.0},
        "joint_map": "g1_opensim",
        "slowdown": 1.0,
    },
    "dt": 0.02,
    "n_basis": 6,
    "tolerances": {"foot_height_m": 0.001, "com_margin_m": 0.02},
    "solver": {"name": "ipopt", "options": {"max_iter": 10}},
    "penalty": {"lambda": {"foot_height": 1.0e5}},
    "tracking": {"weights": {"left_knee_joint": 2.0}},
    "regularisation": {"roughness": 1.0e-6},
    "simulation": {"hold_s": 1.0},
    "unconstrained": {"base": "pelvis"},
}
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**400), 10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["g1", "talos", "g1_opensim", "squat", "1e-3", "mocap:x.mot", "a.yaml"]),
    st.dates(),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.one_of(st.text(max_size=8)), inner)
    ),
    max_leaves=8,
)
FIELDS = [
    "name",
    "robot",
    "input",
    "input.synthetic",
    "input.synthetic.duration_s",
    "input.synthetic.kind",
    "input.file",
    "input.joint_map",
    "input.slowdown",
    "input.repetition",
    "input.crop_s",
    "dt",
    "n_basis",
    "tolerances",
    "tolerances.foot_height_m",
    "solver",
    "solver.name",
    "solver.options",
    "penalty.lambda",
    "tracking.weights",
    "tracking.weights.left_knee_joint",
    "regularisation",
    "simulation",
    "unconstrained.base",
    "extra",
]


@st.composite
def mutated(draw, good: dict, fields: list[str]):
    """``good`` with 1-3 of ``fields`` (dotted; ``a.0`` = list item 0) removed or replaced."""
    raw = copy.deepcopy(good)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(fields)).split(".")
        d = raw
        for k, nxt in zip(path[:-1], path[1:], strict=True):
            key = min(int(k), len(d) - 1) if isinstance(d, list) else k
            child = d[key] if isinstance(d, list) else d.get(key)
            if nxt.isdigit() and not (isinstance(child, list) and child):
                child = [{}]
            elif not nxt.isdigit() and not isinstance(child, dict):
                child = {}
            d[key] = child
            d = child
        last = path[-1]
        drop = draw(st.integers(0, 4)) == 0
        if isinstance(d, list):
            i = min(int(last), len(d) - 1)
            if drop and len(d) > 1:
                d.pop(i)
            else:
                d[i] = draw(values)
        elif drop:
            d.pop(last, None)
        else:
            d[last] = draw(values)
    return raw


def mutated_problem():
    return mutated(GOOD, FIELDS)


@SETTINGS
@given(raw=mutated_problem())
def test_problem_loader_raises_only_project_errors(scratch, raw):
    p = scratch / "p.yaml"
    p.write_text(yaml.safe_dump(raw, allow_unicode=True))
    try:
        load_problem(p)
    except CasretargetError:
        pass


@SETTINGS
@given(raw=values)
def test_problem_from_any_object_raises_only_project_errors(raw):
    try:
        problem_from_dict(raw)
    except CasretargetError:
        pass


@SETTINGS
@given(text=st.one_of(st.text(max_size=200), mot_text()))
def test_problem_yaml_text_raises_only_project_errors(scratch, text):
    p = scratch / "t.yaml"
    p.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        load_problem(p)
    except CasretargetError:
        pass


# --- deep branches: files and problems that pass the first checks, each with one flaw
#
# The strategies above mostly stop at the door ("file is empty", "needs 5 header lines", "not
# a mapping"). The cases below are well-formed except for one chosen flaw, so each reaches the
# branch that handles it, and the test asserts that branch's outcome (error, warning or the
# values read back). test_*_reaches_every_branch shows that a fixed-seed run hits all of them.

ROT = ["knee_angle_r", "hip_flexion_l", "pelvis_tilt", "lumbar_extension"]
TRANS = ["pelvis_tx", "pelvis_ty", "pelvis_tz"]
exact = st.floats(-170.0, 170.0, allow_nan=False).map(lambda x: round(x, 4))
MOT_FLAWS = {
    "none": None,
    "dup_column": r"duplicate column names",
    "in_degrees_unknown": r"unknown inDegrees value",
    "no_in_degrees": r"header has no inDegrees=yes\|no line",
    "no_endheader": r"no 'endheader' line found",
    "time_not_first": r"first column must be 'time'",
    "not_a_number": r"cannot read 'abc' as a number",
    "time_not_increasing": r"is not after .* \(time must be strictly increasing\)",
    "short_row": r"values, expected \d+ \(one per column name\)",
    "inf_value": r"infinite value\(s\) in coordinate\(s\)",
    "empty_column": r"without any sample \(all missing\)",
    "truncated_last_row": r"last row has \d+ of \d+ values",
    "nrows_more": r"header says nRows=\d+ but the file has",
    "big_radians": r"inDegrees=no but .* exceed",
}
MOT_WARNINGS = {"inf_value", "empty_column", "truncated_last_row", "nrows_more", "big_radians"}


@st.composite
def mot_case(draw, flaw: str | None = None):
    """``(text, flaw, time, names, values, in_degrees)``: a .mot with at most one flaw
    (``flaw``, or one drawn from :data:`MOT_FLAWS`)."""
    flaw = flaw or draw(st.sampled_from(sorted(MOT_FLAWS)))
    sep = draw(st.sampled_from(["\t", " "]))
    names = draw(st.lists(st.sampled_from(ROT + TRANS), min_size=2, max_size=5, unique=True))
    n = draw(st.integers(3, 6))
    in_deg = draw(st.booleans()) if flaw != "big_radians" else False
    t = [round(0.01 * k + draw(st.floats(0, 0.004)), 6) for k in range(n)]
    vals = [[draw(exact) / (1.0 if in_deg else 100.0) for _ in names] for _ in range(n)]
    i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, len(names) - 1))
    cells = [[repr(x) for x in row] for row in vals]
    if flaw == "inf_value":
        cells[i][j], vals[i][j] = draw(st.sampled_from(["inf", "-inf", "1e999"])), np.nan
    if flaw == "empty_column":
        for r in range(n):
            cells[r][j], vals[r][j] = "nan", np.nan
    if flaw == "big_radians":  # 7.5 rad in a rotation column of an inDegrees=no file
        rot = [k for k, c in enumerate(names) if c in ROT]
        if not rot:
            names[0], rot = ROT[0], [0]
        j = draw(st.sampled_from(rot))
        cells[i][j], vals[i][j] = "7.5", 7.5
    if flaw == "not_a_number":
        cells[i][j] = "abc"
    if flaw == "time_not_increasing":
        t[max(i, 1)] = t[max(i, 1) - 1]
    header = ["Coordinates", "version=1", f"nRows={n + 2 if flaw == 'nrows_more' else n}"]
    header += [f"nColumns={len(names) + 1}"]
    if flaw != "no_in_degrees":
        flag = (
            draw(st.sampled_from(["maybe", "1", "true"]))
            if flaw == "in_degrees_unknown"
            else ("yes" if in_deg else "no")
        )
        header.append(f"inDegrees={flag}")
    if flaw != "no_endheader":
        header.append("endheader")
    cols = ["time", *names]
    if flaw == "dup_column":
        cols.append(names[j])
        cells = [c + [c[j]] for c in cells]
    if flaw == "time_not_first":
        cols = [*names, "time"]
        rows = [sep.join([*c, f"{tk:.6g}"]) for tk, c in zip(t, cells, strict=True)]
    else:
        rows = [sep.join([f"{tk:.6g}", *c]) for tk, c in zip(t, cells, strict=True)]
    if flaw == "short_row":
        rows[min(i, n - 2)] = sep.join(rows[min(i, n - 2)].split(sep)[:-1])
    if flaw == "truncated_last_row":
        rows[-1] = sep.join(rows[-1].split(sep)[:-1])
    text = "\n".join([*header, sep.join(cols), *rows]) + "\n"
    return text, flaw, t, names, vals, in_deg


def _read(reader, path: Path, text: str):
    """``(motion or None, error message or None, warning messages)``."""
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            m = reader(path)
        except CasretargetError as e:
            return None, str(e), [str(w.message) for w in caught]
    return m, None, [str(w.message) for w in caught]


def _check_mot_case(path: Path, case) -> str:
    text, flaw, t, names, vals, in_deg = case
    m, err, warned = _read(read_mot, path, text)
    expect = MOT_FLAWS[flaw] or ""
    if flaw not in MOT_WARNINGS and flaw != "none":
        assert err is not None and re.search(expect, err), (flaw, err)
        assert err.startswith(str(path)), err  # names the file
        return flaw
    assert err is None and m is not None, (flaw, err)
    if expect:
        assert any(re.search(expect, w) for w in warned), (flaw, warned)
        assert m.meta["warnings"] == warned
    else:
        assert warned == [] and "warnings" not in m.meta
    # Successful loads are inspected: values read back exactly (degrees -> rad for rotations).
    n = len(t) - (flaw == "truncated_last_row")
    assert m.coordinate_names == names and m.n_frames == n
    np.testing.assert_array_equal(m.time, np.array(t[:n]))
    want = np.array(vals[:n], float)
    if in_deg:
        rot = [c in ROT for c in names]
        want[:, rot] = np.deg2rad(want[:, rot])
    np.testing.assert_allclose(m.coordinates, want, rtol=1e-12, atol=0, equal_nan=True)
    assert m.meta["in_degrees"] is in_deg
    return flaw


@SETTINGS
@given(case=mot_case())
def test_read_mot_flaw_gives_its_outcome(scratch, case):
    _check_mot_case(scratch / "case.mot", case)


@pytest.mark.parametrize("flaw", sorted(MOT_FLAWS))
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_mot_strategy_reaches_every_branch(scratch, flaw, data):
    """Each flaw of the strategy, drawn on purpose, ends in the branch that handles it."""
    case = data.draw(mot_case(flaw))
    assert _check_mot_case(scratch / "reach.mot", case) == flaw


MARKERS = ["RASI", "LASI", "RKNE", "LKNE", "RANK"]
TRC_FLAWS = {
    "none": None,
    "dup_marker": r"duplicate marker names",
    "rate_not_positive": r"DataRate=.*, expected a rate > 0 \[Hz\]",
    "rate_not_a_number": r"NumMarkers/DataRate are not numbers",
    "units_unknown": r"unknown Units",
    "marker_count": r"marker names but NumMarkers=",
    "missing_key": r"header key 'Units' missing",
    "not_a_number": r"cannot read 'abc' as a number",
    "time_not_increasing": r"\(time must be strictly increasing\)",
    "too_many_cells": r"cells, expected at most",
    "inf_value": r"infinite value\(s\) in marker\(s\)",
    "empty_marker": r"without any sample \(all missing\)",
    "numframes_more": r"header says NumFrames=\d+ but the file has",
    "truncated_last_row": r"and no final newline \(file truncated\?\); dropped",
}
TRC_WARNINGS = {"inf_value", "empty_marker", "numframes_more", "truncated_last_row"}


@st.composite
def trc_case(draw, flaw: str | None = None):
    """``(text, flaw, time, markers, values [m], units)``: a .trc with at most one flaw
    (``flaw``, or one drawn from :data:`TRC_FLAWS`)."""
    flaw = flaw or draw(st.sampled_from(sorted(TRC_FLAWS)))
    sep = draw(st.sampled_from(["\t", " "]))
    markers = draw(st.lists(st.sampled_from(MARKERS), min_size=1, max_size=3, unique=True))
    units = draw(st.sampled_from(["mm", "m", "cm"]))
    n = draw(st.integers(3, 5))
    t = [round(0.01 * k + draw(st.floats(0, 0.004)), 6) for k in range(n)]
    vals = [[[draw(exact) for _ in range(3)] for _ in markers] for _ in range(n)]
    i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, len(markers) - 1))
    cells = [[repr(x) for m in row for x in m] for row in vals]
    if flaw == "inf_value":
        cells[i][3 * j], vals[i][j][0] = "inf", np.nan
    if flaw == "empty_marker":
        for r in range(n):
            cells[r][3 * j : 3 * j + 3] = ["nan"] * 3
            vals[r][j] = [np.nan] * 3
    if flaw == "not_a_number":
        cells[i][3 * j + 1] = "abc"
    if flaw == "time_not_increasing":
        t[max(i, 1)] = t[max(i, 1) - 1]
    if flaw == "too_many_cells":
        cells[i].append("1.0")
    rate = {
        "rate_not_positive": draw(st.sampled_from(["0", "-100", "-0.5"])),
        "rate_not_a_number": draw(st.sampled_from(["abc", "fast"])),
    }.get(flaw, "100")
    unit_cell = draw(st.sampled_from(["in", "ft", "km"])) if flaw == "units_unknown" else units
    n_frames = n + 3 if flaw == "numframes_more" else n
    n_markers = len(markers) + 1 if flaw == "marker_count" else len(markers)
    keys = ["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units"]
    hvals = [rate, "100", str(n_frames), str(n_markers), unit_cell]
    if flaw == "missing_key":
        keys, hvals = keys[:-1], hvals[:-1]
    names = [*markers, markers[j]] if flaw == "dup_marker" else markers
    if flaw == "dup_marker":
        hvals[3] = str(len(names))
    lines = [
        sep.join(["PathFileType", "4", "(X/Y/Z)", "case.trc"]),
        sep.join(keys),
        sep.join(hvals),
        sep.join(["Frame#", "Time", *names]),
        sep.join(f"X{k}{sep}Y{k}{sep}Z{k}" for k in range(1, len(names) + 1)),
    ]
    lines += [
        sep.join([str(k + 1), f"{tk:.6g}", *c])
        for k, (tk, c) in enumerate(zip(t, cells, strict=True))
    ]
    end = "\n"
    if flaw == "truncated_last_row":
        lines[-1] = sep.join(lines[-1].split(sep)[:-2])
        end = ""
    return "\n".join(lines) + end, flaw, t, markers, vals, units


def _check_trc_case(path: Path, case) -> str:
    text, flaw, t, markers, vals, units = case
    m, err, warned = _read(read_trc, path, text)
    expect = TRC_FLAWS[flaw] or ""
    if flaw not in TRC_WARNINGS and flaw != "none":
        assert err is not None and re.search(expect, err), (flaw, err)
        assert err.startswith(str(path)), err
        return flaw
    assert err is None and m is not None, (flaw, err)
    if expect:
        assert any(re.search(expect, w) for w in warned), (flaw, warned)
    else:
        assert warned == []
    n = len(t) - (flaw == "truncated_last_row")
    assert m.marker_names == markers and m.n_frames == n and m.meta["units"] == units
    np.testing.assert_array_equal(m.time, np.array(t[:n]))
    scale = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[units]
    want = np.array(vals[:n], float) * scale
    np.testing.assert_allclose(m.markers, want, rtol=1e-12, atol=0, equal_nan=True)
    assert m.meta["data_rate_hz"] == 100.0
    return flaw


@SETTINGS
@given(case=trc_case())
def test_read_trc_flaw_gives_its_outcome(scratch, case):
    _check_trc_case(scratch / "case.trc", case)


@pytest.mark.parametrize("flaw", sorted(TRC_FLAWS))
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_trc_strategy_reaches_every_branch(scratch, flaw, data):
    """Each flaw of the strategy, drawn on purpose, ends in the branch that handles it."""
    case = data.draw(trc_case(flaw))
    assert _check_trc_case(scratch / "reach.trc", case) == flaw


# problem files: a valid problem (random valid values, inspected after loading) or one flaw
PROBLEM_FLAWS: dict[str, tuple[tuple[str, ...], Any, str] | None] = {
    "none": None,
    "unknown_joint_map": (
        ("input", "joint_map"),
        "g1_mocap",
        r"input\.joint_map: unknown joint map 'g1_mocap'",
    ),
    "missing_joint_map_file": (
        ("input", "joint_map"),
        "maps/none.yaml",
        r"input\.joint_map: joint map maps/none\.yaml does not exist",
    ),
    "missing_input_file": (
        ("input", "file"),
        "nowhere.mot",
        r"input\.file: .*nowhere\.mot.*does not exist",
    ),
    "crop_reversed": (
        ("input", "crop_s"),
        [0.8, 0.2],
        r"input\.crop_s: must be \[t0, t1\] with t1 > t0",
    ),
    "crop_empty": (
        ("input", "crop_s"),
        [0.5, 0.5],
        r"input\.crop_s: must be \[t0, t1\] with t1 > t0",
    ),
    "crop_not_a_pair": (
        ("input", "crop_s"),
        [0.5],
        r"input\.crop_s: must be \[t0, t1\] in seconds",
    ),
    "unknown_robot": (("robot",), "asimo", r"robot: unknown robot 'asimo'"),
    "unknown_weight_joint": (
        ("tracking", "weights"),
        {"no_such_joint": 1.0},
        r"tracking\.weights.*unknown robot joint 'no_such_joint'",
    ),
    "unknown_field": (("extra",), 1, r"unknown field 'extra'"),
    "dt_zero": (("dt",), 0, r"dt: must be >="),
    "n_basis_too_small": (("n_basis",), 2, r"n_basis: must be an integer >= 4, got 2"),
    "negative_tolerance": (
        ("tolerances", "foot_height_m"),
        -1e-3,
        r"tolerances\.foot_height_m: must be > 0",
    ),
    "unknown_solver": (("solver", "name"), "snopt", r"solver\.name: unknown solver 'snopt'"),
    "bad_name": (("name",), "a/b", r"name: must be a plain folder name"),
}


@st.composite
def problem_case(draw, flaw: str | None = None):
    """``(raw, flaw)``: :data:`GOOD` with random valid values, then at most one flaw."""
    flaw = flaw or draw(st.sampled_from(sorted(PROBLEM_FLAWS)))
    raw: dict[str, Any] = copy.deepcopy(GOOD)
    raw["dt"] = draw(st.sampled_from([0.01, 0.02, 0.025, 0.05]))
    raw["n_basis"] = draw(st.integers(4, 40))
    raw["robot"] = draw(st.sampled_from(["g1", "talos"]))
    raw["input"]["joint_map"] = f"{raw['robot']}_opensim"
    raw["input"]["slowdown"] = draw(st.sampled_from([0.5, 1.0, 2.0]))
    raw["tracking"] = {"weights": {}}
    if draw(st.booleans()):
        t0 = draw(st.floats(0.0, 0.4))
        raw["input"]["crop_s"] = [t0, t0 + draw(st.floats(0.1, 0.5))]
    raw["tolerances"]["foot_height_m"] = draw(st.floats(1e-4, 1e-2))
    spec = PROBLEM_FLAWS[flaw]
    if spec:
        keys, value, _ = spec
        d = raw
        for k in keys[:-1]:
            d = d.setdefault(k, {})
        d[keys[-1]] = value
        if flaw == "missing_input_file":
            del raw["input"]["synthetic"]
    return raw, flaw


def _check_problem_case(path: Path, case) -> str:
    raw, flaw = case
    path.write_text(yaml.safe_dump(raw))
    try:
        p = load_problem(path)
    except CasretargetError as e:
        assert flaw != "none", str(e)
        msg = str(e)
        spec = PROBLEM_FLAWS[flaw]
        assert spec is not None and re.search(spec[2], msg), (flaw, msg)
        assert msg.startswith(str(path)) and "\n" not in msg, msg  # one line, names the file
        return flaw
    assert flaw == "none", f"{flaw} was accepted"
    # Successful loads are inspected: every given value is kept.
    assert (p.name, p.robot, p.dt, p.n_basis) == (
        raw["name"],
        raw["robot"],
        raw["dt"],
        raw["n_basis"],
    )
    assert p.input.joint_map == raw["input"]["joint_map"] and p.input.file is None
    assert p.input.synthetic == raw["input"]["synthetic"]
    assert p.input.slowdown == raw["input"]["slowdown"]
    assert p.input.crop_s == (tuple(raw["input"]["crop_s"]) if "crop_s" in raw["input"] else None)
    assert p.tolerances["foot_height_m"] == raw["tolerances"]["foot_height_m"]
    assert p.tolerances["com_margin_m"] == raw["tolerances"]["com_margin_m"]
    assert p.solver == "ipopt" and p.solver_options["ipopt"]["max_iter"] == 10
    assert p.regularisation["roughness"] == raw["regularisation"]["roughness"]
    assert p.simulation["hold_s"] == 1.0 and p.path == path
    return flaw


@SETTINGS
@given(case=problem_case())
def test_problem_flaw_gives_its_error_and_good_loads_keep_values(scratch, case):
    _check_problem_case(scratch / "case.yaml", case)


@pytest.mark.parametrize("flaw", sorted(PROBLEM_FLAWS))
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_problem_strategy_reaches_every_branch(scratch, flaw, data):
    """Each flaw, drawn on purpose, ends in the branch that reports it."""
    assert _check_problem_case(scratch / "reach.yaml", data.draw(problem_case(flaw))) == flaw


# --- FPCA problem files: validated by the same field machinery, fuzzed the same way

GOOD_FPCA = {
    "name": "f",
    "description": "d",
    "robot": "g1",
    "joint_map": "g1_opensim",
    "dt": 0.04,
    "slowdown": 1.0,
    "n_basis": 6,
    "tolerances": {"foot_height_m": 0.001},
    "alignment": {"method": "landmark", "before_s": 0.5, "after_s": 0.5},
    "classes": {
        "a": [{"synthetic": {"kind": "squat", "depth_deg": 40}}, "mocap:s1/x.mot"],
        "b": [{"file": "s2/y.mot", "repetitions": [1, 2], "subject": "s2"}],
    },
    "synthesis": {"pair": ["a", "b"], "u": [0.3, 0.7], "variance": 0.9, "n_components": 2},
    "max_motions_per_file": 2,
    "split_signal": "knee_angle_r",
    "solver": {"name": "ipopt", "options": {"max_iter": 10}},
    "centring": "subject",
    "standardise": True,
    "standardise_floor": 0.1,
    "joint_weights": {"left_knee_joint": 2.0},
}
FPCA_FIELDS = [
    "name",
    "description",
    "robot",
    "joint_map",
    "dt",
    "slowdown",
    "n_basis",
    "tolerances.foot_height_m",
    "alignment",
    "alignment.method",
    "alignment.before_s",
    "alignment.n_samples",
    "classes",
    "classes.a",
    "classes.a.0",
    "classes.a.0.synthetic",
    "classes.a.1",
    "classes.b.0.file",
    "classes.b.0.repetitions",
    "classes.b.0.repetitions.0",
    "classes.b.0.subject",
    "classes.c",
    "synthesis",
    "synthesis.pair",
    "synthesis.pair.1",
    "synthesis.u",
    "synthesis.u.0",
    "synthesis.variance",
    "synthesis.n_components",
    "max_motions_per_file",
    "split_signal",
    "solver.name",
    "centring",
    "standardise",
    "standardise_floor",
    "joint_weights",
    "joint_weights.left_knee_joint",
    "extra",
]
# fields that are numbers: a YAML true/false must never pass for one (the hand-written
# validator before read ``true`` as 1.0)
FPCA_NUMBER_FIELDS = [
    "dt",
    "slowdown",
    "n_basis",
    "alignment.before_s",
    "alignment.n_samples",
    "synthesis.u.0",
    "synthesis.variance",
    "synthesis.n_components",
    "max_motions_per_file",
    "standardise_floor",
    "joint_weights.left_knee_joint",
    "classes.b.0.repetitions.0",
]


def test_good_fpca_problem_is_valid():
    cfg = fpca_config_from_dict(copy.deepcopy(GOOD_FPCA), Path("f.yaml"))
    assert cfg.pair == ("a", "b") and cfg.u == [0.3, 0.7] and cfg.standardise is True
    assert cfg.classes["a"][1] == {"file": "mocap:s1/x.mot"}


@SETTINGS
@given(raw=mutated(GOOD_FPCA, FPCA_FIELDS))
def test_fpca_loader_raises_only_project_errors(scratch, raw):
    p = scratch / "f.yaml"
    p.write_text(yaml.safe_dump(raw, allow_unicode=True))
    try:
        load_fpca_config(p)
    except CasretargetError as exc:
        assert str(exc).startswith(str(p)) and "\n" not in str(exc)


@SETTINGS
@given(raw=values)
def test_fpca_problem_from_any_object_raises_only_project_errors(raw):
    try:
        fpca_config_from_dict(raw, Path("<fpca>"))
    except CasretargetError:
        pass


@SETTINGS
@given(field=st.sampled_from(FPCA_NUMBER_FIELDS), flag=st.booleans())
def test_fpca_bool_is_never_a_number(field, flag):
    raw = copy.deepcopy(GOOD_FPCA)
    *parents, last = field.split(".")
    d = raw
    for k in parents:
        d = d[int(k)] if isinstance(d, list) else d[k]
    if isinstance(d, list):
        d[int(last)] = flag
    else:
        d[last] = flag
    with pytest.raises(ConfigError) as e:
        fpca_config_from_dict(raw, Path("f.yaml"))
    dotted = re.sub(r"\.(\d+)", r"[\1]", field)  # classes.b.0.repetitions.0 -> b[0]...[0]
    assert str(e.value).startswith(f"f.yaml: {dotted}: must be "), str(e.value)
