"""Final cost vs number of basis functions N_B (the reference chose N_B where it flattens)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd

from casretarget.base.atomic import check_replaceable, replace_dir
from casretarget.config.problem import check_n_basis, load_problem
from casretarget.pipeline import prepare_input, smooth
from casretarget.robots.model import load_robot

MARKER = "sweep_n_basis.csv"


def sweep_n_basis(
    problem_path: str | Path,
    n_basis: list[int],
    out: str | Path | None = None,
    solver: str = "ipopt",
) -> pd.DataFrame:
    """Solve the problem for each N_B and write ``sweep_n_basis.csv``.

    The input is prepared once; every N_B is checked against its length before the first
    solve; the output folder is replaced atomically at the end
    (:func:`casretarget.base.atomic.replace_dir`), so an interrupted sweep writes nothing.

    Args:
        problem_path: Problem YAML.
        n_basis: Values of N_B to try.
        out: Output folder (default ``results/<name>_sweep``).
        solver: ``ipopt`` or ``penalty``.

    Returns:
        Table with ``n_basis``, ``tracking_rmse_rad``, ``final_cost``, ``success``,
        ``iterations``, ``solve_time_s`` and the max violations.
    """
    base = load_problem(problem_path)
    d = Path(out) if out else Path("results") / f"{base.name}_sweep"
    check_replaceable(d, MARKER)
    robot = load_robot(base.robot)
    mapped, motion = prepare_input(base, robot)
    for nb in n_basis:  # all N_B checked before the first solve
        check_n_basis(base, mapped.n_frames, int(nb))
    rows = []
    for nb in n_basis:
        r = smooth(
            replace(base, n_basis=int(nb)), solver, mapped=mapped, robot=robot, motion=motion
        )
        hist = r.solve.history
        rows.append(
            {
                "n_basis": nb,
                "tracking_rmse_rad": r.tracking_rmse_rad,
                "final_cost": float(hist["objective"].iloc[-1]) if len(hist) else None,
                "success": r.solve.success,
                "iterations": r.solve.iterations,
                "solve_time_s": r.solve.solve_time_s,
                **r.max_violation,
            }
        )
        print(
            f"N_B {nb}: rmse {r.tracking_rmse_rad:.4f} rad, {r.solve.status}, "
            f"{r.solve.solve_time_s:.1f} s",
            flush=True,
        )
    df = pd.DataFrame(rows)
    with replace_dir(d, MARKER) as tmp:
        df.to_csv(tmp / MARKER, index=False)
    return df
