"""Where the planned-vs-simulated CoP gap comes from (issue #16): model or execution.

Per problem and contact-tolerance scale, solves once (interior point) and simulates the
plan with each servo feed-forward. Reports the CoP prediction error and its two shares
(:mod:`casretarget.check.agreement`): the *model* share (Pinocchio's inverse dynamics of the
simulated motion against MuJoCo's CoP) and the *execution* share (that against the plan's
CoP), the largest base orientation error of the simulation, and the plan's own sole tilt
(RMS over the samples, the larger sole; its tolerance is ``foot_tilt_deg``).

Writes ``OUT/cop_gap.csv`` and ``OUT/cop_gap.md`` (stamped: commit, command, machine).

    python tools/bench_cop_gap.py                                  # shipped squats, x1 and x0.2
    python tools/bench_cop_gap.py --problems problems/demo_squat.yaml --scales 1
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py

import provenance  # noqa: E402
from bench_tolerances import tightened  # noqa: E402

from casretarget.base.errors import CasretargetError  # noqa: E402
from casretarget.check.simulate import SimulationOptions, simulate  # noqa: E402
from casretarget.config.problem import load_problem  # noqa: E402
from casretarget.pipeline import smooth  # noqa: E402
from casretarget.robots.model import SIDES  # noqa: E402

PROBLEMS = [
    "problems/demo_squat.yaml",
    "problems/g1_squat_opencap.yaml",
    "problems/talos_squat_opencap.yaml",
    "problems/g1_squat_markers.yaml",
    "problems/talos_squat_markers.yaml",
    "problems/jvrc1_squat_markers.yaml",
]
SCALES = [1.0, 0.2]
MODES = ("gravity", "inverse_dynamics")
KEYS = (
    "cop_prediction_rmse_m",
    "cop_model_rmse_m",
    "cop_execution_rmse_m",
    "max_base_orientation_error_deg",
    "min_cop_margin_m",
    "max_foot_lift_m",
    "max_torque_ratio",
)


def planned_sole_tilt_deg(residuals: pd.DataFrame) -> float:
    """RMS over the samples of the planned sole tilt [deg] (``residuals.csv``'s
    ``foot_tilt_{left,right}_rad``), the larger of the two soles."""
    cols = [f"foot_tilt_{s}_rad" for s in SIDES]
    return float(np.degrees(np.sqrt((residuals[cols].to_numpy() ** 2).mean(axis=0)).max()))


def rows_for(path: str, scale: float, solver: str) -> list[dict]:
    """Solve one problem at one tolerance scale, simulate it in every feed-forward mode."""
    problem = tightened(load_problem(ROOT / path), scale)
    tilt_tol = problem.tolerances.foot_tilt_deg
    head = {"problem": problem.name, "scale": scale, "tilt_tol_deg": tilt_tol}
    t0 = time.perf_counter()
    try:
        r = smooth(problem, solver)
    except CasretargetError as e:
        return [{**head, "status": f"error: {e}"}]
    head.update(
        status=r.solve.status, solve_s=time.perf_counter() - t0,
        planned_sole_tilt_deg=planned_sole_tilt_deg(r.residuals),
    )  # fmt: skip
    out = []
    for mode in MODES:
        sim = simulate(r.robot, r.trajectory, hold_s=problem.simulation.hold_s,
                       options=SimulationOptions(feedforward=mode))  # fmt: skip
        out.append({**head, "feedforward": mode, "fell": sim.metrics["fell"],
                    **{k: sim.metrics[k] for k in KEYS}})  # fmt: skip
    return out


def markdown(df: pd.DataFrame) -> str:
    mm = lambda v: f"{1e3 * v:.1f}" if isinstance(v, float) and v == v else ""  # noqa: E731
    lines = [
        "| problem | tol. scale | plan sole tilt [deg] (tol.) | feed-forward | fell "
        "| CoP pred. [mm] | model [mm] | execution [mm] | base orient. err. [deg] "
        "| min CoP margin [mm] | lift [mm] | torque ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for _, r in df.iterrows():
        if "feedforward" not in r or not isinstance(r["feedforward"], str):
            lines.append(f"| {r['problem']} | {r['scale']:g} | | | | | | | | | | {r['status']} |")
            continue
        lines.append(
            f"| {r['problem']} | {r['scale']:g} | {r['planned_sole_tilt_deg']:.3f} "
            f"({r['tilt_tol_deg']:.2g}) | {r['feedforward']} | {bool(r['fell'])} | "
            f"{mm(r['cop_prediction_rmse_m'])} | {mm(r['cop_model_rmse_m'])} | "
            f"{mm(r['cop_execution_rmse_m'])} | {r['max_base_orientation_error_deg']:.2f} | "
            f"{mm(r['min_cop_margin_m'])} | {mm(r['max_foot_lift_m'])} | "
            f"{r['max_torque_ratio']:.2f} |"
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
            rows += rows_for(path, scale, args.solver)
    df = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    csv, md = args.out / "cop_gap.csv", args.out / "cop_gap.md"
    df.to_csv(csv, index=False)
    head = provenance.header(__file__, argv)
    md.write_text("# Planned vs simulated CoP: model or execution (issue #16)\n\n"
                  f"- {head[2:]}\n\n" + markdown(df))  # fmt: skip
    for p in (csv, md):
        provenance.stamp(p, __file__, argv)
    print(md.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
