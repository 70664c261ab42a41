"""Contact tolerances vs tracking and the MuJoCo check (issue #16 item 5: "contacts that do not
live on their tolerance").

The optimum sits on its contact tolerances (feet tilted by the full band for most of a
motion), so in simulation a sole lands on an edge. This tool tightens the four contact
tolerances (``foot_height_m``, ``foot_tilt_deg``, ``foot_slip_m``, ``foot_yaw_deg``) by common
factors, re-solves each problem with the interior point and simulates it with the problem's
own feed-forward, and tabulates the trade-off: tracking RMSE against the measured angles,
solver time and status, and the simulation's fall, min CoP margin (total and per sole),
max foot lift, max torque ratio and planned-vs-simulated CoP error.

Writes ``OUT/tolerances.csv`` and ``OUT/tolerances.md`` (stamped: commit, command, machine).

    python tools/bench_tolerances.py                       # shipped squats, scales 1 0.5 0.2 0.1
    python tools/bench_tolerances.py --problems problems/demo_squat.yaml --scales 1 0.1
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py

import provenance  # noqa: E402

from casretarget.base.errors import CasretargetError  # noqa: E402
from casretarget.config.problem import load_problem  # noqa: E402
from casretarget.pipeline import run  # noqa: E402

PROBLEMS = [
    "problems/demo_squat.yaml",
    "problems/g1_squat_opencap.yaml",
    "problems/talos_squat_opencap.yaml",
    "problems/g1_squat_markers.yaml",
]
SCALES = [1.0, 0.5, 0.2, 0.1]
CONTACT = ("foot_height_m", "foot_tilt_deg", "foot_slip_m", "foot_yaw_deg")
SIM_KEYS = (
    "fell",
    "min_cop_margin_m",
    "min_foot_cop_margin_m",
    "max_foot_lift_m",
    "max_foot_slip_m",
    "max_torque_ratio",
    "cop_prediction_rmse_m",
)


def tightened(problem, scale: float):
    """``problem`` with its four contact tolerances multiplied by ``scale``."""
    tol = problem.tolerances
    changes = {k: getattr(tol, k) * scale for k in CONTACT}
    return dataclasses.replace(problem, tolerances=dataclasses.replace(tol, **changes))


def one_row(path: str, scale: float, solver: str) -> dict:
    """Solve and simulate one problem at one tolerance scale; a row of the table."""
    problem = tightened(load_problem(ROOT / path), scale)
    row: dict = {"problem": problem.name, "scale": scale}
    row.update({k: getattr(problem.tolerances, k) for k in CONTACT})
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        try:
            rep = run(problem, Path(tmp) / "out", solver=solver, simulate=True, record=False)
        except CasretargetError as e:
            return {**row, "status": f"error: {e}"}
    sol, sim = rep["solver"], rep.get("simulation") or {}
    row.update(
        {
            "solver": sol["name"],
            "status": sol["status"],
            "iterations": sol["iterations"],
            "solve_s": sol["solve_time_s"],
            "wall_s": time.perf_counter() - t0,
            "tracking_rmse_rad": rep["tracking_rmse_rad"],
            "within_tolerance": all(rep["within_tolerance"].values()),
            "feedforward": sim.get("feedforward"),
        }
    )
    row.update({f"sim_{k}": sim.get(k) for k in SIM_KEYS})
    return row


def markdown(df: pd.DataFrame) -> str:
    """The table of the rows, with the RMSE's change against scale 1 of the same problem."""
    ref = df[df["scale"] == 1.0].set_index("problem")["tracking_rmse_rad"]
    lines = [
        "| problem | scale | tilt [deg] | height [mm] | it | solve [s] | RMSE [rad] (vs 1) "
        "| within | fell | CoP margin [mm] | sole CoP margin [mm] | lift [mm] | torque ratio "
        "| CoP pred. [mm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for _, r in df.iterrows():
        if not isinstance(r.get("tracking_rmse_rad"), float):
            lines.append(f"| {r['problem']} | {r['scale']:g} | | | | | | | | | | | | "
                         f"{r.get('status', '')} |")  # fmt: skip
            continue
        rel = r["tracking_rmse_rad"] / ref.get(r["problem"], float("nan")) - 1.0
        mm = lambda v: f"{1e3 * v:.1f}" if v == v and v is not None else ""  # noqa: E731
        lines.append(
            f"| {r['problem']} | {r['scale']:g} | {r['foot_tilt_deg']:.3g} | "
            f"{1e3 * r['foot_height_m']:.3g} | {r['iterations']} | {r['solve_s']:.1f} | "
            f"{r['tracking_rmse_rad']:.4f} ({100 * rel:+.1f} %) | {r['within_tolerance']} | "
            f"{bool(r['sim_fell'])} | {mm(r['sim_min_cop_margin_m'])} | "
            f"{mm(r['sim_min_foot_cop_margin_m'])} | {mm(r['sim_max_foot_lift_m'])} | "
            f"{r['sim_max_torque_ratio']:.2f} | {mm(r['sim_cop_prediction_rmse_m'])} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", nargs="+", default=PROBLEMS)
    ap.add_argument("--scales", nargs="+", type=float, default=SCALES)
    ap.add_argument("--solver", default="interior-point")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    args = ap.parse_args(argv)
    rows = []
    for path in args.problems:
        for scale in args.scales:
            print(f"{Path(path).stem} x{scale:g} ...", file=sys.stderr, flush=True)
            rows.append(one_row(path, scale, args.solver))
            print(f"  {rows[-1]}", file=sys.stderr, flush=True)
    df = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    csv, md = args.out / "tolerances.csv", args.out / "tolerances.md"
    df.to_csv(csv, index=False)
    head = provenance.header(__file__, argv)
    md.write_text(f"# Contact tolerances vs tracking and simulation (issue #16)\n\n- {head[2:]}\n\n"
                  + markdown(df))  # fmt: skip
    for p in (csv, md):
        provenance.stamp(p, __file__, argv)
    print(f"wrote {csv} and {md}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
