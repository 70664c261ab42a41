"""Solvers for a built :class:`~casretarget.smoothing.nlp.RetargetingNLP`, plugged in by name.

``solve(nlp, "ipopt" | "penalty" | "unconstrained", options)``:

* ``ipopt``: CasADi ``nlpsol`` with exact Hessian, linear solver selectable
  (``linear_solver: mumps`` default; ``spral`` also ships in the casadi wheel), warm-started
  from the unconstrained least-squares fit.
* ``penalty``: the reference paper's method. ``cost + sum_k lambda_k sum(max(g - ub, 0)^2 +
  max(lb - g, 0)^2)`` over the same constraint terms (equalities as ``g^2``), minimised by
  scipy's L-BFGS-B with CasADi reverse-mode gradients on the reduced variables
  ``[C, base, feet]`` (q_t = B_t C substituted); joint limits are the box bounds.
* ``unconstrained``: the least-squares spline fit alone; the base follows the measured pelvis
  (scaled to the robot) or is held at the standing pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pandas as pd
from scipy.optimize import minimize

from casretarget.base.errors import SolverError, unknown_name
from casretarget.smoothing.nlp import RetargetingNLP

DEFAULT_LAMBDA = {
    # Per constraint kind, in the residual's own units (see casretarget.smoothing.constraints):
    "foot_height": 1e5,  # [1/m^2]: 1 mm costs 0.1
    "foot_tilt": 1e8,  # residual is sin^2(tilt)
    "foot_slip": 1e12,  # residual is a squared distance [m^2]
    "com_support": 1e5,  # [1/m^2]
    "zmp_support": 1e5,  # [1/m^2]
    "joint_velocity": 1e2,  # [s^2/rad^2]
    "static_torque": 1e-1,  # [1/(N m)^2]
    "foot_stance": 1e4,  # [1/m^2]
}


@dataclass
class SolveResult:
    """Outcome of one solve.

    Attributes:
        name: Solver name.
        w: Solution in the lifted layout of the NLP.
        status: Solver's own status string.
        success: Whether the solver reports success.
        iterations: Iteration count.
        solve_time_s: Wall time of the solve [s].
        history: Per-iteration ``iter``, ``objective``, ``inf_pr``.
        options: Options used.
        setup_time_s: Solver set-up before iterating (Ipopt: ``nlpsol`` construction;
            penalty: the penalty function and its gradient) [s].
    """

    name: str
    w: np.ndarray
    status: str
    success: bool
    iterations: int
    solve_time_s: float
    history: pd.DataFrame = field(default_factory=pd.DataFrame)
    options: dict = field(default_factory=dict)
    setup_time_s: float = 0.0


def solve_ipopt(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    """Solve with Ipopt (exact Hessian).

    Args:
        nlp: The built problem.
        options: ``linear_solver`` (mumps|spral|ma27..), ``max_iter``, ``tol``,
            ``print_level``, ``mu_strategy``, and any ``ipopt.*`` key passed through.
    """
    opts = {
        "linear_solver": "mumps",
        "max_iter": 500,
        "tol": 1e-6,
        "print_level": 0,
        "mu_strategy": "adaptive",
        **(options or {}),
    }
    hessian = opts.pop("exact_hessian", "blocks")
    if hessian not in ("blocks", "casadi"):
        raise SolverError(unknown_name("exact_hessian", hessian, ["blocks", "casadi"]))
    valid_ls = ("mumps", "spral", "ma27", "ma57", "ma77", "ma86", "ma97")
    if opts["linear_solver"] not in valid_ls:
        raise SolverError(unknown_name("linear solver", opts["linear_solver"], valid_ls))
    ipopt = {f"ipopt.{k}": v for k, v in opts.items()}
    ipopt.update({"print_time": False, "ipopt.sb": "yes"})
    if nlp.jac_g is not None and hessian == "blocks":
        ipopt["jac_g"] = nlp.jac_g
    exact = opts.get("hessian_approximation", "exact") == "exact"
    if nlp.hess_lag is not None and hessian == "blocks" and exact:
        ipopt["hess_lag"] = nlp.hess_lag
    if opts["linear_solver"] == "spral":
        ipopt.setdefault("ipopt.spral_use_gpu", "no")
    t_setup = time.perf_counter()
    try:
        solver = ca.nlpsol("retarget", "ipopt", {"x": nlp.w, "f": nlp.f, "g": nlp.g}, ipopt)
    except RuntimeError as e:
        raise SolverError(
            f"Ipopt could not be set up with options {opts}: {str(e).splitlines()[-1]}"
        ) from None
    t0 = time.perf_counter()
    setup = t0 - t_setup
    sol = solver(x0=nlp.w0, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
    dt = time.perf_counter() - t0
    st = solver.stats()
    it = st.get("iterations", {})
    hist = pd.DataFrame(
        {
            "iter": np.arange(len(it.get("obj", []))),
            "objective": it.get("obj", []),
            "inf_pr": it.get("inf_pr", []),
        }
    )
    return SolveResult(
        "ipopt",
        np.array(sol["x"]).ravel(),
        st["return_status"],
        bool(st["success"]),
        int(st.get("iter_count", len(hist) - 1)),
        dt,
        hist,
        opts,
        setup,
    )


def solve_penalty(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    """Solve the penalty problem with L-BFGS-B.

    Args:
        nlp: The built problem.
        options: ``lambda`` (dict kind -> weight, defaults :data:`DEFAULT_LAMBDA`),
            ``max_iter`` (default 3000), ``memory`` (L-BFGS pairs, default 20), ``ftol``,
            ``gtol``.
    """
    opts = {"max_iter": 3000, "memory": 20, "ftol": 1e-15, "gtol": 1e-9, **(options or {})}
    lam_cfg = {**DEFAULT_LAMBDA, **(opts.get("lambda") or {})}
    kinds = {b.kind for b in nlp.blocks if b.kind != "spline_lift"}
    bad = set(lam_cfg) - kinds - set(DEFAULT_LAMBDA)
    if bad:
        raise SolverError(unknown_name("penalty kind", sorted(bad)[0], kinds))
    lam = np.zeros(len(nlp.reduced_lbg))
    for b in nlp.blocks:
        if b.kind != "spline_lift":
            lam[b.start : b.stop] = lam_cfg.get(b.kind, 1e4)
    t_setup = time.perf_counter()
    wr = ca.MX.sym("w", nlp.reduced.size1_in(0))
    f, _, g = nlp.reduced(wr)
    big = 1e20
    lb = np.where(np.isfinite(nlp.reduced_lbg), nlp.reduced_lbg, -big)
    ub = np.where(np.isfinite(nlp.reduced_ubg), nlp.reduced_ubg, big)
    viol = ca.fmax(g - ub, 0) ** 2 + ca.fmax(lb - g, 0) ** 2
    phi = f + ca.dot(ca.DM(lam), viol)
    inf_pr = ca.mmax(ca.fmax(g - ub, 0) + ca.fmax(lb - g, 0))
    fg = ca.Function("penalty", [wr], [phi, ca.gradient(phi, wr), f, inf_pr])
    nb_nj = nlp.n_coef
    bounds = [(lo, hi) for lo, hi in zip(nlp.lbw[:nb_nj], nlp.ubw[:nb_nj], strict=True)]
    bounds += [(None, None)] * (nlp.reduced.size1_in(0) - nb_nj)
    hist = []

    def fun(x):
        v, gr, fo, ip = fg(x)
        fun.last = (float(fo), float(ip))
        return float(v), np.array(gr).ravel()

    def callback(x):
        hist.append((len(hist), *fun.last))

    x0 = np.clip(
        nlp.reduce(nlp.w0),
        [b[0] if b[0] is not None else -np.inf for b in bounds],
        [b[1] if b[1] is not None else np.inf for b in bounds],
    )
    t0 = time.perf_counter()
    setup = t0 - t_setup
    res = minimize(
        fun,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        callback=callback,
        options={
            "maxiter": opts["max_iter"],
            "maxcor": opts["memory"],
            "ftol": opts["ftol"],
            "gtol": opts["gtol"],
            "maxfun": 10 * opts["max_iter"],
        },
    )
    dt = time.perf_counter() - t0
    history = pd.DataFrame(hist, columns=["iter", "objective", "inf_pr"])
    return SolveResult(
        "penalty",
        nlp.unreduce(res.x),
        str(res.message),
        bool(res.success),
        int(res.nit),
        dt,
        history,
        {**opts, "lambda": lam_cfg},
        setup,
    )


def solve_unconstrained(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    """The baseline: least-squares spline fit; base from ``options['base']`` or held.

    Args:
        nlp: The built problem (only its initial guess is used).
        options: ``base``: (N_T, 6) base trajectory [x y z roll pitch yaw] to use (e.g. from
            the measured pelvis); default: the robot's standing base pose at every sample.
    """
    opts = dict(options or {})
    c, _, feet = nlp.unpack(nlp.w0)
    base = opts.pop("base", None)
    if base is None:
        st = nlp.robot.standing
        from scipy.spatial.transform import Rotation

        base = np.tile(
            np.r_[st[:3], Rotation.from_quat(st[3:7]).as_euler("xyz")], (nlp.n_frames, 1)
        )
    hist = pd.DataFrame(
        {
            "iter": [0],
            "objective": [float(nlp.reduced(nlp.reduce(nlp.pack(c, base, feet)))[0])],
            "inf_pr": [np.nan],
        }
    )
    return SolveResult(
        "unconstrained",
        nlp.pack(c, np.asarray(base), feet),
        "least_squares",
        True,
        1,
        0.0,
        hist,
        opts,
    )


def _penalty_lbfgs(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    from casretarget.smoothing.penalty import solve_penalty as solve_continuation

    return solve_continuation(nlp, options)


def _penalty_gn(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    from casretarget.smoothing.penalty import solve_penalty_gn

    return solve_penalty_gn(nlp, options)


# "penalty" and "penalty-gn": casretarget.smoothing.penalty (squared hinge in tolerance units
# with a lambda continuation), imported on use (it imports SolveResult from here).
SOLVERS = {
    "ipopt": solve_ipopt,
    "penalty": _penalty_lbfgs,
    "penalty-gn": _penalty_gn,
    "unconstrained": solve_unconstrained,
}


def solve(nlp: RetargetingNLP, name: str = "ipopt", options: dict | None = None) -> SolveResult:
    """Solve a built problem with the solver of that name (see :data:`SOLVERS`)."""
    if name not in SOLVERS:
        raise SolverError(unknown_name("solver", name, SOLVERS))
    return SOLVERS[name](nlp, options)
