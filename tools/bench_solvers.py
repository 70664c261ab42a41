"""Benchmark: build time, solve time, iterations, tracking RMSE and max violations of the three
solvers on the shipped problems (a markdown table; the issue-note table comes from here).

Usage: ``python tools/bench_solvers.py [problems/demo_squat.yaml ...] [--solvers ipopt,penalty,unconstrained]``
"""  # noqa: E501

from __future__ import annotations

import argparse

from casretarget.pipeline import smooth
from casretarget.problem import load_problem

DEFAULT = [
    "problems/demo_squat.yaml",
    "problems/g1_squat_opencap.yaml",
    "problems/talos_squat_opencap.yaml",
    "problems/g1_squats1_full.yaml",
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="*", default=DEFAULT)
    ap.add_argument("--solvers", default="ipopt,penalty,unconstrained")
    a = ap.parse_args()
    print(
        "| problem | solver | frames | status | iter | build s | solve s | RMSE rad | "
        "tilt deg | height mm | slip mm | CoM outside mm | CoM margin mm |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for path in a.problems:
        prob = load_problem(path)
        for s in a.solvers.split(","):
            r = smooth(prob, s)
            mv = r.max_violation
            print(
                f"| {prob.name} | {s} | {len(r.trajectory.time)} | {r.solve.status} | "
                f"{r.solve.iterations} | {r.build_time_s:.2f} | {r.solve.solve_time_s:.1f} | "
                f"{r.tracking_rmse_rad:.4f} | {mv['foot_tilt_rad'] * 57.2958:.2f} | "
                f"{mv['foot_height_m'] * 1e3:.2f} | {mv['foot_slip_m'] * 1e3:.2f} | "
                f"{mv['com_outside_support_m'] * 1e3:.1f} | {mv['com_min_margin_m'] * 1e3:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
