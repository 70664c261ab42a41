"""Problem files are validated on load: one-line errors naming file, field and valid choices."""

from __future__ import annotations

import copy

import pytest
import yaml

from casretarget.base.errors import ConfigError
from casretarget.cli import main
from casretarget.config.problem import check_n_basis, load_problem, problem_from_dict
from casretarget.robots.joint_map import JointMap, builtin_joint_maps
from casretarget.robots.model import builtin_robots

ROBOTS = ", ".join(sorted(builtin_robots()))  # the valid choices the messages list
JOINT_MAPS = ", ".join(sorted(builtin_joint_maps()))

GOOD = {
    "name": "p",
    "robot": "g1",
    "input": {
        "synthetic": {"kind": "squat", "duration_s": 1.0, "depth_deg": 40.0},
        "joint_map": "g1_opensim",
    },
    "dt": 0.02,
    "n_basis": 6,
}


def changed(path: str, value) -> dict:
    """GOOD with the dotted field ``path`` set to ``value`` (``...`` deletes it)."""
    raw = copy.deepcopy(GOOD)
    *parents, last = path.split(".")
    d = raw
    for k in parents:
        d = d.setdefault(k, {})
    if value is ...:
        del d[last]
    else:
        d[last] = value
    return raw


def write(tmp_path, raw, name="p.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(raw) if not isinstance(raw, str) else raw)
    return p


def test_good_problem_loads_and_numbers_may_be_yaml_strings(tmp_path):
    p = load_problem(write(tmp_path, changed("tolerances", {"foot_height_m": "1e-3"})))
    assert p.tolerances.foot_height_m == 1e-3  # PyYAML reads 1e-3 as a string
    assert p.n_basis == 6 and p.input.synthetic["duration_s"] == 1.0


@pytest.mark.parametrize(
    "field, value, needles",
    [
        ("inptu", {}, ["unknown field 'inptu'", "valid: constraint_dt, description, dt"]),
        ("input.slowdwn", 2, ["unknown field 'input.slowdwn'", "slowdown"]),
        ("input.slowdown", -1, ["input.slowdown: must be > 0, got -1"]),
        ("input.slowdown", "fast", ["input.slowdown: must be a number > 0 or 'auto', got 'fast'"]),
        ("input.slowdown", True, ["input.slowdown: must be a number, got True"]),
        ("input.repetition", True, ["input.repetition: must be an integer >= 1"]),
        ("input.repetition", 0, ["input.repetition: must be an integer >= 1, got 0"]),
        ("input.crop_s", 5, ["input.crop_s: must be [t0, t1]"]),
        ("input.crop_s", [2, 1], ["input.crop_s", "t1 > t0"]),
        ("input.crop_s", ["a", 1], ["input.crop_s: must be a number"]),
        ("input.synthetic", 5, ["input.synthetic: must be a mapping"]),
        ("input.synthetic.kind", "walk", ["input.synthetic.kind", "unknown synthetic kind 'walk'"]),
        ("input.synthetic.speed", 1, ["unknown field 'input.synthetic.speed'", "duration_s"]),
        ("input.synthetic.n_reps", 1.5, ["input.synthetic.n_reps: must be an integer"]),
        ("input.joint_map", "g2", ["input.joint_map", f"valid: {JOINT_MAPS}"]),
        ("input.joint_map", ..., ["missing field 'input.joint_map'"]),
        ("input.file", "a.mot", ["needs exactly one of 'file' or 'synthetic'"]),
        ("input", [1], ["input: must be a mapping"]),
        ("robot", "atlas", [f"robot: unknown robot 'atlas' (valid: {ROBOTS})"]),
        ("robot", 7, ["robot: must be a non-empty string, got 7"]),
        ("robot", "nowhere.yaml", ["robot: robot config nowhere.yaml does not exist"]),
        ("name", ..., ["missing field 'name'"]),
        ("name", "../x", ["name: must be a plain folder name"]),
        ("dt", 0, ["dt: must be >= 0.0001, got 0"]),
        ("dt", 2, ["dt: must be <= 1, got 2"]),
        ("input.slowdown", 10**400, ["input.slowdown: must be a finite number"]),
        ("dt", float("nan"), ["dt: must be a finite number"]),
        ("n_basis", 3, ["n_basis: must be an integer >= 4, got 3"]),
        ("n_basis", 10.0, ["n_basis: must be an integer >= 4, got 10.0"]),
        ("tolerances", 5, ["tolerances: must be a mapping"]),
        (
            "tolerances.foot_heigth_m",
            1,
            ["unknown field 'tolerances.foot_heigth_m'", "foot_height_m"],
        ),
        ("tolerances.foot_height_m", 0, ["tolerances.foot_height_m: must be > 0, got 0"]),
        ("tolerances.foot_slip_m", -1e-3, ["tolerances.foot_slip_m: must be > 0"]),
        ("solver", [1], ["solver: must be a mapping"]),
        (
            "solver.name",
            "snopt",
            [
                "solver.name: unknown solver 'snopt'",
                "valid: interior-point, ipopt, penalty, penalty-gn, unconstrained",
            ],
        ),
        ("solver.options", "fast", ["solver.options: must be a mapping"]),
        ("solver.options", {"max_iter": "many"}, ["solver.options.max_iter: must be an integer"]),
        ("solver.method", "x", ["unknown field 'solver.method'", "valid: name, options"]),
        (
            "solver",
            {"name": "penalty", "options": {"maxiter": 3}},
            ["unknown field 'solver.options.maxiter'", "max_iter"],
        ),
        ("solver.options", {"tol": -1}, ["solver.options.tol: must be > 0"]),
        ("penalty.lambda", {"foot_height": -1}, ["penalty.lambda.foot_height: must be > 0"]),
        ("penalty.maxiter", 3, ["unknown field 'penalty.maxiter'", "max_iter"]),
        ("regularisation.roughness", -1, ["regularisation.roughness: must be >= 0"]),
        ("regularisation.smooth", 1, ["unknown field 'regularisation.smooth'", "roughness"]),
        ("tracking.weights", [1], ["tracking.weights: must be a mapping"]),
        ("tracking.weights.left_knee_joint", "x", ["tracking.weights.left_knee_joint: must be"]),
        ("simulation.hold_s", -1, ["simulation.hold_s: must be >= 0"]),
        ("unconstrained.base", "floating", ["unconstrained.base", "valid: held, pelvis"]),
    ],
)
def test_bad_field_is_named_with_valid_choices(tmp_path, field, value, needles):
    p = write(tmp_path, changed(field, value))
    with pytest.raises(ConfigError) as e:
        load_problem(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: ") and "\n" not in msg
    for needle in needles:
        assert needle in msg


def test_not_a_mapping_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="must be a YAML mapping"):
        load_problem(write(tmp_path, "- 1\n- 2\n"))
    with pytest.raises(ConfigError, match="does not exist"):
        load_problem(tmp_path / "absent.yaml")
    with pytest.raises(ConfigError, match=r"p\.yaml:2:\d+: invalid YAML"):
        load_problem(write(tmp_path, "name: [x\nrobot: g1\n"))


def test_references_are_checked_on_load(tmp_path):
    raw = changed("input", {"file": "missing.mot", "joint_map": "g1_opensim"})
    p = write(tmp_path, raw)
    with pytest.raises(ConfigError, match=rf"{p}: input\.file: motion file .*missing\.mot"):
        load_problem(p)
    p = write(tmp_path, changed("tracking", {"weights": {"left_knee": 2.0}}))
    with pytest.raises(ConfigError) as e:
        load_problem(p)
    msg = str(e.value)
    assert "tracking.weights: unknown robot joint 'left_knee'" in msg
    assert "left_knee_joint" in msg
    jm = tmp_path / "m.yaml"
    jm.write_text("joints:\n  right_knee: {source: knee_angle_r}\n")
    with pytest.raises(ConfigError) as e:
        load_problem(write(tmp_path, changed("input.joint_map", str(jm))))
    msg = str(e.value)
    assert f"{jm}: joints: unknown g1 joint 'right_knee'" in msg and "right_knee_joint" in msg


def test_joint_map_errors_name_the_dotted_field(tmp_path):
    jm = tmp_path / "m.yaml"
    jm.write_text("joints:\n  right_knee_joint: {source: knee_angle_r, sign: 2}\n")
    with pytest.raises(ConfigError, match=r"m\.yaml: joints\.right_knee_joint\.sign: must be"):
        JointMap.load(jm)
    jm.write_text("joints:\n  right_knee_joint: {source: knee_r}\n")
    from casretarget.io.synthetic import synthetic_squat
    from casretarget.robots.model import load_robot

    with pytest.raises(ConfigError) as e:
        JointMap.load(jm).validate(load_robot("g1"), synthetic_squat())
    msg = str(e.value)
    assert "joints.right_knee_joint.source" in msg and "unknown source coordinate 'knee_r'" in msg
    assert "knee_angle_r" in msg


def test_n_basis_checked_against_the_prepared_samples():
    p = problem_from_dict(GOOD)
    check_n_basis(p, 51)
    with pytest.raises(ConfigError, match=r"n_basis: 60 basis functions for 51 samples"):
        check_n_basis(p, 51, 60)
    with pytest.raises(ConfigError, match=r"valid: 4\.\.51"):
        check_n_basis(p, 51, 3)
    with pytest.raises(ConfigError, match="only 5 samples"):
        check_n_basis(p, 5)


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("n_basis", 60, "n_basis: 60 basis functions for 51 samples"),
        ("input.slowdown", 0, "input.slowdown: must be > 0"),
        ("robot", "atlas", f"valid: {ROBOTS}"),
    ],
)
def test_cli_exit_2_one_line_no_traceback(tmp_path, capsys, field, value, needle):
    p = write(tmp_path, changed(field, value))
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--no-sim", "--no-record"]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("casretarget: error: ")
    assert not out.exists()


