"""The ``casretarget run`` pipeline: motion in, smoothed + checked robot motion out.

Stages: :func:`prepare_input` (read, split, crop, slow down, resample, map joints) ->
:func:`smooth` (build the NLP, solve it by name, evaluate) -> :func:`write_outputs`
(``trajectory.csv``, ``coefficients.csv``, ``residuals.csv``, ``report.json``, figures,
``recording.rrd``). Everything is computed before anything is written, and the result folder
is built in a temporary sibling and renamed into place at the end
(:mod:`casretarget.base.atomic`), so a failing or interrupted run leaves earlier results
untouched.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from casretarget.base.atomic import check_replaceable, jsonable, replace_dir
from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.data_paths import resolve_input_path
from casretarget.base.errors import ConfigError, unknown_name
from casretarget.base.motion import Motion
from casretarget.base.trajectory import Trajectory
from casretarget.check.evaluation import max_violation, residual_series
from casretarget.config.problem import Problem, check_n_basis, check_references
from casretarget.io.motion_ops import (
    crop,
    opensim_to_robot_frame,
    resample,
    split_repetitions,
    time_scale,
)
from casretarget.io.readers import read_motion
from casretarget.io.synthetic import synthetic_squat
from casretarget.robots.joint_map import JointMap, MappedMotion
from casretarget.robots.model import Robot, load_robot
from casretarget.smoothing.constraints import default_terms
from casretarget.smoothing.nlp import base_to_pose, build_nlp, violations
from casretarget.smoothing.solvers import SolveResult, solve


def load_motion(problem: Problem) -> Motion:
    """Read (or synthesise) the problem's raw motion."""
    spec = problem.input
    if spec.synthetic is not None:
        syn = dict(spec.synthetic)
        kind = syn.pop("kind", "squat")
        if kind != "squat":
            raise ConfigError(unknown_name("synthetic kind", kind, ["squat"], "input.synthetic"))
        valid = {
            "duration_s": "duration",
            "depth_deg": "depth_deg",
            "n_reps": "n_reps",
            "rate_hz": "rate_hz",
        }
        for k in syn:
            if k not in valid:
                raise ConfigError(unknown_name("field", k, valid, "input.synthetic"))
        return synthetic_squat(**{valid[k]: v for k, v in syn.items()})
    return read_motion(resolve_input_path(spec.file, problem.path))


def prepare_input(problem: Problem, robot: Robot) -> tuple[MappedMotion, Motion]:
    """Motion -> measured robot joint angles at the problem's sample time.

    Returns:
        ``(mapped, motion)``: joint targets at ``dt`` and the prepared human motion (robot
        frame, same times) for markers.
    """
    spec = problem.input
    check_references(problem, robot)
    jmap = JointMap.load(spec.joint_map)
    motion = load_motion(problem)
    jmap.validate(robot, motion)
    if spec.repetition is not None:
        reps = split_repetitions(motion, signal=spec.split_signal)
        if spec.repetition > len(reps):
            raise ConfigError(
                f"{problem.path}: input.repetition {spec.repetition} but the "
                f"recording has {len(reps)} repetitions (valid: 1..{len(reps)})"
            )
        motion = reps[spec.repetition - 1]
    if spec.crop_s is not None:
        motion = crop(motion, *spec.crop_s, rebase=True)
    if spec.slowdown != 1.0:
        motion = time_scale(motion, spec.slowdown)
    motion = resample(motion, problem.dt)
    if motion.meta.get("frame", "opensim") == "opensim":
        motion = opensim_to_robot_frame(motion)
    mapped = jmap.apply(motion, robot)
    for jn, w in problem.tracking_weights.items():
        mapped.weights[:, robot.joint_index(jn)] *= float(w)
    return mapped, motion


