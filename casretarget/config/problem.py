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
    constraint_dt: auto            # constraint samples: auto | frames | a spacing [s]
    n_basis: 30                    # B-spline basis functions
    tolerances: {foot_height_m: 0.001, foot_tilt_deg: 0.5, foot_slip_m: 0.001,
                 foot_yaw_deg: 0.5, com_margin_m: 0.02}
    solver: {name: ipopt, options: {linear_solver: mumps}}

``input.synthetic: {kind: squat, duration_s: 4, depth_deg: 70}`` replaces ``file`` with the
package's own synthetic squat (labelled synthetic in the report).

Validation happens in three steps, each raising a one-line
:class:`~casretarget.base.errors.ConfigError` ``<file>: <dotted.field>: <what is wrong>`` that
lists the valid choices where there is a list (see :mod:`casretarget.base.fields`):
:func:`problem_from_dict` (keys, types, ranges, names of solver, robot and joint map),
:func:`check_references` (input file exists, robot builds, joint map and tracking-weight
joints are robot joints; called by :func:`load_problem`) and :func:`check_n_basis` (N_B
against the prepared motion's samples; called before the NLP is built).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from casretarget.base import fields as cf
from casretarget.base.errors import ConfigError, unknown_name
from casretarget.base.fields import Where
from casretarget.base.yaml_io import read_yaml
from casretarget.config.settings import Regularisation, Simulation, Tolerances
from casretarget.config.solver_options import SOLVER_OPTIONS, section_keys

# Derived views of the typed sections (each default is written once, in the dataclass).
TOLERANCE_DEFAULTS = Tolerances().as_dict()
SIGNED_TOLERANCES = tuple(
    f.name for f in dataclasses.fields(Tolerances) if f.metadata["gt"] is None
)  # any finite value; all others > 0
REGULARISATION_DEFAULTS = Regularisation().as_dict()
SOLVER_NAMES = tuple(SOLVER_OPTIONS)
PENALTY_KEYS = section_keys("penalty")
UNCONSTRAINED_BASES = ("pelvis", "held")
SYNTHETIC_KINDS = ("squat",)
SYNTHETIC_KEYS = ("kind", "duration_s", "depth_deg", "n_reps", "rate_hz")
MIN_BASIS = 4  # a cubic B-spline needs at least 4 basis functions
MIN_SAMPLES = 8  # samples after preparation
MIN_DT, MAX_DT = 1e-4, 1.0  # sample time range [s]
CONSTRAINT_DT_CHOICES = ("auto", "frames")  # or a number [s]
TOP_KEYS = {
    "name",
    "description",
    "robot",
    "input",
    "dt",
    "constraint_dt",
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
INPUT_KEYS = {
    "file",
    "synthetic",
    "joint_map",
    "keypoints",
    "repetition",
    "crop_s",
    "slowdown",
    "split_signal",
}
KEYPOINT_FILE_TYPES = (".trc", ".c3d", ".bvh")  # files input.keypoints reads


@dataclass
class InputSpec:
    """Where the motion comes from and how it is prepared.

    Attributes:
        file: Motion file (``mocap:`` prefix = shared recordings folder), or None.
        synthetic: Synthetic motion parameters (``kind: squat``, ...), or None.
        joint_map: Built-in joint-map name or path.
        repetition: 1-based repetition to keep, or None for the whole recording.
        crop_s: Optional (t0, t1) crop [s] (after repetition split, before slow-down).
        slowdown: Time scaling factor (2 = half speed) [-], or ``"auto"``: the smallest
            factor >= 1 at which the measured motion keeps the joint speed, torque and
            balance limits (:func:`casretarget.robots.timescale.automatic_slowdown`).
        split_signal: Coordinate used to split repetitions.
        keypoints: Marker set for keypoint input (``auto``, a built-in set, a set
            ``.yaml``; ``auto`` for ``.bvh``), or None for the joint-map path.
    """

    file: str | None = None
    synthetic: dict | None = None
    joint_map: str = ""
    repetition: int | None = None
    crop_s: tuple[float, float] | None = None
    slowdown: float | str = 1.0
    split_signal: str = "knee_angle_r"
    keypoints: str | None = None


@dataclass
class Problem:
    """A retargeting problem (one YAML file).

    Attributes:
        name: Problem name (output folder ``results/<name>/``).
        robot: Robot name or path.
        input: :class:`InputSpec`.
        dt: Sample time [s].
        constraint_dt: Spacing of the constraint samples [s] (each with its own floating
            base; the tracking cost stays on every frame), ``frames`` (every frame) or
            ``auto`` (:func:`casretarget.pipeline.constraint_spacing`: 6 per knot interval of
            the spline, at most 0.06 s apart, never denser than the frames; see
            :func:`casretarget.pipeline.smooth` for the check on every frame).
        n_basis: Number of B-spline basis functions N_B.
        tolerances: Contact/balance tolerances (:class:`~casretarget.config.settings.Tolerances`).
        solver: Solver name (one of :data:`SOLVER_NAMES`).
        solver_options: Options given per solver name (validated by that solver's options
            class in :mod:`casretarget.config.solver_options`; defaults filled in at solve).
        tracking_weights: Per-joint tracking weight multipliers.
        regularisation: Objective weights (:class:`~casretarget.config.settings.Regularisation`).
        simulation: The MuJoCo check (:class:`~casretarget.config.settings.Simulation`).
        unconstrained_base: ``pelvis`` or ``held``.
        path: The file it came from.
        raw: The parsed YAML.
    """

    name: str
    robot: str
    input: InputSpec
    dt: float = 0.01
    n_basis: int = 30
    constraint_dt: float | str = "auto"
    description: str = ""
    tolerances: Tolerances = field(default_factory=Tolerances)
    solver: str = "ipopt"
    solver_options: dict[str, dict] = field(default_factory=dict)
    tracking_weights: dict[str, float] = field(default_factory=dict)
    regularisation: Regularisation = field(default_factory=Regularisation)
    simulation: Simulation = field(default_factory=Simulation)
    unconstrained_base: str = "pelvis"
    path: Path | None = None
    raw: dict = field(default_factory=dict)


def _name(raw: dict, where: Where) -> str:
    name = cf.string(raw, "name", where)
    if "/" in name or "\\" in name or name.strip() in (".", "..") or name.startswith("."):
        raise where.at("name").error(
            f"must be a plain folder name (no '/', not starting with '.'), got {name!r}"
        )
    return name


def _constraint_dt(raw: dict, where: Where) -> float | str:
    """``constraint_dt``: ``auto``, ``frames`` or a spacing [s] in ``[MIN_DT, MAX_DT]``."""
    value = raw.get("constraint_dt", "auto")
    if value in CONSTRAINT_DT_CHOICES:
        return str(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise where.at("constraint_dt").error(
            f"must be one of {', '.join(CONSTRAINT_DT_CHOICES)} or a spacing in seconds, "
            f"got {value!r}"
        )
    return cf.number(raw, "constraint_dt", where, ge=MIN_DT, le=MAX_DT)


def _robot_name(raw: dict, where: Where) -> str:
    from casretarget.robots.model import builtin_robots

    robot = cf.string(raw, "robot", where)
    if Path(robot).suffix in (".yaml", ".yml"):
        if not Path(robot).is_file():
            raise where.at("robot").error(f"robot config {robot} does not exist")
    elif robot not in builtin_robots():
        raise ConfigError(
            unknown_name("robot", robot, builtin_robots(), str(where.at("robot")))
            + " or a path to a robot .yaml"
        )
    return robot


def _joint_map_name(inp: dict, where: Where) -> str:
    from casretarget.robots.joint_map import builtin_joint_maps

    jm = cf.string(inp, "joint_map", where)
    w = where.at("joint_map")
    if Path(jm).suffix in (".yaml", ".yml"):
        if not Path(jm).is_file():
            raise w.error(f"joint map {jm} does not exist")
    elif jm not in builtin_joint_maps():
        raise ConfigError(
            unknown_name("joint map", jm, builtin_joint_maps(), str(w))
            + " or a path to a joint map .yaml"
        )
    return jm


def _synthetic(value, where: Where) -> dict:
    syn = cf.mapping(value, where, optional=False)
    cf.check_keys(syn, SYNTHETIC_KEYS, where)
    out = {
        "kind": cf.choice(syn, "kind", SYNTHETIC_KINDS, where, "squat", "synthetic kind"),
        "duration_s": cf.number(syn, "duration_s", where, default=None, gt=0, le=600),
        "depth_deg": cf.number(syn, "depth_deg", where, default=None, gt=0, le=170),
        "n_reps": cf.integer(syn, "n_reps", where, default=None, ge=1),
        "rate_hz": cf.number(syn, "rate_hz", where, default=None, gt=0, le=1000),
    }
    return {k: v for k, v in out.items() if k in syn and v is not None}


def _keypoints_field(inp: dict, w: Where) -> str | None:
    """``input.keypoints``: ``auto``, a built-in marker set or a set ``.yaml`` (or None)."""
    from casretarget.io.keypoints import MARKER_SETS

    if "keypoints" not in inp:
        return None
    kp = cf.string(inp, "keypoints", w)
    wk = w.at("keypoints")
    if "joint_map" in inp:
        raise wk.error("give either input.keypoints or input.joint_map, not both")
    if "file" not in inp or Path(str(inp["file"])).suffix.lower() not in KEYPOINT_FILE_TYPES:
        raise wk.error(
            f"needs input.file with markers or a skeleton ({', '.join(KEYPOINT_FILE_TYPES)}), "
            f"got {inp.get('file', 'no file')!r}"
        )
    if Path(kp).suffix in (".yaml", ".yml"):
        if not Path(kp).is_file():
            raise wk.error(f"marker set {kp} does not exist")
    elif kp not in ("auto", *MARKER_SETS):
        raise ConfigError(
            unknown_name("marker set", kp, ["auto", *MARKER_SETS], str(wk))
            + " or a path to a marker-set .yaml"
        )
    return kp


def _slowdown(inp: dict, w: Where) -> float | str:
    """``input.slowdown``: a factor > 0, or ``auto`` (see :mod:`casretarget.robots.timescale`)."""
    v = inp.get("slowdown")
    if v == "auto":
        return "auto"
    if isinstance(v, str):
        raise w.at("slowdown").error(f"must be a number > 0 or 'auto', got {v!r}")
    return cf.number(inp, "slowdown", w, default=1.0, gt=0)


def _input_spec(raw: dict, where: Where) -> InputSpec:
    w = where.at("input")
    inp = cf.mapping(raw["input"], w, optional=False)
    cf.check_keys(inp, INPUT_KEYS, w)
    if ("file" in inp) == ("synthetic" in inp):
        raise w.error("needs exactly one of 'file' or 'synthetic'")
    keypoints = _keypoints_field(inp, w)
    if keypoints is None:
        cf.require(inp, ["joint_map"], w)
    crop = inp.get("crop_s")
    if crop is not None:
        wc = w.at("crop_s")
        if not isinstance(crop, list | tuple) or len(crop) != 2:
            raise wc.error(f"must be [t0, t1] in seconds, got {crop!r}")
        crop = tuple(cf.to_number(c, wc) for c in crop)
        if not crop[1] > crop[0]:
            raise wc.error(f"must be [t0, t1] with t1 > t0, got {list(crop)}")
    return InputSpec(
        file=cf.string(inp, "file", w) if "file" in inp else None,
        synthetic=_synthetic(inp["synthetic"], w.at("synthetic")) if "synthetic" in inp else None,
        joint_map="" if keypoints is not None else _joint_map_name(inp, w),
        keypoints=keypoints,
        repetition=cf.integer(inp, "repetition", w, default=None, ge=1),
        crop_s=crop,
        slowdown=_slowdown(inp, w),
        split_signal=cf.string(inp, "split_signal", w, default="knee_angle_r"),
    )


def _solver(raw: dict, where: Where) -> tuple[str, dict[str, dict]]:
    """The solver name and the options given per solver name.

    ``solver.options`` go to the named solver; a top-level section (``penalty:``) to every
    solver whose options class reads it, so that ``--solver penalty`` finds them.
    """
    w = where.at("solver")
    solver = raw.get("solver")
    if isinstance(solver, str):
        solver = {"name": solver}
    solver = cf.mapping(solver, w)
    cf.check_keys(solver, ("name", "options"), w)
    name = cf.choice(solver, "name", SOLVER_NAMES, w, "ipopt", "solver")
    out: dict[str, dict] = {n: {} for n in SOLVER_OPTIONS}
    sections: dict[str, dict] = {}
    for n, cls in SOLVER_OPTIONS.items():
        if cls.section is not None:
            if cls.section not in sections:
                sections[cls.section] = cls.validate(raw.get(cls.section), where.at(cls.section))
            out[n] = dict(sections[cls.section])
    options = SOLVER_OPTIONS[name].validate(solver.get("options"), w.at("options"))
    out[name] = {**out[name], **options}
    return name, out


def _tracking_weights(raw: dict, where: Where) -> dict:
    w = where.at("tracking")
    tracking = cf.mapping(raw.get("tracking"), w)
    cf.check_keys(tracking, ("weights",), w)
    ww = w.at("weights")
    weights = cf.mapping(tracking.get("weights"), ww)
    out = {}
    for jn in weights:
        if not isinstance(jn, str):
            raise ww.error(f"keys must be robot joint names, got {jn!r}")
        out[jn] = cf.number(weights, jn, ww, ge=0)
    return out


def problem_from_dict(raw, path: Path | None = None) -> Problem:
    """Validate a parsed problem file: structure, types, ranges and names.

    Checks every field's type and range, unknown keys (listing the valid ones), the solver,
    robot and joint-map names (built-in or an existing ``.yaml``). Checks that need the robot
    model, the motion file or the motion's length are in :func:`check_references` and
    :func:`check_n_basis`.

    Args:
        raw: The parsed YAML.
        path: The file it came from (used in messages).

    Raises:
        ConfigError: ``<file>: <dotted.field>: <what is wrong>`` (one line).
    """
    where = Where(str(path) if path else "<problem>")
    if not isinstance(raw, dict):
        raise where.error(f"a problem file must be a YAML mapping, got {type(raw).__name__}")
    cf.check_keys(raw, TOP_KEYS, where)
    cf.require(raw, ("name", "robot", "input"), where)
    name, solver_options = _solver(raw, where)
    wu = where.at("unconstrained")
    unconstrained = cf.mapping(raw.get("unconstrained"), wu)
    cf.check_keys(unconstrained, ("base",), wu)
    simulation = Simulation.from_dict(raw.get("simulation"), where.at("simulation"))
    cf.mapping(raw.get("fpca"), where.at("fpca"))
    return Problem(
        name=_name(raw, where),
        robot=_robot_name(raw, where),
        input=_input_spec(raw, where),
        dt=cf.number(raw, "dt", where, default=0.01, ge=MIN_DT, le=MAX_DT),
        n_basis=cf.integer(raw, "n_basis", where, default=30, ge=MIN_BASIS),
        constraint_dt=_constraint_dt(raw, where),
        description=cf.string(raw, "description", where, default="", nonempty=False),
        tolerances=Tolerances.from_dict(raw.get("tolerances"), where.at("tolerances")),
        solver=name,
        solver_options=solver_options,
        tracking_weights=_tracking_weights(raw, where),
        regularisation=Regularisation.from_dict(
            raw.get("regularisation"), where.at("regularisation")
        ),
        simulation=simulation,
        unconstrained_base=cf.choice(
            unconstrained, "base", UNCONSTRAINED_BASES, wu, "pelvis", "unconstrained base"
        ),
        path=path,
        raw=raw,
    )


def check_references(problem: Problem, robot=None) -> None:
    """Check what a problem refers to: input file, robot model, joint map, joint names.

    Loads the robot (cached) and the joint map, checks that every joint the map and
    ``tracking.weights`` name is a robot joint and that the input file exists. The map's
    source coordinates are checked against the motion when it is read
    (:meth:`~casretarget.robots.joint_map.JointMap.validate`).

    Args:
        problem: A problem from :func:`problem_from_dict`.
        robot: The loaded robot (default: load ``problem.robot``).

    Raises:
        ConfigError: Missing input file, unknown joint (lists the robot's joints), ...
        RobotError: The robot model cannot be built.
    """
    from casretarget.base.data_paths import resolve_input_path
    from casretarget.base.errors import DataError
    from casretarget.robots.joint_map import JointMap
    from casretarget.robots.model import load_robot

    where = Where(str(problem.path) if problem.path else "<problem>")
    if problem.input.file is not None:
        try:
            resolve_input_path(problem.input.file, problem.path)
        except DataError as e:
            raise where.at("input.file").error(str(e)) from None
    robot = robot or load_robot(problem.robot)
    if problem.input.keypoints is not None:
        from casretarget.robots.keypoint_ik import keypoint_targets

        keypoint_targets(robot)
    else:
        JointMap.load(problem.input.joint_map).validate(robot)
    ww = str(where.at("tracking.weights"))
    for jn in problem.tracking_weights:
        if jn not in robot.joint_names:
            raise ConfigError(unknown_name("robot joint", jn, robot.joint_names, ww))


def check_n_basis(problem: Problem, n_samples: int, n_basis: int | None = None) -> None:
    """Check N_B against the number of samples the prepared input has.

    A cubic B-spline needs at least 4 basis functions; more basis functions than samples
    leave coefficients that no sample determines.

    Args:
        problem: The problem (for ``dt`` and the file name).
        n_samples: Samples after repetition split, crop, slow-down and resampling.
        n_basis: N_B to check (default ``problem.n_basis``).

    Raises:
        ConfigError: ``n_basis`` outside ``[4, n_samples]`` or fewer than 8 samples.
    """
    where = Where(str(problem.path) if problem.path else problem.name or "<problem>")
    nb = problem.n_basis if n_basis is None else n_basis
    dur = (n_samples - 1) * problem.dt
    got = f"{n_samples} samples ({dur:.3g} s at dt {problem.dt:g} s)"
    if n_samples < MIN_SAMPLES:
        raise where.at("input").error(
            f"the prepared motion has only {got} after repetition/crop/slowdown; "
            f"need >= {MIN_SAMPLES} samples"
        )
    if not MIN_BASIS <= nb <= n_samples:
        raise where.at("n_basis").error(
            f"{nb} basis functions for {got}: a cubic B-spline needs n_basis >= {MIN_BASIS}, "
            f"and at most one per sample (valid: {MIN_BASIS}..{n_samples})"
        )


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem YAML file (:func:`problem_from_dict` +
    :func:`check_references`).

    Raises:
        ConfigError: Missing file, invalid YAML, unknown or malformed field, unknown robot,
            joint map or joint, missing input file (named, with the valid choices).
        RobotError: The robot model cannot be built.
    """
    problem = problem_from_dict(read_yaml(path, "problem file"), Path(path))
    check_references(problem)
    return problem
