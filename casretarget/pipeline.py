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
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np
import pandas as pd

from casretarget.base import progress
from casretarget.base.atomic import check_replaceable, jsonable, replace_dir
from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.data_paths import resolve_input_path
from casretarget.base.errors import ConfigError, unknown_name
from casretarget.base.geometry import interpolate_base
from casretarget.base.interrupts import reraise_interrupt
from casretarget.base.motion import Motion
from casretarget.base.trajectory import Trajectory
from casretarget.check.evaluation import (
    COLUMN_ORDER,
    VIOLATION_ORDER,
    max_violation,
    ordered,
    residual_series,
)
from casretarget.check.lagged import LaggedRounds, lagged_terms, run_rounds
from casretarget.config.problem import Problem, check_n_basis, check_references
from casretarget.config.settings import Tolerances
from casretarget.io.bvh import keypoints_from_bvh
from casretarget.io.keypoints import keypoints_from_markers
from casretarget.io.motion_ops import (
    crop,
    opensim_to_robot_frame,
    resample,
    split_repetitions,
    time_scale,
)
from casretarget.io.readers import read_motion
from casretarget.io.synthetic import synthetic_squat
from casretarget.robots.joint_map import JointMap, MappedMotion, pelvis_base
from casretarget.robots.keypoint_ik import keypoints_to_joints
from casretarget.robots.model import Robot, load_robot
from casretarget.robots.timescale import SlowdownChoice, automatic_slowdown
from casretarget.smoothing.constraints import build_terms, default_terms
from casretarget.smoothing.nlp import (
    FORMULATION_DEFAULT,
    HESSIAN_DEFAULT,
    MAX_SAMPLE_SPACING_S,
    SAMPLES_PER_INTERVAL,
    RetargetingNLP,
    base_to_pose,
    build_nlp,
    constraint_samples,
    violations,
)
from casretarget.smoothing.solvers import SOLVERS, SolveResult, make_solver

if TYPE_CHECKING:
    from casretarget.check.simulate import SimulationResult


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
    if spec.file is None:  # problem_from_dict requires exactly one of file/synthetic
        raise ConfigError(f"{problem.path}: input: needs exactly one of 'file' or 'synthetic'")
    return read_motion(resolve_input_path(spec.file, problem.path))


def load_keypoint_motion(problem: Problem) -> Motion:
    """The problem's keypoint motion (``input.keypoints``): from a ``.bvh`` skeleton or from
    the markers of a ``.trc``/``.c3d`` file (see :mod:`casretarget.io.keypoints`); prints
    which marker set ``auto`` chose."""
    path = resolve_input_path(problem.input.file or "", problem.path)
    if path.suffix.lower() == ".bvh":
        motion = keypoints_from_bvh(path)
    else:
        motion = keypoints_from_markers(read_motion(path), problem.input.keypoints or "auto")
    if problem.input.keypoints == "auto":
        print(
            f"casretarget: keypoints from {path.name}: marker set "
            f"{motion.meta['keypoints']['set']} (auto)",
            file=sys.stderr,
        )
    return motion


def _map(problem: Problem, robot: Robot, jmap: JointMap | None, motion: Motion):
    """Resample to ``dt``, bring to the robot frame, map onto the robot's joints (by the
    joint map, or for ``jmap=None`` by keypoint IK, whose scaled targets become the
    motion's markers: the recording draws what the robot followed)."""
    motion = resample(motion, problem.dt)
    if motion.meta.get("frame", "opensim") == "opensim":
        motion = opensim_to_robot_frame(motion)
    if jmap is None:
        mapped, fit = keypoints_to_joints(motion, robot)
        return replace(motion, marker_names=list(fit.names), markers=fit.targets.copy()), mapped
    return motion, jmap.apply(motion, robot)