def pelvis_base(robot: Robot, mapped: MappedMotion) -> np.ndarray | None:
    """Base trajectory [x y z roll pitch yaw] following the measured pelvis, scaled to the robot.

    Displacements from the first sample are scaled by robot/human pelvis height; rotations
    are applied relative to the first sample on top of the standing orientation.
    """
    if mapped.pelvis is None or not np.all(np.isfinite(mapped.pelvis[0])):
        return None
    st = robot.standing
    pel = pd.DataFrame(mapped.pelvis).interpolate(limit_direction="both").to_numpy()
    scale = st[2] / max(pel[0, 2], 1e-3)
    pos = st[:3] + (pel - pel[0]) * scale
    r_st = Rotation.from_quat(st[3:7])
    if mapped.pelvis_quat is not None and np.all(np.isfinite(mapped.pelvis_quat)):
        rq = Rotation.from_quat(mapped.pelvis_quat)
        rot = rq * rq[0].inv() * r_st
    else:
        rot = Rotation.from_quat(np.tile(st[3:7], (len(pel), 1)))
    return np.hstack([pos, rot.as_euler("xyz")])


@dataclass
class SmoothingResult:
    """Everything a run produces before it is written."""

    problem: Problem
    robot: Robot
    mapped: MappedMotion
    motion: Motion
    spline: UniformCubicBSpline
    trajectory: Trajectory
    solve: SolveResult
    build_time_s: float
    residuals: pd.DataFrame
    max_violation: dict
    tracking_rmse_rad: float
    failure: list = field(default_factory=list)
    simulation: object | None = None
    n_vars: int = 0
    n_constraints: int = 0


def smooth(
    problem: Problem,
    solver: str | None = None,
    mapped: MappedMotion | None = None,
    robot: Robot | None = None,
    motion: Motion | None = None,
) -> SmoothingResult:
    """Build and solve the problem; evaluate the result with numeric Pinocchio.

    Args:
        problem: The problem.
        solver: Solver name overriding the problem's.
        mapped: Pre-computed measured joint angles (e.g. a synthesized FPCA motion); default
            from :func:`prepare_input`.
        robot: Pre-loaded robot.
        motion: Human motion matching ``mapped`` (markers), if any.
    """
    robot = robot or load_robot(problem.robot)
    if mapped is None:
        mapped, motion = prepare_input(problem, robot)
    name = solver or problem.solver
    t = mapped.time
    check_n_basis(problem, len(t))
    spline = UniformCubicBSpline(float(t[0]), float(t[-1]), problem.n_basis)
    terms = default_terms(robot, problem.tolerances)
    nlp = build_nlp(
        robot,
        spline,
        t,
        mapped.joints,
        mapped.weights,
        terms,
        roughness=problem.regularisation["roughness"],
        base_smoothing=problem.regularisation["base_smoothing"],
        com_acceleration=problem.regularisation["com_acceleration"],
    )
    opts = dict(problem.solver_options.get(name, {}))
    if name == "unconstrained" and problem.unconstrained_base == "pelvis":
        opts["base"] = pelvis_base(robot, mapped)
    result = solve(nlp, name, opts)
    coef, base, _ = nlp.unpack(result.w)
    pos, quat = base_to_pose(base)
    traj = Trajectory(
        t.copy(), pos, quat, spline.evaluate(coef, t), list(robot.joint_names), spline, coef
    )
    res = residual_series(robot, traj)
    mv = max_violation(robot, traj, res)
    w = mapped.weights * np.isfinite(mapped.joints)
    err = np.where(w > 0, traj.joints - np.nan_to_num(mapped.joints), 0.0)
    rmse = float(np.sqrt((err**2 * (w > 0)).sum() / max((w > 0).sum(), 1)))
    failure = []
    if name != "unconstrained":
        g = np.array(nlp.reduced(nlp.reduce(result.w))[2]).ravel()
        lifted_g = np.concatenate([g, np.zeros(len(nlp.lbg) - len(g))])
        failure = violations(nlp, lifted_g) if not result.success else []
    return SmoothingResult(
        problem,
        robot,
        mapped,
        motion,
        spline,
        traj,
        result,
        nlp.build_time_s,
        res,
        mv,
        rmse,
        failure,
        n_vars=int(nlp.w.numel()),
        n_constraints=int(nlp.g.numel()),
    )


