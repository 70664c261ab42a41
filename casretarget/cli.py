"""Command line: ``casretarget run|simulate|fpca|sweep|batch|export ...`` (see ``--help``)."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from casretarget.base.errors import CasretargetError, CasretargetWarning, ConfigError
from casretarget.config.settings import FEEDFORWARD_MODES, Simulation
from casretarget.config.solver_options import SOLVER_OPTIONS

RESULTS = Path("results")
DEBUG_HELP = "show the Python traceback of errors instead of a one-line message"
EXIT_OK = 0
EXIT_FAILED = 1  # ran, but the solver failed, a result is outside tolerance or the robot fell
EXIT_BAD_INPUT = 2  # a CasretargetError: bad file, field, name; nothing was written
EXIT_INTERNAL = 3  # an unexpected exception (a bug): rerun with --debug for the traceback
EXIT_INTERRUPTED = 130


def _out_dir(args, name: str) -> Path:
    return Path(args.out) if args.out else RESULTS / name


def cmd_run(args) -> int:
    from casretarget.config.problem import load_problem
    from casretarget.pipeline import run

    problem = load_problem(args.problem)
    out = _out_dir(args, problem.name)
    rep = run(problem, out, solver=args.solver, simulate=not args.no_sim, record=not args.no_record)
    _summary(rep, out)
    from casretarget.smoothing.solvers import SOLVERS

    ok = rep["solver"]["success"] and all(rep["within_tolerance"].values())
    if not SOLVERS[rep["solver"]["name"]].constrained:  # a baseline: violations expected
        ok = True
    return EXIT_OK if ok else EXIT_FAILED


def readable(key: str, value) -> str:
    """A report value in the units people read: mm, deg, deg/s, % (report.json keeps SI)."""
    if not isinstance(value, float):
        return f"{key} {value}"
    for suffix, unit, factor in (
        ("_rad_s2", "deg/s^2", 180 / 3.141592653589793),
        ("_rad_s", "deg/s", 180 / 3.141592653589793),
        ("_rad", "deg", 180 / 3.141592653589793),
        ("_m_s2", "mm/s^2", 1000.0),
        ("_m_s", "mm/s", 1000.0),
        ("_m", "mm", 1000.0),
        ("_ratio", "%", 100.0),
    ):
        if key.endswith(suffix) or (suffix == "_ratio" and key.endswith("ratio")):
            name = key[: -len(suffix)] if key.endswith(suffix) else key
            return f"{name} {value * factor:.3g} {unit}"
    return f"{key} {value:.3g}"


def _summary(rep: dict, out: Path) -> None:
    s = rep["solver"]
    mv = rep["max_violation"]
    print(
        f"{rep['problem']}: robot {rep['robot']}, {rep['n_frames']} frames, "
        f"N_B {rep['n_basis']}, input {rep['input']['source']}"
        + (" (synthetic)" if rep["input"]["synthetic"] else "")
    )
    dyn = s.get("dynamics")
    rounds = (
        f", {dyn['rounds']} lagged-dynamics round(s): "
        + "+".join(map(str, dyn["iterations"]))
        + (f", a round ended {dyn['failed']}: the last solution kept" if dyn.get("failed") else "")
        + ("" if dyn["within"] else ", dynamics NOT within tolerance")
        if dyn and dyn["rounds"]
        else ""
    )
    grid = s.get("constraint_samples") or {}
    on = (
        f" on {grid['n_samples']} constraint samples"
        + (" (every frame again: outside a tolerance between samples)"
           if grid.get("every_frame_again") else "")
        if grid.get("n_samples")
        else ""
    )  # fmt: skip
    print(
        f"  solver {s['name']}: {s['status']} in {s['iterations']} iterations{on} "
        f"(build {s['build_time_s']:.2f} s, solve {s['solve_time_s']:.2f} s{rounds})"
    )
    print(
        f"  tracking RMSE {rep['tracking_rmse_rad'] * 57.29577951308232:.2f} deg; max violation: "
        + ", ".join(readable(k, v) for k, v in mv.items())
    )
    bad = [k for k, v in rep["within_tolerance"].items() if not v]
    if bad:
        print(f"  OUTSIDE TOLERANCE: {', '.join(bad)}")
    if "failure" in rep:
        print(f"  FAILED: {rep['failure']['message']}")
    for v in rep.get("failure", {}).get("violations", [])[1:]:
        print(
            f"  violated {v['constraint']} at t = {v['time_s']:.2f} s: {v['value']:.3g} "
            f"not in [{v['lower']:.3g}, {v['upper']:.3g}]"
        )
    if "simulation" in rep:
        m = rep["simulation"]
        print(
            f"  simulation: fell {m['fell']}"
            + (f" ({m['fell_reason']})" if m["fell"] else "")
            + ", "
            + ", ".join(
                readable(k, m[k])
                for k in (
                    "max_foot_slip_m",
                    "min_cop_margin_m",
                    "min_foot_cop_margin_m",
                    "cop_prediction_rmse_m",
                    "tracking_rmse_rad",
                    "max_torque_ratio",
                )
                if m.get(k) is not None
            )
        )
    print(
        f"  wrote {out}/ (report.json, trajectory.csv, coefficients.csv, residuals.csv"
        + (", recording.rrd" if (out / "recording.rrd").exists() else "")
        + ")"
    )


def cmd_simulate(args) -> int:
    import shutil

    from casretarget.base.atomic import atomic_write_text, check_replaceable, jsonable, replace_dir
    from casretarget.base.errors import DataError
    from casretarget.check.simulate import SimulationOptions, simulate_result_dir
    from casretarget.robots.model import load_robot

    d = Path(args.result_dir)
    if not (d / "trajectory.csv").is_file():
        raise DataError(f"{d}: not a result folder (no trajectory.csv)")
    rep_path = d / "report.json"
    rep = {}
    if rep_path.is_file():
        try:
            rep = json.loads(rep_path.read_text())
        except (ValueError, UnicodeDecodeError) as e:
            raise DataError(f"{rep_path}: not valid JSON: {e}") from None
        if not isinstance(rep, dict):
            raise DataError(f"{rep_path}: expected a JSON object")
    robot_name = args.robot or rep.get("robot")
    if not robot_name:
        raise CasretargetError(f"{d}: no report.json with 'robot'; pass --robot NAME")
    out = Path(args.out) if args.out else d
    same = out.resolve() == d.resolve()
    if not same:
        check_replaceable(out)
    opts = SimulationOptions(feedforward=args.feedforward)
    res = simulate_result_dir(load_robot(robot_name), d, hold_s=args.hold, options=opts)
    rep["simulation"] = res.metrics
    text = json.dumps(jsonable(rep), indent=2)
    if same:  # only report.json changes: one atomic file replacement
        atomic_write_text(rep_path, text)
    else:  # a complete result folder: the run's files plus the updated report
        with replace_dir(out) as tmp:
            for f in d.iterdir():
                if f.is_file() and not f.name.startswith("."):
                    shutil.copy2(f, tmp / f.name)
            (tmp / "report.json").write_text(text)
    print(json.dumps(jsonable(res.metrics), indent=2))
    return 1 if res.metrics["fell"] else 0


def _jobs(jobs: int | None) -> int:
    """``--jobs``: the CPU count when not given; at least 1."""
    if jobs is None:
        from casretarget.base.pool import cpu_count

        return cpu_count()
    if jobs < 1:
        raise ConfigError(f"--jobs {jobs}: give a number of worker processes >= 1")
    return jobs


def cmd_fpca(args) -> int:
    from casretarget.fpca.pipeline import run_fpca

    rep = run_fpca(
        args.problem,
        out=args.out,
        record=not args.no_record,
        simulate=not args.no_sim,
        use_cache=not args.no_cache,
        adopt_motions=args.adopt_motions,
        jobs=_jobs(args.jobs),
    )
    print(json.dumps(rep.get("summary", {}), indent=2))
    return 0 if rep.get("ok", True) else 1


def cmd_sweep(args) -> int:
    from casretarget.sweep import sweep_n_basis

    try:
        n_basis = [int(n) for n in args.n_basis.split(",")]
    except ValueError:
        raise ConfigError(
            f"--n-basis must be comma-separated integers such as 10,20,30, got {args.n_basis!r}"
        ) from None
    df = sweep_n_basis(args.problem, n_basis, out=args.out, solver=args.solver)
    return EXIT_OK if bool(df["success"].all()) else EXIT_FAILED


def cmd_batch(args) -> int:
    from casretarget.batch import collect_problem_files, plan_tasks, print_summary, run_batch
    from casretarget.output.export import check_format

    if args.export:
        check_format(args.export, "--export")
    out = Path(args.out) if args.out else RESULTS
    files = collect_problem_files(args.problems, args.glob or [])
    tasks = plan_tasks(
        files,
        out,
        simulate=not args.no_sim,
        record=not args.no_record,
        export=args.export,
        fps=args.fps,
    )
    res = run_batch(
        tasks,
        out,
        jobs=args.jobs,
        engine=args.engine,
        address=args.address,
        force=args.force,
        progress=not args.no_progress,
    )
    print_summary(res)
    return EXIT_OK if not res.failed else EXIT_FAILED


def cmd_export(args) -> int:
    from casretarget.output.export import export_result

    path = export_result(args.result_dir, args.format, fps=args.fps, out=args.out)
    print(f"wrote {path} ({args.format}, {args.fps:g} frames/s)")
    return EXIT_OK


# casretarget.output.export.FORMATS / DEFAULT_FPS, repeated so that building the parser does not
# import Pinocchio (tests/test_batch.py checks they agree)
EXPORT_FORMATS = ("beyondmimic-csv", "gmr-pkl", "npz")
EXPORT_FPS = 50.0


def _add_batch_parsers(sub, common) -> None:
    b = sub.add_parser(
        parents=[common],
        name="batch",
        help="retarget many problems in parallel (process pool or Ray), resumable",
    )
    b.add_argument("problems", nargs="*", metavar="PROBLEM.yaml", help="problem files")
    b.add_argument(
        "--glob",
        action="append",
        metavar="PATTERN",
        help="add the problem files matching PATTERN (quote it; ** recurses; repeatable)",
    )
    b.add_argument(
        "--jobs", type=int, help="parallel solves (default: the CPU count; 1 = in this process)"
    )
    b.add_argument(
        "--engine",
        choices=["local", "ray"],
        default="local",
        help="local: a process pool on this machine (default); ray: one Ray task per problem "
        "(pip install 'casretarget[cluster]')",
    )
    b.add_argument(
        "--address",
        help="Ray cluster to use: auto (the one `ray start` made on this machine) or "
        "HOST:PORT; default a local Ray instance (--engine ray only)",
    )
    b.add_argument(
        "--out",
        help="output folder: <out>/<problem name>/ per problem + summary.* (default results)",
    )
    b.add_argument("--no-sim", action="store_true", help="skip the MuJoCo check")
    b.add_argument("--no-record", action="store_true", help="skip recording.rrd and figures")
    b.add_argument("--force", action="store_true", help="recompute results that are up to date")
    b.add_argument(
        "--export", metavar="FORMAT", help=f"also export every result ({', '.join(EXPORT_FORMATS)})"
    )
    b.add_argument("--fps", type=float, default=EXPORT_FPS, help="export frame rate [1/s]")
    b.add_argument("--no-progress", action="store_true", help="no progress bar / per-problem lines")
    b.set_defaults(func=cmd_batch)
    e = sub.add_parser(
        parents=[common],
        name="export",
        help="write a result folder as beyondmimic-csv, gmr-pkl or npz",
    )
    e.add_argument("result_dir")
    e.add_argument("--format", required=True, choices=list(EXPORT_FORMATS))
    e.add_argument("--fps", type=float, default=EXPORT_FPS, help="frame rate [1/s] (default 50)")
    e.add_argument(
        "--out",
        help="output file (default RESULT_DIR/motion.csv|motion.pkl|motion.npz by format)",
    )
    e.set_defaults(func=cmd_export)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="casretarget", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser(
        parents=[common], name="run", help="retarget one problem file (smooth, simulate, record)"
    )
    r.add_argument("problem", help="problem YAML, e.g. problems/demo_squat.yaml")
    r.add_argument(
        "--solver",
        choices=list(SOLVER_OPTIONS),
        help="override the problem's solver (" + ", ".join(SOLVER_OPTIONS) + ")",
    )
    r.add_argument("--out", help="output folder (default results/<problem name>)")
    r.add_argument("--no-sim", action="store_true", help="skip the MuJoCo check")
    r.add_argument("--no-record", action="store_true", help="skip recording.rrd and figures")
    r.set_defaults(func=cmd_run)
    s = sub.add_parser(
        parents=[common], name="simulate", help="MuJoCo check of a result folder's trajectory.csv"
    )
    s.add_argument("result_dir")
    s.add_argument("--robot", help="robot (default: from the folder's report.json)")
    s.add_argument("--hold", type=float, default=1.0, help="hold the last posture [s]")
    s.add_argument(
        "--feedforward",
        choices=FEEDFORWARD_MODES,
        default=Simulation().feedforward,
        help="servo feed-forward torques: whole-body inverse dynamics of the plan "
        "(inverse_dynamics, default), quasi-static (gravity), or none",
    )
    s.add_argument(
        "--out",
        help="write a copy of the result folder with the updated report.json there "
        "(default: update result_dir/report.json in place)",
    )
    s.set_defaults(func=cmd_simulate)
    f = sub.add_parser(
        parents=[common], name="fpca", help="functional PCA motion space + synthesis"
    )
    f.add_argument("problem", help="FPCA problem YAML, e.g. problems/g1_squat_fpca.yaml")
    f.add_argument("--out", help="output folder (default results/<problem name>)")
    f.add_argument("--no-sim", action="store_true")
    f.add_argument("--no-record", action="store_true")
    f.add_argument(
        "--no-cache",
        action="store_true",
        help="smooth every input motion again instead of reusing <out>/motions/<id>/ "
        "folders whose report.json records the same smoothing settings and input",
    )
    f.add_argument(
        "--adopt-motions",
        metavar="DIR",
        help="reuse motion folders written before the cache existed (a results folder "
        "with motions/, or the motions folder) after checking them against the problem",
    )
    f.add_argument(
        "--jobs",
        type=int,
        help="worker processes smoothing the input motions (default: the CPU count; "
        "1 = in this process)",
    )
    f.set_defaults(func=cmd_fpca)
    w = sub.add_parser(parents=[common], name="sweep", help="final cost vs N_B for one problem")
    w.add_argument("problem")
    w.add_argument("--n-basis", default="10,15,20,25,30,40,50")
    w.add_argument("--solver", default="ipopt", choices=list(SOLVER_OPTIONS))
    w.add_argument("--out", help="output folder (default results/<problem name>_sweep)")
    w.set_defaults(func=cmd_sweep)
    _add_batch_parsers(sub, common)
    _add_robot_parsers(sub, common)
    return p


def cmd_robot_init(args) -> int:
    import warnings as _w

    from casretarget.robots.onboarding import guess_robot, write_robot_yaml

    with _w.catch_warnings():
        _w.simplefilter("ignore")  # Pinocchio's note on package dirs
        ob = guess_robot(args.urdf, name=args.name)
    out = Path(args.out) if args.out else Path(f"{ob.name}.yaml")
    if out.exists() and not args.force:
        raise ConfigError(f"{out} exists: pass --force to replace it, or choose --out")
    for note in ob.notes:
        print(f"  guess: {note}")
    write_robot_yaml(ob, out)
    print(f"wrote {out}: review the lines marked '# guess', then use robot: {out}")
    return EXIT_OK


def _add_robot_parsers(sub, common) -> None:
    r = sub.add_parser(parents=[common], name="robot", help="robot onboarding")
    rsub = r.add_subparsers(dest="robot_command", required=True)
    i = rsub.add_parser(
        parents=[common],
        name="init",
        help="write a robot YAML for a humanoid URDF (feet, soles, standing posture, gains, "
        "keypoint links), every guess marked for review",
    )
    i.add_argument(
        "urdf", help="the robot's URDF file, or example-robot-data://... / python://<package>/..."
    )
    i.add_argument("--out", help="robot YAML to write (default ./<robot name>.yaml)")
    i.add_argument("--name", help="robot name (default: the URDF's)")
    i.add_argument("--force", action="store_true", help="replace an existing --out file")
    i.set_defaults(func=cmd_robot_init)


# Commands whose steps (input, NLP build, solver iterations, simulation, FPCA motions) are
# shown as a progress display on stderr when it is a terminal (batch has its own).
PROGRESS_COMMANDS = ("run", "fpca", "simulate", "sweep")


def _progress(args):
    from casretarget.base import progress

    wanted = args.command in PROGRESS_COMMANDS and sys.stderr.isatty()
    return progress.show(enabled=wanted)


def _one_line(text: object) -> str:
    return " | ".join(line.strip() for line in str(text).splitlines() if line.strip())


def _show_warning(message, category, filename, lineno, file=None, line=None):
    if issubclass(category, CasretargetWarning):
        print(f"casretarget: warning: {_one_line(message)}", file=sys.stderr)
    else:
        _default_showwarning(message, category, filename, lineno, file, line)


_default_showwarning = warnings.showwarning


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``casretarget`` console script.

    Returns:
        The exit status: 0 success, 1 ran but failed (solver, tolerance, fall; the report
        says why), 2 bad input (one-line message naming the file and field), 3 internal
        error, 130 interrupted. ``--debug`` re-raises instead (full traceback).
    """
    args = build_parser().parse_args(argv)
    debug = getattr(args, "debug", False)
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            with _progress(args):
                return args.func(args)
        except CasretargetError as e:
            if debug:
                raise
            print(f"casretarget: error: {_one_line(e)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            if debug:
                raise
            print("casretarget: interrupted; earlier results are untouched", file=sys.stderr)
            return EXIT_INTERRUPTED
        except Exception as e:
            if debug:
                raise
            print(
                f"casretarget: internal error: {type(e).__name__}: {_one_line(e)} "
                "(a bug; rerun with --debug for the traceback)",
                file=sys.stderr,
            )
            return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
