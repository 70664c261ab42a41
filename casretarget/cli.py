"""Command line: ``casretarget run|simulate|fpca|sweep ...`` (``casretarget --help``)."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from casretarget.base.errors import CasretargetError, CasretargetWarning, ConfigError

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
    ok = rep["solver"]["success"] and all(rep["within_tolerance"].values())
    if rep["solver"]["name"] == "unconstrained":
        ok = True
    return EXIT_OK if ok else EXIT_FAILED


def _summary(rep: dict, out: Path) -> None:
    s = rep["solver"]
    mv = rep["max_violation"]
    print(
        f"{rep['problem']}: robot {rep['robot']}, {rep['n_frames']} frames, "
        f"N_B {rep['n_basis']}, input {rep['input']['source']}"
        + (" (synthetic)" if rep["input"]["synthetic"] else "")
    )
    print(
        f"  solver {s['name']}: {s['status']} in {s['iterations']} iterations "
        f"(build {s['build_time_s']:.2f} s, solve {s['solve_time_s']:.2f} s)"
    )
    print(
        f"  tracking RMSE {rep['tracking_rmse_rad']:.4f} rad; max violation: "
        + ", ".join(f"{k} {v:.3g}" for k, v in mv.items())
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
            + f", foot slip {m['max_foot_slip_m']}, CoP margin {m['min_cop_margin_m']}, "
            f"tracking {m['tracking_rmse_rad']}"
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
    from casretarget.check.simulate import simulate_result_dir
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
    res = simulate_result_dir(load_robot(robot_name), d, hold_s=args.hold)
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


def cmd_fpca(args) -> int:
    from casretarget.fpca.pipeline import run_fpca

    rep = run_fpca(
        args.problem,
        out=args.out,
        record=not args.no_record,
        simulate=not args.no_sim,
        use_cache=not args.no_cache,
        adopt_motions=args.adopt_motions,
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
        choices=["ipopt", "penalty", "penalty-gn", "unconstrained"],
        help="override the problem's solver",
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
    f.set_defaults(func=cmd_fpca)
    w = sub.add_parser(parents=[common], name="sweep", help="final cost vs N_B for one problem")
    w.add_argument("problem")
    w.add_argument("--n-basis", default="10,15,20,25,30,40,50")
    w.add_argument("--solver", default="ipopt", choices=["ipopt", "penalty"])
    w.add_argument("--out", help="output folder (default results/<problem name>_sweep)")
    w.set_defaults(func=cmd_sweep)
    return p


def _one_line(text: str) -> str:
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