def auto_slowdown(
    problem: Problem, robot: Robot, jmap: JointMap | None, motion: Motion
) -> SlowdownChoice:
    """``input.slowdown: auto``: the factor for the motion as prepared so far (unit speed).

    The balance criterion uses the problem's ``com_margin_m`` and ``zmp_margin_m`` (when the
    ZMP term is on, else 5 mm), the torque criterion its ``static_torque_ratio``.
    """
    _, mapped = _map(problem, robot, jmap, motion)
    tol = problem.tolerances
    return automatic_slowdown(
        robot,
        mapped.time,
        mapped.joints,
        mapped.weights,
        problem.n_basis,
        base=pelvis_base(robot, mapped),
        torque_ratio=tol.static_torque_ratio,
        com_margin_m=tol.com_margin_m,
        zmp_margin_m=tol.zmp_margin_m if tol.zmp_margin_m >= 0 else 0.005,
        rest_at_ends=tol.end_velocity_rad_s >= 0,
    )


def prepare_input(problem: Problem, robot: Robot) -> tuple[MappedMotion, Motion]:
    """Motion -> measured robot joint angles at the problem's sample time.

    Returns:
        ``(mapped, motion)``: joint targets at ``dt`` and the prepared human motion (robot
        frame, same times) for markers; for ``input.keypoints`` its markers are the scaled
        keypoint targets of the IK, in the robot's world frame [m].
    """
    spec = problem.input
    check_references(problem, robot)
    jmap = None
    if spec.keypoints is not None:
        motion = load_keypoint_motion(problem)
    else:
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
    choice = auto_slowdown(problem, robot, jmap, motion) if spec.slowdown == "auto" else None
    factor = float(choice.factor if choice is not None else spec.slowdown)
    if factor != 1.0:
        motion = time_scale(motion, factor)
    motion, mapped = _map(problem, robot, jmap, motion)
    mapped.meta["slowdown_used"] = factor
    if choice is not None:
        mapped.meta["slowdown_auto"] = choice.to_dict()
        if not choice.feasible:
            _warn_slowdown(problem, choice, mapped.meta)
    for jn, w in problem.tracking_weights.items():
        mapped.weights[:, robot.joint_index(jn)] *= float(w)
    return mapped, motion


def _warn_slowdown(problem: Problem, choice: SlowdownChoice, meta: dict) -> None:
    """Say (stderr and ``report.json`` -> ``input.warnings``) that no factor up to the scan's
    largest met the criteria: the run goes on at that factor, and the constrained smoothing's
    own limits decide (its report names any constraint it cannot meet)."""
    import warnings

    from casretarget.base.errors import DataWarning

    msg = (
        f"{problem.path}: input.slowdown: auto: no factor up to {choice.factor:g} meets the "
        f"'{choice.limiting}' criterion (largest ZMP-CoM offset at {choice.factor:g}x: "
        f"{1000 * choice.max_zmp_offset_m:.0f} mm); smoothing at {choice.factor:g}x"
    )
    meta.setdefault("warnings", []).append(msg)
    warnings.warn(msg, DataWarning, stacklevel=3)


@dataclass
class SmoothingResult:
    """Everything a run produces before it is written."""

    problem: Problem
    robot: Robot
    mapped: MappedMotion
    motion: Motion | None
    spline: UniformCubicBSpline
    trajectory: Trajectory
    solve: SolveResult
    build_time_s: float
    residuals: pd.DataFrame
    max_violation: dict
    tracking_rmse_rad: float
    failure: list = field(default_factory=list)
    simulation: SimulationResult | None = None
    n_vars: int = 0
    n_constraints: int = 0
    objective: float = float("nan")  # NLP objective at the solution, gauge term excluded
    formulation: str = ""
    hessian: str = ""
    dynamics: LaggedRounds | None = None  # the lagged-dynamics rounds, when a term has them
    # the constraint samples (report.json -> solver.constraint_samples): constraint_dt asked
    # for, how many, their spacing [s], whether the frames' check sent it to every frame
    constraint_samples: dict = field(default_factory=dict)