def test_cli_debug_shows_the_traceback(tmp_path):
    p = write(tmp_path, changed("dt", -1))
    with pytest.raises(ConfigError, match="dt: must be >= 0.0001"):
        main(["run", str(p), "--debug"])
    with pytest.raises(ConfigError, match="dt: must be >= 0.0001"):
        main(["--debug", "run", str(p)])


def test_cli_bad_sweep_values(tmp_path, capsys):
    p = write(tmp_path, GOOD)
    assert main(["sweep", str(p), "--n-basis", "10,x", "--out", str(tmp_path / "s")]) == 2
    assert "--n-basis must be comma-separated integers" in capsys.readouterr().err
    assert main(["sweep", str(p), "--n-basis", "10,99", "--out", str(tmp_path / "s")]) == 2
    assert "n_basis: 99 basis functions for 51 samples" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_typed_sections_hold_given_values_and_single_defaults(tmp_path):
    from casretarget.config.problem import PENALTY_KEYS, SOLVER_NAMES, TOLERANCE_DEFAULTS
    from casretarget.config.settings import Regularisation, Simulation, Tolerances
    from casretarget.config.solver_options import SOLVER_OPTIONS, PenaltyOptions

    p = load_problem(write(tmp_path, changed("regularisation", {"roughness": "1e-6"})))
    assert isinstance(p.tolerances, Tolerances) and isinstance(p.simulation, Simulation)
    assert p.regularisation.roughness == 1e-6
    assert p.regularisation.base_smoothing == Regularisation().base_smoothing
    assert p.tolerances.zmp_margin_m == Tolerances().zmp_margin_m  # not given: default
    assert TOLERANCE_DEFAULTS == Tolerances().as_dict()
    assert SOLVER_NAMES == tuple(SOLVER_OPTIONS)
    assert set(PENALTY_KEYS) == set(PenaltyOptions.keys())
    # the penalty section reaches both penalty solvers, solver.options the named one
    raw = changed("penalty", {"max_iter": 7, "lambda": {"foot_height": 10}})
    p = load_problem(write(tmp_path, raw))
    assert p.solver_options["penalty"] == p.solver_options["penalty-gn"]
    assert p.solver_options["penalty"]["lambda"] == {"foot_height": 10.0}
    opts = PenaltyOptions.from_dict(p.solver_options["penalty"])
    assert opts.max_iter == 7 and opts.memory == PenaltyOptions().memory


def test_solver_options_round_trip_defaults_and_passthrough():
    from casretarget.config.solver_options import SOLVER_OPTIONS, IpoptOptions

    for cls in SOLVER_OPTIONS.values():
        d = cls().to_dict()
        assert cls.from_dict(d) == cls()  # defaults survive a trip through a dict
        assert list(d) == cls.keys()
    o = IpoptOptions.from_dict({"max_iter": 7, "print_timing_statistics": "yes"})
    assert o.max_iter == 7 and o.tol == IpoptOptions().tol
    assert o.extra == {"print_timing_statistics": "yes"}  # handed to Ipopt as ipopt.<key>
    assert o.to_dict()["print_timing_statistics"] == "yes"
    with pytest.raises(ConfigError, match="max_iter: must be an integer >= 0"):
        IpoptOptions.from_dict({"max_iter": -1})
