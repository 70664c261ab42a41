"""The paper's penalty problem, solved to within tolerance: L-BFGS and Gauss-Newton.

``phi(z) = f(z) + sum_k lambda_k sum_rows (h_r(z) / s_r)^2`` on the reduced variables
``z = [vec(C), base_1 .. base_NT, feet]`` (lifted joints ``q_t = B_t C`` and CoM
``c_t = com(base_t, q_t)`` substituted), over the same constraint rows as Ipopt (every row
of the built :class:`~casretarget.smoothing.nlp.RetargetingNLP` except the lifting ties):

* ``h_r = max(g_r - ub'_r, 0) - max(lb'_r - g_r, 0)``: the squared hinge against the band
  tightened by ``shrink`` (default 2 %) of its tolerance, so that a penalty solution (whose
  violation of the tightened band is ~ multiplier / lambda, never exactly zero) can end
  strictly inside the problem's own band.
* ``s_r``: the row's tolerance: half the band if both bounds are finite, else the finite
  bound's magnitude (``sin^2`` of the tilt tolerance, the squared slip radius, the CoM
  margin), so ``h_r / s_r`` is a violation in tolerance units and one lambda per kind means
  the same for every kind.
* Continuation: minimise, then multiply lambda by ``growth`` on every kind still outside its
  (original) band, warm-start, repeat until every kind is inside, or ``max_rounds``
  (reported in ``SolveResult.options['penalty']``).
* Joint limits are box bounds on C (L-BFGS-B bounds; projected Gauss-Newton steps), so they
  hold exactly at all times (convex hull of the B-spline).

Derivatives come from the NLP's sparse constraint Jacobian ``jac_g`` (per-sample SX blocks)
at the lifted point, chained through the sparse map ``T = dw/dz`` (``q_t = B_t C`` and the
CoM rows of ``jac_g``), and from the objective's own small MX function (quadratic, no
kinematics); no MX graph of the whole problem is differentiated.

Solvers: :func:`solve_penalty` (``penalty``: scipy L-BFGS-B, the paper's quasi-Newton) and
:func:`solve_penalty_gn` (``penalty-gn``: Levenberg-Marquardt on the sparse normal equations
of the same sum of squares). The linear solver is SuperLU (``scipy.sparse.linalg.splu``,
COLAMD ordering): ``scikit-sparse`` (CHOLMOD) does not build here (no ``cholmod.h``), and
the six foot-pose columns couple every sample, which rules out a plain banded Cholesky.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pandas as pd
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import minimize

from casretarget.base.errors import SolverError, unknown_name
from casretarget.smoothing.nlp import RetargetingNLP
from casretarget.smoothing.solvers import SolveResult

LIFT_KINDS = ("com_lift", "spline_lift")
# Rows bounding a square from above (squared slip distance, sin^2 of the tilt): penalised
# as the excess of its square root, i.e. of the distance itself, over the tolerance. The
# constraint is the same; Gauss-Newton on the squared form only halves a distance excess per
# iteration (Newton on x^2), measured on the demo: 25 iterations from a 3 cm slip to 2 mm.
SQUARED_KINDS = ("foot_slip", "foot_tilt")
# Scale of a row whose only finite bound is 0 (e.g. a ZMP margin of 0) [residual units].
ZERO_BOUND_SCALE = {"com_support": 0.01, "zmp_support": 0.01}
LBFGS_MAX_ITER = 500  # default inner cap per round of ``penalty`` (L-BFGS-B)
DEFAULTS = {
    # Initial weight of one tolerance unit squared, every kind. Small, so the first rounds
    # keep the tracking fit while the violations shrink; on the demo lambda0 = 1 spent 139
    # iterations in round 0 (still 1.2 units outside), 0.01 reached tolerance in 11 rounds.
    "lambda0": 0.01,
    "lambda": {},  # per-kind initial weights overriding lambda0
    "growth": 10.0,  # lambda factor per round on the kinds still outside tolerance
    "max_rounds": 15,
    "shrink": 0.02,  # band tightening [tolerance units]
    # Cap on inner iterations per round (reported per round in ``converged``): the early
    # rounds need not be solved exactly, raising lambda does more (demo: 40 per round, the
    # last round stationary after 15). The result succeeds only if its last round is
    # stationary.
    "max_iter": 40,
    "memory": 20,  # L-BFGS pairs
    "ftol": 1e-7,  # relative decrease of phi below which an inner solve is stationary
    "gtol": 1e-8,  # projected-gradient norm (inf) below which it is stationary
}


@dataclass
class PenaltyState:
    """Everything evaluated at one point ``z``.

    Attributes:
        phi: Penalty objective.
        f: Objective of the NLP.
        grad: Gradient of phi w.r.t. z.
        viol: Per-row violation of the original band [tolerance units] (>= 0).
        h: Per-row hinge of the tightened band divided by the scale (signed).
        jr: Constraint Jacobian w.r.t. z (rows of the penalised constraints), or None.
        t: ``dw/dz`` (sparse), or None.
    """

    phi: float
    f: float
    grad: np.ndarray | None
    viol: np.ndarray
    h: np.ndarray
    jr: sp.csr_matrix | None = None
    t: sp.csr_matrix | None = None


@dataclass
class PenaltyProblem:
    """The squared-hinge problem of a built NLP on the reduced variables."""

    nlp: RetargetingNLP
    shrink: float = 0.02
    kinds: list[str] = field(default_factory=list)
    row_kind: np.ndarray = field(init=False)  # index into kinds per penalised row
    scale: np.ndarray = field(init=False)
    lb: np.ndarray = field(init=False)  # tightened
    ub: np.ndarray = field(init=False)
    lb0: np.ndarray = field(init=False)  # original
    ub0: np.ndarray = field(init=False)
    lam_row: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        nlp = self.nlp
        self.n_r = min(b.start for b in nlp.blocks if b.kind in LIFT_KINDS)
        blocks = [b for b in nlp.blocks if b.kind not in LIFT_KINDS]
        self.kinds = sorted({b.kind for b in blocks})
        self.row_kind = np.zeros(self.n_r, int)
        for b in blocks:
            self.row_kind[b.start : b.stop] = self.kinds.index(b.kind)
        self.lb0, self.ub0 = nlp.lbg[: self.n_r].copy(), nlp.ubg[: self.n_r].copy()
        kind_of = np.array(self.kinds)[self.row_kind]
        self.sq = np.isin(kind_of, SQUARED_KINDS) & ~np.isfinite(self.lb0) & (self.ub0 > 0)
        self.ub0[self.sq] = np.sqrt(self.ub0[self.sq])
        self.scale = row_scales(self.lb0, self.ub0, [self.kinds[k] for k in self.row_kind])
        self.lb = self.lb0 + self.shrink * self.scale
        self.ub = self.ub0 - self.shrink * self.scale
        self.lam_row = np.ones(self.n_r)
        nb, nj, nt = nlp.spline.n_basis, nlp.robot.n_joints, nlp.n_frames
        self.nb, self.nj, self.nt, self.nx = nb, nj, nt, 9 + nj
        self.n_c = nb * nj
        self.nz = self.n_c + 6 * nt + 6
        self.c0 = next(b.start for b in nlp.blocks if b.kind == "com_lift")
        self.f_fun = ca.Function("objective", [nlp.w], [nlp.f, ca.gradient(nlp.f, nlp.w)])
        self.g_fun = ca.Function("g", [nlp.w], [nlp.g[: self.n_r]])
        self.com_fun = nlp.frame_function.map(nt)
        self.t0 = self._linear_map()
        self.com_rows = sp.csr_matrix(
            (
                np.ones(3 * nt),
                (
                    self.n_c
                    + np.repeat(np.arange(nt) * self.nx, 3)
                    + 6
                    + nj
                    + np.tile([0, 1, 2], nt),
                    np.arange(3 * nt),
                ),
            ),
            shape=(nlp.w.numel(), 3 * nt),
        )
        keep = np.ones(nlp.w.numel())
        keep[self.com_rows.nonzero()[0]] = 0.0
        self.not_com = sp.diags(keep)
        h = nlp.objective_hessian
        self.hess_f = sp.csr_matrix(h) if h is not None else None
        lo, hi = nlp.lbw[: self.n_c], nlp.ubw[: self.n_c]
        self.zlo = np.r_[lo, -np.inf * np.ones(self.nz - self.n_c)]
        self.zhi = np.r_[hi, np.inf * np.ones(self.nz - self.n_c)]

    def _linear_map(self) -> sp.csr_matrix:
        """The part of ``dw/dz`` without the CoM: identity on C, base, feet; ``q_t = B_t C``."""
        nlp, nb, nj, nt, nx, n_c = self.nlp, self.nb, self.nj, self.nt, self.nx, self.n_c
        rows, cols, vals = [np.arange(n_c)], [np.arange(n_c)], [np.ones(n_c)]
        t_idx = np.repeat(np.arange(nt), 6)
        k_idx = np.tile(np.arange(6), nt)
        rows.append(n_c + t_idx * nx + k_idx)
        cols.append(n_c + t_idx * 6 + k_idx)
        vals.append(np.ones(6 * nt))
        basis = sp.coo_matrix(nlp.spline.basis(nlp.time))
        for j in range(nj):
            rows.append(n_c + basis.row * nx + 6 + j)
            cols.append(j * nb + basis.col)
            vals.append(basis.data)
        n_feet0 = n_c + nx * nt
        rows.append(n_feet0 + np.arange(6))
        cols.append(n_c + 6 * nt + np.arange(6))
        vals.append(np.ones(6))
        return sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(nlp.w.numel(), self.nz),
        )

    def set_lambda(self, lam: dict) -> None:
        """Per-kind weights [1 / tolerance unit^2] onto the rows."""
        self.lam_row = np.array([lam[k] for k in self.kinds])[self.row_kind]

    def lift(self, z: np.ndarray) -> np.ndarray:
        """Reduced -> lifted variables (q_t from the spline, CoM from the kinematics)."""
        nj, nt, nx, n_c = self.nj, self.nt, self.nx, self.n_c
        w = self.t0 @ z
        base = z[n_c : n_c + 6 * nt].reshape(nt, 6).T
        q = w[n_c : n_c + nx * nt].reshape(nt, nx)[:, 6 : 6 + nj].T
        feet = np.tile(z[-6:, None], (1, nt))
        com = np.array(self.com_fun(base, q, feet)[1])
        w[self.com_rows.nonzero()[0]] = com.T.ravel()
        return w

    def _jacobian_setup(self) -> None:
        """Numeric buffers of ``jac_g`` and the fixed sparse layout of its row blocks.

        Measured on the demo (401 samples): ``DM.sparse()`` of the lifted Jacobian took 0.3 s
        per evaluation, three times the evaluation itself; writing the nonzeros into a numpy
        buffer and reusing the pattern costs nothing.
        """
        fn = self.nlp.jac_g
        self._buf, self._eval = fn.buffer()
        self._w = np.zeros(fn.size1_in(0))
        self._p = np.zeros(0)
        self._g = np.zeros(fn.size1_out(0))
        self._jnz = np.zeros(fn.nnz_out(1))
        for i, a in enumerate((self._w, self._p)):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, a in enumerate((self._g, self._jnz)):
            self._buf.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        sparsity = fn.sparsity_out(1)
        indptr, indices = sparsity.get_ccs()
        cols = np.repeat(np.arange(sparsity.size2()), np.diff(indptr))
        rows = np.asarray(indices)
        is_com_col = np.zeros(fn.size1_in(0), bool)
        is_com_col[self.com_rows.nonzero()[0]] = True
        self._pen = self._sub(rows, cols, rows < self.n_r, 0, self.n_r)
        com_sel = (rows >= self.c0) & (rows < self.c0 + 3 * self.nt) & ~is_com_col[cols]
        self._com = self._sub(rows, cols, com_sel, self.c0, 3 * self.nt)

    def _sub(self, rows, cols, sel, first: int, n_rows: int):
        """(CSR matrix with placeholder data, nonzero positions in the buffer) of a block."""
        idx = np.flatnonzero(sel)
        m = sp.csr_matrix(
            (idx.astype(float) + 1.0, (rows[idx] - first, cols[idx])),
            shape=(n_rows, len(self._w)),
        )
        m.sort_indices()
        return m, m.data.astype(int) - 1

    def _block(self, which) -> sp.csr_matrix:
        m, pos = which
        out = m.copy()
        out.data = self._jnz[pos]
        return out

    def evaluate(self, z: np.ndarray, derivatives: bool = True) -> PenaltyState:
        """phi and (optionally) its gradient and the Jacobians at z."""
        w = self.lift(z)
        if derivatives:
            if not hasattr(self, "_buf"):
                self._jacobian_setup()
            self._w[:] = w
            self._eval()
            g = self._g[: self.n_r].copy()
        else:
            g = np.array(self.g_fun(w)).ravel()
        root = np.sqrt(np.maximum(g[self.sq], 0.0))
        g[self.sq] = root
        hi = np.maximum(g - self.ub, 0.0) - np.maximum(self.lb - g, 0.0)
        h = hi / self.scale
        viol = (np.maximum(g - self.ub0, 0.0) + np.maximum(self.lb0 - g, 0.0)) / self.scale
        fo, gf = self.f_fun(w)
        f = float(fo)
        phi = f + float(np.dot(self.lam_row, h**2))
        if not derivatives:
            return PenaltyState(phi, f, None, viol, h)
        jcom = self._block(self._com)  # d com(x_t) / d x_t
        t = (self.t0 + self.com_rows @ (jcom @ self.t0)).tocsr()
        dsq = np.ones(self.n_r)
        dsq[self.sq] = 0.5 / np.maximum(root, 1e-12)  # d sqrt(g) / dg
        jr = (sp.diags(dsq) @ (self._block(self._pen) @ t)).tocsr()
        grad = t.T @ np.array(gf).ravel() + jr.T @ (2.0 * self.lam_row * h / self.scale)
        return PenaltyState(phi, f, grad, viol, h, jr, t)

    def kind_violation(self, viol: np.ndarray) -> dict:
        """Max violation of the original band per kind [tolerance units]."""
        out = {k: 0.0 for k in self.kinds}
        np.maximum.at(m := np.zeros(len(self.kinds)), self.row_kind, viol)
        out.update({k: float(m[i]) for i, k in enumerate(self.kinds)})
        return out

    def gn_matrix(self, st: PenaltyState) -> sp.csc_matrix:
        """Gauss-Newton matrix ``T^T H_f T + 2 J^T diag(lambda active / s^2) J``."""
        active = st.h != 0
        wgt = 2.0 * self.lam_row * active / self.scale**2
        jr = st.jr
        assert jr is not None and st.t is not None, "evaluate(z, derivatives=True) first"
        n = (jr.T @ sp.diags(wgt) @ jr).tocsc()
        hf = self.hess_f
        return (st.t.T @ hf @ st.t + n).tocsc()

    def held(self, z: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """Variables at a box bound whose gradient points out of the box."""
        return ((z <= self.zlo) & (grad > 0)) | ((z >= self.zhi) & (grad < 0))

    def projected_gradient(self, z: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """Gradient with the held components (:meth:`held`) zeroed."""
        return np.where(self.held(z, grad), 0.0, grad)


def row_scales(lb: np.ndarray, ub: np.ndarray, kinds: list[str]) -> np.ndarray:
    """Tolerance of each row: half-band, else the finite bound's magnitude [residual units]."""
    both = np.isfinite(lb) & np.isfinite(ub)
    one = np.where(np.isfinite(ub), np.abs(ub), np.abs(lb))
    s = np.where(both, (ub - lb) / 2, one)
    zero = ~(s > 0) | ~np.isfinite(s)
    if zero.any():
        s[zero] = [ZERO_BOUND_SCALE.get(kinds[i], 1.0) for i in np.flatnonzero(zero)]
    return s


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