def tolerance_lines(tol: dict) -> dict:
    """Tolerance per residual column (for plots and recordings)."""
    out = {}
    for s in ("left", "right"):
        out[f"foot_tilt_{s}_rad"] = math.radians(tol["foot_tilt_deg"])
        out[f"foot_height_{s}_m"] = tol["foot_height_m"]
        out[f"foot_slip_{s}_m"] = tol["foot_slip_m"]
        out[f"foot_yaw_{s}_rad"] = math.radians(tol["foot_yaw_deg"])
    out["com_margin_m"] = tol["com_margin_m"]
    out["zmp_margin_m"] = max(tol["zmp_margin_m"], 0.0)
    out["joint_limit_margin_rad"] = 0.0
    out["joint_velocity_margin_rad_s"] = 0.0
    out["static_torque_ratio"] = tol["static_torque_ratio"]
    return out


def within_tolerance(mv: dict, tol: dict, slack: float = 1.05) -> dict:
    """Which ``max_violation`` entries are within the problem's tolerances."""
    from casretarget.config.problem import TOLERANCE_DEFAULTS

    tol = {**TOLERANCE_DEFAULTS, **tol}
    return {
        "joint_limit_rad": mv["joint_limit_rad"] <= 1e-6,
        "joint_velocity_rad_s": mv["joint_velocity_rad_s"] <= 1e-6,
        "foot_tilt_rad": mv["foot_tilt_rad"] <= slack * math.radians(tol["foot_tilt_deg"]),
        "foot_height_m": mv["foot_height_m"] <= slack * tol["foot_height_m"],
        "foot_slip_m": mv["foot_slip_m"] <= slack * tol["foot_slip_m"],
        "com_outside_support_m": mv["com_outside_support_m"] <= 1e-6,
        "static_torque_ratio": mv["static_torque_ratio"] <= 1.01 * tol["static_torque_ratio"],
        "zmp_outside_support_m": tol["zmp_margin_m"] < 0 or mv["zmp_outside_support_m"] <= 1e-6,
    }


def report_dict(r: SmoothingResult) -> dict:
    """The ``report.json`` content."""
    p = r.problem
    src = r.mapped.source or (p.input.file or "synthetic")
    synthetic = bool(r.mapped.meta.get("synthetic")) or p.input.synthetic is not None
    rep = {
        "problem": p.name,
        "description": p.description,
        "robot": r.robot.name,
        "input": {
            "source": src,
            "synthetic": synthetic,
            "note": r.mapped.meta.get("description", "") if synthetic else "",
            "joint_map": p.input.joint_map,
            "repetition": p.input.repetition,
            "slowdown": p.input.slowdown,
            "crop_s": p.input.crop_s,
            "warnings": list(r.mapped.meta.get("warnings", [])),
        },
        "n_frames": int(len(r.trajectory.time)),
        "dt_s": p.dt,
        "n_basis": p.n_basis,
        "n_joints": r.robot.n_joints,
        "basis": r.spline.to_dict(),
        "solver": {
            "name": r.solve.name,
            "status": r.solve.status,
            "success": r.solve.success,
            "iterations": r.solve.iterations,
            "build_time_s": r.build_time_s,
            "setup_time_s": r.solve.setup_time_s,
            "solve_time_s": r.solve.solve_time_s,
            "n_vars": r.n_vars,
            "n_constraints": r.n_constraints,
            "options": {k: v for k, v in r.solve.options.items() if k not in ("base", "penalty")},
        },
        "tracking_rmse_rad": r.tracking_rmse_rad,
        "max_violation": r.max_violation,
        "tolerances": p.tolerances,
        "within_tolerance": within_tolerance(r.max_violation, p.tolerances),
        "measured_limit_violations": r.mapped.limit_violations(r.robot),
        "joints": r.robot.joint_names,
    }
    pen = r.solve.options.get("penalty")
    if isinstance(pen, dict):  # penalty / penalty-gn: the continuation (smoothing/penalty.py)
        rep["solver"]["penalty"] = {
            k: pen[k]
            for k in ("rounds", "lambda_final", "iterations", "converged", "max_violation")
            if k in pen
        }
    if not r.solve.success:
        rep["failure"] = failure_dict(r)
    if r.simulation is not None:
        rep["simulation"] = r.simulation.metrics
    return rep