def constraint_spacing(problem: Problem, spline: UniformCubicBSpline) -> float | None:
    """Spacing [s] of the constraint samples ``problem.constraint_dt`` asks for (None: every
    frame); ``auto``: :data:`~casretarget.smoothing.nlp.SAMPLES_PER_INTERVAL` per knot
    interval of the spline, at most :data:`~casretarget.smoothing.nlp.MAX_SAMPLE_SPACING_S`
    apart, or every frame when the base rows of
    :class:`~casretarget.smoothing.constraints.RestAtEnds` are on.

    Why every frame with those rows: they bound differences of the samples' bases at the ends,
    and the check measures them on the frames, where the base between samples is a spline
    through them. Measured on ``jvrc1_squat_markers`` (the shipped problem with them on):
    on 163 samples the frames' base ended at 5.3 mm/s and 0.20 m/s^2 against the rows'
    5 mm/s and 0.1 m/s^2, so the run was solved again on every frame (24 + 35 iterations)."""
    value = problem.constraint_dt
    tol = problem.tolerances
    base_rows = max(
        tol.end_base_speed_m_s,
        tol.end_base_rate_rad_s,
        tol.end_base_acceleration_m_s2,
        tol.end_base_angular_acceleration_rad_s2,
    )
    if value == "frames" or (value == "auto" and base_rows >= 0):
        return None
    if value == "auto":
        return min(spline.h / SAMPLES_PER_INTERVAL, MAX_SAMPLE_SPACING_S)
    return float(value)


@dataclass
class _Solved:
    """One build + solve (+ lagged rounds) of :func:`smooth` on one grid of samples."""

    nlp: RetargetingNLP
    result: SolveResult
    constrained: bool
    dynamics: LaggedRounds | None
    trajectory: Trajectory
    formulation: str
    hessian: str