def continuation(prob: PenaltyProblem, z0: np.ndarray, opts: dict, lam: dict, inner) -> tuple:
    """Rounds of ``inner(prob, z, round) -> (z, iterations, converged)`` with growing lambda.

    Returns:
        ``(z, info)`` with info ``rounds``, ``lambda_final``, ``iterations`` (per round),
        ``converged`` (per round), ``within_tolerance``, ``max_violation`` (per kind).
    """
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
        if not outside and conv:
            break
        for k in outside:
            lam[k] *= opts["growth"]
    info["lambda_final"] = dict(lam)
    info["within_tolerance"] = all(v <= 0 for v in info["max_violation"].values())
    return z, info


def _result(name, prob, z, info, hist, opts, setup, dt) -> SolveResult:
    ok = info["within_tolerance"] and info["converged"][-1]
    status = (
        "within_tolerance"
        if ok
        else ("max_rounds" if not info["within_tolerance"] else "not_stationary")
    )
    history = pd.DataFrame(hist, columns=["iter", "objective", "inf_pr", "penalty", "round"])
    info = {k: v for k, v in info.items() if k != "lambda"}
    return SolveResult(
        name,
        prob.nlp.unreduce(z),
        status,
        bool(ok),
        int(sum(info["iterations"])),
        dt,
        history,
        {**opts, "penalty": info},
        setup,
    )