def failure_dict(r: SmoothingResult) -> dict:
    """The ``failure`` entry of a report whose solver did not succeed.

    Returns:
        ``status`` (the solver's), ``message`` (one line), ``worst_constraint``,
        ``worst_sample`` (0-based index into ``trajectory.csv``), ``worst_time_s`` [s],
        ``worst_excess`` (distance outside the bounds, in the constraint's units; all
        ``None`` when no constraint is violated at the last iterate) and ``violations``
        (the worst few, from :func:`casretarget.smoothing.nlp.violations`).
    """
    w = r.failure[0] if r.failure else None
    head = f"solver {r.solve.name} did not succeed ({r.solve.status})"
    if w is None:
        msg = f"{head}; no constraint is outside its bounds at the last iterate"
    else:
        msg = (
            f"{head}; worst violated constraint {w['constraint']} at sample {w['sample']} "
            f"(t = {w['time_s']:.3f} s): {w['value']:.4g} not in "
            f"[{w['lower']:.4g}, {w['upper']:.4g}]"
        )
    return {
        "status": r.solve.status,
        "message": msg,
        "worst_constraint": None if w is None else w["constraint"],
        "worst_sample": None if w is None else w["sample"],
        "worst_time_s": None if w is None else w["time_s"],
        "worst_excess": None if w is None else w["excess"],
        "violations": r.failure,
    }


def write_outputs(r: SmoothingResult, out: Path, record: bool = True, figures: bool = True) -> dict:
    """Write every output of a run into the folder ``out`` and return the report.

    The folder is built next to ``out`` and renamed over it at the end
    (:func:`casretarget.base.atomic.replace_dir`): an error or interruption while writing leaves
    the previous ``out`` as it was.

    Raises:
        ConfigError: ``out`` is a non-empty folder that is not a result folder.
    """
    with replace_dir(out) as tmp:
        return _write_outputs(r, tmp, record, figures)


def _write_outputs(r: SmoothingResult, out: Path, record: bool, figures: bool) -> dict:
    rep = report_dict(r)
    measured = Trajectory(
        r.mapped.time,
        np.full((len(r.mapped.time), 3), np.nan),
        np.tile([0, 0, 0, 1.0], (len(r.mapped.time), 1)),
        r.mapped.joints,
        list(r.mapped.joint_names),
    )
    sim_traj = cop = None
    if r.simulation is not None:
        sim_traj = r.simulation.to_trajectory()
        cop = (r.simulation.time, r.simulation.cop_xy)
    t0 = time.perf_counter()
    if figures:
        from casretarget.output.figures import plot_joint_curves, plot_residuals

        plot_joint_curves(out / "joints.png", measured, r.trajectory, sim_traj)
        plot_residuals(out / "residuals.png", r.residuals, tolerance_lines(r.problem.tolerances))
    if record:
        from casretarget.output.recording import record_run

        markers = None
        if r.motion is not None and r.motion.marker_names:
            markers = (r.motion.time, r.motion.marker_names, r.motion.markers)
        desc = (
            f"**problem** {r.problem.name} · **robot** {r.robot.name} · **solver** "
            f"{r.solve.name} · **status** {r.solve.status} · input {rep['input']['source']}"
            + (" (synthetic)" if rep["input"]["synthetic"] else "")
        )
        record_run(
            out / "recording.rrd",
            robot=r.robot,
            trajectory=r.trajectory,
            measured=measured,
            simulated=sim_traj,
            residuals=r.residuals,
            tolerances=tolerance_lines(r.problem.tolerances),
            iterations=r.solve.history,
            markers=markers,
            cop=cop,
            description=desc,
        )
    rep["record_time_s"] = time.perf_counter() - t0
    r.trajectory.save(out)
    r.residuals.to_csv(out / "residuals.csv", index=False, float_format="%.9g")
    (out / "report.json").write_text(json.dumps(jsonable(rep), indent=2))
    return rep


def run(
    problem: Problem,
    out: Path,
    solver: str | None = None,
    simulate: bool = True,
    record: bool = True,
) -> dict:
    """Run one problem end to end and write its outputs; returns the report.

    ``out`` is checked first (:func:`casretarget.base.atomic.check_replaceable`) so a solve is
    not wasted on an output folder that may not be replaced.
    """
    check_replaceable(out)
    r = smooth(problem, solver)
    if simulate:
        from casretarget.check.simulate import simulate as simulate_fn

        r.simulation = simulate_fn(r.robot, r.trajectory, hold_s=problem.simulation["hold_s"])
    return write_outputs(r, out, record=record, figures=record)
