"""A primal-dual interior-point solver that exploits the retargeting NLP's time structure.

Why a solver of our own: Ipopt spends ~82 % of its ~0.5 s per iteration in MUMPS on the
~50k-row lifted KKT (issue #14, ``results/bench/levers.md``), and no MUMPS ordering finds the
structure. Here the slacks, slack duals and bound duals are eliminated analytically, which
leaves the *condensed* Newton matrix of the reduced variables ``[vec(C), x_1 .. x_NT, feet]``

    K = W + J^T S J + S_x (+ delta I),

(W the Lagrangian Hessian, S and S_x the barrier weights of the rows and bounds), and ``K``
is factorised in a *time order* that keeps the fill local: the per-sample variables of the
samples whose first active basis function is k, then the coefficient block c_k (all joints),
k = 0 .. N_B - 1, then the feet. A sample's variables are eliminated before the coefficients
they touch, a coefficient block once no later sample touches it, so a front never holds more
than one knot interval's variables, the next three coefficient blocks, two neighbouring
samples and the feet. Per iteration on ``g1_squat_opencap`` (5,241 variables, 1.26 M
nonzeros in K), measured one at a time:

* K from per-sample blocks (:mod:`casretarget.smoothing.condensed`) 0.016 s (0.03 s before
  the compiled ``M_t`` blocks and the summing straight from their buffer), against 0.18 s
  for scipy's ``J^T S J`` plus the assembled Hessian;
* its factorisation by dense fronts (:mod:`casretarget.smoothing.frontal`) 0.018 s; SuperLU
  in the same order with diagonal pivots 0.083-0.097 s, with its own minimum-degree ordering
  0.24 s, COLAMD 0.59 s; qdldl 0.73 s; CHOLMOD (cholespy, analysis included) 0.22 s.

Where an iteration's ~75 ms go on the G1 squat (1 BLAS thread, profiled, 34 iterations):
1.2 factorisations 21 ms, K 16 ms (the compiled blocks 8), ~5 solves with the fronts 13 ms,
the Jacobian operator's ~10 products 9 ms (:class:`~.numeric.JacobianOperator`: no CSR of
the 0.9 M-nonzero Jacobian), the rest elementwise; set-up ~0.3 s per solve (K's pattern
0.15 s). Main before issue #14's speed-s11 branch: ~105 ms and ~0.45 s.

A failed Cholesky (or a negative SuperLU pivot) means K is not positive definite: the
Hessian is then shifted like Ipopt's (``delta I``). Equality rows (the tie of the lifted CoM)
enter with ``S = 1 / delta_c`` (the quasi-definite form of the augmented system).
Globalisation: Ipopt's filter line search with a second-order correction; barrier update:
Mehrotra's predictor (safeguarded while the rows are infeasible) or Ipopt's monotone rule
(Wachter & Biegler 2006, sec. 2-3).

The problem's derivatives come from the NLP built with ``formulation="reduced"``
(:func:`casretarget.smoothing.nlp.build_nlp`): the same constraint rows, objective and bounds
as Ipopt's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from casretarget.base import progress
from casretarget.base.errors import SolverError
from casretarget.base.pool import one_blas_thread
from casretarget.config.solver_options import InteriorPointOptions
from casretarget.smoothing.result import SolveResult

__all__ = [
    "InteriorPointSettings",
    "elimination_order",
    "solve_interior_point",
    "time_groups",
    "time_order",
]

_OPTIONS = InteriorPointOptions()  # the problem options' defaults


@dataclass(frozen=True)
class InteriorPointSettings:
    """Settings of :func:`solve_interior_point` (Ipopt's names and defaults where they exist).

    Attributes:
        tol: Convergence tolerance of the scaled optimality error.
        max_iter: Iteration limit.
        mu_init: Initial barrier parameter.
        kappa_eps: Barrier subproblem solved when its error <= kappa_eps * mu.
        kappa_mu, theta_mu: mu <- max(tol / 10, min(kappa_mu mu, mu^theta_mu)).
        tau_min: Fraction-to-the-boundary, tau = max(tau_min, 1 - mu).
        bound_push: Initial relative distance of x and s from their bounds.
        delta_c: Regularisation of the equality rows.
        obj_scaling_max_gradient: Rows without a two-sided tolerance band scaled so that their
            gradient at the start is at most this (Ipopt's gradient-based scaling).
        mu_strategy: ``adaptive`` (Mehrotra's predictor, the barrier parameter from an
            affine-scaling step on the same factorisation) or ``monotone`` (Fiacco-McCormick,
            Ipopt's update).
        hessian: ``exact`` or ``convexified`` (each sample's Lagrangian Hessian block
            projected onto the PSD cone: one factorisation per iteration).
        factorisation: ``fronts`` (dense fronts per knot interval,
            :mod:`casretarget.smoothing.frontal`) or ``superlu`` (same order).
        compile: ``yes`` (the per-sample blocks as C, compiled once per robot and terms and
            kept on disk; interpreted when no C compiler is found) or ``no``.
        acceptable_iter: Stop as ``Solved_To_Acceptable_Level`` (Ipopt's status) after this
            many consecutive iterations with the rows feasible to
            ``acceptable_constr_viol_tol`` [scaled rows: half tolerance bands], the barrier
            at ``tol`` or below and the objective changing by at most
            ``acceptable_obj_change_tol`` relative; 0: off. Measured on the three shipped
            squats: the last 4-9 iterations (8-21 %) only reduced the dual infeasibility of
            a few base variables (alpha cut by the fraction to the boundary), the objective
            already within 5e-7 relative of its final value. ``acceptable_obj_change_tol``
            1e-6 -> 1e-5 (shipped settings of issue #16): G1 squat 37 -> 32 iterations, demo
            24 -> 23, TALOS 34 -> 31, full trial 39 -> 37, objectives within 1.3e-6 relative
            of the full-tolerance solve (the issue's "same answer": 1e-3). 1e-5 -> 3e-5
            (session 16), the 13 shipped problems (one solve each): 416 iterations against
            424, none more (full trial 38 -> 37, G1 32 -> 31, jvrc1 37 -> 35, TALOS markers
            35 -> 34, ...), objectives within 7.6e-6 relative (full trial; the others 2.2e-6).
        acceptable_obj_change_tol: See ``acceptable_iter``.
        acceptable_constr_viol_tol: See ``acceptable_iter``.
    """

    # The options a problem file may set take their defaults from the one declaration of
    # them (config.solver_options.InteriorPointOptions); the rest are the algorithm's own.
    tol: float = _OPTIONS.tol
    max_iter: int = _OPTIONS.max_iter
    mu_init: float = _OPTIONS.mu_init
    kappa_eps: float = 10.0
    kappa_mu: float = 0.2
    theta_mu: float = 1.5
    tau_min: float = 0.99
    bound_push: float = 1e-2
    delta_c: float = 1e-9
    obj_scaling_max_gradient: float = 100.0
    mu_strategy: str = _OPTIONS.mu_strategy
    hessian: str = "exact"
    factorisation: str = _OPTIONS.factorisation
    compile: str = _OPTIONS.compile
    acceptable_iter: int = _OPTIONS.acceptable_iter
    acceptable_obj_change_tol: float = _OPTIONS.acceptable_obj_change_tol
    acceptable_constr_viol_tol: float = _OPTIONS.acceptable_constr_viol_tol
    correctors: int = _OPTIONS.correctors


def _acceptable(history: list, mu: float, cfg: InteriorPointSettings) -> bool:
    """The last ``acceptable_iter`` iterations met the acceptable level (see the settings)."""
    n = cfg.acceptable_iter
    if n <= 0 or len(history) <= n or mu > cfg.tol:
        return False
    recent = history[-n - 1 :]  # (k, f, inf_pr, ...) rows
    return all(
        cur[2] <= cfg.acceptable_constr_viol_tol
        and abs(cur[1] - prev[1]) <= cfg.acceptable_obj_change_tol * abs(cur[1])
        for prev, cur in zip(recent[:-1], recent[1:], strict=True)
    )


def time_order(nlp) -> np.ndarray:
    """Elimination order of the reduced variables (see the module docstring).

    Args:
        nlp: A :class:`~casretarget.smoothing.nlp.RetargetingNLP` (reduced formulation).

    Returns:
        Permutation ``p`` of ``range(n)``: variable ``p[i]`` is eliminated i-th.
    """
    return time_groups(nlp)[0]


# A knot interval's samples are eliminated in two fronts (the first half, then the rest with
# c_k) when it has at least twice this many: the first front is narrower than the whole
# group's (fewer flops in the trsm/syrk onto the coefficients). Measured on the G1 squat's
# K (same process, median of 15): one front per interval 18.5 ms, two 16.6, three 18.1,
# four 20.2 (each front costs ~55 us of Python and copies); TALOS 18.3 / 17.5 / 20.1.
MIN_HALF_GROUP = 4


def _interval_groups(lay, samples: np.ndarray, coef: int, start: int):
    """One knot interval's variables in the elimination order (its ``samples``, then the
    coefficient block ``coef``) and its groups: the first half of the samples alone when
    there are at least ``2 MIN_HALF_GROUP``."""
    order = [lay.sample_index(np.asarray(samples)[:, None], np.arange(lay.nx)[None, :]).ravel(),
             lay.coef_index(coef, np.arange(lay.n_joints))]  # fmt: skip
    stop = start + sum(len(o) for o in order)
    half = len(samples) // 2 if len(samples) >= 2 * MIN_HALF_GROUP else 0
    groups = [(start, start + half * lay.nx)] if half else []
    groups.append((start + half * lay.nx, stop))
    return order, groups, stop


# Two arms only on clips this long: each arm then has >= ARMS_MIN_INTERVALS knot intervals
# (the separator's front costs about one interval's).
ARMS_MIN_INTERVALS = 4
# Samples of the middle interval put in the separator: window rows (ZMP) and the base
# smoothing couple samples up to two apart.
SEPARATOR_SAMPLES = 2


def time_groups(
    nlp, arms: bool = False
) -> tuple[np.ndarray, list[tuple[int, int]], tuple[int, int] | None]:
    """:func:`time_order` and its groups ``(start, stop)`` in that order: per knot k, the
    samples whose first active basis function is k (in two groups when there are at least
    ``2 MIN_HALF_GROUP``) with the coefficient block c_k; the feet.

    With ``arms``, the order has two arms that share no entry of K, for two threads
    (:class:`~casretarget.smoothing.frontal.FrontalCholesky`): arm A the knot intervals
    before the middle one m forward in time, arm B the intervals from the end back to m
    (interval k with c_{k+3}), then the separator (c_m, c_{m+1}, c_{m+2} and the first
    :data:`SEPARATOR_SAMPLES` samples of interval m) and the feet.

    Returns:
        ``(perm, groups, arms)``: ``arms = (a, b)`` when split, groups ``[0, a)`` arm A,
        ``[a, b)`` arm B, ``[b, ...)`` the separator and the feet; else None.
    """
    from casretarget.smoothing.condensed import first_basis

    lay = nlp.layout
    first = first_basis(nlp.spline.basis(nlp.time))
    m = int(first[lay.n_frames // 2])
    split = arms and m >= ARMS_MIN_INTERVALS and lay.n_basis - 4 - m >= ARMS_MIN_INTERVALS
    order: list[np.ndarray] = []
    groups: list[tuple[int, int]] = []
    start = 0
    for k in range(m if split else lay.n_basis):
        o, g, start = _interval_groups(lay, np.flatnonzero(first == k), k, start)
        order, groups = order + o, groups + g
    cut = None
    if split:
        a = len(groups)
        mid = np.flatnonzero(first == m)
        sep = mid[:SEPARATOR_SAMPLES]
        for k in range(lay.n_basis - 1, m + 2, -1):
            # the last group also takes a last sample whose first basis function is N_B - 3
            samples = np.flatnonzero((first == k - 3) | ((first > k - 3) & (k == lay.n_basis - 1)))
            samples = samples[~np.isin(samples, sep)][::-1]
            o, g, start = _interval_groups(lay, samples, k, start)
            order, groups = order + o, groups + g
        cut = (a, len(groups))
        o = [lay.sample_index(s, np.arange(lay.nx)) for s in sep]
        o += [lay.coef_index(k, np.arange(lay.n_joints)) for k in (m, m + 1, m + 2)]
        order.extend(o)
        groups.append((start, start + sum(len(x) for x in o)))
        start = groups[-1][1]
    order.append(lay.feet0 + np.arange(6))
    groups.append((start, start + 6))
    p = np.concatenate(order)
    if len(p) != lay.n or len(np.unique(p)) != lay.n or groups[-1][1] != lay.n:
        raise SolverError("interior point: the time order does not cover every variable")
    return p, groups, cut


def elimination_order(
    nlp, fronts: bool = True
) -> tuple[np.ndarray, list[tuple[int, int]], tuple[int, int] | None]:
    """:func:`time_groups` as the solvers use it: two arms for the fronts only where a second
    thread runs them (on one thread the split buys nothing: batch, FPCA and Ray workers,
    ``$CASRETARGET_THREADS=1``, keep the chain they were measured with)."""
    from casretarget.smoothing.derivatives import threads

    return time_groups(nlp, arms=fronts and threads() > 1)


REFINE_RTOL = 1e-10  # residual (max norm, relative to the right-hand side) left unrefined


def _diagonal_positions(k: sp.csc_matrix) -> np.ndarray | None:
    """Positions of the diagonal in ``k.data`` (sorted CSC), None unless every diagonal
    entry is stored. Why: ``k.diagonal()`` searches every column, 0.65 ms per factorisation
    on the G1 squat's K; a gather at these positions 0.01 ms."""
    cols = np.repeat(np.arange(k.shape[1]), np.diff(k.indptr))
    pos = np.flatnonzero(k.indices == cols)
    return pos if len(pos) == k.shape[0] == k.shape[1] else None


class CondensedFactor:
    """``K + delta I`` factorised in the time order: by dense fronts per knot interval
    (:class:`~casretarget.smoothing.frontal.FrontalCholesky`, when the groups are given) or by
    SuperLU with natural ordering and diagonal pivots; K positive definite or refused; one
    step of iterative refinement on each solve.

    K is given by its lower triangle (as :class:`~.condensed.CondensedAssembly` assembles it:
    half the entries to sum, scatter and store; the fronts read no other).

    Measured on the G1 squat's K (5,241 variables, 1.26 M nonzeros): fronts 0.018 s, SuperLU
    0.097 s (same order), SuperLU minimum degree 0.24 s, CHOLMOD via cholespy 0.22 s, qdldl
    0.73 s.

    Args:
        perm: Elimination order; :meth:`factor` takes the lower triangle of K already in that
            order (``tril(K[perm][:, perm])``), :meth:`solve` right-hand sides in the
            variables' order.
        groups: ``(start, stop)`` groups of that order (:func:`time_groups`); None: SuperLU.
        kernel: Run the fronts in the compiled C kernel when it is available
            (:func:`casretarget.smoothing.frontal.kernel`).
        arms: The order's two arms (:func:`time_groups` with ``arms``), factorised and
            solved on two threads by the kernel when ``$CASRETARGET_THREADS`` allows; an
            order whose arms share an entry of K is factorised as one chain.
    """

    def __init__(
        self,
        perm: np.ndarray,
        groups: list[tuple[int, int]] | None = None,
        kernel: bool = True,
        arms: tuple[int, int] | None = None,
    ) -> None:
        self.perm, self.groups, self.kernel, self.arms = perm, groups, kernel, arms
        self.matrix: sp.csc_matrix | None = None
        self.diag = np.zeros(0)
        self.delta = 0.0
        self.lu = None
        self.frontal: Any = None
        self.frontal_nnz = -1
        self.diag_pos: np.ndarray | None = None

    def factor(self, kp: sp.csc_matrix, delta: float = 0.0) -> bool:
        """Factorise ``K + delta I`` (``kp``: its permuted lower triangle, CSC); False when it
        is not positive definite."""
        kp.sort_indices()
        if self.groups is not None:
            from casretarget.smoothing.frontal import FrontalCholesky

            if self.frontal is None or self.frontal_nnz != kp.nnz:
                try:
                    self.frontal = FrontalCholesky.from_matrix(kp, self.groups, self.arms)
                except ValueError:  # the arms share an entry: one chain, same order
                    self.arms = None
                    self.frontal = FrontalCholesky.from_matrix(kp, self.groups)
                from casretarget.smoothing.derivatives import threads

                self.frontal.use_kernel(self.kernel, 2 if self.arms and threads() > 1 else 1)
                self.frontal_nnz = kp.nnz
                self.diag_pos = _diagonal_positions(kp)
            if not self.frontal.factor(kp.data, delta):
                return False
            diag = kp.data[self.diag_pos] if self.diag_pos is not None else kp.diagonal()
            self.matrix, self.delta, self.diag = kp, delta, diag
            return True
        diag = kp.diagonal()
        full = (kp + kp.T - sp.diags(diag)).tocsc()
        shifted = (full + delta * sp.identity(kp.shape[0], format="csc")).tocsc() if delta else full
        try:
            lu = spla.splu(
                shifted, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )  # fmt: skip
        except RuntimeError:  # exactly singular
            return False
        if np.any(lu.U.diagonal() <= 0) or np.any(lu.perm_r != np.arange(kp.shape[0])):
            return False
        self.matrix, self.delta, self.lu, self.diag = kp, delta, lu, diag
        return True

    def _solve(self, bp: np.ndarray) -> np.ndarray:
        if self.groups is not None:
            assert self.frontal is not None
            return self.frontal.solve(bp)
        assert self.lu is not None
        return self.lu.solve(bp)

    def _apply(self, vp: np.ndarray) -> np.ndarray:
        """``(K + delta I) vp`` from the lower triangle ``L``: ``L v + L^T v - diag(L) v``."""
        lo = self.matrix
        assert lo is not None
        return lo @ vp + lo.T @ vp + (self.delta - self.diag) * vp

    def solve(self, rhs: np.ndarray, refine: int = 1) -> np.ndarray:
        """``(K + delta I)^{-1} rhs`` (with up to ``refine`` steps of iterative refinement,
        each only while the residual exceeds :data:`REFINE_RTOL` of ``rhs``: measured on the
        three shipped squats, refining every solve changed no iterate and cost a quarter of
        the linear algebra)."""
        bp = rhs[self.perm]
        xp = self._solve(bp)
        scale = float(np.abs(bp).max())
        for _ in range(refine):
            res = bp - self._apply(xp)
            if float(np.abs(res).max()) <= REFINE_RTOL * scale:
                break
            xp += self._solve(res)
        x = np.empty_like(rhs)
        x[self.perm] = xp
        return x


class Evaluator:
    """f, grad f, g, J and W of the reduced NLP, scaled: objective by ``sf``, rows by ``sg``
    (Ipopt's gradient-based scaling at the start point). f, g and J come from the compiled
    per-sample blocks (:class:`~casretarget.smoothing.numeric.NumericRows`; the objective is
    quadratic, so ``grad f = H_f x + grad f(0)``)."""

    def __init__(
        self, nlp, x0: np.ndarray, max_gradient: float, compile_blocks: bool = True
    ) -> None:
        from casretarget.smoothing.numeric import NumericRows

        self.nlp = nlp
        self.rows = NumericRows(nlp, compile_blocks)
        self.hess: Any = None  # the assembled Hessian, only for checks (tests): on demand
        self.sf = 1.0
        # Objective in units of its value at the start (the least-squares fit), rows in units
        # of their tolerance band where it is two-sided and finite, otherwise Ipopt's
        # gradient-based scaling (measured: unscaled, the barrier mu = 0.1 dwarfs an objective
        # of ~0.002 and the multipliers reach 1e3).
        self.sf = 1.0 / max(abs(self.f(x0)), 1e-12)
        # unscaled, as an operator: the whole CSR's scatter (0.1 s on the G1 squat) is not built
        rowmax = self.rows.operator(x0, np.ones(self.rows.m)).row_abs_max()
        lb, ub = np.asarray(nlp.lbg, float), np.asarray(nlp.ubg, float)
        band = np.isfinite(lb) & np.isfinite(ub) & (ub > lb)
        by_grad = np.minimum(1.0, max_gradient / np.maximum(rowmax, 1e-300))
        self.sg = np.where(band, 2.0 / np.where(band, ub - lb, 1.0), by_grad)

    def f(self, x: np.ndarray) -> float:
        """Scaled objective."""
        return self.sf * self.rows.f(x)

    def grad(self, x: np.ndarray) -> np.ndarray:
        """Scaled objective gradient."""
        return self.sf * self.rows.grad(x)

    def g_jac(self, x: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix]:
        """Scaled rows and their Jacobian (CSR, a fixed pattern: explicit zeros kept)."""
        return self.g(x), self.rows.jacobian(x, self.sg)

    def g_jop(self, x: np.ndarray):
        """Scaled rows and their Jacobian as a
        :class:`~casretarget.smoothing.numeric.JacobianOperator` (what the iterations use:
        ``J @ v``, ``J.T @ u`` and the CSR of the rows that are not frame rows)."""
        return self.g(x), self.rows.operator(x, self.sg)

    def g(self, x: np.ndarray) -> np.ndarray:
        """Scaled rows."""
        return self.sg * self.rows.g(x)

    def hessian(self, x: np.ndarray, y: np.ndarray) -> sp.csc_matrix:
        """Hessian of ``sf f + (sg y)^T g`` (full symmetric, CSC)."""
        if self.hess is None:
            if self.nlp.hessian_assembly is None:
                raise SolverError("the NLP was built with hessian='blocks': no assembled Hessian")
            self.hess = self.nlp.hessian_assembly()
        h = self.hess.evaluate(x, self.sf, self.sg * y)
        return (h + sp.triu(h, 1).T).tocsc()


@dataclass
class _Rows:
    """Row and bound classification of the scaled problem."""

    eq: np.ndarray  # equality rows (l == u)
    lo: np.ndarray  # inequality rows with a finite lower bound
    up: np.ndarray  # inequality rows with a finite upper bound
    l: np.ndarray
    u: np.ndarray
    xlo: np.ndarray  # variables with a finite lower bound
    xup: np.ndarray
    xl: np.ndarray
    xu: np.ndarray


def _rows(lbg, ubg, lbw, ubw, sg) -> _Rows:
    l, u = sg * np.asarray(lbg, float), sg * np.asarray(ubg, float)
    eq = np.isfinite(l) & (l == u)
    return _Rows(
        eq, np.isfinite(l) & ~eq, np.isfinite(u) & ~eq, np.where(np.isfinite(l), l, 0.0),
        np.where(np.isfinite(u), u, 0.0), np.isfinite(lbw), np.isfinite(ubw),
        np.where(np.isfinite(lbw), lbw, 0.0), np.where(np.isfinite(ubw), ubw, 0.0),
    )  # fmt: skip


def _push(v, lo, up, l, u, push: float, frac: float):
    """Move ``v`` strictly inside its bounds (Ipopt's bound_push / bound_frac)."""
    v = v.copy()
    both = lo & up
    pl = np.where(lo, push * np.maximum(1.0, np.abs(l)), 0.0)
    pu = np.where(up, push * np.maximum(1.0, np.abs(u)), 0.0)
    pl[both] = np.minimum(pl[both], frac * (u - l)[both])
    pu[both] = np.minimum(pu[both], frac * (u - l)[both])
    v = np.where(lo, np.maximum(v, l + pl), v)
    return np.where(up, np.minimum(v, u - pu), v)


@dataclass
class _Iterate:
    x: np.ndarray
    s: np.ndarray  # slacks of all rows (equality rows: unused)
    y: np.ndarray
    vl: np.ndarray
    vu: np.ndarray
    zl: np.ndarray
    zu: np.ndarray
    gap_cache: tuple | None = field(default=None, repr=False, compare=False)


def _gaps(it: _Iterate, r: _Rows):
    """Distances to the bounds (1 where there is no bound), kept for the iterate's ``s``
    and ``x`` (the same iterate asks ~15 times per iteration, 0.06 ms each on G1; an
    attempt to gather all four bounds into one fraction-to-the-boundary pass was slower,
    0.37 -> 0.45 ms: fancy indexing of 13k-entry index arrays costs more than the masks)."""
    hit = it.gap_cache
    if hit is not None and hit[0] is it.s and hit[1] is it.x and hit[2] is r:
        return hit[3]
    gaps = (
        np.where(r.lo, it.s - r.l, 1.0), np.where(r.up, r.u - it.s, 1.0),
        np.where(r.xlo, it.x - r.xl, 1.0), np.where(r.xup, r.xu - it.x, 1.0),
    )  # fmt: skip
    it.gap_cache = (it.s, it.x, r, gaps)
    return gaps


def _barrier(f: float, it: _Iterate, r: _Rows, mu: float) -> float:
    gl, gu, xl, xu = _gaps(it, r)
    with np.errstate(divide="ignore", invalid="ignore"):  # a trial on a bound: +inf, rejected
        return f - mu * (
            np.log(gl[r.lo]).sum() + np.log(gu[r.up]).sum()
            + np.log(xl[r.xlo]).sum() + np.log(xu[r.xup]).sum()
        )  # fmt: skip


def _infeasibility(g: np.ndarray, it: _Iterate, r: _Rows) -> np.ndarray:
    """Row residuals: ``g - s`` (inequality rows), ``g - l`` (equality rows)."""
    return np.where(r.eq, g - r.l, g - it.s)


def _error(grad, jac, g, it: _Iterate, r: _Rows, mu: float) -> float:
    """Ipopt's scaled optimality error E_mu."""
    gl, gu, xl, xu = _gaps(it, r)
    dual = grad + jac.T @ it.y - it.zl + it.zu
    dual_s = np.where(r.eq, 0.0, -it.y - it.vl + it.vu)
    compl = np.concatenate(
        [(gl * it.vl - mu)[r.lo], (gu * it.vu - mu)[r.up],
         (xl * it.zl - mu)[r.xlo], (xu * it.zu - mu)[r.xup]]
    )  # fmt: skip
    n_mult = len(it.y) + r.lo.sum() + r.up.sum() + r.xlo.sum() + r.xup.sum()
    s_max = 100.0
    s_d = (
        max(
            s_max,
            (
                np.abs(it.y).sum()
                + np.abs(it.vl).sum()
                + np.abs(it.vu).sum()
                + np.abs(it.zl).sum()
                + np.abs(it.zu).sum()
            )
            / max(n_mult, 1),
        )
        / s_max
    )
    n_z = r.lo.sum() + r.up.sum() + r.xlo.sum() + r.xup.sum()
    s_c = (
        max(
            s_max,
            (np.abs(it.vl).sum() + np.abs(it.vu).sum() + np.abs(it.zl).sum() + np.abs(it.zu).sum())
            / max(n_z, 1),
        )
        / s_max
    )
    primal = np.abs(_infeasibility(g, it, r)).max() if len(g) else 0.0
    return float(max(
        max(np.abs(dual).max(), np.abs(dual_s).max() if len(dual_s) else 0.0) / s_d, primal,
        (np.abs(compl).max() if len(compl) else 0.0) / s_c,
    ))  # fmt: skip


def _fraction_to_boundary(v, dv, mask, tau: float) -> float:
    """Largest alpha in (0, 1] with ``v + alpha dv >= (1 - tau) v`` where ``mask``."""
    neg = mask & (dv < 0)
    if not neg.any():
        return 1.0
    return float(min(1.0, np.min(-tau * v[neg] / dv[neg])))


@dataclass
class _Step:
    dx: np.ndarray
    ds: np.ndarray
    y: np.ndarray  # full new multipliers (not a difference)
    vl: np.ndarray
    vu: np.ndarray
    zl: np.ndarray
    zu: np.ndarray


class _Newton:
    """The condensed primal-dual Newton step with Ipopt's inertia correction."""

    def __init__(
        self,
        assembly,
        perm: np.ndarray,
        groups,
        delta_c: float,
        kernel: bool = True,
        arms: tuple[int, int] | None = None,
    ) -> None:
        self.assembly = assembly
        self.factor = CondensedFactor(perm, groups, kernel, arms)
        self.delta_c = delta_c
        self.delta_w_last = 0.0
        self.perturbed = False
        # A perturbed iteration's successor starts at a third of its delta instead of 0 (Ipopt
        # tries 0 first): G1 squat 110 -> 89 factorisations, 62 -> 61 iterations.
        self.keep = True
        self.n_factor = 0
        self.t_factor = 0.0

    def weights(self, it: _Iterate, r: _Rows):
        gl, gu, xl, xu = _gaps(it, r)
        sig = np.where(r.lo, it.vl / gl, 0.0) + np.where(r.up, it.vu / gu, 0.0)
        sig = np.where(r.eq, 1.0 / self.delta_c, sig)
        sig_x = np.where(r.xlo, it.zl / xl, 0.0) + np.where(r.xup, it.zu / xu, 0.0)
        return sig, sig_x

    def matrix(self, x, y, jac, sig, sig_x) -> sp.csc_matrix:
        """K in the elimination order (:class:`~.condensed.CondensedAssembly`)."""
        return self.assembly.matrix(x, y, jac, sig, sig_x)

    def factorise(self, k: sp.csc_matrix) -> float:
        """Factorise ``k + delta_w I`` for the smallest tried delta_w making it PD."""
        # Ipopt's order: 0 first, then first_hessian_perturbation 1e-4; with ``keep`` a
        # perturbed iteration's successor starts at a third of it
        delta = self.delta_w_last / 3 if self.keep and self.perturbed else 0.0
        if delta < 1e-8:
            delta = 0.0
        while True:
            t0 = time.perf_counter()
            ok = self.factor.factor(k, delta)
            self.t_factor += time.perf_counter() - t0
            self.n_factor += 1
            if ok:
                if delta:
                    self.delta_w_last = delta
                self.perturbed = delta > 0
                return delta
            if delta == 0.0:
                delta = 1e-4 if self.delta_w_last == 0 else max(1e-20, self.delta_w_last / 3)
            else:
                delta *= 100.0 if self.delta_w_last == 0 else 8.0
            if delta > 1e20:
                raise SolverError("interior point: the Hessian could not be made positive definite")

    def step(
        self,
        it: _Iterate,
        r: _Rows,
        grad,
        jac,
        g,
        mu,
        sig,
        sig_x,
        res: np.ndarray | None = None,
        refine: int = 1,
    ) -> _Step:
        """Newton step at barrier ``mu`` (``res``: the row residual to close, default the
        current one; a second-order correction passes its own). ``mu`` is a number or, for
        Mehrotra's corrector, the complementarity targets ``(lower rows, upper rows, lower
        bounds, upper bounds)``; ``refine``: steps of iterative refinement (the affine
        predictor, which only sets mu, takes none)."""
        gl, gu, xl, xu = _gaps(it, r)
        res = _infeasibility(g, it, r) if res is None else res
        ml, mu_u, mxl, mxu = (mu, mu, mu, mu) if np.isscalar(mu) else mu
        b = np.where(r.up, mu_u / gu, 0.0) - np.where(r.lo, ml / gl, 0.0)
        b = np.where(r.eq, it.y, b)
        b_x = np.where(r.xup, mxu / xu, 0.0) - np.where(r.xlo, mxl / xl, 0.0)
        rhs = -(grad + jac.T @ (sig * res + b) + b_x)
        dx = self.factor.solve(rhs, refine)
        jdx = jac @ dx
        ds = np.where(r.eq, 0.0, res + jdx)
        y = np.where(r.eq, it.y + (res + jdx) / self.delta_c, b + sig * ds)
        vl = np.where(r.lo, (ml - it.vl * ds) / gl, 0.0)
        vu = np.where(r.up, (mu_u + it.vu * ds) / gu, 0.0)
        zl = np.where(r.xlo, (mxl - it.zl * dx) / xl, 0.0)
        zu = np.where(r.xup, (mxu + it.zu * dx) / xu, 0.0)
        return _Step(dx, ds, y, vl, vu, zl, zu)


def _trial(it: _Iterate, st: _Step, a_p: float, a_d: float) -> _Iterate:
    return _Iterate(
        it.x + a_p * st.dx, it.s + a_p * st.ds, it.y + a_p * (st.y - it.y),
        it.vl + a_d * (st.vl - it.vl), it.vu + a_d * (st.vu - it.vu),
        it.zl + a_d * (st.zl - it.zl), it.zu + a_d * (st.zu - it.zu),
    )  # fmt: skip


def _inside(it: _Iterate, r: _Rows, eps: float = 1e-14) -> _Iterate:
    """Slacks and variables kept at least ``eps max(1, |bound|)`` inside their bounds: with
    tau = 1 - mu -> 1 the step to the boundary fraction can round onto a bound (measured: a
    zero gap, then a division by zero, on the demo with a tight filter)."""

    def clamp(v, lo, up, lb, ub):
        v = np.where(lo, np.maximum(v, lb + eps * np.maximum(1.0, np.abs(lb))), v)
        return np.where(up, np.minimum(v, ub - eps * np.maximum(1.0, np.abs(ub))), v)

    it.s = clamp(it.s, r.lo, r.up, r.l, r.u)
    it.x = clamp(it.x, r.xlo, r.xup, r.xl, r.xu)
    return it


KAPPA_SIGMA = 1e10  # Ipopt's kappa_sigma
# After each step the multipliers of inequality rows are set to vu - vl (the slack's own
# stationarity), which Newton's step only meets to first order. Measured: with it the two
# FPCA motions that failed (one at the iteration cap, one by a runaway Hessian shift) solve
# in 43 and 52 iterations; G1 squat 50 -> 52, TALOS 56 -> 46, demo 42 -> 38.
CONSISTENT_Y = True


def _reset_duals(it: _Iterate, r: _Rows, mu: float) -> _Iterate:
    """Ipopt's safeguard (Wachter & Biegler 2006, eq. 16): each bound dual stays within a
    factor kappa_sigma of its central value mu / gap, so that the primal-dual Hessian cannot
    drift from the barrier Hessian (measured: without it, one FPCA motion's duals ran away,
    the Hessian shift reached 6e12 and the solve failed at iteration 7)."""
    gl, gu, xl, xu = _gaps(it, r)

    def clip(v, gap, mask):
        return np.where(mask, np.clip(v, mu / (KAPPA_SIGMA * gap), KAPPA_SIGMA * mu / gap), v)

    it.vl, it.vu = clip(it.vl, gl, r.lo), clip(it.vu, gu, r.up)
    it.zl, it.zu = clip(it.zl, xl, r.xlo), clip(it.zu, xu, r.xup)
    return it


def _max_steps(it: _Iterate, st: _Step, r: _Rows, tau: float) -> tuple[float, float]:
    gl, gu, xl, xu = _gaps(it, r)
    a_p = min(
        _fraction_to_boundary(gl, st.ds, r.lo, tau),
        _fraction_to_boundary(gu, -st.ds, r.up, tau),
        _fraction_to_boundary(xl, st.dx, r.xlo, tau),
        _fraction_to_boundary(xu, -st.dx, r.xup, tau),
    )
    a_d = min(
        _fraction_to_boundary(it.vl, st.vl - it.vl, r.lo, tau),
        _fraction_to_boundary(it.vu, st.vu - it.vu, r.up, tau),
        _fraction_to_boundary(it.zl, st.zl - it.zl, r.xlo, tau),
        _fraction_to_boundary(it.zu, st.zu - it.zu, r.xup, tau),
    )
    return a_p, a_d


def _barrier_slope(grad, it: _Iterate, st: _Step, r: _Rows, mu: float) -> float:
    gl, gu, xl, xu = _gaps(it, r)
    return float(
        grad @ st.dx
        - mu * (np.where(r.lo, st.ds / gl, 0.0).sum() - np.where(r.up, st.ds / gu, 0.0).sum())
        - mu * (np.where(r.xlo, st.dx / xl, 0.0).sum() - np.where(r.xup, st.dx / xu, 0.0).sum())
    )


@dataclass
class _State:
    """What the line search needs at the current iterate."""

    it: _Iterate
    f: float
    g: np.ndarray
    grad: np.ndarray
    jac: Any  # a JacobianOperator (J @ v, J.T @ u, J[rest rows])


@dataclass
class _Filter:
    """Ipopt's filter (Wachter & Biegler 2006, sec. 2.3) on (theta, phi): theta = ||c||_1 of
    the scaled rows, phi the barrier objective at the current mu (entries dropped when mu
    changes)."""

    theta_min: float
    theta_max: float
    entries: list = field(default_factory=list)
    mu: float = -1.0

    def acceptable(self, theta: float, phi: float) -> bool:
        return theta <= self.theta_max and all(theta < t or phi < p for t, p in self.entries)

    def add(self, theta: float, phi: float) -> None:
        self.entries = [(t, p) for t, p in self.entries if t < theta or p < phi]
        self.entries.append((theta, phi))


SAFEGUARD = 0.1
SAFEGUARD_ON = "primal"
# A floor of the barrier proportional to the row infeasibility (max norm, half bands): with
# the relative safeguard alone mu reached 1e-8 while the rows were still 1-2 half bands
# infeasible, and the fraction to the boundary cut the next ~50 steps to alpha 0.02-0.1
# (TALOS squat, contact tolerances x 0.2). Measured (iterations; floor 0 / 1e-8 / 3e-8 /
# 1e-7 / 3e-7 / 1e-6): TALOS x0.2 93 / 80 / 64 / 39 / - / 50, G1 x0.2 49 / 49 / 41 / 35 / - / 38,
# TALOS x0.1 169 / 135 / 73 / 59 / 74, G1 x0.1 64 / 56 / 56 / 44 / 47; shipped tolerances:
# G1 31 -> 34, demo 22 -> 22, TALOS 36 -> 35, full trial 42 -> 40 (1e-7; objectives within
# 1.2e-7 relative). 1e-5 and above: 58-300 iterations.
SAFEGUARD_ABS = 1e-7
# Mehrotra's corrector term in the complementarity targets: measured G1 squat 60 -> 73
# iterations, so off.
CORRECTOR = False
# The filter's upper bound on the infeasibility, in units of the start's (Ipopt: 1e4). The
# first Newton step from the least-squares start (multipliers 0: no constraint curvature)
# multiplied the infeasibility by 8.5 on the G1 squat and the next 12 iterations recovered
# from it; with 2 (measured, one run each): G1 60 -> 49 iterations, TALOS 162 -> 57, demo
# 51 -> 45, same objectives.
THETA_MAX_FACT = 2.0
MU_MIN = 1e-11  # Ipopt's mu_min: the duality gap is ~ mu x (number of bounds), so mu = tol / 10
# left the G1 demo objective 4.5e-4 (relative) above Ipopt's
GAMMA_THETA, GAMMA_PHI, ETA_PHI, S_THETA, S_PHI = 1e-5, 1e-8, 1e-8, 1.1, 2.3


def _evaluate_trial(ev: Evaluator, trial: _Iterate, r: _Rows, mu: float):
    f_t, g_t = ev.f(trial.x), ev.g(trial.x)
    theta = float(np.abs(_infeasibility(g_t, trial, r)).sum())
    return f_t, g_t, theta, _barrier(f_t, trial, r, mu)


def _line_search(
    ev: Evaluator,
    newton: _Newton,
    cur: _State,
    st: _Step,
    r: _Rows,
    mu: float,
    filt: _Filter,
    tau: float,
    args,
) -> tuple[_State, float, int]:
    """Filter line search with one second-order correction; returns (state, alpha, trials).

    When no trial is acceptable within 12 halvings, the step to the boundary fraction is taken
    anyway and the filter cleared (a watchdog in place of Ipopt's restoration phase)."""
    if filt.mu != mu:
        filt.entries, filt.mu = [], mu
    theta0 = float(np.abs(_infeasibility(cur.g, cur.it, r)).sum())
    phi0 = _barrier(cur.f, cur.it, r, mu)
    dphi = _barrier_slope(cur.grad, cur.it, st, r, mu)
    a_p, a_d = _max_steps(cur.it, st, r, tau)
    alpha, accepted, k = a_p, None, 0
    for k in range(12):
        trial = _trial(cur.it, st, alpha, a_d)
        f_t, g_t, theta, phi = _evaluate_trial(ev, trial, r, mu)
        f_type = (
            theta0 <= filt.theta_min and dphi < 0 and alpha * (-dphi) ** S_PHI > theta0**S_THETA
        )
        if np.isfinite(phi) and filt.acceptable(theta, phi):
            if f_type:
                ok = phi <= phi0 + ETA_PHI * alpha * dphi
            else:
                ok = theta <= (1 - GAMMA_THETA) * theta0 or phi <= phi0 - GAMMA_PHI * theta0
            if ok:
                accepted = (trial, f_t, f_type)
                break
        if k == 0 and theta >= theta0:  # second-order correction (Maratos effect)
            res = alpha * _infeasibility(cur.g, cur.it, r) + _infeasibility(g_t, trial, r)
            soc = newton.step(cur.it, r, cur.grad, cur.jac, cur.g, mu, args[0], args[1], res)
            a_s, _ = _max_steps(cur.it, soc, r, tau)
            t_soc = _trial(cur.it, soc, a_s, a_d)
            f_s, _, th_s, ph_s = _evaluate_trial(ev, t_soc, r, mu)
            if (
                np.isfinite(ph_s)
                and filt.acceptable(th_s, ph_s)
                and (th_s <= (1 - GAMMA_THETA) * theta0 or ph_s <= phi0 - GAMMA_PHI * theta0)
            ):
                accepted = (t_soc, f_s, False)
                break
        alpha *= 0.5
    if accepted is None:
        accepted, filt.entries = (_trial(cur.it, st, a_p, a_d), None, False), []
        alpha = a_p
    trial, _, f_type = accepted
    trial = _reset_duals(_inside(trial, r), r, mu)
    if CONSISTENT_Y:  # inequality rows: y = vu - vl (the slack's stationarity) after the step
        trial.y = np.where(r.eq, trial.y, trial.vu - trial.vl)
    f_t = ev.f(trial.x)
    if not f_type:
        filt.add((1 - GAMMA_THETA) * theta0, phi0 - GAMMA_PHI * theta0)
    g_t, jac_t = ev.g_jop(trial.x)
    return _State(trial, f_t, g_t, ev.grad(trial.x), jac_t), alpha, k + 1


def _complementarity(it: _Iterate, r: _Rows) -> np.ndarray:
    gl, gu, xl, xu = _gaps(it, r)
    return np.concatenate(
        [(gl * it.vl)[r.lo], (gu * it.vu)[r.up], (xl * it.zl)[r.xlo], (xu * it.zu)[r.xup]]
    )


def _mehrotra_mu(
    newton: _Newton, cur: _State, r: _Rows, sig, sig_x, tol: float, err0: float
) -> float | tuple[float, tuple]:
    """Mehrotra's barrier parameter: ``sigma mu_avg`` with ``sigma = (mu_aff / mu_avg)^3``
    from the affine-scaling step (mu = 0), on the same factorisation."""
    it = cur.it
    mu_avg = float(_complementarity(it, r).mean())
    aff = newton.step(it, r, cur.grad, cur.jac, cur.g, 0.0, sig, sig_x, refine=0)
    a_p, a_d = _max_steps(it, aff, r, 1.0)
    mu_aff = float(_complementarity(_trial(it, aff, a_p, a_d), r).mean())
    sigma = min(1.0, (mu_aff / max(mu_avg, 1e-300)) ** 3)
    # Safeguard: while the rows are far from feasible, keep the iterates off the bounds
    # (measured on g1_squat_opencap: without it mu reaches 1e-7 at an infeasibility of 0.5
    # tolerance bands and the fraction-to-the-boundary rule cuts every step to 2-10 %).
    theta = float(np.abs(_infeasibility(cur.g, it, r)).max()) if len(cur.g) else 0.0
    if SAFEGUARD_ON == "kkt":
        theta = max(theta, err0)
    mu = max(sigma * mu_avg, SAFEGUARD * min(1.0, theta) * mu_avg, SAFEGUARD_ABS * theta, MU_MIN)
    if not CORRECTOR:
        return mu
    ds, dx = aff.ds, aff.dx  # Mehrotra's corrector: targets mu - (second-order term)
    return mu, (
        mu - ds * (aff.vl - it.vl), mu + ds * (aff.vu - it.vu),
        mu - dx * (aff.zl - it.zl), mu + dx * (aff.zu - it.zu),
    )  # fmt: skip


# Gondzio's corrector parameters: enlarged step alpha + delta, complementarity box
# [mu / beta, beta mu], required gain gamma delta. Why correctors: after the first ten
# iterations the steps are cut to alpha 0.1-0.5 by the fraction to the boundary of a few
# (3-50) row slacks. Measured (iterations, 1 BLAS thread, same run), 0 / 3 correctors with
# delta 0.1 / 0.3 / 0.5 / 1.0: G1 squat 43 / 38 / 31 / 34 / 37, demo 30 / 27 / 22 / 26 / 23,
# TALOS 43 / 36 / 35 / 37 / 37; 2 and 4 correctors (delta 0.3): 36 / 30, 23 / 20, 35 / 34;
# beta 4: demo 33. Full trial (2603 frames) 46 -> 42. A corrector costs one solve with the
# same factorisation (~5 ms on G1, an iteration ~90 ms). Objectives within 2e-7 relative.
# Measured and kept at gamma 0.1 (issue #14, session 16): on the full trial the steps of
# iterations 15-28 are cut to alpha 0.006-0.3 by the slacks of a few static-torque rows
# (active at the optimum, in one repetition of the squat after another), and gamma 0.01 lets
# correctors that lengthen such a step (0.006 -> 0.02) through: full trial 37 -> 30
# iterations. But over the 13 shipped single-solve problems the total went 416 -> 469: the
# video squat 35 -> 86 (to another local optimum, 0.6 % lower), subject4 24 -> 31, the TALOS
# deep squat 35 -> 39 (gamma 0.03: 461; 0.01 only while the step is shorter than 0.1 / 0.3:
# 416 / 428, full trial 33 / 36, G1 squat 35 / 36). Also tried and dropped: a relative gain
# (a corrected step 1.5x / 2x / 3x as long: no change anywhere), 4 correctors (31 / 31 / 30 / 23
# on the four speed problems, but the 40-sample sinusoid of tests/test_interior.py ran away
# in its Hessian shift), a barrier floor on the dual infeasibility (1e-6 x error: demo 300
# iterations), Mehrotra's sigma (mu_aff / mu)^2 (full 37), LOQO's sigma from the centrality
# without the predictor solve (full 44, G1 37), slacks clipped at the boundary fraction
# instead of a shorter step (full 69), 5 / 8 correctors (41 / 43), beta 4 (36), a start from
# a feasible iterate of the same solve (G1 squat from iterate 8: 68 iterations against 32).
GONDZIO_DELTA, GONDZIO_BETA, GONDZIO_GAMMA = 0.3, 10.0, 0.1


def _centrality_correctors(
    newton: _Newton,
    cur: _State,
    r: _Rows,
    st: _Step,
    targets,
    mu: float,
    tau: float,
    args,
    cfg: InteriorPointSettings,
) -> _Step:
    """Gondzio's multiple centrality correctors (Gondzio 1996; Colombo & Gondzio 2008): on
    the same factorisation, move the complementarity targets of the bounds that would block
    a longer step (products outside ``[mu / beta, beta mu]`` at the enlarged trial step) into
    that box; keep a corrected step while it lengthens the step by ``gamma delta``."""
    if cfg.correctors <= 0:
        return st
    it = cur.it
    gl, gu, xl, xu = _gaps(it, r)
    tgt = [np.broadcast_to(np.asarray(t, float), m.shape).copy() for t, m in
           zip(targets if isinstance(targets, tuple) else (targets,) * 4,
               (r.lo, r.up, r.xlo, r.xup), strict=True)]  # fmt: skip
    a_p, a_d = _max_steps(it, st, r, tau)
    for _ in range(cfg.correctors):
        if min(a_p, a_d) >= 1.0:
            break
        tp, td = min(1.0, a_p + GONDZIO_DELTA), min(1.0, a_d + GONDZIO_DELTA)
        prods = (
            (gl + tp * st.ds) * (it.vl + td * (st.vl - it.vl)),
            (gu - tp * st.ds) * (it.vu + td * (st.vu - it.vu)),
            (xl + tp * st.dx) * (it.zl + td * (st.zl - it.zl)),
            (xu - tp * st.dx) * (it.zu + td * (st.zu - it.zu)),
        )
        new = []
        for t, v, m in zip(tgt, prods, (r.lo, r.up, r.xlo, r.xup), strict=True):
            corr = np.clip(v, mu / GONDZIO_BETA, GONDZIO_BETA * mu) - v
            new.append(np.where(m, t + np.maximum(corr, -GONDZIO_BETA * mu), t))
        # no refinement: measured, G1 squat, demo and full trial the same iteration counts
        # and objectives (to 1e-9) as with it, TALOS 35 -> 36; ~5 % less time per iteration
        st2 = newton.step(it, r, cur.grad, cur.jac, cur.g, tuple(new), args[0], args[1], refine=0)
        b_p, b_d = _max_steps(it, st2, r, tau)
        if min(b_p, b_d) < min(a_p, a_d) + GONDZIO_GAMMA * GONDZIO_DELTA:
            break
        st, tgt, a_p, a_d = st2, new, b_p, b_d
    return st


HISTORY = ["iter", "objective", "inf_pr", "error", "mu", "alpha", "delta_w", "trials"]
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _start(nlp, ev: Evaluator, r: _Rows, cfg: InteriorPointSettings) -> _State:
    """Ipopt's start: x and the slacks pushed inside their bounds, bound duals 1, y = 0."""
    x0 = _push(np.asarray(nlp.w0, float), r.xlo, r.xup, r.xl, r.xu, cfg.bound_push,
               cfg.bound_push)  # fmt: skip
    g0, jac0 = ev.g_jop(x0)
    s0 = _push(g0, r.lo, r.up, r.l, r.u, cfg.bound_push, cfg.bound_push)
    m, n = np.ones(len(g0)), np.ones(len(x0))
    it = _Iterate(x0, s0, 0 * m, np.where(r.lo, m, 0.0), np.where(r.up, m, 0.0),
                  np.where(r.xlo, n, 0.0), np.where(r.xup, n, 0.0))  # fmt: skip
    return _State(it, ev.f(x0), g0, ev.grad(x0), jac0)


def _monotone_mu(cur: _State, r: _Rows, mu: float, cfg: InteriorPointSettings) -> float:
    """Ipopt's Fiacco-McCormick update, as often as the barrier subproblem is solved."""
    while _error(cur.grad, cur.jac, cur.g, cur.it, r, mu) <= cfg.kappa_eps * mu:
        mu_new = max(cfg.tol / 10, min(cfg.kappa_mu * mu, mu**cfg.theta_mu))
        if mu_new >= mu:
            break
        mu = mu_new
    return mu


@one_blas_thread
def solve_interior_point(nlp, settings: InteriorPointSettings | None = None) -> SolveResult:
    """Solve a reduced-formulation NLP (see the module docstring).

    Args:
        nlp: :class:`~casretarget.smoothing.nlp.RetargetingNLP` built with
            ``formulation="reduced"``.
        settings: Algorithm settings (defaults: :class:`InteriorPointSettings`).

    Returns:
        A :class:`~casretarget.smoothing.result.SolveResult` (not yet decoded); its
        ``options["stats"]`` holds factorisations, factorisation and Hessian seconds.
    """
    cfg = settings or InteriorPointSettings()
    if nlp.formulation != "reduced":
        raise SolverError("solver 'interior-point' needs the reduced formulation")
    t0 = time.perf_counter()
    ev = Evaluator(
        nlp, np.asarray(nlp.w0, float), cfg.obj_scaling_max_gradient, cfg.compile == "yes"
    )
    r = _rows(nlp.lbg, nlp.ubg, nlp.lbw, nlp.ubw, ev.sg)
    cur = _start(nlp, ev, r, cfg)
    from casretarget.smoothing.condensed import CondensedAssembly

    perm, groups, arms = elimination_order(nlp, cfg.factorisation == "fronts")
    assembly = CondensedAssembly(
        nlp, perm, ev.sf, ev.sg, cfg.hessian == "convexified", cfg.compile == "yes", ev.rows
    )
    newton = _Newton(assembly, perm, groups if cfg.factorisation == "fronts" else None,
                     cfg.delta_c, cfg.compile == "yes", arms)  # fmt: skip
    theta0 = float(np.abs(_infeasibility(cur.g, cur.it, r)).sum())
    filt = _Filter(1e-4 * max(1.0, theta0), THETA_MAX_FACT * max(1.0, theta0))
    mu, history, status = cfg.mu_init, [], "Maximum_Iterations_Exceeded"
    t_hess, alpha, delta_w, trials = 0.0, 0.0, 0.0, 0
    for k in range(cfg.max_iter + 1):
        err0 = _error(cur.grad, cur.jac, cur.g, cur.it, r, 0.0)
        inf_pr = float(np.abs(_infeasibility(cur.g, cur.it, r)).max())
        history.append((k, cur.f / ev.sf, inf_pr, err0, mu, alpha, delta_w, trials))
        progress.advance(f"iteration {k}, objective {cur.f / ev.sf:.5g}")
        if err0 <= cfg.tol:
            status = "Solve_Succeeded"
            break
        if _acceptable(history, mu, cfg):
            status = "Solved_To_Acceptable_Level"
            break
        if k == cfg.max_iter:
            break
        if cfg.mu_strategy == "monotone":
            mu = _monotone_mu(cur, r, mu, cfg)
        te = time.perf_counter()
        sig, sig_x = newton.weights(cur.it, r)
        k_mat = newton.matrix(cur.it.x, cur.it.y, cur.jac, sig, sig_x)
        t_hess += time.perf_counter() - te
        try:
            delta_w = newton.factorise(k_mat)
        except SolverError:  # diverged: report it as a failed solve, not a crash
            status = "Hessian_Correction_Failed"
            break
        if cfg.mu_strategy == "adaptive":
            out = _mehrotra_mu(newton, cur, r, sig, sig_x, cfg.tol, err0)
            mu, targets = out if isinstance(out, tuple) else (out, out)
        else:
            targets = mu
        st = newton.step(cur.it, r, cur.grad, cur.jac, cur.g, targets, sig, sig_x)
        tau = max(cfg.tau_min, 1 - mu)
        st = _centrality_correctors(newton, cur, r, st, targets, mu, tau, (sig, sig_x), cfg)
        cur, alpha, trials = _line_search(ev, newton, cur, st, r, mu, filt, tau, (sig, sig_x))
    stats = {"factorisations": newton.n_factor, "factor_s": newton.t_factor,
             "assembly_s": t_hess}  # fmt: skip
    return SolveResult(
        "interior-point", cur.it.x, status, status in SUCCESS, len(history) - 1,
        time.perf_counter() - t0, pd.DataFrame(history, columns=HISTORY),
        {**cfg.__dict__, "stats": stats},
    )  # fmt: skip
