"""Property-based tests: no input makes the readers or the problem loader raise anything but
the project's own errors (:class:`~casretarget.base.errors.CasretargetError`).

The generated files mix well-formed pieces (headers, column names, numbers) with broken ones
(missing cells, junk, truncation at any byte) so that every branch of the parsers is reached,
not only the first check. Example counts are modest to keep the suite fast; there are no
timing assertions (``deadline=None``).
"""

from __future__ import annotations

import copy
import re
import warnings
from pathlib import Path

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

GOOD = {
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
