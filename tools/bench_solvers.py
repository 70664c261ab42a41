"""Solver benchmark: Ipopt (exact Hessian), Ipopt (limited-memory Hessian), the interior point,
penalty L-BFGS-B, penalty-gn and unconstrained smoothing side by side, plus scaling in frames
and N_B.

Writes to ``--out`` (default ``results/bench/``):

* ``solvers.csv`` / ``solvers.md``: one row per problem and solver: problem, solver, n_frames,
  n_basis, n_vars, n_constraints, build_s (NLP build + solver set-up), solve_s, iterations,
  tracking_rmse_rad, every ``max_violation`` entry (recomputed with numeric Pinocchio),
  sim_fell / sim_slip_m / sim_cop_margin_m (MuJoCo check), success, repeats, wall_s (measured
  around the whole ``smooth`` call), max_iter (the iteration cap used) and options (the
  solver's effective options, JSON). The unconstrained baseline has no iterative solve (its
  least-squares fit is part of the NLP build, in build_s): its solve_s and iterations are
  empty, not 0 / 1;
* ``scaling.csv`` + ``scaling.png``: time vs frames (the full G1 trial cropped to 100 .. 2603
  frames, N_B = 30 per 391 frames as the reference) and vs N_B (391 frames, N_B 10 .. 60),
  for ``--scaling-solvers`` (penalty L-BFGS-B only up to ``--penalty-max-frames``);
* ``profile.txt``: where Ipopt's time goes on the paper-size problem (391 frames, N_B = 30):
  Ipopt's own timing statistics (KKT factorisation vs function evaluations).

Every output file gets a provenance sidecar ``<file>.meta.json`` (commit, exact command, date,
cores: ``tools/provenance.py``).

Timings are the median of ``--repeat`` runs (default 3); a configuration whose first run takes
longer than ``--max-repeat-s`` (default 60 s) is run once (``repeats`` column says so).

Usage::

    python tools/bench_solvers.py                      # everything (about an hour on 2 cores)
    python tools/bench_solvers.py --quick              # demo problem + small scaling, minutes
    python tools/bench_solvers.py --skip-scaling --problems problems/demo_squat.yaml
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from casretarget.base.atomic import jsonable
from casretarget.check.evaluation import violation_columns
from casretarget.check.simulate import simulate
from casretarget.config.problem import load_problem
from casretarget.pipeline import prepare_input, smooth
from casretarget.robots.model import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
import provenance  # noqa: E402

DEFAULT_PROBLEMS = [
    "problems/demo_squat.yaml",
    "problems/g1_squat_opencap.yaml",
    "problems/talos_squat_opencap.yaml",
    "problems/g1_squats1_full.yaml",
]
# name -> (solver, options)
VARIANTS = {
    "ipopt": ("ipopt", {}),
    "ipopt_lbfgs": ("ipopt", {"hessian_approximation": "limited-memory", "max_iter": 100}),
    "interior-point": ("interior-point", {}),
    "penalty": ("penalty", {}),
    "penalty-gn": ("penalty-gn", {}),
    "unconstrained": ("unconstrained", {}),
}


def crop(mapped, n: int):
    """The first ``n`` samples of a mapped motion."""
    cut = {
        f.name: getattr(mapped, f.name)[:n]
        for f in dataclasses.fields(mapped)
        if isinstance(getattr(mapped, f.name), np.ndarray) and f.name != "mapped"
    }
    return dataclasses.replace(mapped, **cut)


def run_case(problem, variant: str, robot, mapped, motion, repeat: int, max_repeat_s: float, sim):
    """Solve one problem with one solver variant; median timings over the repeats."""
    name, opts = VARIANTS[variant]
    prob = dataclasses.replace(problem, solver_options={**problem.solver_options, name: opts})
    runs, walls = [], []
    for k in range(repeat):
        t0 = time.perf_counter()
        r = smooth(prob, name, mapped=mapped, robot=robot, motion=motion)
        runs.append(r)
        walls.append(time.perf_counter() - t0)
        if k == 0 and walls[-1] > max_repeat_s:
            break
    r = runs[-1]
    iterative = name != "unconstrained"  # its fit is in the build: no solve time to report
    options = {k: v for k, v in r.solve.options.items() if k != "base"}
    row = {
        "problem": problem.name,
        "solver": variant,
        "n_frames": len(r.trajectory.time),
        "n_basis": problem.n_basis,
        "constraint_samples": r.constraint_samples.get("n_samples", len(r.trajectory.time)),
        "n_vars": r.n_vars,
        "n_constraints": r.n_constraints,
        "build_s": statistics.median(x.build_time_s + x.solve.setup_time_s for x in runs),
        "solve_s": statistics.median(x.solve.solve_time_s for x in runs) if iterative else np.nan,
        "iterations": r.solve.iterations if iterative else np.nan,
        "status": r.solve.status,
        "success": bool(r.solve.success),
        "tracking_rmse_rad": r.tracking_rmse_rad,
        **violation_columns(r.max_violation),
        "repeats": len(runs),
        "wall_s": statistics.median(walls),
        "max_iter": options.get("max_iter", np.nan),
        "options": json.dumps(jsonable(options), sort_keys=True),
    }
    if sim:
        m = simulate(robot, r.trajectory).metrics
        row.update(
            sim_fell=m["fell"],
            sim_slip_m=m["max_foot_slip_m"],
            sim_cop_margin_m=m["min_cop_margin_m"],
        )
    return row


def markdown(df: pd.DataFrame) -> str:
    """A compact markdown table of the solver comparison."""
    cols = [
        ("problem", "{}"),
        ("solver", "{}"),
        ("n_frames", "{}"),
        ("n_vars", "{}"),
        ("n_constraints", "{}"),
        ("build_s", "{:.2f}"),
        ("solve_s", "{:.2f}"),
        ("iterations", "{:.0f}"),
        ("status", "{}"),
        ("tracking_rmse_rad", "{:.4f}"),
    ]
    extra = [
        ("max_foot_tilt_rad", "tilt deg", 57.29578, "{:.2f}"),
        ("max_foot_height_m", "height mm", 1e3, "{:.2f}"),
        ("max_foot_slip_m", "slip mm", 1e3, "{:.2f}"),
        ("max_com_outside_support_m", "CoM out mm", 1e3, "{:.1f}"),
        ("max_static_torque_ratio", "torque ratio", 1.0, "{:.2f}"),
    ]
    head = [c for c, _ in cols] + [e[1] for e in extra if e[0] in df]
    if "sim_fell" in df:
        head += ["sim"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, row in df.iterrows():
        cells = [fmt.format(row[c]) for c, fmt in cols]
        cells += [fmt.format(row[k] * s) for k, _, s, fmt in extra if k in df]
        if "sim_fell" in df:
            cells.append(
                "fell"
                if row["sim_fell"]
                else f"up, slip {row['sim_slip_m'] * 1e3:.1f} mm, "
                f"CoP {row['sim_cop_margin_m'] * 1e3:.1f} mm"
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def scaling(
    full_problem, robot, mapped, motion, frames, bases, solvers, repeat, max_repeat_s, pen_max
):
    """Time vs frames (N_B ~ 30 per 391 frames) and vs N_B (391 frames); the penalty solver
    only up to ``pen_max`` frames (its 3000 L-BFGS iterations take minutes beyond)."""
    rows = []
    cases = [("frames", n, max(6, round(30 * n / 391))) for n in frames]
    cases += [("n_basis", 391, nb) for nb in bases]
    for sweep, n, nb in cases:
        prob = dataclasses.replace(full_problem, n_basis=nb, name=f"{full_problem.name}_{n}")
        sub = crop(mapped, n)
        for v in solvers:
            if v == "penalty" and (n > pen_max or sweep == "n_basis"):
                continue
            row = run_case(prob, v, robot, sub, motion, repeat, max_repeat_s, sim=False)
            row["sweep"] = sweep
            rows.append(row)
            print(
                f"  {sweep:8s} frames {n:5d} N_B {nb:3d} {v:14s} build {row['build_s']:6.2f} s "
                f"solve {row['solve_s']:7.2f} s it {row['iterations']} {row['status']}",
                flush=True,
            )
    return pd.DataFrame(rows)


def plot_scaling(df: pd.DataFrame, path: Path) -> None:
    """time vs frames and vs N_B, one line per solver."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    # one colour per solver in both panels (solve: solid, build + solve: dashed)
    colour = {s: plt.get_cmap("tab10")(i) for i, s in enumerate(sorted(df["solver"].unique()))}
    for ax, sweep, x, label in (
        (axes[0], "frames", "n_frames", "frames (N_B = 30 per 391 frames)"),
        (axes[1], "n_basis", "n_basis", "N_B (391 frames)"),
    ):
        d = df[df["sweep"] == sweep]
        for solver, g in d.groupby("solver"):
            # the unconstrained fit has no iterative solve (empty solve_s): its time is build
            total = g["build_s"] + g["solve_s"].fillna(0.0)
            c = colour[solver]
            if g["solve_s"].notna().any():
                ax.plot(g[x], g["solve_s"], "o-", color=c, label=f"{solver} solve")
            ax.plot(g[x], total, "x--", color=c, alpha=0.6, label=f"{solver} build+solve")
        ax.set_xlabel(label)
        ax.set_ylabel("time [s]")
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("casretarget solvers, G1 expert1 squats1 (cropped), 2 cores")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def profile(full_problem, robot, mapped, motion, path: Path) -> None:
    """Ipopt timing statistics on the paper-size problem, captured from Ipopt's own output."""
    prob = dataclasses.replace(
        full_problem,
        n_basis=30,
        solver_options={"ipopt": {"print_level": 5, "print_timing_statistics": "yes"}},
    )
    sub = crop(mapped, 391)
    with tempfile.TemporaryFile() as tmp:
        saved = os.dup(1)
        sys.stdout.flush()
        os.dup2(tmp.fileno(), 1)  # Ipopt prints to the C-level stdout
        try:
            buf = io.StringIO()  # CasADi routes Ipopt's output through Python's stdout
            with contextlib.redirect_stdout(buf):
                r = smooth(prob, "ipopt", mapped=sub, robot=robot, motion=motion)
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
        tmp.seek(0)
        text = buf.getvalue() + tmp.read().decode(errors="replace")
    keep = [ln for ln in text.splitlines() if ":" in ln and ("." * 3 in ln or "Total" in ln)]
    head = (
        f"paper-size problem: 391 frames, N_B 30, G1 (expert1 squats1 cropped)\n"
        f"build {r.build_time_s:.2f} s + Ipopt set-up {r.solve.setup_time_s:.2f} s, "
        f"solve {r.solve.solve_time_s:.2f} s, {r.solve.iterations} iterations, "
        f"{r.solve.status}\n\n"
    )
    path.write_text(head + "\n".join(keep) + "\n")
    print(head, flush=True)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", nargs="*", default=DEFAULT_PROBLEMS)
    ap.add_argument("--solvers", default=",".join(VARIANTS), help=f"of {', '.join(VARIANTS)}")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--max-repeat-s", type=float, default=60.0)
    ap.add_argument("--frames", default="100,200,391,800,1300,2603")
    ap.add_argument("--n-basis", default="10,20,30,45,60")
    ap.add_argument(
        "--scaling-solvers", default="ipopt,interior-point,penalty,penalty-gn,unconstrained"
    )
    ap.add_argument("--penalty-max-frames", type=int, default=391)
    # per continuation round, as the CLI (PenaltyOptions.max_iter; was 3000 in one solve)
    ap.add_argument("--penalty-max-iter", type=int, default=500)
    ap.add_argument("--append", action="store_true", help="keep other rows of solvers.csv")
    ap.add_argument("--skip-table", action="store_true")
    ap.add_argument("--skip-scaling", action="store_true")
    ap.add_argument("--no-sim", action="store_true")
    ap.add_argument("--quick", action="store_true", help="demo problem, 100/200 frames, N_B 10/20")
    ap.add_argument("--out", default="results/bench")
    ap.add_argument("--plot-only", action="store_true", help="redraw scaling.png from scaling.csv")
    a = ap.parse_args(argv)

    def stamp(path: Path) -> None:
        provenance.stamp(path, __file__, argv, penalty_max_iter=a.penalty_max_iter)

    if a.plot_only:
        plot_scaling(pd.read_csv(Path(a.out) / "scaling.csv"), Path(a.out) / "scaling.png")
        stamp(Path(a.out) / "scaling.png")
        return

    if a.quick:
        a.problems, a.frames, a.n_basis, a.repeat = [DEFAULT_PROBLEMS[0]], "100,200", "10,20", 1
    solvers = a.solvers.split(",")
    VARIANTS["penalty"] = ("penalty", {"max_iter": a.penalty_max_iter})  # the CLI's cap
    bad = [s for s in solvers + a.scaling_solvers.split(",") if s not in VARIANTS]
    if bad:
        sys.exit(f"unknown solver {bad[0]!r}; valid: {', '.join(VARIANTS)}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    robots: dict[str, Any] = {}
    if not a.skip_table:
        rows = []
        old = out / "solvers.csv"
        keep = pd.read_csv(old) if a.append and old.exists() else pd.DataFrame()
        for path in a.problems:
            prob = load_problem(path)
            robot = robots.setdefault(prob.robot, load_robot(prob.robot))
            mapped, motion = prepare_input(prob, robot)
            for v in solvers:
                row = run_case(
                    prob, v, robot, mapped, motion, a.repeat, a.max_repeat_s, sim=not a.no_sim
                )
                rows.append(row)
                print(
                    f"{prob.name:22s} {v:14s} build {row['build_s']:6.2f} s solve "
                    f"{row['solve_s']:7.2f} s it {row['iterations']:5.0f} {row['status']}",
                    flush=True,
                )
                df = pd.DataFrame(rows)
                if len(keep):
                    new = set(zip(df["problem"], df["solver"], strict=True))
                    mask = [
                        (p, s) not in new
                        for p, s in zip(keep["problem"], keep["solver"], strict=True)
                    ]
                    df = pd.concat([keep[mask], df], ignore_index=True)
                df.to_csv(out / "solvers.csv", index=False)
                (out / "solvers.md").write_text(markdown(df))
                stamp(out / "solvers.csv")
                stamp(out / "solvers.md")
        print(markdown(df))
    if not a.skip_scaling:
        full = load_problem("problems/g1_squats1_full.yaml")
        robot = robots.setdefault(full.robot, load_robot(full.robot))
        mapped, motion = prepare_input(full, robot)
        profile(full, robot, mapped, motion, out / "profile.txt")
        stamp(out / "profile.txt")
        df = scaling(
            full,
            robot,
            mapped,
            motion,
            [int(x) for x in a.frames.split(",")],
            [int(x) for x in a.n_basis.split(",")],
            a.scaling_solvers.split(","),
            a.repeat,
            a.max_repeat_s,
            a.penalty_max_frames,
        )
        df.to_csv(out / "scaling.csv", index=False)
        plot_scaling(df, out / "scaling.png")
        stamp(out / "scaling.csv")
        stamp(out / "scaling.png")
        print(f"wrote {out / 'scaling.csv'} and {out / 'scaling.png'}")


if __name__ == "__main__":
    main()
