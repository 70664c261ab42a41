"""Where the planned-vs-simulated CoP gap comes from (issue #16): model or execution.

Per problem and variant (tolerance settings; by default the soles' tilt tolerance 0.5 deg
with free ends against the problem files as shipped), solves once
(interior point) and simulates the plan with each servo feed-forward. Reports the CoP
prediction error and its two shares (:mod:`casretarget.check.agreement`): the *model*
share (Pinocchio's inverse dynamics of the simulated motion against MuJoCo's CoP) and the
*execution* share (that against the plan's CoP), the largest base orientation error of the
simulation, and the plan's own sole tilt (RMS over the samples, the larger sole).

Writes ``OUT/cop_gap.csv`` and ``OUT/cop_gap.md`` (stamped: commit, command, machine).

    python tools/bench_cop_gap.py                      # shipped problems, the two variants
    python tools/bench_cop_gap.py --problems problems/demo_squat.yaml \
        --variant "as given" --variant "tilt 0.05: foot_tilt_deg=0.05"
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py

import provenance  # noqa: E402

from casretarget.base.errors import CasretargetError  # noqa: E402
from casretarget.check.simulate import SimulationOptions, simulate  # noqa: E402
from casretarget.config.problem import load_problem  # noqa: E402
from casretarget.pipeline import smooth, within_tolerance  # noqa: E402
from casretarget.robots.model import SIDES  # noqa: E402

PROBLEMS = [
    "problems/demo_squat.yaml",
    "problems/g1_squat_opencap.yaml",
    "problems/talos_squat_opencap.yaml",
    "problems/g1_squat_markers.yaml",
    "problems/talos_squat_markers.yaml",
    "problems/jvrc1_squat_markers.yaml",
    "problems/g1_squat_subject4.yaml",
    "problems/g1_squat_asym.yaml",
    "problems/talos_squat_asym.yaml",
    "problems/talos_deep_squat.yaml",
    "problems/g1_squat_video.yaml",
    "problems/g1_sit_to_stand.yaml",
]
VARIANTS = [
    "0.5 deg, free ends: foot_tilt_deg=0.5 end_velocity_rad_s=-1",  # before issue #16 item 5
    "shipped",  # the problem files as they are
]
MODES = ("gravity", "inverse_dynamics")
END_KEYS = (  # the plan's base at its ends (RestAtEnds' measures)
    "end_base_speed_m_s",
    "end_base_rate_rad_s",
    "end_base_acceleration_m_s2",
    "end_base_angular_acceleration_rad_s2",
)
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


def planned_cop_ends(robot, trajectory, n_first: int = 5, window_s: float = 0.1) -> dict:
    """The plan's CoP at its ends (inverse dynamics of the plan, ``residuals.csv``'s
    ``planned_cop_{x,y}_m``): x at the first and the last ``n_first`` samples [mm] (text) and
    the largest step of the CoP (xy norm) between consecutive samples within ``window_s`` of
    either end and in between [mm]."""
    from casretarget.check.feedforward import plan_feedforward

    plan = plan_feedforward(robot, trajectory)
    cop, t = plan.cop, np.asarray(plan.time, float)
    step = np.linalg.norm(np.diff(cop, axis=0), axis=1)
    mid = 0.5 * (t[1:] + t[:-1])
    ends = (mid - t[0] <= window_s) | (t[-1] - mid <= window_s)
    fmt = lambda v: " ".join(f"{1e3 * x:.0f}" for x in v)  # noqa: E731
    return {
        "planned_cop_x_first_mm": fmt(cop[:n_first, 0]),
        "planned_cop_x_last_mm": fmt(cop[-n_first:, 0]),
        "planned_cop_end_step_m": float(np.nanmax(step[ends])),
        "planned_cop_mid_step_m": float(np.nanmax(step[~ends])) if (~ends).any() else np.nan,
    }


def with_tolerances(problem, settings: list[str]):
    """``problem`` with ``KEY=VALUE`` tolerance settings applied."""
    changes = {}
    for item in settings:
        key, _, value = item.partition("=")
        if not hasattr(problem.tolerances, key):
            raise SystemExit(f"--variant: {item!r}: no tolerance {key!r}")
        changes[key] = float(value)
    tol = dataclasses.replace(problem.tolerances, **changes)
    return dataclasses.replace(problem, tolerances=tol)


def parse_variant(text: str) -> tuple[str, list[str]]:
    """``"NAME: KEY=VALUE ..."`` -> (name, settings); ``"NAME"`` alone: the problem as is."""
    name, _, rest = text.partition(":")
    return name.strip(), rest.split()


def rows_for(
    path: str, variant: tuple[str, list[str]], solver: str, modes: tuple[str, ...] = MODES
) -> list[dict]:
    """Solve one problem in one variant, simulate it in every feed-forward mode."""
    name, settings = variant
    problem = with_tolerances(load_problem(ROOT / path), settings)
    head = {"problem": problem.name, "variant": name, "settings": " ".join(settings),
            "tilt_tol_deg": problem.tolerances.foot_tilt_deg,
            "end_velocity_rad_s": problem.tolerances.end_velocity_rad_s}  # fmt: skip
    t0 = time.perf_counter()
    try:
        r = smooth(problem, solver)
    except CasretargetError as e:
        return [{**head, "status": f"error: {e}"}]
    head.update(
        status=r.solve.status, solve_s=time.perf_counter() - t0, iterations=r.solve.iterations,
        tracking_rmse_rad=r.tracking_rmse_rad,
        within_tolerance=all(within_tolerance(r.max_violation, problem.tolerances).values()),
        planned_sole_tilt_deg=planned_sole_tilt_deg(r.residuals),
        **{k: r.max_violation.get(k) for k in END_KEYS},
        **planned_cop_ends(r.robot, r.trajectory),
    )  # fmt: skip
    out = []
    for mode in modes:
        sim = simulate(r.robot, r.trajectory, hold_s=problem.simulation.hold_s,
                       options=SimulationOptions(feedforward=mode))  # fmt: skip
        out.append({**head, "feedforward": mode, "fell": sim.metrics["fell"],
                    **{k: sim.metrics[k] for k in KEYS}})  # fmt: skip
    return out


def markdown(df: pd.DataFrame) -> str:
    """One row per problem, variant and feed-forward."""
    mm = lambda v: f"{1e3 * v:.1f}" if isinstance(v, float) and v == v else ""  # noqa: E731
    lines = [
        "| problem | variant | it | RMSE [rad] | plan sole tilt [deg] | feed-forward | fell "
        "| CoP pred. [mm] | model [mm] | execution [mm] | base orient. err. [deg] "
        "| min CoP margin [mm] | lift [mm] | torque ratio | base end speed [mm/s] "
        "| base end acc. [mm/s^2] | plan CoP x, first 5 [mm] | plan CoP x, last 5 [mm] "
        "| plan CoP step ends / mid [mm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for _, r in df.iterrows():
        if not isinstance(r.get("feedforward"), str):
            lines.append(f"| {r['problem']} | {r['variant']} |" + " |" * 16 + f" {r['status']} |")
            continue
        lines.append(
            f"| {r['problem']} | {r['variant']} | {r['iterations']} | "
            f"{r['tracking_rmse_rad']:.4f} | {r['planned_sole_tilt_deg']:.3f} | "
            f"{r['feedforward']} | {bool(r['fell'])} | {mm(r['cop_prediction_rmse_m'])} | "
            f"{mm(r['cop_model_rmse_m'])} | {mm(r['cop_execution_rmse_m'])} | "
            f"{r['max_base_orientation_error_deg']:.2f} | {mm(r['min_cop_margin_m'])} | "
            f"{mm(r['max_foot_lift_m'])} | {r['max_torque_ratio']:.2f} | "
            f"{mm(r.get('end_base_speed_m_s'))} | {mm(r.get('end_base_acceleration_m_s2'))} | "
            f"{r.get('planned_cop_x_first_mm', '')} | {r.get('planned_cop_x_last_mm', '')} | "
            f"{mm(r.get('planned_cop_end_step_m'))} / {mm(r.get('planned_cop_mid_step_m'))} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", nargs="+", default=PROBLEMS)
    ap.add_argument(
        "--variant",
        action="append",
        type=parse_variant,
        metavar='"NAME: K=V ..."',
        help=f"tolerance settings to compare (repeatable; default {VARIANTS})",
    )
    ap.add_argument("--solver", default="interior-point")
    ap.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES,
                    help="servo feed-forwards to simulate (default: both)")  # fmt: skip
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    args = ap.parse_args(argv)
    variants = args.variant or [parse_variant(v) for v in VARIANTS]
    rows = []
    for path in args.problems:
        for variant in variants:
            print(f"{Path(path).stem} {variant[0]} ...", file=sys.stderr, flush=True)
            rows += rows_for(path, variant, args.solver, tuple(args.modes))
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
