"""Wall time of ``casretarget batch`` serial vs ``--jobs N`` vs Ray, and of a cached rerun.

Usage: ``python tools/bench_batch.py [--n 4] [--jobs 2] [--repeats 1] [--max-iter 25]
[--no-ray]``

Makes ``--n`` small synthetic G1 squats (1.5 s at 50 Hz, N_B 10, depths 40..60 deg, Ipopt
with ``max_iter`` capped so every problem costs about the same), runs the batch as a
subprocess (``casretarget batch ... --no-sim --no-record --force``; the wall time includes
the interpreter start, the worker start-up and, for Ray, starting a local instance) serial
(``--jobs 1``), with ``--jobs N`` and with ``--engine ray``, then once more without
``--force`` (everything cached). Writes ``results/bench/batch.csv`` and ``batch.md``
(medians over ``--repeats``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
import provenance  # noqa: E402

PROBLEM = """name: bench_{i}
robot: g1
input:
  synthetic: {{kind: squat, duration_s: 1.5, depth_deg: {depth}}}
  joint_map: g1_opensim
dt: 0.02
n_basis: 10
solver: {{name: ipopt, options: {{linear_solver: mumps, max_iter: {max_iter}}}}}
"""


def run_batch(files: list[Path], out: Path, extra: list[str]) -> float:
    """Wall time [s] of one ``casretarget batch`` subprocess."""
    cmd = [sys.executable, "-m", "casretarget.cli", "batch", *map(str, files), "--out", str(out)]
    cmd += ["--no-sim", "--no-record", "--no-progress", *extra]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr[-2000:]}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--max-iter", type=int, default=25)
    ap.add_argument("--no-ray", action="store_true")
    ap.add_argument("--out", default="results/bench")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    files = []
    for i in range(args.n):
        p = tmp / f"bench_{i}.yaml"
        depth = 40 + 20 * i / max(args.n - 1, 1)
        p.write_text(PROBLEM.format(i=i, depth=depth, max_iter=args.max_iter))
        files.append(p)
    modes = {"serial": ["--jobs", "1"], f"jobs {args.jobs}": ["--jobs", str(args.jobs)]}
    if not args.no_ray:
        modes["ray"] = ["--engine", "ray", "--jobs", str(args.jobs)]
    rows = []
    for rep in range(args.repeats):
        for mode, extra in modes.items():
            load0 = os.getloadavg()[0]
            dt = run_batch(files, tmp / "out", [*extra, "--force"])
            sm = pd.read_csv(tmp / "out" / "summary.csv")
            solve = float((sm["build_time_s"] + sm["solve_time_s"]).sum())
            rows.append(
                {
                    "mode": mode,
                    "repeat": rep,
                    "wall_time_s": dt,
                    "sum_build_solve_s": solve,
                    "load_avg_1min": load0,
                }
            )
            print(f"{mode}: {dt:.1f} s (sum of build + solve {solve:.1f} s)", flush=True)
        dt = run_batch(files, tmp / "out", ["--jobs", "1"])
        rows.append(
            {"mode": "cached rerun", "repeat": rep, "wall_time_s": dt, "sum_build_solve_s": 0.0}
        )
        print(f"cached rerun: {dt:.1f} s", flush=True)
    df = pd.DataFrame(rows)
    summary = pd.read_csv(tmp / "out" / "summary.csv")
    med = df.groupby("mode", sort=False)["wall_time_s"].median()
    work = df.groupby("mode", sort=False)["sum_build_solve_s"].median()
    load = df.groupby("mode", sort=False)["load_avg_1min"].median()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "batch.csv", index=False, float_format="%.2f")
    lines = [
        f"# casretarget batch: {args.n} synthetic problems ({os.cpu_count()} CPUs)",
        "",
        f"Each: 1.5 s squat at 50 Hz (76 frames), N_B 10, Ipopt max_iter {args.max_iter}; "
        f"median solve {summary['solve_time_s'].median():.1f} s, build "
        f"{summary['build_time_s'].median():.1f} s (as measured inside the batch).",
        "",
        "Sum of build + solve = the problems' own times added up: when it grows with the number",
        "of jobs the cores were not free (the 1-minute load average before each run is given).",
        "",
        f"| mode | wall time [s] (median of {args.repeats}) | speed-up vs serial "
        "| sum of build + solve [s] | load average |",
        "|---|---:|---:|---:|---:|",
    ]
    for mode, v in med.items():
        lines.append(
            f"| {mode} | {v:.1f} | {med['serial'] / v:.2f} | {work[mode]:.1f} | {load[mode]:.1f} |"
        )
    (out / "batch.md").write_text("\n".join(lines) + "\n")
    for name in ("batch.csv", "batch.md"):  # commit, command, date, cores
        provenance.stamp(out / name, __file__, None, repeats=args.repeats, n=args.n)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
