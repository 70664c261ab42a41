"""Peer benchmark (issue #9): per-frame IK (mink), two-step and casretarget on the same inputs.

Methods (one row each per problem):

* ``ik1``, ``ik5``: per-frame mink IK to the measured angles, 1 / 5 iterations per frame
  (:func:`casretarget.peers.mapped_ik`);
* ``unconstrained``: unconstrained B-spline smoothing alone (step 1 of the two-step);
* ``twostep1``, ``twostep5``: unconstrained smoothing, then per-frame IK (1 / 5 iterations)
  to the smoothed angles (:func:`casretarget.peers.two_step`);
* ``ipopt``, ``interior-point``, ``penalty``, ``penalty-gn``: casretarget constrained
  smoothing (``casretarget.pipeline.smooth(problem, solver=...)``).

Every output is scored by :func:`casretarget.peers.evaluate` (the ``report.json`` checker,
tracking RMSE vs the measured angles, velocity/acceleration RMS, MuJoCo check). Wall time is
build + solve (NLP build and solver, or mink setup and the per-frame loop; input preparation
and checking excluded); frames/s = frames / wall time.

Writes ``OUT/peers.csv``, ``OUT/peers.png`` (tracking RMSE vs frames/s) and each method's
trajectory as ``OUT/<problem>/<method>/{trajectory.csv, report.json}`` (re-checkable with
``casretarget simulate``). Problems whose recordings are absent are skipped with the reason
(a ``note`` row in the CSV).

Usage::

    python tools/bench_peers.py                       # both problems, all methods
    python tools/bench_peers.py --quick               # first 120 frames, N_B scaled (dev)
    python tools/bench_peers.py --reuse results       # solver rows from run folders
    python tools/bench_peers.py --plot-only           # redraw peers.png from peers.csv

``--reuse DIR`` takes Ipopt / penalty results from folders written by ``casretarget run``
(``DIR/*/report.json`` whose ``problem`` and ``solver.name`` match), with the build and solve
times of their ``report.json``; a folder whose samples differ from the current input (other
frames, times or N_B) is ignored with a message and the solver runs fresh. Metrics are
always recomputed from the reused ``trajectory.csv`` (+ spline).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from casretarget.base.atomic import jsonable
from casretarget.base.errors import CasretargetError
from casretarget.base.trajectory import Trajectory
from casretarget.config.problem import load_problem
from casretarget.peers import IKOptions, evaluate, mapped_ik, two_step
from casretarget.pipeline import prepare_input, smooth
from casretarget.robots.model import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
import provenance  # noqa: E402

PROBLEMS = ["problems/demo_squat.yaml", "problems/g1_squat_opencap.yaml"]
METHODS = [
    "ik1",
    "ik5",
    "unconstrained",
    "twostep1",
    "twostep5",
    "ipopt",
    "interior-point",
    "penalty",
    "penalty-gn",
]
SOLVED = ("ipopt", "interior-point", "penalty", "penalty-gn")  # reusable from run folders
LABELS = {
    "ik1": "mink IK, 1 it/frame",
    "ik5": "mink IK, 5 it/frame",
    "unconstrained": "unconstrained spline",
    "twostep1": "two-step (spline + IK 1 it)",
    "twostep5": "two-step (spline + IK 5 it)",
    "ipopt": "casretarget Ipopt",
    "interior-point": "casretarget interior point",
    "penalty": "casretarget penalty L-BFGS",
    "penalty-gn": "casretarget penalty Gauss-Newton",
}
QUICK_FRAMES = 120


def crop_mapped(mapped, n: int):
    """First ``n`` samples of a mapped motion (every per-sample array sliced)."""
    per_sample = ("time", "joints", "weights", "pelvis", "pelvis_quat")
    cut = {k: getattr(mapped, k)[:n] for k in per_sample if getattr(mapped, k) is not None}
    return dataclasses.replace(mapped, **cut)


def find_reusable(reuse: Path, problem, solver: str, mapped) -> tuple[Path, dict] | None:
    """A ``casretarget run`` folder under ``reuse`` holding this problem solved by ``solver``.

    Returns ``(folder, report)`` or None; mismatching folders are reported on stderr.
    """
    for rep_path in sorted(Path(reuse).glob("*/report.json")):
        try:
            rep = json.loads(rep_path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if rep.get("problem") != problem.name or rep.get("solver", {}).get("name") != solver:
            continue
        d = rep_path.parent
        try:
            traj = Trajectory.load(d)
        except CasretargetError as e:
            print(f"  reuse {d}: {e}; solving fresh", file=sys.stderr)
            continue
        why = None
        if traj.n_frames != mapped.n_frames or not np.allclose(traj.time, mapped.time):
            why = f"{traj.n_frames} samples, the current input has {mapped.n_frames}"
        elif rep.get("n_basis") != problem.n_basis:
            why = f"N_B {rep.get('n_basis')}, the problem has {problem.n_basis}"
        elif list(traj.joint_names) != list(mapped.joint_names):
            why = "other joints"
        if why:
            print(f"  reuse {d}: {why}; not reused", file=sys.stderr)
            continue
        return d, rep
    return None


def run_method(method, problem, robot, mapped, motion, reuse):
    """Run (or reuse) one method. Returns (trajectory, info dict)."""
    info: dict[str, Any] = {"iterations_per_frame": "", "status": "", "source": "fresh"}
    if method in ("ik1", "ik5"):
        it = int(method[-1])
        r = mapped_ik(robot, mapped, IKOptions(iterations=it))
        info.update(iterations_per_frame=it, build_s=r.setup_time_s, solve_s=r.solve_time_s)
        return r.trajectory, info
    if method in ("twostep1", "twostep5"):
        it = int(method[-1])
        sm, r = two_step(problem, robot, mapped, motion, IKOptions(iterations=it))
        info.update(
            iterations_per_frame=it,
            build_s=sm.build_time_s + r.setup_time_s,
            solve_s=sm.solve.solve_time_s + r.solve_time_s,
            status=sm.solve.status,
        )
        return r.trajectory, info
    if method in SOLVED and reuse is not None:
        found = find_reusable(reuse, problem, method, mapped)
        if found is not None:
            d, rep = found
            s = rep["solver"]
            opts = s.get("options") or {}
            info.update(
                build_s=s["build_time_s"],
                solve_s=s["solve_time_s"],
                status=s.get("status", ""),
                source=f"reused {d}",
                max_iter=opts.get("max_iter", ""),
                options=json.dumps(jsonable(opts), sort_keys=True) if opts else "",
            )
            print(f"  {method}: reusing {d}", file=sys.stderr)
            return Trajectory.load(d), info
    sr = smooth(problem, method, mapped=mapped, robot=robot, motion=motion)
    opts = {k: v for k, v in sr.solve.options.items() if k != "base"}
    # The unconstrained fit happens in the NLP build (build_s): no solve time to report.
    solve_s = math.nan if method == "unconstrained" else sr.solve.solve_time_s
    info.update(
        build_s=sr.build_time_s,
        solve_s=solve_s,
        status=sr.solve.status,
        max_iter=opts.get("max_iter", ""),
        options=json.dumps(jsonable(opts), sort_keys=True),
    )
    return sr.trajectory, info


def save_method(out: Path, problem, robot, method: str, traj: Trajectory, row: dict) -> None:
    """``trajectory.csv`` (+ spline) and a small ``report.json`` for ``casretarget simulate``."""
    out.mkdir(parents=True, exist_ok=True)
    traj.save(out)
    rep = {
        "problem": problem.name,
        "robot": robot.name,
        "method": method,
        "n_frames": traj.n_frames,
        "dt_s": problem.dt,
        "solver": {
            "name": method,
            "status": row.get("status", ""),
            "build_time_s": row["build_s"],
            "solve_time_s": row["solve_s"],
        },
        "bench": row,
    }
    if traj.spline is not None:
        rep["basis"] = traj.spline.to_dict()
        rep["n_basis"] = traj.spline.n_basis
    (out / "report.json").write_text(json.dumps(jsonable(rep), indent=2))


def bench_problem(path: str, methods, args) -> list[dict]:
    """All rows of one problem (a single ``note`` row when it is skipped)."""
    try:
        problem = load_problem(path)  # checks that the input file exists
        robot = load_robot(problem.robot)
        mapped, motion = prepare_input(problem, robot)
    except CasretargetError as e:
        name = Path(path).stem
        print(f"{name}: skipped: {e}", file=sys.stderr)
        return [{"problem": name, "method": "", "note": f"skipped: {e}"}]
    if args.quick:
        n_full = mapped.n_frames
        mapped = crop_mapped(mapped, min(args.quick_frames, n_full))
        motion = None  # type: ignore[assignment]  # human markers only matter for recordings
        nb = max(8, round(problem.n_basis * mapped.n_frames / n_full))
        problem = dataclasses.replace(problem, n_basis=nb)
    rows = []
    for method in methods:
        t0 = time.perf_counter()
        print(f"{problem.name}: {method} ...", file=sys.stderr, flush=True)
        traj, info = run_method(method, problem, robot, mapped, motion, args.reuse)
        wall = info["build_s"] + np.nan_to_num(info["solve_s"])
        row = {
            "problem": problem.name,
            "method": method,
            "label": LABELS[method],
            **info,
            "wall_s": wall,
            "frames_per_s": traj.n_frames / wall if wall > 0 else math.inf,
        }
        row.update(evaluate(robot, problem, mapped, traj, simulate=not args.no_sim))
        row["note"] = "quick (cropped)" if args.quick else ""
        save_method(Path(args.out) / problem.name / method, problem, robot, method, traj, row)
        rows.append(row)
        print(
            f"  {method}: {row['frames_per_s']:.0f} frames/s, RMSE "
            f"{row['tracking_rmse_rad']:.4f} rad, within tolerance {row['within_tolerance']}"
            + (f", fell {row['sim_fell']}" if "sim_fell" in row else "")
            + f" ({time.perf_counter() - t0:.1f} s incl. checks)",
            file=sys.stderr,
            flush=True,
        )
    return rows


def write_csv(rows: list[dict], path: Path) -> None:
    """Union of the rows' keys as columns (first-seen order)."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k, "")) for k in cols})
    tmp.replace(path)


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return f"{v:.6g}"
    return "" if v is None else v