def smooth(
    problem: Problem,
    solver: str | None = None,
    mapped: MappedMotion | None = None,
    robot: Robot | None = None,
    motion: Motion | None = None,
) -> SmoothingResult:
    """Build and solve the problem; evaluate the result with numeric Pinocchio on every frame.

    The constraints are imposed on the samples :func:`constraint_spacing` gives (each with its
    floating base; the base between them a cubic spline through theirs) and checked on every
    frame: when a solve that succeeded is outside a tolerance on the frames, it is solved
    again on every frame (``report.json`` -> ``solver.constraint_samples``).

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
        with progress.stage("read and map the input"):
            mapped, motion = prepare_input(problem, robot)
    name = solver or problem.solver
    t = mapped.time
    check_n_basis(problem, len(t))
    spline = UniformCubicBSpline(float(t[0]), float(t[-1]), problem.n_basis)
    samples = constraint_samples(t, constraint_spacing(problem, spline))
    solved = _solve_on(problem, robot, mapped, spline, name, samples)
    traj = solved.trajectory
    res = residual_series(robot, traj)
    mv = max_violation(robot, traj, res)
    grid = {"requested": problem.constraint_dt, "n_samples": len(samples),
            "spacing_s": float(samples[1] - samples[0]) if len(samples) > 1 else 0.0,
            "every_frame_again": False}  # fmt: skip
    if (
        len(samples) < len(t)
        and solved.constrained
        and solved.result.success
        and not all(within_tolerance(mv, problem.tolerances).values())
    ):
        first = solved
        with progress.stage("solve again on every frame"):
            solved = _solve_on(problem, robot, mapped, spline, name, t)
        solved.result.solve_time_s += first.result.solve_time_s
        solved.result.iterations += first.result.iterations
        traj = solved.trajectory
        res = residual_series(robot, traj)
        mv = max_violation(robot, traj, res)
        grid.update(every_frame_again=True, n_samples=len(t),
                    first_iterations=first.result.iterations)  # fmt: skip
    nlp, result = solved.nlp, solved.result
    w = mapped.weights * np.isfinite(mapped.joints)
    err = np.where(w > 0, traj.joints - np.nan_to_num(mapped.joints), 0.0)
    rmse = float(np.sqrt((err**2 * (w > 0)).sum() / max((w > 0).sum(), 1)))
    failure = []
    f_red, _, g_red = nlp.reduced(nlp.reduce(result.w))
    if solved.constrained and not result.success:
        g = np.array(g_red).ravel()
        lifted_g = np.concatenate([g, np.zeros(len(nlp.lbg) - len(g))])
        failure = violations(nlp, lifted_g)
    return SmoothingResult(
        problem, robot, mapped, motion, spline, traj, result, nlp.build_time_s, res, mv, rmse,
        failure, n_vars=int(nlp.w.numel()), n_constraints=int(nlp.g.numel()),
        objective=float(f_red), formulation=nlp.formulation, hessian=solved.hessian,
        dynamics=solved.dynamics, constraint_samples=grid,
    )  # fmt: skip


def problem_nlp(
    problem: Problem,
    robot: Robot,
    mapped: MappedMotion,
    spline: UniformCubicBSpline,
    formulation: str = FORMULATION_DEFAULT,
    hessian: str = HESSIAN_DEFAULT,
    samples: np.ndarray | None = None,
    terms: list | None = None,
) -> RetargetingNLP:
    """The problem's NLP on the measured frames of ``mapped``: its terms (default
    :func:`default_terms` of its tolerances), its regularisation, constraint samples
    ``samples`` [s] (None or the frames themselves: every frame)."""
    t = mapped.time
    reg = problem.regularisation
    every_frame = samples is None or len(samples) == len(t)
    return build_nlp(
        robot, spline, t, mapped.joints, mapped.weights,
        default_terms(robot, problem.tolerances) if terms is None else terms,
        roughness=reg.roughness, base_smoothing=reg.base_smoothing,
        com_acceleration=reg.com_acceleration, formulation=formulation, hessian=hessian,
        samples=None if every_frame else samples,
    )  # fmt: skip


def _solve_on(problem: Problem, robot: Robot, mapped: MappedMotion,
              spline: UniformCubicBSpline, name: str, samples: np.ndarray) -> _Solved:  # fmt: skip
    """Build the NLP with constraint samples ``samples`` [s] (every frame when they are the
    frames), solve it by name (Ipopt when a method falls back to it), run the lagged rounds;
    the trajectory on every frame."""
    t = mapped.time
    terms = default_terms(robot, problem.tolerances)
    opts = dict(problem.solver_options.get(name, {}))
    # chosen when the NLP is built, not by the solver (see casretarget.smoothing.nlp)
    needed = SOLVERS[name].formulation if name in SOLVERS else None
    formulation = str(opts.pop("formulation", needed or FORMULATION_DEFAULT))
    if needed and formulation != needed:
        raise ConfigError(
            f"solver.options.formulation: solver {name!r} needs {needed!r}, got {formulation!r}"
        )
    hessian = str(opts.pop("hessian", (SOLVERS[name].hessian if name in SOLVERS else None)
                           or HESSIAN_DEFAULT))  # fmt: skip
    every_frame = len(samples) == len(t)

    def build(form: str, hess: str):
        with progress.stage("build the NLP"):
            return problem_nlp(problem, robot, mapped, spline, form, hess, samples, terms)

    nlp = build(formulation, hessian)
    method = resolver = make_solver(name, opts)
    if method.uses_reference_base and problem.unconstrained_base == "pelvis":
        ref = pelvis_base(robot, mapped)
        method.reference_base = (
            ref if ref is None or every_frame else interpolate_base(t, ref, samples)
        )
    # CasADi's Ipopt swallows Ctrl-C: never write a stopped solve
    with reraise_interrupt(), progress.stage(f"solve ({name})"):
        result = method.solve(nlp)
    if not result.success and method.fallback == "ipopt":
        formulation, hessian = FORMULATION_DEFAULT, HESSIAN_DEFAULT
        nlp = build(formulation, hessian)
        result = _ipopt_fallback(problem, nlp, result)
        resolver = make_solver("ipopt", _ipopt_options(problem))  # the rounds go on with it

    def trajectory(res: SolveResult) -> Trajectory:
        sol = res.decoded(nlp).solution
        assert sol is not None  # decoded() fills it in
        base = sol.base if every_frame else interpolate_base(samples, sol.base, t)
        pos, quat = base_to_pose(base)
        return Trajectory(t.copy(), pos, quat, spline.evaluate(sol.coefficients, t),
                          list(robot.joint_names), spline, sol.coefficients)  # fmt: skip

    dynamics = None
    if method.constrained and lagged_terms(nlp.terms):
        with reraise_interrupt(), progress.stage("lagged dynamics"):
            # measured on the frames, as the check after them (the base's accelerations by
            # differences of the frames' poses: on the samples' the fast squat's torque ratio
            # was 0.405 against 0.401 on the frames)
            result, dynamics = run_rounds(nlp, lambda: resolver.solve(nlp), result, trajectory)
    return _Solved(nlp, result, method.constrained, dynamics, trajectory(result), formulation,
                   hessian)  # fmt: skip


def _ipopt_options(problem: Problem) -> dict:
    """The problem's Ipopt options without the build-time keys (formulation, hessian)."""
    opts = dict(problem.solver_options.get("ipopt", {}))
    return {k: v for k, v in opts.items() if k not in ("formulation", "hessian")}


