"""Speed benchmark of the whole-clip constrained retargeting (issue #14).

Per problem and configuration (solver, formulation, Hessian): frames, constraint samples
(the problem's ``constraint_dt``, as the pipeline; ``--constraint-dt`` overrides), iterations,
time per iteration, build time (first in the process / cached), solve time (wall and CPU),
build + solve frames/s (the median of ``--solve-reps`` runs for solves under 20 s), and
per-frame mink IK frames/s measured in the same run (:func:`casretarget.peers.mapped_ik`, 1 QP
per frame; the median of ``--reps`` runs before and as many after each problem's solves),
with the ratio. The answer is checked
as ``report.json`` does (numeric Pinocchio: tracking RMSE, max violations, within tolerance)
and by the objective value of the reduced NLP (no gauge term) at the solution (on coarser
constraint samples also the every-frame NLP's objective there, ``objective_frames``).

Writes ``OUT/speed.csv`` and ``OUT/speed.md`` (header: git commit, command, date, nproc,
load average). The machine is shared: CPU seconds of this process are given next to wall
seconds.

    python tools/bench_speed.py                       # 4 problems, default configurations
    python tools/bench_speed.py --quick               # g1 + demo cropped to 120 frames
    python tools/bench_speed.py --configs reduced:convexified lifted:exact interior-point
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from casretarget.base.bspline import UniformCubicBSpline  # noqa: E402
from casretarget.base.errors import CasretargetError  # noqa: E402
from casretarget.base.geometry import interpolate_base  # noqa: E402
from casretarget.base.trajectory import Trajectory  # noqa: E402
from casretarget.config.problem import load_problem  # noqa: E402
from casretarget.peers import IKOptions, evaluate, mapped_ik, mink_available  # noqa: E402
from casretarget.pipeline import constraint_spacing, prepare_input, problem_nlp  # noqa: E402
from casretarget.robots.model import load_robot  # noqa: E402
from casretarget.smoothing.nlp import base_to_pose, constraint_samples  # noqa: E402
from casretarget.smoothing.solvers import solve  # noqa: E402

PROBLEMS = [
    "problems/g1_squat_opencap.yaml",
    "problems/demo_squat.yaml",
    "problems/talos_squat_opencap.yaml",
    "problems/g1_squats1_full.yaml",
]
CONFIGS = ["lifted:exact", "lifted:shifted", "reduced:exact", "interior-point"]
REPEAT_MAX_S = 20.0  # solves longer than this run once (Ipopt: 13-200 s)
# The longer runs: the reduced formulation is measured slower on the single squats (G1
# cropped to 200 frames: 120 iterations against 48), so it is left out of them.
LONG = {
    "talos_squat_opencap": ["lifted:exact", "lifted:shifted", "interior-point"],
    "g1_squats1_full": ["lifted:exact", "lifted:shifted", "interior-point"],
}


def crop(mapped, n: int):
    """First ``n`` samples of a mapped motion (every per-sample array sliced)."""
    per_sample = ("time", "joints", "weights", "pelvis", "pelvis_quat")
    cut = {k: getattr(mapped, k)[:n] for k in per_sample if getattr(mapped, k) is not None}
    return dataclasses.replace(mapped, **cut)


def mink_fps(robot, mapped, reps: int) -> list[float]:
    """Frames/s (setup + loop) of ``reps`` runs of per-frame mink IK, 1 QP per frame."""
    if not mink_available():
        return []
    return [mapped_ik(robot, mapped, IKOptions(iterations=1)).frames_per_s for _ in range(reps)]


def build(problem, robot, mapped, form: str, hessian: str, frames: bool = False):
    """Build the NLP on the constraint samples ``problem.constraint_dt`` gives, as the
    pipeline does (``frames``: on every frame); returns (nlp, wall seconds)."""
    t = mapped.time
    spline = UniformCubicBSpline(float(t[0]), float(t[-1]), problem.n_basis)
    grid = t if frames else constraint_samples(t, constraint_spacing(problem, spline))
    t0 = time.perf_counter()
    nlp = problem_nlp(problem, robot, mapped, spline, form, hessian, grid)
    return nlp, time.perf_counter() - t0


def frames_objective(problem, robot, mapped, nlp, coef, base, feet) -> float:
    """The every-frame NLP's objective (no gauge term) at a solution on coarser constraint
    samples, its base on the frames (the issue's "same answer" compares objectives of one
    function: the constraint samples' own objective sums the base and CoM accelerations on
    their grid)."""
    if nlp.n_frames == len(mapped.time):
        return float("nan")
    fine, _ = build(problem, robot, mapped, nlp.formulation, "exact", frames=True)
    return float(fine.reduced(fine.reduce(fine.pack(coef, base, feet)))[0])


def run_config(problem, robot, mapped, config: str, fps_ik: float, reps: int = 1) -> dict:
    """One configuration: ``formulation:hessian`` (Ipopt) or a solver name (its own
    formulation, exact Hessian): timings (the median of ``reps`` build + solve runs; one
    when the first solve takes more than :data:`REPEAT_MAX_S`) and the answer's checks."""
    if ":" in config:
        name, (form, hessian) = "ipopt", config.split(":")
    else:
        from casretarget.smoothing.solvers import SOLVERS

        cls = SOLVERS[config]
        name, form, hessian = config, cls.formulation or "lifted", cls.hessian or "exact"
    _, build_first = build(problem, robot, mapped, form, hessian)
    opts = {k: v for k, v in problem.solver_options.get(name, {}).items()}
    opts.pop("formulation", None)
    opts.pop("hessian", None)
    runs = []  # (wall, build, solve result, CPU s, NLP)
    while not runs or (len(runs) < reps and runs[0][2].solve_time_s <= REPEAT_MAX_S):
        nlp, build_cached = build(problem, robot, mapped, form, hessian)
        c0 = time.process_time()
        r = solve(nlp, name, opts)
        cpu = time.process_time() - c0
        runs.append((build_cached + r.solve_time_s + r.setup_time_s, build_cached, r, cpu, nlp))
    _, build_cached, r, cpu, nlp = sorted(runs, key=lambda v: v[0])[len(runs) // 2]
    coef, base, feet = nlp.unpack(r.w)
    t = mapped.time
    if nlp.n_frames != len(t):  # the base between the constraint samples, as the pipeline
        base = interpolate_base(nlp.time, base, t)
    pos, quat = base_to_pose(base)
    traj = Trajectory(
        t.copy(), pos, quat, nlp.spline.evaluate(coef, t), list(robot.joint_names), nlp.spline, coef
    )
    ev = evaluate(robot, problem, mapped, traj, simulate=False)
    wall = build_cached + r.solve_time_s + r.setup_time_s
    fps = len(t) / wall
    return {
        "problem": problem.name,
        "solver": name,
        "formulation": form,
        "hessian": hessian,
        "frames": len(t),
        "constraint_samples": nlp.n_frames,
        "n_vars": int(nlp.w.numel()),
        "n_constraints": int(nlp.g.numel()),
        "status": r.status,
        "iterations": r.iterations,
        "time_per_iteration_s": r.solve_time_s / max(r.iterations, 1),
        "factorisations": r.options.get("stats", {}).get("factorisations", ""),
        "factor_share": r.options.get("stats", {}).get("factor_s", float("nan")) / r.solve_time_s,
        "cpu_per_iteration_s": cpu / max(r.iterations, 1),
        "build_first_s": build_first,
        "build_cached_s": build_cached,
        "solve_s": r.solve_time_s,
        "solve_cpu_s": cpu,
        "solve_runs": len(runs),
        "frames_per_s": fps,
        "mink_frames_per_s": fps_ik,
        "ratio_to_mink": fps / fps_ik if fps_ik == fps_ik else float("nan"),
        "objective": float(nlp.reduced(nlp.reduce(r.w))[0]),
        "objective_frames": frames_objective(problem, robot, mapped, nlp, coef, base, feet),
        "tracking_rmse_rad": ev["tracking_rmse_rad"],
        "within_tolerance": ev["within_tolerance"],
        "outside_tolerance": ev["outside_tolerance"],
        "max_foot_slip_m": ev["max_foot_slip_m"],
        "max_foot_height_m": ev["max_foot_height_m"],
        "max_foot_tilt_rad": ev["max_foot_tilt_rad"],
        "max_com_outside_support_m": ev["max_com_outside_support_m"],
    }


def bench_problem(path: str, configs: list[str], args) -> list[dict]:
    """Rows of one problem (one ``note`` row if its input is missing)."""
    try:
        problem = load_problem(ROOT / path)
        robot = load_robot(problem.robot)
        mapped, _ = prepare_input(problem, robot)
    except CasretargetError as e:
        return [{"problem": Path(path).stem, "status": f"skipped: {e}"}]
    if args.constraint_dt is not None:
        cdt = args.constraint_dt
        problem = dataclasses.replace(
            problem, constraint_dt=cdt if cdt in ("auto", "frames") else float(cdt)
        )
    if args.quick:
        n_full = len(mapped.time)
        mapped = crop(mapped, min(120, n_full))
        problem = dataclasses.replace(
            problem, n_basis=max(8, round(problem.n_basis * len(mapped.time) / n_full))
        )
    ik_runs = mink_fps(robot, mapped, args.reps)
    fps_ik = float(np.median(ik_runs)) if ik_runs else float("nan")
    rows = []
    if args.configs == CONFIGS:
        configs = LONG.get(problem.name, configs)
    for config in configs:
        print(f"{problem.name}: {config} ...", file=sys.stderr, flush=True)
        row = run_config(problem, robot, mapped, config, fps_ik, args.solve_reps)
        print(
            f"  {row['iterations']} it, build {row['build_cached_s']:.2f} s, solve "
            f"{row['solve_s']:.2f} s ({row['solve_cpu_s']:.2f} CPU s), {row['frames_per_s']:.0f}"
            f" frames/s vs mink {fps_ik:.0f}, objective {row['objective']:.9g}",
            file=sys.stderr,
            flush=True,
        )
        rows.append(row)
    # mink again after the solves, the ratio on the median of all its runs: the machine is
    # shared and its speed drifts over a problem's minutes (mink's frames/s on the TALOS
    # squat: 2994 and 1803 in two runs of the same command, session 16)
    ik_runs += mink_fps(robot, mapped, args.reps)
    fps_ik = float(np.median(ik_runs)) if ik_runs else float("nan")
    for row in rows:
        row["mink_frames_per_s"], row["mink_runs"] = fps_ik, len(ik_runs)
        row["ratio_to_mink"] = row["frames_per_s"] / fps_ik if fps_ik == fps_ik else float("nan")
    return rows


def header(argv: list[str]) -> list[str]:
    """Provenance lines for the markdown table."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
    except OSError:
        commit = "?"
    return [
        f"- commit: `{commit}`",
        f"- command: `python tools/bench_speed.py {' '.join(argv)}`",
        f"- date: {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- nproc: {os.cpu_count()}, load average at the end: {os.getloadavg()[0]:.1f}"
        f" (shared machine: compare CPU seconds), {platform.processor() or platform.machine()}",
    ]


def write(rows: list[dict], out: Path, argv: list[str]) -> None:
    """speed.csv and speed.md."""
    out.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with (out / "speed.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    cols = [
        ("problem", "problem"), ("solver", "solver"), ("formulation", "form"),
        ("hessian", "Hessian"), ("frames", "frames"), ("constraint_samples", "samples"),
        ("iterations", "it"),
        ("time_per_iteration_s", "s/it"),
        ("cpu_per_iteration_s", "CPU s/it"), ("factor_share", "factor share"),
        ("build_first_s", "build 1st [s]"),
        ("build_cached_s", "build cached [s]"), ("solve_s", "solve [s]"),
        ("solve_cpu_s", "solve CPU [s]"), ("frames_per_s", "frames/s"),
        ("mink_frames_per_s", "mink frames/s"), ("ratio_to_mink", "ratio"),
        ("objective", "objective"), ("objective_frames", "objective on frames"),
        ("tracking_rmse_rad", "RMSE [rad]"),
        ("within_tolerance", "within tol."), ("status", "status"),
    ]  # fmt: skip

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.9g}" if abs(v) < 1 and v != 0 else f"{v:.3g}"
        return str(v)

    lines = ["# Speed benchmark (issue #14)", "", *header(argv), ""]
    lines.append("| " + " | ".join(c[1] for c in cols) + " |")
    lines.append("|" + "---|" * len(cols))
    for r in rows:
        lines.append("| " + " | ".join(fmt(r.get(c[0], "")) for c in cols) + " |")
    (out / "speed.md").write_text("\n".join(lines) + "\n")
    sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
    import provenance

    for name in ("speed.csv", "speed.md"):
        provenance.stamp(out / name, __file__, argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="g1 + demo, first 120 frames")
    ap.add_argument("--problems", nargs="*", default=None)
    ap.add_argument(
        "--configs", nargs="*", default=CONFIGS, help="formulation:hessian (Ipopt) or a solver name"
    )
    ap.add_argument(
        "--reps",
        type=int,
        default=3,
        help="mink IK runs before and after a problem's solves (median of all)",
    )
    ap.add_argument("--solve-reps", type=int, default=3,
                    help=f"build + solve runs per configuration (median; one if the first "
                         f"solve takes more than {REPEAT_MAX_S:.0f} s)")  # fmt: skip
    ap.add_argument(
        "--constraint-dt", default=None, help="the problems' constraint_dt: auto, frames, seconds"
    )
    ap.add_argument("--out", default=str(ROOT / "results" / "bench"))
    args = ap.parse_args(argv)
    problems = args.problems or (PROBLEMS[:2] if args.quick else PROBLEMS)
    rows: list[dict] = []
    for p in problems:  # written after each problem: a long run leaves partial results
        rows += bench_problem(p, args.configs, args)
        write(rows, Path(args.out), argv)
    print(f"wrote {Path(args.out) / 'speed.csv'} and speed.md", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