def plot(rows: list[dict], path: Path) -> None:
    """Tracking RMSE vs frames/s, one point per method and problem."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in rows if r.get("method")]
    offsets = {"twostep1": (6, -11), "unconstrained": (6, -11)}
    problems = list(dict.fromkeys(r["problem"] for r in rows))
    markers = ["o", "s", "^", "D"]
    colors = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(10.5, 5.5))
    for r in rows:
        ok = _true(r["within_tolerance"]) and not _true(r.get("sim_fell", False))
        c = colors(METHODS.index(r["method"]))
        x, y = float(r["frames_per_s"]), float(r["tracking_rmse_rad"])
        ax.scatter(
            x,
            y,
            marker=markers[problems.index(r["problem"]) % len(markers)],
            s=70,
            facecolors=c if ok else "none",
            edgecolors=c,
            linewidths=1.8,
        )
        ax.annotate(
            r["method"],
            (x, y),
            textcoords="offset points",
            xytext=offsets.get(r["method"], (6, 3)),
            fontsize=7,
        )
    for m in METHODS:
        if any(r["method"] == m for r in rows):
            ax.scatter([], [], color=colors(METHODS.index(m)), label=LABELS[m])
    for i, p in enumerate(problems):
        ax.scatter([], [], marker=markers[i % len(markers)], color="k", label=p)
    ax.scatter([], [], facecolors="none", edgecolors="k", label="hollow: outside tolerance or fell")
    ax.set_xscale("log")
    ax.set_xlabel("frames per second (build + solve wall time)")
    ax.set_ylabel("tracking RMSE vs measured angles [rad]")
    ax.set_title("Peer baseline: per-frame IK vs two-step vs constrained smoothing")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _true(v) -> bool:
    """A boolean from a row value (bool, or its CSV text)."""
    return v if isinstance(v, bool) else str(v).strip().lower() == "true"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="*", default=PROBLEMS)
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset")
    ap.add_argument("--out", default="results/bench", help="output folder")
    ap.add_argument("--quick", action="store_true", help=f"first {QUICK_FRAMES} frames only")
    ap.add_argument("--quick-frames", type=int, default=QUICK_FRAMES)
    ap.add_argument("--reuse", type=Path, help="take the solver rows from casretarget run folders")
    ap.add_argument("--no-sim", action="store_true", help="skip the MuJoCo check")
    ap.add_argument("--plot-only", action="store_true", help="redraw peers.png from peers.csv")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.plot_only:
        with (out / "peers.csv").open() as f:
            plot(list(csv.DictReader(f)), out / "peers.png")
        provenance.stamp(out / "peers.png", __file__, argv, redrawn_from="peers.csv")
        print(f"wrote {out / 'peers.png'}", file=sys.stderr)
        return 0
    methods = [m for m in args.methods.split(",") if m]
    bad = [m for m in methods if m not in METHODS]
    if bad:
        ap.error(f"unknown methods {bad}; valid: {', '.join(METHODS)}")
    rows = []
    for p in args.problems:
        rows += bench_problem(p, methods, args)
    write_csv(rows, out / "peers.csv")
    reused = sorted({r["source"] for r in rows if str(r.get("source", "")).startswith("reused")})
    extra = {"reuse": str(args.reuse) if args.reuse else None, "reused": reused}
    provenance.stamp(out / "peers.csv", __file__, argv, **extra)
    if any(r.get("method") for r in rows):
        plot(rows, out / "peers.png")
        provenance.stamp(out / "peers.png", __file__, argv, **extra)
    print(f"wrote {out / 'peers.csv'} and {out / 'peers.png'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