def _ipopt_fallback(problem: Problem, nlp, first: SolveResult) -> SolveResult:
    """Solve ``nlp`` (the reference formulation) with Ipopt after the interior point ended
    without success (``solver.options.fallback: ipopt``, its default). Why: the interior point
    has no restoration phase; on toy problems with few basis functions per sample (tests: 160
    samples, N_B 8) it can stall with a Hessian shift of 1e5+ where Ipopt converges."""
    print(
        f"casretarget: the interior point ended with {first.status} after {first.iterations} "
        "iterations; solving again with Ipopt (solver.options.fallback: none turns this off)",
        file=sys.stderr,
        flush=True,
    )
    with reraise_interrupt(), progress.stage("solve (ipopt, fallback)"):
        result = make_solver("ipopt", _ipopt_options(problem)).solve(nlp)
    result.options = {
        **result.options,
        "fallback_from": {
            "solver": first.name,
            "status": first.status,
            "iterations": first.iterations,
            "solve_time_s": first.solve_time_s,
        },
    }
    return result


def tolerance_lines(tol: Tolerances | Mapping) -> dict:
    """Tolerance per residual column (for plots and recordings), from every term."""
    out: dict = {}
    for term in build_terms(None, tol):
        out.update(term.tolerance_lines())
    return ordered(out, COLUMN_ORDER)


def within_tolerance(mv: dict, tol: Tolerances | Mapping, slack: float = 1.05) -> dict:
    """Which ``max_violation`` entries are within the problem's tolerances (every term's
    :meth:`~casretarget.smoothing.constraints.ConstraintTerm.within`; ``slack``: relative
    margin on the sampled contact tolerances)."""
    out: dict = {}
    for term in build_terms(None, tol):
        out.update(term.within(mv, slack))
    return ordered(out, VIOLATION_ORDER)  # the keys are max_violation's, in its order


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
            "joint_map": p.input.joint_map or None,
            "repetition": p.input.repetition,
            "slowdown": p.input.slowdown,
            "slowdown_used": r.mapped.meta.get("slowdown_used", p.input.slowdown),
            **(
                {"slowdown_auto": r.mapped.meta["slowdown_auto"]}
                if "slowdown_auto" in r.mapped.meta
                else {}
            ),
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
            "objective": r.objective,
            "formulation": r.formulation,
            "hessian": r.hessian,
            "options": {
                k: v
                for k, v in r.solve.options.items()
                if k not in ("base", "penalty", "fallback_from")
            },
        },
        "tracking_rmse_rad": r.tracking_rmse_rad,
        "max_violation": r.max_violation,
        "tolerances": p.tolerances.as_dict(),
        "within_tolerance": within_tolerance(r.max_violation, p.tolerances),
        "measured_limit_violations": r.mapped.limit_violations(r.robot),
        "joints": r.robot.joint_names,
    }
    kmeta = r.mapped.meta.get("keypoints")
    if p.input.keypoints is not None and kmeta:
        cast(dict, rep["input"])["keypoints"] = {
            "requested": p.input.keypoints,
            "set": kmeta.get("set"),
            "scale": kmeta.get("scale"),
            "fit_rmse_m": kmeta.get("fit_rmse_m", {}),
            "n_masked_frames": kmeta.get("n_masked_frames", 0),
            "rules": kmeta.get("rules", {}),
        }
    pen = r.solve.options.get("penalty")
    if isinstance(pen, dict):  # penalty / penalty-gn: the continuation (smoothing/penalty.py)
        cast(dict, rep["solver"])["penalty"] = {
            k: pen[k]
            for k in ("rounds", "lambda_final", "iterations", "converged", "max_violation")
            if k in pen
        }
    if r.constraint_samples:  # the grid the constraints were imposed on (see smooth)
        cast(dict, rep["solver"])["constraint_samples"] = r.constraint_samples
    if r.dynamics is not None:  # lagged dynamics (check/lagged.py)
        cast(dict, rep["solver"])["dynamics"] = r.dynamics.as_dict()
    if "fallback_from" in r.solve.options:  # the interior point failed; Ipopt solved it
        cast(dict, rep["solver"])["fallback_from"] = r.solve.options["fallback_from"]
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


