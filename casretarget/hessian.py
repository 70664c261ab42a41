"""Exact Lagrangian Hessian of the retargeting NLP, assembled from per-sample SX blocks.

CasADi's automatic Hessian of the MX graph differentiates the mapped kinematics once per
colour of the Hessian sparsity, which costs ~0.7 ms per sample and iteration on G1; and
``expand=True`` (one big SX graph) evaluates fast but takes ~0.07 s per sample to build. Here
each sample's Hessian block is one small SX function (symbolic second derivatives of the
frame residuals, CoM and window residuals), mapped over samples, and scattered into the upper
triangle with one constant sparse matrix: fast to build and to evaluate. The objective is
quadratic, so its Hessian is a constant computed once. Lifting equalities and spline terms are
linear and contribute nothing.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp


def _block_function(z_parts: list, lam: list, expr: ca.SX, name: str):
    """SX function (parts..., lams...) -> nonzeros of the Hessian of expr w.r.t. the parts."""
    z = ca.vertcat(*z_parts)
    h = ca.hessian(expr, z)[0]
    rows, cols = h.sparsity().get_triplet()
    nz = ca.vertcat(*h.nonzeros()) if h.nnz() else ca.SX.zeros(0, 1)
    return ca.Function(name, [*z_parts, *lam], [nz]), np.array(rows, int), np.array(cols, int)


class HessianAssembler:
    """Collects (values, global rows, global cols) contributions and builds ``hess_lag``."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.values: list[ca.MX] = []
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []

    def add(self, values: ca.MX, rows: np.ndarray, cols: np.ndarray) -> None:
        """``values`` (column, len(rows)) land at (rows, cols) of the full Hessian."""
        self.values.append(values)
        self.rows.append(np.asarray(rows, int).ravel())
        self.cols.append(np.asarray(cols, int).ravel())

    def build(self, w: ca.MX, lam_f: ca.MX, lam_g: ca.MX) -> ca.Function:
        """``hess_lag(x, p, lam_f, lam_g) -> triu(H)`` for ``nlpsol``."""
        r = np.concatenate(self.rows)
        c = np.concatenate(self.cols)
        keep = r <= c  # blocks are symmetric: keep the upper triangle once
        idx = np.flatnonzero(keep)
        rr, cc = r[keep], c[keep]
        pattern = sp.csc_matrix((np.ones(len(rr)), (rr, cc)), shape=(self.n, self.n))
        pattern.sum_duplicates()
        pattern.sort_indices()
        lookup = sp.csc_matrix(
            (np.arange(pattern.nnz) + 1.0, pattern.indices, pattern.indptr), shape=pattern.shape
        )
        target = np.asarray(lookup[rr, cc]).ravel().astype(int) - 1
        scatter = sp.csc_matrix((np.ones(len(idx)), (target, idx)), shape=(pattern.nnz, len(r)))
        v = ca.vertcat(*self.values)
        nz = ca.mtimes(ca.DM(scatter), v)
        sparsity = ca.Sparsity(self.n, self.n, pattern.indptr.tolist(), pattern.indices.tolist())
        h = ca.MX(sparsity, nz)
        p = ca.MX.sym("p", 0, 1)
        return ca.Function(
            "hess_lag",
            [w, p, lam_f, lam_g],
            [h],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )


def constant_hessian(f: ca.MX, w: ca.MX, w0: np.ndarray) -> sp.coo_matrix:
    """Hessian of a quadratic objective (evaluated once) as a sparse matrix."""
    h = ca.Function("hf", [w], [ca.hessian(f, w)[0]])(w0)
    return sp.coo_matrix(h.sparse())
