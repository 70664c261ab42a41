"""Problem definition files (YAML): what to retarget, onto which robot, how.

Example (``problems/g1_squat_opencap.yaml``)::

    name: g1_squat_opencap
    robot: g1                      # built-in name or path to a robot .yaml
    input:
      file: mocap:opencap_lab_expert1/squats1.mot   # mocap: = the shared recordings folder
      joint_map: g1_opensim        # built-in map or path to a map .yaml
      repetition: 1                # 1-based; omit for the whole trial
      slowdown: 2.0                # time scaling (2 = half speed)
    dt: 0.01                       # sample time [s]
    n_basis: 30                    # B-spline basis functions
    tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.5, foot_slip_m: 0.001,
                 foot_yaw_deg: 0.5, com_margin_m: 0.02}
    solver: {name: ipopt, options: {linear_solver: mumps}}

``input.synthetic: {kind: squat, duration_s: 4, depth_deg: 70}`` replaces ``file`` with the
package's own synthetic squat (labelled synthetic in the report).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from casretarget.errors import ConfigError, unknown_name
from casretarget.yaml_io import read_yaml

TOLERANCE_DEFAULTS = {
    "foot_height_m": 1e-3,
    "foot_tilt_deg": 0.5,
    "foot_slip_m": 1e-3,
    "foot_yaw_deg": 0.5,
    "com_margin_m": 0.02,
    "zmp_margin_m": -1.0,  # < 0: ZMP term off (it makes Ipopt ~5x slower on real squats)
    "velocity_scale": 1.0,
    "static_torque_ratio": 0.8,
    "stance_offset_m": 0.02,
    "toe_out_deg": 20.0,
}
SOLVER_NAMES = ("ipopt", "penalty", "unconstrained")
TOP_KEYS = {
    "name",
    "description",
    "robot",
    "input",
    "dt",
    "n_basis",
    "tolerances",
    "solver",
    "penalty",
    "tracking",
    "regularisation",
    "simulation",
    "unconstrained",
    "fpca",
}
INPUT_KEYS = {"file", "synthetic", "joint_map", "repetition", "crop_s", "slowdown", "split_signal"}


@dataclass
class InputSpec:
    """Where the motion comes from and how it is prepared.

    Attributes:
        file: Motion file (``mocap:`` prefix = shared recordings folder), or None.
        synthetic: Synthetic motion parameters (``kind: squat``, ...), or None.
        joint_map: Built-in joint-map name or path.
        repetition: 1-based repetition to keep, or None for the whole recording.
        crop_s: Optional (t0, t1) crop [s] (after repetition split, before slow-down).
        slowdown: Time scaling factor (2 = half speed) [-].
        split_signal: Coordinate used to split repetitions.
    """

    file: str | None = None
    synthetic: dict | None = None
    joint_map: str = ""
    repetition: int | None = None
    crop_s: tuple[float, float] | None = None
    slowdown: float = 1.0
    split_signal: str = "knee_angle_r"


@dataclass
class Problem:
    """A retargeting problem (one YAML file).

    Attributes:
        name: Problem name (output folder ``results/<name>/``).
        robot: Robot name or path.
        input: :class:`InputSpec`.
        dt: Sample time [s].
        n_basis: Number of B-spline basis functions N_B.
        tolerances: Contact/balance tolerances (see :data:`TOLERANCE_DEFAULTS`).
        solver: Solver name (ipopt | penalty | unconstrained).
        solver_options: Options per solver name.
        tracking_weights: Per-joint tracking weight multipliers.
        regularisation: ``roughness`` and ``base_smoothing`` weights.
        simulation: Simulation options (``hold_s``...).
        unconstrained_base: ``pelvis`` or ``held``.
        path: The file it came from.
        raw: The parsed YAML.
    """

    name: str
    robot: str
    input: InputSpec
    dt: float = 0.01
    n_basis: int = 30
    description: str = ""
    tolerances: dict = field(default_factory=lambda: dict(TOLERANCE_DEFAULTS))
    solver: str = "ipopt"
    solver_options: dict = field(default_factory=dict)
    tracking_weights: dict = field(default_factory=dict)
    regularisation: dict = field(
        default_factory=lambda: {"roughness": 1e-6, "base_smoothing": 1.0, "com_acceleration": 0.1}
    )
    simulation: dict = field(default_factory=lambda: {"hold_s": 1.0})
    unconstrained_base: str = "pelvis"
    path: Path | None = None
    raw: dict = field(default_factory=dict)


def _num(d: dict, key: str, where: str, positive: bool = True) -> float:
    try:
        v = float(d[key])
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: field {key!r} must be a number, got {d[key]!r}") from None
    if positive and not v > 0:
        raise ConfigError(f"{where}: field {key!r} must be > 0, got {v}")
    return v


def _check_keys(d: dict, valid: set, where: str) -> None:
    for k in d:
        if k not in valid:
            raise ConfigError(unknown_name("field", k, valid, where))


def problem_from_dict(raw: dict, path: Path | None = None) -> Problem:
    """Validate a parsed problem file (errors name the file and field)."""
    where = str(path) if path else "<problem>"
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: a problem file must be a YAML mapping")
    _check_keys(raw, TOP_KEYS, where)
    for key in ("name", "robot", "input"):
        if key not in raw:
            raise ConfigError(f"{where}: missing field {key!r}")
    inp = raw["input"]
    if not isinstance(inp, dict):
        raise ConfigError(f"{where}: field 'input' must be a mapping")
    _check_keys(inp, INPUT_KEYS, f"{where}: input")
    if ("file" in inp) == ("synthetic" in inp):
        raise ConfigError(f"{where}: input needs exactly one of 'file' or 'synthetic'")
    if "joint_map" not in inp:
        raise ConfigError(f"{where}: missing field 'input.joint_map'")
    rep = inp.get("repetition")
    if rep is not None and (not isinstance(rep, int) or rep < 1):
        raise ConfigError(f"{where}: input.repetition must be an integer >= 1, got {rep!r}")
    crop = inp.get("crop_s")
    if crop is not None and (len(crop) != 2 or not float(crop[1]) > float(crop[0])):
        raise ConfigError(f"{where}: input.crop_s must be [t0, t1] with t1 > t0, got {crop!r}")
    spec = InputSpec(
        file=inp.get("file"),
        synthetic=inp.get("synthetic"),
        joint_map=str(inp["joint_map"]),
        repetition=rep,
        crop_s=tuple(float(c) for c in crop) if crop else None,
        slowdown=_num(inp, "slowdown", f"{where}: input") if "slowdown" in inp else 1.0,
        split_signal=str(inp.get("split_signal", "knee_angle_r")),
    )
    tol = dict(TOLERANCE_DEFAULTS)
    tol_in = raw.get("tolerances") or {}
    _check_keys(tol_in, set(TOLERANCE_DEFAULTS), f"{where}: tolerances")
    for k in tol_in:
        tol[k] = _num(
            tol_in, k, f"{where}: tolerances", positive=k not in ("com_margin_m", "zmp_margin_m")
        )
    solver = raw.get("solver") or {}
    if isinstance(solver, str):
        solver = {"name": solver}
    name = solver.get("name", "ipopt")
    if name not in SOLVER_NAMES:
        raise ConfigError(unknown_name("solver", name, SOLVER_NAMES, f"{where}: solver.name"))
    solver_options = {
        "ipopt": dict(solver.get("options") or {}) if name == "ipopt" else {},
        "penalty": dict(raw.get("penalty") or {}),
    }
    if name != "ipopt":
        solver_options[name] = {**solver_options.get(name, {}), **(solver.get("options") or {})}
    ub = (raw.get("unconstrained") or {}).get("base", "pelvis")
    if ub not in ("pelvis", "held"):
        raise ConfigError(unknown_name("unconstrained base", ub, ["pelvis", "held"], where))
    reg = {
        "roughness": 1e-6,
        "base_smoothing": 1.0,
        "com_acceleration": 0.1,
        **(raw.get("regularisation") or {}),
    }
    _check_keys(
        reg, {"roughness", "base_smoothing", "com_acceleration"}, f"{where}: regularisation"
    )
    n_basis = raw.get("n_basis", 30)
    if not isinstance(n_basis, int) or n_basis < 4:
        raise ConfigError(f"{where}: field 'n_basis' must be an integer >= 4, got {n_basis!r}")
    return Problem(
        name=str(raw["name"]),
        robot=str(raw["robot"]),
        input=spec,
        dt=_num(raw, "dt", where) if "dt" in raw else 0.01,
        n_basis=n_basis,
        description=str(raw.get("description", "")),
        tolerances=tol,
        solver=name,
        solver_options=solver_options,
        tracking_weights=dict((raw.get("tracking") or {}).get("weights") or {}),
        regularisation=reg,
        simulation={"hold_s": 1.0, **(raw.get("simulation") or {})},
        unconstrained_base=ub,
        path=path,
        raw=raw,
    )


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem YAML file.

    Raises:
        ConfigError: Missing file, invalid YAML, unknown or malformed field (named).
    """
    return problem_from_dict(read_yaml(path, "problem file"), Path(path))
