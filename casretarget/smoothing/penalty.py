"""The paper's penalty problem, solved to within tolerance: L-BFGS and Levenberg-Marquardt.

``phi(w) = sf f(w) + sum_k lambda_k sum_rows h_r(w)^2`` on the variables of the reduced NLP
``w = [vec(C), base_1 .. base_NT, (c_t,) feet]`` (``q_t = B_t C`` substituted, as for the
interior point), over every constraint row of the built
:class:`~casretarget.smoothing.nlp.RetargetingNLP`, the same rows as Ipopt's:

* ``h_r = psi(x_up) - psi(x_lo)``, ``x`` the excess of the row over its band tightened by
  ``shrink`` (default 2 %) of its tolerance, in units of the row's tolerance ``s_r`` (half
  the band if both bounds are finite, else the finite bound's magnitude: ``sin^2`` of the
  tilt tolerance, the squared slip radius, the CoM margin), so one lambda per kind means the
  same for every kind. ``psi = max(x, 0)`` (the paper's squared hinge; ``penalty``) or its
  smoothing ``(x + sqrt(x^2 + eps^2)) / 2`` (``smoothing`` = eps; ``penalty-gn``: 0.5).
  The tightening lets a penalty solution (violation ~ multiplier / lambda, never exactly
  zero) end strictly inside the problem's own band.
* Equality rows (the tie ``c_t = com(q_t)`` of a lifted CoM): ``(r / s)^2``, and
  every accepted point projected onto them (:data:`TIE_SCALE`).
* ``sf = 1 / f(w_0)``: the objective in units of its value at the start (the least-squares
  fit), so that lambda = 1 weighs one tolerance unit squared like the whole fit.
* Continuation: minimise, then multiply lambda by ``growth`` on every kind still outside its
  (original) band, warm-start, repeat until every kind is inside and the last minimisation
  is stationary, or ``max_rounds`` (reported in ``SolveResult.options['penalty']``).
* Joint limits are box bounds on C (active sets and projected steps), so they hold exactly
  at all times (convex hull of the B-spline).

Derivatives: the rows and their Jacobian from the per-sample SX blocks
(:class:`~casretarget.smoothing.numeric.NumericRows`), the objective from its constant
Hessian (it is quadratic).

Solvers: :func:`solve_penalty` (``penalty``: L-BFGS, the paper's quasi-Newton, with the
Gauss-Newton matrix of :class:`NewtonSteps` as its initial inverse Hessian,
:mod:`casretarget.smoothing.lbfgs`; ``precondition: none``: scipy's L-BFGS-B) and
:func:`solve_penalty_gn` (``penalty-gn``: Levenberg-Marquardt on phi with the exact Hessian:
each row's Gauss-Newton term ``2 lambda (dh/dg)^2 J^T J``, its second derivative and its
curvature ``2 lambda h dh/dg Hess g``, in the interior point's condensed per-sample form,
factorised by dense fronts in time order).

Why not plain Gauss-Newton: measured on the demo with the earlier Gauss-Newton form
(``T^T H_f T + 2 lambda J^T J`` on the lifted variables, SuperLU), 15 rounds x 40 iterations
in 95 s ended 0.003 tolerance units outside: at lambda ~ 1e12 the dropped term
``2 lambda h Hess g`` (multiplier x curvature) is as large as the kept ones, so the steps
stall. Why fronts and not CHOLMOD: ``scikit-sparse`` does not build here (no
``cholmod.h``); the time-ordered fronts factorise the G1 squat's matrix in 0.018 s against
0.22 s for CHOLMOD via cholespy (:mod:`casretarget.smoothing.interior`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pandas as pd
import scipy.sparse as sp
from scipy.optimize import minimize

from casretarget.base import progress
from casretarget.base.errors import SolverError, unknown_name
from casretarget.base.pool import one_blas_thread
from casretarget.smoothing import lbfgs
from casretarget.smoothing.condensed import quadratic
from casretarget.smoothing.nlp import RetargetingNLP
from casretarget.smoothing.result import SolveResult

# Rows bounding a square (squared slip, sin^2 of the tilt) are penalised as they are. Their
# square root (the distance itself) was tried: its curvature is unbounded where a slip is near
# zero, which no quadratic model sees coming; measured on the demo with smoothing 0.5: 600
# iterations not stationary with it, 90 without.
# Scale of a row whose only finite bound is 0 (e.g. a ZMP margin of 0) [residual units].
ZERO_BOUND_SCALE = {"com_support": 0.01, "zmp_support": 0.01}
# Equality rows (the tie c_t = com(q_t) of a lifted CoM): every point the solvers accept is
# projected onto them (PenaltyProblem.project), so they hold exactly; their penalty
# lambda (r / TIE_SCALE)^2, with lambda = TIE_LAMBDA, only shapes the step so that it moves
# c_t with the kinematics. Measured on the demo (lambda0 1e-2): a plain penalty on the tie
# with scale 1e-5 m never became stationary (600 iterations); scale 1e-3 m, 90 iterations
# but the tie met to 1 mm only (4e-3 rad from Ipopt's optimum with every other row
# inactive); projected, tie lambda 0.01 / 1 / 100: 518 (not within tolerance) / 62 / 181.
TIE_SCALE = 1e-3  # [m]
TIE_LAMBDA = 1.0
TIE_BAND = 1e-6  # half band of an equality row [m]
HELD = 1e12  # diagonal weight that freezes a variable held at its box bound
LBFGS_MAX_ITER = 500  # default inner cap per round of ``penalty`` (L-BFGS-B)
DEFAULTS = {
    # Initial weight of one tolerance unit squared (objective scaled to 1 at the start),
    # every kind but the ties (TIE_LAMBDA); penalty-gn: 1e-4 (PenaltyGNOptions, measured).
    "lambda0": 0.01,
    "lambda": {},  # per-kind initial weights overriding lambda0
    "growth": 10.0,  # lambda factor per round on the kinds still outside tolerance
    "max_rounds": 15,
    "shrink": 0.02,  # band tightening [tolerance units]
    # Width of the smoothed hinge [tolerance units]; 0: max(x, 0), the paper's. penalty-gn
    # uses 0.5 (PenaltyGNOptions): measured on the demo (lambda0 0.01, growth 10), Newton on
    # the exact hinge never became stationary (15 rounds x 40 iterations, 97 s: every step
    # moves rows across their bound, where the curvature jumps by lambda / s^2); with 0.2,
    # 0.5, 1.0: 102, 90, 104 iterations (13.5, 10.7, 13.2 s), stationary and within
    # tolerance, objective 0.00274 (0.5) against the interior point's 0.00254.
    "smoothing": 0.0,
    # Cap on inner iterations per round (reported per round in ``converged``); the result
    # succeeds only if its last round is stationary. penalty-gn: 80 (PenaltyGNOptions).
    "max_iter": 80,
    "memory": 20,  # L-BFGS pairs
    # Stationary: relative decrease of phi (L-BFGS-B) or Newton decrement relative to phi
    # (penalty-gn) below ftol, or projected-gradient norm (inf) below gtol.
    "ftol": 1e-7,
    "gtol": 1e-8,
    # Augmented Lagrangian (see PenaltyOptions.multipliers): "yes" | "no".
    "multipliers": "no",
    # L-BFGS's initial inverse Hessian (``penalty``): "gauss-newton" (the factorised
    # penalty Newton matrix of NewtonSteps, refreshed every ``refresh`` iterations) | "none"
    # (scipy's L-BFGS-B, scalar H_0). See casretarget.smoothing.lbfgs for the measurements.
    "precondition": "gauss-newton",
    "refresh": 10,
    "damping": 1e-8,  # Marquardt damping of the preconditioner (relative to its diagonal)
}
PRECONDITIONERS = ["gauss-newton", "none"]


@dataclass
class PenaltyState:
    """Everything evaluated at one point ``w``.

    Attributes:
        phi: Penalty objective (scaled objective plus penalties).
        f: Objective of the NLP (unscaled).
        grad: Gradient of phi w.r.t. w, or None.
        viol: Per-row violation of the original band [tolerance units] (>= 0).
        h: Per-row hinge of the tightened band divided by the scale (signed).
        jac: Constraint Jacobian (CSR, fixed pattern), or None.
        d1: dh/dg per row.
        d2: d^2h/dg^2 per row.
    """

    phi: float
    f: float
    grad: np.ndarray | None
    viol: np.ndarray
    h: np.ndarray
    jac: sp.csr_matrix | None = None
    d1: np.ndarray | None = None
    d2: np.ndarray | None = None


class PenaltyProblem:
    """The squared-hinge problem of a reduced-formulation NLP.

    Args:
        nlp: Built with ``formulation="reduced"``.
        shrink: Band tightening [tolerance units].
        smoothing: Hinge smoothing width [tolerance units] (0: the paper's hinge).
        compile_blocks: Evaluate the per-sample blocks as compiled C.
    """

    def __init__(
        self,
        nlp: RetargetingNLP,
        shrink: float = 0.02,
        smoothing: float = 0.0,
        compile_blocks: bool = True,
    ) -> None:
        from casretarget.smoothing.numeric import NumericRows

        if nlp.formulation != "reduced":
            raise SolverError("the penalty solvers need solver.options.formulation: reduced")
        self.nlp, self.shrink, self.smoothing = nlp, shrink, smoothing
        self.rows = NumericRows(nlp, compile_blocks)  # f, g, J from the compiled blocks
        self.f_fun = ca.Function("objective", [nlp.w], [nlp.f])
        self.hf, self.gf0, self.f0 = self.rows.hf, self.rows.gf0, self.rows.f0
        self._rows()
        lay = nlp.layout
        self._com = None
        self._tie_col: np.ndarray | None = None
        if lay.lifted_com:
            self._com = self.rows.fmap
            self._com_idx = lay.sample_index(
                np.arange(nlp.n_frames)[:, None], lay.com_offset + np.arange(3)[None, :]
            ).ravel()
        self.zlo, self.zhi = np.asarray(nlp.lbw, float), np.asarray(nlp.ubw, float)
        self.sf = 1.0 / max(abs(self.objective(self.start())), 1e-12)
        self.lam_row = np.ones(len(self.lb))
        self.lam_first: np.ndarray | None = None
        self.eps_row = np.full(len(self.lb), smoothing)
        # Multiplier shifts [tolerance units] of the upper and lower hinges (augmented
        # Lagrangian, :meth:`update_shifts`); zero: the plain penalty.
        self.shift_up = np.zeros(len(self.lb))
        self.shift_lo = np.zeros(len(self.lb))

    def _rows(self) -> None:
        """Kinds, original and tightened bands, scales."""
        nlp = self.nlp
        m = int(nlp.g.numel())
        self.kinds = sorted({b.kind for b in nlp.blocks})
        self.row_kind = np.zeros(m, int)
        for b in nlp.blocks:
            self.row_kind[b.start : b.stop] = self.kinds.index(b.kind)
        lb0, ub0 = np.array(nlp.lbg, float), np.array(nlp.ubg, float)
        eq = np.isfinite(lb0) & (lb0 == ub0)
        self.eq, self.mid = eq, np.where(eq, lb0, 0.0)  # equality rows: see TIE_SCALE
        self._eq_rows = np.flatnonzero(eq)
        self.equality_kinds = {self.kinds[k] for k in np.unique(self.row_kind[eq])}
        lb0[eq] -= TIE_BAND
        ub0[eq] += TIE_BAND
        kind_of = np.array(self.kinds)[self.row_kind]
        self.lb0, self.ub0 = lb0, ub0
        self.scale = row_scales(lb0, ub0, list(kind_of))
        self.scale[eq] = TIE_SCALE
        self.lb = lb0 + self.shrink * self.scale
        self.ub = ub0 - self.shrink * self.scale

    def start(self) -> np.ndarray:
        """The NLP's start point inside the box, its lifted CoM on the kinematics."""
        return self.project(np.clip(np.asarray(self.nlp.w0, float), self.zlo, self.zhi))

    def project(self, w: np.ndarray) -> np.ndarray:
        """``w`` with each lifted CoM ``c_t`` set to ``com(base_t, q_t)``: the tie rows hold
        exactly at every point the solvers accept (a no-op without a lifted CoM)."""
        if self._com is None:
            return w
        nt = self.nlp.n_frames
        com = self._com(*self.nlp.frame_inputs(w))[1]
        out = w.copy()
        out[self._com_idx] = np.asarray(com).reshape(3, nt, order="F").T.ravel()
        return out

    def objective(self, w: np.ndarray) -> float:
        """The NLP's objective (quadratic: ``f0 + gf0 . w + w H w / 2``)."""
        return float(self.f0 + self.gf0 @ w + 0.5 * w @ (self.hf @ w))

    def reduced_gradient(self, st: PenaltyState) -> np.ndarray:
        """Gradient of ``phi(project(w))`` at a projected ``w``: the lifted CoM's part
        carried to the variables it is a function of through the tie rows' Jacobian
        ``[d com / dx, -I]`` (zero on the CoM itself)."""
        assert st.grad is not None and st.jac is not None
        if self._com is None:
            return st.grad
        jeq = st.jac[self._eq_rows]
        if self._tie_col is None:
            jt = jeq.tocoo()
            neg = np.isin(jt.col, self._com_idx) & (jt.data < 0)
            self._tie_col = np.empty(len(self._eq_rows), int)
            self._tie_col[jt.row[neg]] = jt.col[neg]
        return st.grad + jeq.T @ st.grad[self._tie_col]

    def update_shifts(self, w: np.ndarray, lam_next: np.ndarray) -> None:
        """Powell-Hestenes-Rockafellar multiplier step at ``w``: each hinge's multiplier
        ``y = 2 lambda max(x + shift, 0)`` kept as the shift ``y / (2 lambda_next)`` of the
        next round (so the rows need not be pushed inside by an ever larger lambda)."""
        u = self.rows.g(w)
        for side, x in (
            ("up", np.where(np.isfinite(self.ub), (u - self.ub) / self.scale, -np.inf)),
            ("lo", np.where(np.isfinite(self.lb), (self.lb - u) / self.scale, -np.inf)),
        ):
            cur = getattr(self, f"shift_{side}")
            y = 2.0 * self.lam_row * np.maximum(np.where(np.isfinite(x), x, -np.inf) + cur, 0.0)
            new = np.where(self.eq, 0.0, y / (2.0 * np.maximum(lam_next, 1e-300)))
            setattr(self, f"shift_{side}", new)

    def set_lambda(self, lam: dict) -> None:
        """Per-kind weights [1 / tolerance unit^2] onto the rows, and the smoothing width
        per row: ``smoothing sqrt(lambda_first / lambda)``, so that the pull of a row inside
        its band (``lambda psi^2 ~ lambda eps^4 / (16 x^2)``) fades as lambda grows.
        Measured on g1_squat_opencap with a fixed width 0.5: the tilt ended at 0.02 deg of
        its 0.5 deg tolerance and the tracking RMSE at 6.6 deg (Ipopt: 4.1 deg)."""
        self.lam_row = np.array([lam[k] for k in self.kinds])[self.row_kind]
        if self.lam_first is None:
            self.lam_first = self.lam_row.copy()
        self.eps_row = self.smoothing * np.sqrt(self.lam_first / np.maximum(self.lam_row, 1e-300))

    def residuals(self, g: np.ndarray):
        """(h, violation of the original band, dh/dg, d^2h/dg^2) from the rows.

        ``h = psi(x_up) - psi(x_lo)`` with ``x`` the excess over the tightened band in
        tolerance units and ``psi(x) = (x + sqrt(x^2 + eps^2)) / 2`` (``max(x, 0)`` for
        eps = 0, the paper's hinge; smoothed over ``eps = self.smoothing`` units).
        """
        u = g
        eps2 = self.eps_row**2
        x_up = np.where(np.isfinite(self.ub), (u - self.ub) / self.scale + self.shift_up, -np.inf)
        x_lo = np.where(np.isfinite(self.lb), (self.lb - u) / self.scale + self.shift_lo, -np.inf)
        h = np.zeros(len(u))
        d1 = np.zeros(len(u))
        d2 = np.zeros(len(u))
        for x, sign in ((x_up, 1.0), (x_lo, -1.0)):
            fin = np.isfinite(x)
            xf = np.where(fin, x, 0.0)
            r = np.sqrt(xf**2 + eps2)
            psi = np.where(fin, 0.5 * (xf + r), 0.0)
            sharp = eps2 == 0.0  # the exact hinge (no division by r = 0)
            r = np.where(sharp, 1.0, r)
            psi = np.where(sharp, np.maximum(xf, 0.0) * fin, psi)
            dpsi = np.where(fin, np.where(sharp, 1.0 * (xf > 0), 0.5 * (1.0 + xf / r)), 0.0)
            ddpsi = np.where(fin & ~sharp, 0.5 * eps2 / r**3, 0.0)
            h += sign * psi
            d1 += dpsi / self.scale  # dh/du (both sides: d x_lo / du = -1/s)
            d2 += sign * ddpsi / self.scale**2
        eq = self.eq
        h[eq] = (u[eq] - self.mid[eq]) / self.scale[eq]
        d1[eq], d2[eq] = 1.0 / self.scale[eq], 0.0
        viol = (np.maximum(u - self.ub0, 0.0) + np.maximum(self.lb0 - u, 0.0)) / self.scale
        return h, viol, d1, d2

    def evaluate(self, w: np.ndarray, derivatives: bool = True) -> PenaltyState:
        """phi and (optionally) its gradient and the rows' Jacobian at w."""
        h, viol, d1, d2 = self.residuals(self.rows.g(w))
        f = self.objective(w)
        phi = self.sf * f + float(np.dot(self.lam_row, h**2))
        if not derivatives:
            return PenaltyState(phi, f, None, viol, h)
        jac = self.rows.jacobian(w)  # a fixed pattern (explicit zeros kept)
        grad = self.sf * (self.hf @ w + self.gf0) + jac.T @ self.row_weight(h, d1)
        return PenaltyState(phi, f, grad, viol, h, jac, d1, d2)

    def row_weight(self, h: np.ndarray, d1: np.ndarray) -> np.ndarray:
        """d phi / d g_r: ``2 lambda h dh/dg`` (the rows' multipliers)."""
        return 2.0 * self.lam_row * h * d1

    def curvature_weight(self, st: PenaltyState) -> np.ndarray:
        """Weight of each row in ``J^T S J``: ``2 lambda (dh/dg^2 + h d^2h/dg^2)``. The
        second part (on square-root rows, and of the smoothing) is not small far from the
        band: measured at the demo's start (slip 64 tolerance units outside), without it the
        model's curvature along a random direction was 1.5x phi's."""
        assert st.d1 is not None and st.d2 is not None
        return 2.0 * self.lam_row * (st.d1**2 + st.h * st.d2)

    def kind_violation(self, viol: np.ndarray) -> dict:
        """Max violation of the original band per kind [tolerance units]."""
        m = np.zeros(len(self.kinds))
        np.maximum.at(m, self.row_kind, viol)
        return {k: float(m[i]) for i, k in enumerate(self.kinds)}

    def held(self, w: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """Variables at a box bound whose gradient points out of the box."""
        return ((w <= self.zlo) & (grad > 0)) | ((w >= self.zhi) & (grad < 0))

    def projected_gradient(self, w: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """Gradient with the held components (:meth:`held`) zeroed."""
        return np.where(self.held(w, grad), 0.0, grad)


def row_scales(lb: np.ndarray, ub: np.ndarray, kinds: list[str]) -> np.ndarray:
    """Tolerance of each row: half-band, else the finite bound's magnitude [residual units]."""
    both = np.isfinite(lb) & np.isfinite(ub)
    one = np.where(np.isfinite(ub), np.abs(ub), np.abs(lb))
    s = np.where(both, (ub - lb) / 2, one)
    zero = ~(s > 0) | ~np.isfinite(s)
    if zero.any():
        s[zero] = [ZERO_BOUND_SCALE.get(kinds[i], 1.0) for i in np.flatnonzero(zero)]
    return s


def _problem(nlp: RetargetingNLP, options: dict | None) -> PenaltyProblem:
    o = {**DEFAULTS, **(options or {})}
    return PenaltyProblem(nlp, float(o["shrink"]), float(o["smoothing"]))


def _options(options: dict | None, kinds: list[str]) -> tuple[dict, dict]:
    opts = {**DEFAULTS, **(options or {})}
    bad = set(opts) - set(DEFAULTS)
    if bad:
        raise SolverError(unknown_name("penalty option", sorted(bad)[0], DEFAULTS))
    lam_cfg = dict(opts["lambda"] or {})
    unknown = set(lam_cfg) - set(kinds)
    if unknown:
        raise SolverError(unknown_name("penalty.lambda kind", sorted(unknown)[0], kinds))
    lam = {k: float(lam_cfg.get(k, opts["lambda0"])) for k in kinds}
    return opts, lam


def _initial_lambda(prob: PenaltyProblem, opts: dict, lam: dict) -> dict:
    """The equality kinds (ties) at :data:`TIE_LAMBDA` unless given."""
    given = set(opts["lambda"] or {})
    return {k: (TIE_LAMBDA if k in prob.equality_kinds and k not in given else v)
            for k, v in lam.items()}  # fmt: skip


def _yes_no(value, key: str) -> bool:
    if value in (True, "yes"):
        return True
    if value in (False, "no"):
        return False
    raise SolverError(unknown_name(f"penalty option {key}", str(value), ["yes", "no"]))


def continuation(prob: PenaltyProblem, z0: np.ndarray, opts: dict, lam: dict, inner) -> tuple:
    """Rounds of ``inner(prob, z, round) -> (z, iterations, converged)`` with growing lambda.

    Returns:
        ``(z, info)`` with info ``rounds``, ``lambda_final``, ``iterations`` (per round),
        ``converged`` (per round), ``within_tolerance``, ``max_violation`` (per kind).
    """
    multipliers = _yes_no(opts.get("multipliers", "no"), "multipliers")
    z = z0
    info: dict = {"rounds": 0, "iterations": [], "converged": [], "lambda": [], "max_violation": {}}
    for rnd in range(int(opts["max_rounds"])):
        prob.set_lambda(lam)
        info["lambda"].append(dict(lam))
        z, nit, conv = inner(prob, z, rnd)
        info["rounds"] = rnd + 1
        info["iterations"].append(int(nit))
        info["converged"].append(bool(conv))
        kv = prob.kind_violation(prob.evaluate(z, derivatives=False).viol)
        info["max_violation"] = kv
        outside = [k for k, v in kv.items() if v > 0]
        progress.advance(f"round {rnd}: {len(outside)} kinds outside tolerance")
        if not outside and conv:
            break
        prev = info.get("_prev", {})
        for k in outside:  # with multipliers: only where the violation fell too slowly
            if not multipliers or kv[k] > 0.25 * prev.get(k, np.inf):
                lam[k] *= opts["growth"]
        info["_prev"] = kv
        if multipliers:
            prob.update_shifts(z, np.array([lam[k] for k in prob.kinds])[prob.row_kind])
    info["lambda_final"] = dict(lam)
    info["within_tolerance"] = all(v <= 0 for v in info["max_violation"].values())
    return z, info


HISTORY = ["iter", "objective", "inf_pr", "penalty", "round"]


def _result(name, prob, z, info, hist, opts, setup, dt) -> SolveResult:
    ok = info["within_tolerance"] and info["converged"][-1]
    status = (
        "within_tolerance"
        if ok
        else ("max_rounds" if not info["within_tolerance"] else "not_stationary")
    )
    info = {k: v for k, v in info.items() if k not in ("lambda", "_prev")}
    return SolveResult(
        name, z, status, bool(ok), int(sum(info["iterations"])), dt,
        pd.DataFrame(hist, columns=HISTORY), {**opts, "penalty": info}, setup,
    )  # fmt: skip


def _log(hist: list, st: PenaltyState, rnd: int) -> None:
    hist.append((len(hist), st.f, float(st.viol.max(initial=0.0)), st.phi, rnd))


@one_blas_thread
def solve_penalty(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    """The paper's method: squared-hinge penalty minimised by L-BFGS, with continuation.

    Args:
        nlp: The built problem (reduced formulation).
        options: See :data:`DEFAULTS` (``lambda0``, ``lambda`` per kind, ``growth``,
            ``max_rounds``, ``shrink``, ``max_iter`` per round, ``memory``, ``ftol``, ``gtol``,
            ``precondition``, ``refresh``).
    """
    t_setup = time.perf_counter()
    prob = _problem(nlp, options)
    # L-BFGS needs many more (cheap) iterations per round than Newton.
    opts, lam = _options({"max_iter": LBFGS_MAX_ITER, **(options or {})}, prob.kinds)
    lam = _initial_lambda(prob, opts, lam)
    hist: list = []
    if opts["precondition"] not in PRECONDITIONERS:
        raise SolverError(
            unknown_name("penalty option precondition", str(opts["precondition"]), PRECONDITIONERS)
        )
    if opts["precondition"] == "none":
        inner = _lbfgsb_round(opts, hist)
    else:
        inner = _preconditioned_round(NewtonSteps(prob), opts, hist)
    t0 = time.perf_counter()
    z, info = continuation(prob, prob.start(), opts, lam, inner)
    return _result("penalty", prob, z, info, hist, opts, t0 - t_setup, time.perf_counter() - t0)


def _lbfgsb_round(opts: dict, hist: list):
    """One round by scipy's L-BFGS-B (``precondition: none``; its scalar ``H_0``)."""

    def inner(p: PenaltyProblem, z: np.ndarray, rnd: int):
        last: dict = {}

        def fun(x):  # phi on the tie (lifted CoM projected)
            last["st"] = st = p.evaluate(p.project(x))
            return st.phi, p.reduced_gradient(st)

        res = minimize(
            fun, z, jac=True, method="L-BFGS-B", bounds=list(zip(p.zlo, p.zhi, strict=True)),
            callback=lambda x: _log(hist, last["st"], rnd),
            options={"maxiter": int(opts["max_iter"]), "maxcor": int(opts["memory"]),
                     "ftol": opts["ftol"], "gtol": opts["gtol"],
                     "maxfun": 5 * int(opts["max_iter"])},
        )  # fmt: skip
        return p.project(res.x), res.nit, res.nit < int(opts["max_iter"])

    return inner


class _Phi:
    """A :class:`PenaltyProblem` as :class:`casretarget.smoothing.lbfgs.Problem` (the last
    state kept for the history)."""

    def __init__(self, prob: PenaltyProblem) -> None:
        self.prob, self.zlo, self.zhi = prob, prob.zlo, prob.zhi
        self.last: PenaltyState | None = None

    def value_gradient(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        self.last = st = self.prob.evaluate(z)
        return st.phi, self.prob.reduced_gradient(st)

    def value(self, z: np.ndarray) -> float:
        return self.prob.evaluate(z, derivatives=False).phi

    def project(self, z: np.ndarray) -> np.ndarray:
        return self.prob.project(z)


def _preconditioned_round(steps: NewtonSteps, opts: dict, hist: list):
    """One round by L-BFGS with the Gauss-Newton preconditioner (:mod:`~.lbfgs`)."""
    phi = _Phi(steps.prob)

    def refresh(z: np.ndarray, held: np.ndarray, mu: float):
        # the state at z is the last one evaluated (the start or the accepted trial, with
        # its Jacobian): not evaluated again for the matrix
        return steps.preconditioner(z, held, mu, phi.last)

    def inner(p: PenaltyProblem, z: np.ndarray, rnd: int):
        def log(it: int) -> None:
            assert phi.last is not None
            _log(hist, phi.last, rnd)

        r = lbfgs.minimise(phi, z, refresh, opts, log)
        return p.project(r.z), r.iterations, r.stationary

    return inner


class NewtonSteps:
    """Damped Newton steps on phi in the interior point's condensed, time-ordered form.

    The matrix is ``sf H_f + sum_r y_r Hess g_r + J^T diag(sig) J`` with ``y = d phi / d g``
    (the exact curvature of the active hinges) and ``sig`` their Gauss-Newton weights, plus
    :data:`HELD` on the variables held at a box bound; it is damped by Marquardt's
    ``mu diag(K)`` (Levenberg-Marquardt) and shifted like Ipopt's Hessian (``delta I``) when
    still not positive definite.
    """

    def __init__(self, prob: PenaltyProblem, compile_blocks: bool = True) -> None:
        from casretarget.smoothing.condensed import CondensedAssembly
        from casretarget.smoothing.interior import CondensedFactor, elimination_order

        nlp = prob.nlp
        perm, groups, arms = elimination_order(nlp)
        m = int(nlp.g.numel())
        self.asm = CondensedAssembly(
            nlp, perm, prob.sf, np.ones(m), False, compile_blocks, prob.rows
        )
        self.factor = CondensedFactor(perm, groups, compile_blocks, arms)
        self.prob, self.perm = prob, perm
        self.n_factor = 0
        self.diag_pos: np.ndarray | None = None
        self.mu = 1e-8  # Marquardt damping, carried from round to round

    def matrix(self, w: np.ndarray, st: PenaltyState, held: np.ndarray) -> sp.csc_matrix:
        """The undamped matrix in the elimination order."""
        p = self.prob
        assert st.d1 is not None and st.jac is not None
        y = p.row_weight(st.h, st.d1)
        sig = p.curvature_weight(st)
        k = self.asm.matrix(w, y, st.jac, sig, HELD * held)
        k.sort_indices()
        if self.diag_pos is None:
            cols = np.repeat(np.arange(k.shape[0]), np.diff(k.indptr))
            self.diag_pos = np.flatnonzero(k.indices == cols)
            if len(self.diag_pos) != k.shape[0]:
                raise SolverError("penalty-gn: the Newton matrix lacks diagonal entries")
        return k

    def factorise(self, k: sp.csc_matrix, mu: float) -> bool:
        """Factorise ``K + mu diag(K)``; False when that is not positive definite."""
        d = k.data[self.diag_pos].copy()
        kd = k.copy()
        kd.data[self.diag_pos] = d + mu * np.maximum(d, 1e-8 * max(d.max(), 1.0))
        self.n_factor += 1
        return bool(self.factor.factor(kd, 0.0))

    def solve(self, k: sp.csc_matrix, mu: float, rhs: np.ndarray) -> np.ndarray | None:
        """``(K + mu diag(K))^{-1} rhs``, or None when that is not positive definite."""
        if not self.factorise(k, mu):
            return None
        return self.factor.solve(rhs)

    def preconditioner(
        self, w: np.ndarray, held: np.ndarray, mu: float, st: PenaltyState | None = None
    ):
        """``v -> (K + mu diag(K))^{-1} v`` at ``w`` (the variables ``held`` frozen), ``mu``
        raised x10 until that is positive definite: the initial inverse Hessian of the
        preconditioned L-BFGS. ``st``: the state at ``w`` if the caller has it (with its
        Jacobian), else evaluated."""
        if st is None or st.jac is None:
            st = self.prob.evaluate(w)
        k = self.matrix(w, st, held)
        while not self.factorise(k, mu):
            mu = max(10.0 * mu, 1e-8)
            if mu > 1e6:
                raise SolverError("penalty: no positive definite preconditioner (mu > 1e6)")
        return lambda v: self.factor.solve(v, refine=0)


def newton_round(steps: NewtonSteps, z: np.ndarray, opts: dict, log) -> tuple:
    """Levenberg-Marquardt minimisation of phi at fixed lambda, projected on the box.

    Each iteration assembles the Newton matrix once; a trial whose decrease is below a
    fraction of the quadratic model's prediction is rejected and ``mu`` grown (a
    refactorisation only). Stationary when the Newton decrement ``-grad . dz`` (undamped
    model) is below ``ftol phi`` or the projected gradient below ``gtol``.

    Returns:
        ``(z, iterations, stationary)``.
    """
    prob = steps.prob
    st = prob.evaluate(z)
    mu = min(steps.mu, 1e-2)  # a new round (new lambda) is a new problem
    for it in range(1, int(opts["max_iter"]) + 1):
        assert st.grad is not None
        held = prob.held(z, st.grad)
        pg = np.where(held, 0.0, st.grad)
        k = steps.matrix(z, st, held)
        accepted = False
        for _ in range(30):
            dz = steps.solve(k, mu, -pg)
            if dz is None:
                mu = max(10 * mu, 1e-8)
                continue
            dz[held] = 0.0
            z_new = np.clip(z + dz, prob.zlo, prob.zhi)
            step = z_new - z
            z_new = prob.project(z_new)
            sp_ = step[steps.perm]
            pred = -(pg @ step + 0.5 * quadratic(k, sp_))  # k: the lower triangle
            if pred <= opts["ftol"] * abs(st.phi) and mu <= 1e-6:  # the model: nothing left
                steps.mu = mu
                return z, it - 1, True
            trial = prob.evaluate(z_new, derivatives=False)
            rho = (st.phi - trial.phi) / pred if pred > 0 else -1.0
            if rho > 1e-4:
                accepted = True
                mu = mu / 3 if rho > 0.75 else (mu * 2 if rho < 0.25 else mu)
                mu = max(mu, 1e-10)
                break
            if abs(st.phi - trial.phi) <= 1e-14 * abs(st.phi):  # below rounding: stationary
                steps.mu = mu
                return z, it - 1, True
            mu = max(4 * mu, 1e-8)
        if not accepted:
            steps.mu = mu
            return z, it, np.abs(pg).max(initial=0.0) <= opts["gtol"]
        decrease = st.phi - trial.phi
        z = z_new
        st = prob.evaluate(z)
        log(it, st)
        assert st.grad is not None
        pgn = np.abs(prob.projected_gradient(z, st.grad)).max(initial=0.0)
        if pgn <= opts["gtol"] or (rho > 0.75 and decrease <= opts["ftol"] * abs(st.phi)):
            steps.mu = mu  # L-BFGS-B's rule: a good step that gained < ftol (relative)
            return z, it, True
    steps.mu = mu
    return z, int(opts["max_iter"]), False


@one_blas_thread
def solve_penalty_gn(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    """The same penalty problem by projected Levenberg-Marquardt steps (:class:`NewtonSteps`,
    :func:`newton_round`).

    Args:
        nlp: The built problem (reduced formulation).
        options: As :func:`solve_penalty` (``memory`` unused).
    """
    t_setup = time.perf_counter()
    prob = _problem(nlp, options)
    opts, lam = _options(options, prob.kinds)
    lam = _initial_lambda(prob, opts, lam)
    steps = NewtonSteps(prob)
    hist: list = []

    def inner(p: PenaltyProblem, z: np.ndarray, rnd: int):
        return newton_round(steps, z, opts, lambda it, st: _log(hist, st, rnd))

    t0 = time.perf_counter()
    z, info = continuation(prob, prob.start(), opts, lam, inner)
    info["factorisations"] = steps.n_factor
    return _result("penalty-gn", prob, z, info, hist, opts, t0 - t_setup, time.perf_counter() - t0)


__all__ = ["PenaltyProblem", "row_scales", "solve_penalty", "solve_penalty_gn"]