def _start(nlp: RetargetingNLP, prob: PenaltyProblem) -> np.ndarray:
    return np.clip(nlp.reduce(nlp.w0), prob.zlo, prob.zhi)


def solve_penalty(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    """The paper's method: squared-hinge penalty minimised by L-BFGS-B, with continuation.

    Args:
        nlp: The built problem.
        options: See :data:`DEFAULTS` (``lambda0``, ``lambda`` per kind, ``growth``,
            ``max_rounds``, ``shrink``, ``max_iter`` per round, ``memory``, ``ftol``, ``gtol``).
    """
    t_setup = time.perf_counter()
    prob = PenaltyProblem(nlp, shrink=float((options or {}).get("shrink", DEFAULTS["shrink"])))
    # L-BFGS needs many more (cheap) iterations per round than Gauss-Newton.
    opts, lam = _options({"max_iter": LBFGS_MAX_ITER, **(options or {})}, prob.kinds)
    hist: list = []
    bounds = list(zip(prob.zlo, prob.zhi, strict=True))

    def inner(p: PenaltyProblem, z: np.ndarray, rnd: int):
        last: dict = {}

        def fun(x):
            st = p.evaluate(x)
            last["st"] = st
            return st.phi, st.grad

        def callback(x):
            st = last["st"]
            hist.append((len(hist), st.f, float(st.viol.max(initial=0.0)), st.phi, rnd))

        res = minimize(
            fun,
            z,
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            callback=callback,
            options={
                "maxiter": int(opts["max_iter"]),
                "maxcor": int(opts["memory"]),
                "ftol": opts["ftol"],
                "gtol": opts["gtol"],
                "maxfun": 5 * int(opts["max_iter"]),
            },
        )
        return res.x, res.nit, res.nit < int(opts["max_iter"])

    t0 = time.perf_counter()
    z, info = continuation(prob, _start(nlp, prob), opts, lam, inner)
    return _result("penalty", prob, z, info, hist, opts, t0 - t_setup, time.perf_counter() - t0)


def factorize(a: sp.spmatrix):
    """Sparse factorisation of a symmetric positive definite matrix; returns its solve.

    SuperLU in symmetric mode (minimum degree on A + A^T, diagonal pivots): on the demo
    (3282 variables) 2-5x less fill and time than the default COLAMD ordering.
    """
    lu = spla.splu(
        sp.csc_matrix(a),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )
    return lu.solve


def lm_round(prob: PenaltyProblem, z: np.ndarray, opts: dict, log) -> tuple:
    """One damped Gauss-Newton minimisation of phi at fixed lambda (projected on the box).

    Each iteration factorises ``N + mu diag(N)`` once (Marquardt damping; on the tiny test
    problem 7 rounds / 17 s against 13 rounds / 30 s with Levenberg's ``mu mean(diag N) I``,
    which freezes the low-curvature foot-pose variables. Before rows on squares were
    penalised by their square root, Marquardt had stalled on the demo) and
    backtracks along the projected step until phi decreases (Armijo); ``mu`` shrinks by 3
    after a full step that the quadratic model predicted well and grows by 4 after a
    shortened one. Variables at a box bound whose gradient points outwards are held
    (projected Newton). One factorisation per iteration: measured on the demo, a factorisation
    costs ~5 evaluations of phi, so backtracking is cheaper than LM's rejected steps.

    Returns:
        ``(z, iterations, stationary)``.
    """
    st = prob.evaluate(z)
    mu = float(opts.get("mu0", 1e-4))
    for it in range(1, int(opts["max_iter"]) + 1):
        assert st.grad is not None
        pg = prob.projected_gradient(z, st.grad)
        if np.abs(pg).max(initial=0.0) <= opts["gtol"]:
            return z, it - 1, True
        n = prob.gn_matrix(st)
        free = ~prob.held(z, st.grad)
        d = n.diagonal()
        a_full = (n + sp.diags(mu * np.maximum(d, 1e-6 * d.mean()))).tocsc()
        at_lo, at_hi = z <= prob.zlo, z >= prob.zhi
        dz = np.zeros_like(z)
        for _ in range(4):  # also hold bound variables the step would push out, re-solve
            a = a_full[free][:, free] if not free.all() else a_full
            dz[:] = 0.0
            dz[free] = -factorize(a)(pg[free])
            out = (at_lo & (dz < 0)) | (at_hi & (dz > 0))
            if not out.any():
                break
            free &= ~out
        slope = float(pg @ dz)
        alpha, trial = 1.0, None
        while alpha > 1e-8:
            z_new = np.clip(z + alpha * dz, prob.zlo, prob.zhi)
            trial = prob.evaluate(z_new, derivatives=False)
            if trial.phi <= st.phi + 1e-4 * alpha * slope:
                break
            alpha *= 0.5
        if trial is None or alpha <= 1e-8:
            return z, it, True  # no descent left along the Gauss-Newton step
        step = z_new - z
        pred = -(st.grad @ step + 0.5 * step @ (n @ step))
        actual = st.phi - trial.phi
        if alpha == 1.0 and pred > 0 and actual / pred > 0.75:
            mu = max(mu / 3, 1e-10)
        elif alpha < 1.0:
            mu *= 4
        rel = actual / max(abs(st.phi), 1e-300)
        z = z_new
        st = prob.evaluate(z)
        log(it, st)
        if rel < opts["ftol"] and alpha == 1.0:
            return z, it, True
    return z, int(opts["max_iter"]), False


def solve_penalty_gn(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    """The same squared-hinge problem by Levenberg-Marquardt on its normal equations.

    The objective is a sum of squares of residuals linear in the lifted variables (tracking,
    roughness, base and CoM second differences, foot anchor: its Hessian is the NLP's constant
    ``objective_hessian``) and each penalty row is the residual ``sqrt(lambda) h_r / s_r``, so
    the Gauss-Newton matrix is ``T^T H_f T + 2 sum lambda J^T J`` over the active rows.

    Args:
        nlp: The built problem.
        options: As :func:`solve_penalty` (``memory`` unused).
    """
    t_setup = time.perf_counter()
    prob = PenaltyProblem(nlp, shrink=float((options or {}).get("shrink", DEFAULTS["shrink"])))
    if prob.hess_f is None:
        raise SolverError("penalty-gn needs the NLP's objective_hessian (built by build_nlp)")
    opts, lam = _options(options, prob.kinds)
    hist: list = []

    def inner(p: PenaltyProblem, z: np.ndarray, rnd: int):
        def log(it, st):
            hist.append((len(hist), st.f, float(st.viol.max(initial=0.0)), st.phi, rnd))

        return lm_round(p, z, opts, log)

    t0 = time.perf_counter()
    z, info = continuation(prob, _start(nlp, prob), opts, lam, inner)
    return _result("penalty-gn", prob, z, info, hist, opts, t0 - t_setup, time.perf_counter() - t0)


__all__ = ["PenaltyProblem", "row_scales", "solve_penalty", "solve_penalty_gn"]
