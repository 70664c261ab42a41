"""Whole-body dynamics in the plan and in MuJoCo (issue #16): the lagged torque and sole-wrench
rows against the problems as shipped.

Per problem and variant (tolerance settings, ``slowdown=F`` for the input's time scaling),
solves (interior point by default) and simulates the plan (inverse-dynamics feed-forward).
The solve time is the wall time of ``smooth`` (the first run of a new term set includes its
one-off compilation, ~45-60 s).
Reports the solve (iterations per round, time, tracking RMSE, within tolerance), the plan's
exact inverse dynamics (largest torque ratio over every joint, smallest CoP margin of each
sole inside its own rectangle, smallest sole load) and the simulation (fell, min CoP margin
of the support and of each sole, foot lift, largest torque ratio, planned-vs-simulated CoP).

Writes ``OUT/STEM.csv`` and ``OUT/STEM.md`` (``--stem``, default ``dynamics``; stamped:
commit, command, machine).

    python tools/bench_dynamics.py                     # shipped problems, the two variants
    python tools/bench_dynamics.py --problems problems/g1_squat_video.yaml --stem dynamics_video \
        --variant "real speed: slowdown=1" \
        --variant "real speed, dynamic rows: slowdown=1 torque_ratio=0.9 cop_margin_m=0.01"
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py

import provenance  # noqa: E402
from bench_cop_gap import PROBLEMS, parse_variant, with_tolerances  # noqa: E402

from casretarget.base.errors import CasretargetError  # noqa: E402
from casretarget.check.simulate import SimulationOptions, simulate  # noqa: E402
from casretarget.config.problem import load_problem  # noqa: E402
from casretarget.pipeline import report_dict, smooth  # noqa: E402

VARIANTS = [
    "shipped",
    "dynamic rows: torque_ratio=0.9 cop_margin_m=0.01",
]
PLAN_KEYS = ("torque_ratio", "foot_cop_min_margin_m", "foot_min_load_ratio", "com_min_margin_m")
SIM_KEYS = ("fell", "min_cop_margin_m", "min_foot_cop_margin_m", "max_foot_lift_m",
            "max_torque_ratio", "cop_prediction_rmse_m")  # fmt: skip


def with_settings(problem, settings: list[str]):
    """``problem`` with ``slowdown=F`` (input time scaling) and tolerance settings applied."""
    rest = []
    for item in settings:
        key, _, value = item.partition("=")
        if key == "slowdown":
            inp = dataclasses.replace(problem.input, slowdown=float(value))
            problem = dataclasses.replace(problem, input=inp)
        else:
            rest.append(item)
    return with_tolerances(problem, rest)


def row_for(path: str, variant: tuple[str, list[str]], solver: str) -> dict:
    """Solve one problem in one variant and simulate it."""
    name, settings = variant
    problem = with_settings(load_problem(ROOT / path), settings)
    head = {"problem": problem.name, "variant": name, "settings": " ".join(settings)}
    t0 = time.perf_counter()
    try:
        r = smooth(problem, solver)
    except CasretargetError as e:
        return {**head, "status": f"error: {e}"}
    rep = report_dict(r)
    dyn = rep["solver"].get("dynamics") or {}
    head.update(
        status=r.solve.status, solve_s=time.perf_counter() - t0, iterations=r.solve.iterations,
        rounds=dyn.get("rounds", 0),
        round_iterations=" ".join(map(str, dyn.get("iterations", [r.solve.iterations]))),
        slowdown_used=rep["input"]["slowdown_used"], tracking_rmse_rad=r.tracking_rmse_rad,
        within_tolerance=all(rep["within_tolerance"].values()),
        **{f"plan_{k}": r.max_violation.get(k) for k in PLAN_KEYS},
    )  # fmt: skip
    sim = simulate(r.robot, r.trajectory, hold_s=problem.simulation.hold_s,
                   options=SimulationOptions(feedforward="inverse_dynamics"))  # fmt: skip
    return {**head, **{f"sim_{k}": sim.metrics[k] for k in SIM_KEYS}}


def markdown(df: pd.DataFrame) -> str:
    """One row per problem and variant."""
    mm = lambda v: f"{1e3 * v:.1f}" if isinstance(v, float) and v == v else ""  # noqa: E731
    lines = [
        "| problem | variant | slowdown | it per solve (rounds) | solve [s] | RMSE [rad] | "
        "within | plan torque ratio | plan sole CoP margin [mm] | plan min sole load | fell | "
        "sim CoP margin [mm] | sim sole CoP margin [mm] | lift [mm] | sim torque ratio | "
        "CoP pred. [mm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for _, r in df.iterrows():
        if not isinstance(r.get("sim_fell"), bool | int) or r.get("solve_s") != r.get("solve_s"):
            lines.append(f"| {r['problem']} | {r['variant']} |" + " |" * 13 + f" {r['status']} |")
            continue
        lines.append(
            f"| {r['problem']} | {r['variant']} | {r['slowdown_used']:.2f} | "
            f"{r['round_iterations']} ({r['rounds']}) | {r['solve_s']:.1f} | "
            f"{r['tracking_rmse_rad']:.4f} | {bool(r['within_tolerance'])} | "
            f"{r['plan_torque_ratio']:.2f} | {mm(r['plan_foot_cop_min_margin_m'])} | "
            f"{r['plan_foot_min_load_ratio']:.2f} | {bool(r['sim_fell'])} | "
            f"{mm(r['sim_min_cop_margin_m'])} | {mm(r['sim_min_foot_cop_margin_m'])} | "
            f"{mm(r['sim_max_foot_lift_m'])} | {r['sim_max_torque_ratio']:.2f} | "
            f"{mm(r['sim_cop_prediction_rmse_m'])} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", nargs="+", default=PROBLEMS)
    ap.add_argument("--variant", action="append", type=parse_variant,
                    help='"NAME: KEY=VALUE ..." (tolerances, slowdown); repeatable')  # fmt: skip
    ap.add_argument("--solver", default="interior-point")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    ap.add_argument("--stem", default="dynamics", help="output file names (STEM.csv, STEM.md)")
    args = ap.parse_args(argv)
    variants = args.variant or [parse_variant(v) for v in VARIANTS]
    rows = []
    for path in args.problems:
        for variant in variants:
            print(f"{Path(path).stem} {variant[0]} ...", file=sys.stderr, flush=True)
            rows.append(row_for(path, variant, args.solver))
    df = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    csv, md = args.out / f"{args.stem}.csv", args.out / f"{args.stem}.md"
    df.to_csv(csv, index=False)
    head = provenance.header(__file__, argv)
    md.write_text("# Whole-body dynamics in the plan and in MuJoCo (issue #16)\n\n"
                  f"- {head[2:]}\n\n" + markdown(df))  # fmt: skip
    for p in (csv, md):
        provenance.stamp(p, __file__, argv)
    print(md.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