def planned_columns(plan, robot) -> pd.DataFrame:
    """What the plan asks of the robot per sample (``residuals.csv``): inverse dynamics.

    Columns: ``planned_cop_{x,y}_m`` (whole support), ``planned_{left,right}_cop_{x,y}_m``
    (each sole's own), ``planned_{left,right}_fz_n`` (normal forces) and
    ``planned_torque_ratio`` (largest |torque| / effort limit over the joints: the same
    inverse dynamics as the ``torque_ratio`` measure), from
    :func:`casretarget.check.feedforward.plan_feedforward`.
    """
    cols: dict[str, np.ndarray] = {
        "planned_cop_x_m": plan.cop[:, 0],
        "planned_cop_y_m": plan.cop[:, 1],
    }
    for k, side in enumerate(("left", "right")):
        cols[f"planned_{side}_cop_x_m"] = plan.foot_cop[:, k, 0]
        cols[f"planned_{side}_cop_y_m"] = plan.foot_cop[:, k, 1]
        cols[f"planned_{side}_fz_n"] = plan.wrenches[:, k, 2]
    limit = np.where(robot.effort_max > 0, robot.effort_max, np.inf)
    cols["planned_torque_ratio"] = np.max(np.abs(plan.torques) / limit, axis=1)
    return pd.DataFrame(cols)


def simulated_forces(sim) -> tuple | None:
    """The simulation's normal force per foot as vertical vectors at the sole centres
    ``(time, origins (N, 2, 3) [m], forces (N, 2, 3) [N])`` for the recording; None without
    a simulation."""
    if sim is None:
        return None
    force = np.zeros(sim.sole_pos.shape)
    force[:, :, 2] = np.where(sim.in_contact, sim.foot_force, np.nan)
    return sim.time, sim.sole_pos, force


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
    from casretarget.check.feedforward import plan_feedforward

    plan = plan_feedforward(r.robot, r.trajectory)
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
            planned_cop=(plan.time, plan.cop),
            planned_forces=(plan.time, plan.sole_pos, plan.wrenches[:, :, :3]),
            simulated_forces=simulated_forces(r.simulation),
            description=desc,
        )
    rep["record_time_s"] = time.perf_counter() - t0
    r.trajectory.save(out)
    table = pd.concat([r.residuals, planned_columns(plan, r.robot)], axis=1)
    table.to_csv(out / "residuals.csv", index=False, float_format="%.9g")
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
        from casretarget.check.simulate import SimulationOptions
        from casretarget.check.simulate import simulate as simulate_fn

        opts = SimulationOptions(feedforward=problem.simulation.feedforward)
        with progress.stage("simulate in MuJoCo"):
            r.simulation = simulate_fn(
                r.robot, r.trajectory, hold_s=problem.simulation.hold_s, options=opts
            )
    with progress.stage("write results" + (" and the recording" if record else "")):
        return write_outputs(r, out, record=record, figures=record)
