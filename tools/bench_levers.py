"""What each speed lever of issue #14 buys on a real clip, measured in one run.

Issue #14 asks to profile first, then choose, and to report what each lever bought. This
benchmark measures, on one problem (default ``g1_squat_opencap``, 485 samples):

* **Ipopt variants** (same NLP, same tolerances): the reference (lifted formulation, exact
  Hessian, MUMPS with its automatic ordering), MUMPS orderings AMD / METIS, SPRAL, the
  shifted and the convexified Hessian, the reduced formulation, and a coarse-to-fine warm
  start (the problem on every ``--coarse``-th sample, then the full problem started from
  its solution with Ipopt's warm-start options). Per row: iterations, seconds per iteration,
  solve seconds, objective of the reduced NLP (no gauge term) and its relative difference to
  the reference, status. Slow variants are capped (``max_iter`` column) and give s/it only.
* **The linear-algebra floor**: at the start point, the lifted KKT matrix (the one MUMPS
  factorises each iteration) and the condensed normal matrix ``H + J^T S J`` of the reduced
  variables (what a structure-exploiting interior-point or Gauss-Newton step factorises),
  each with its size, nonzeros and factorisation time by scipy (SuperLU with minimum degree;
  banded Cholesky after reverse Cuthill-McKee, the six foot columns bordered).
* **Evaluation cost**: one ``jac_g`` and one ``hess_lag`` evaluation (the per-sample SX
  blocks), seconds.

Writes ``OUT/levers.csv`` and ``OUT/levers.md`` with provenance sidecars
(``tools/provenance.py``). About 6 minutes on 2 cores::

    python tools/bench_levers.py                       # g1_squat_opencap
    python tools/bench_levers.py --problem problems/talos_squat_opencap.yaml --out /tmp/l
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import reverse_cuthill_mckee

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_speed import build  # noqa: E402

from casretarget.base.bspline import UniformCubicBSpline  # noqa: E402
from casretarget.config.problem import load_problem  # noqa: E402
from casretarget.pipeline import prepare_input  # noqa: E402
from casretarget.robots.model import load_robot  # noqa: E402
from casretarget.smoothing.constraints import default_terms  # noqa: E402
from casretarget.smoothing.nlp import build_nlp  # noqa: E402
from casretarget.smoothing.solvers import solve  # noqa: E402

# name -> (formulation, hessian, Ipopt options); "max_iter" caps a variant measured for s/it.
VARIANTS = {
    "reference (lifted, exact, MUMPS auto)": ("lifted", "exact", {}),
    "MUMPS AMD ordering": ("lifted", "exact", {"mumps_pivot_order": 0}),
    "MUMPS METIS ordering": ("lifted", "exact", {"mumps_pivot_order": 5}),
    "SPRAL (capped)": ("lifted", "exact", {"linear_solver": "spral", "max_iter": 5}),
    "shifted Hessian": ("lifted", "shifted", {}),
    "convexified Hessian": ("lifted", "convexified", {}),
    "reduced formulation": ("reduced", "exact", {}),
}
WARM = {"warm_start_init_point": "yes", "mu_init": 1e-5, "mu_strategy": "monotone"}


def objective(nlp, w) -> float:
    """Objective of the reduced NLP (no gauge term) at a solution of ``nlp``."""
    return float(nlp.reduced(nlp.reduce(w))[0])


def ipopt_row(name, problem, robot, mapped, form, hess, opts) -> dict:
    """One Ipopt variant."""
    nlp, t_build = build(problem, robot, mapped, form, hess)
    r = solve(nlp, "ipopt", opts)
    return {
        "lever": name,
        "iterations": r.iterations,
        "time_per_iteration_s": r.solve_time_s / max(r.iterations, 1),
        "solve_s": r.solve_time_s,
        "build_s": t_build,
        "objective": objective(nlp, r.w),
        "status": r.status,
        "max_iter": opts.get("max_iter", 500),
        "options": json.dumps({"formulation": form, "hessian": hess, **opts}),
    }


def subsample(mapped, k: int):
    """Every k-th sample of a mapped motion (the last one kept)."""
    idx = np.unique(np.r_[np.arange(0, len(mapped.time), k), len(mapped.time) - 1])
    fields = ("time", "joints", "weights", "pelvis", "pelvis_quat")
    return dataclasses.replace(
        mapped, **{f: getattr(mapped, f)[idx] for f in fields if getattr(mapped, f) is not None}
    )


def nlp_on(problem, robot, mapped, t_all):
    """The lifted exact NLP of ``mapped`` with the spline over the full clip ``t_all``."""
    spline = UniformCubicBSpline(float(t_all[0]), float(t_all[-1]), problem.n_basis)
    reg = problem.regularisation
    return build_nlp(
        robot, spline, mapped.time, mapped.joints, mapped.weights,
        default_terms(robot, problem.tolerances), roughness=reg["roughness"],
        base_smoothing=reg["base_smoothing"], com_acceleration=reg["com_acceleration"],
    )  # fmt: skip


def coarse_to_fine_row(problem, robot, mapped, k: int) -> dict:
    """Solve on every k-th sample, then the full problem warm-started from it."""
    t0 = time.perf_counter()
    coarse = subsample(mapped, k)
    nc = nlp_on(problem, robot, coarse, mapped.time)
    rc = solve(nc, "ipopt", {})
    nf = nlp_on(problem, robot, mapped, mapped.time)
    c, base, feet = nc.unpack(rc.w)
    base_f = np.stack([np.interp(mapped.time, coarse.time, base[:, i]) for i in range(6)], 1)
    nf.w0 = nf.pack(c, base_f, feet)
    rf = solve(nf, "ipopt", WARM)
    total = time.perf_counter() - t0
    return {
        "lever": f"coarse-to-fine (every {k}th sample, then warm start)",
        "iterations": f"{rc.iterations} + {rf.iterations}",
        "time_per_iteration_s": rf.solve_time_s / max(rf.iterations, 1),
        "solve_s": total,
        "objective": objective(nf, rf.w),
        "status": f"{rc.status} / {rf.status}",
        "max_iter": 500,
        "options": json.dumps({"coarse": k, "fine": WARM}),
    }


def kkt_at_start(nlp):
    """Jacobian, Hessian of the Lagrangian (multipliers 1e-2) and their evaluation seconds."""
    m = nlp.g.numel()
    lam = np.full(m, 1e-2)
    t0 = time.perf_counter()
    jac = nlp.jac_g(nlp.w0, [])[1].sparse().tocsc()
    t_j = time.perf_counter() - t0
    t0 = time.perf_counter()
    h = sp.triu(nlp.hess_lag(nlp.w0, [], 1.0, lam).sparse())
    t_h = time.perf_counter() - t0
    return jac, (h + sp.triu(h, 1).T).tocsc(), t_j, t_h


def time_splu(a) -> tuple[float, int]:
    """SuperLU, minimum degree on A + A^T, diagonal pivots: (seconds, nnz(L + U))."""
    t0 = time.perf_counter()
    lu = spla.splu(
        sp.csc_matrix(a), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )  # fmt: skip
    return time.perf_counter() - t0, int(lu.L.nnz + lu.U.nnz)


def time_banded(a, n_border: int) -> tuple[float, int]:
    """Banded Cholesky (LAPACK pbtrf) after RCM, the last ``n_border`` columns left out."""
    n = a.shape[0] - n_border
    inner = sp.csr_matrix(a)[:n, :n]
    p = reverse_cuthill_mckee(inner, symmetric_mode=True)
    c = inner[p][:, p].tocoo()
    low = c.row >= c.col
    bw = int((c.row - c.col)[low].max())
    ab = np.zeros((bw + 1, n))
    ab[(c.row - c.col)[low], c.col[low]] = c.data[low]
    t0 = time.perf_counter()
    sla.cholesky_banded(ab, lower=True)
    return time.perf_counter() - t0, bw


def floor_rows(problem, robot, mapped) -> list[dict]:
    """Factorisation and evaluation costs at the start point."""
    rows = []
    lifted, _ = build(problem, robot, mapped, "lifted", "exact")
    jac, hess, t_j, t_h = kkt_at_start(lifted)
    n, m = jac.shape[1], jac.shape[0]
    kkt = sp.bmat([[hess + sp.eye(n), jac.T], [jac, -1e-4 * sp.eye(m)]]).tocsc()
    t, nnz = time_splu(kkt)
    rows.append({"lever": "lifted KKT, SuperLU", "size": n + m, "nnz": kkt.nnz,
                 "fill_nnz": nnz, "factor_s": t})  # fmt: skip
    rows.append({"lever": "evaluation: jac_g + hess_lag (lifted)", "eval_s": t_j + t_h})
    red, _ = build(problem, robot, mapped, "reduced", "exact")
    jac, hess, t_j, t_h = kkt_at_start(red)
    sigma = sp.diags(np.full(jac.shape[0], 10.0))
    cond = (hess + jac.T @ sigma @ jac + sp.eye(jac.shape[1])).tocsc()
    t, nnz = time_splu(cond)
    rows.append({"lever": "condensed H + J'SJ (reduced), SuperLU", "size": cond.shape[0],
                 "nnz": cond.nnz, "fill_nnz": nnz, "factor_s": t})  # fmt: skip
    t, bw = time_banded(cond, 6)
    rows.append(
        {
            "lever": "condensed H + J'SJ (reduced), banded Cholesky after RCM",
            "size": cond.shape[0],
            "nnz": cond.nnz,
            "bandwidth": bw,
            "factor_s": t,
        }
    )
    rows.append({"lever": "evaluation: jac_g + hess_lag (reduced)", "eval_s": t_j + t_h})
    return rows


COLUMNS = [
    ("lever", "lever"), ("iterations", "it"), ("time_per_iteration_s", "s/it"),
    ("solve_s", "solve [s]"), ("objective", "objective"), ("objective_rel", "rel. to ref."),
    ("status", "status"), ("max_iter", "cap"), ("size", "size"), ("nnz", "nnz"),
    ("fill_nnz", "nnz(L+U)"), ("bandwidth", "bandwidth"), ("factor_s", "factor [s]"),
    ("eval_s", "eval [s]"),
]  # fmt: skip


def fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def write(rows: list[dict], out: Path, argv: list[str], problem: str) -> None:
    """levers.csv and levers.md (with provenance)."""
    import provenance

    out.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with (out / "levers.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    lines = [f"# Speed levers on {problem} (issue #14)", ""]
    lines += ["| " + " | ".join(c[1] for c in COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(fmt(r.get(c[0])) for c in COLUMNS) + " |" for r in rows]
    (out / "levers.md").write_text("\n".join(lines) + "\n")
    for name in ("levers.csv", "levers.md"):
        provenance.stamp(out / name, __file__, argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="problems/g1_squat_opencap.yaml")
    ap.add_argument("--coarse", type=int, default=4, help="coarse grid: every k-th sample")
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), help="names of VARIANTS")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench"))
    a = ap.parse_args(argv)
    problem = load_problem(ROOT / a.problem)
    robot = load_robot(problem.robot)
    mapped, _ = prepare_input(problem, robot)
    rows: list[dict] = []
    for name in a.variants:
        form, hess, opts = VARIANTS[name]
        print(name, "...", file=sys.stderr, flush=True)
        rows.append(ipopt_row(name, problem, robot, mapped, form, hess, opts))
        write(rows, Path(a.out), argv, problem.name)
    rows.append(coarse_to_fine_row(problem, robot, mapped, a.coarse))
    ref = rows[0]["objective"]
    for r in rows:
        r["objective_rel"] = (r["objective"] - ref) / abs(ref)
    rows += floor_rows(problem, robot, mapped)
    write(rows, Path(a.out), argv, problem.name)
    print(f"wrote {Path(a.out) / 'levers.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
