"""A convexified Lagrangian Hessian for Ipopt: each sample's block projected onto the PSD cone.

The exact Hessian of the retargeting Lagrangian is indefinite far from the solution (the
constraint curvature ``sum_i lambda_i nabla^2 g_i`` of the kinematics), so Ipopt's inertia
correction adds ``delta_w I`` until the KKT matrix has the right inertia: measured on G1
(485 samples) ``delta_w`` up to ~30 in the first ~30 iterations, each costing several MUMPS
factorisations, and the large ``delta_w`` turns the step into a damped gradient step.

Here the Hessian is ``H_obj + sum_t P_t^T proj(H_t) P_t + proj(H_feet)``, with ``H_t`` the
per-sample block over ``z_t = [base_t, q_t, feet]`` (dense, (12 + N_J)^2), ``proj`` the
eigenvalue clip ``V max(Lambda, 0) V^T`` and ``P_t`` the chain rule of
:meth:`casretarget.smoothing.layout.Layout.sample_map`. ``H_obj`` (constant) is PSD, so the
sum is PSD: with a full-rank constraint Jacobian one factorisation per iteration suffices.
Only the step changes, not the KKT conditions: Ipopt converges to the same point (the
termination test uses the exact gradients). Window (ZMP) blocks are added exactly.

Two modes, measured on this shared 2-core machine (CPU seconds of the solve):

* ``project`` (``hessian: convexified``): no inertia correction at all, but the projected
  blocks are dense (G1 Hessian nnz 0.42 M against 0.24 M) and the callback costs ~0.2 s:
  G1 485 samples 41 iterations, 49.5 CPU s against the exact Hessian's 48, 26.8 CPU s.
* ``shift`` (``hessian: shifted``): ``H_t + delta_t I`` with ``delta_t = max(0,
  -lambda_min(H_t))``, the exact sparsity plus the block diagonals; no inertia correction
  either. Full problems (results/bench/speed.md): TALOS 82 iterations, 39.5 s against the
  exact Hessian's 122, 69.3 s; but G1 58 against 48 and demo 126 against 56 iterations. The
  shift persists at the solution (active constraints with curvature), so the last digits
  converge linearly; hence not the default.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casretarget.smoothing.layout import block_hessian_entries


def psd_projection(blocks: np.ndarray) -> np.ndarray:
    """Batched ``V max(Lambda, 0) V^T`` of symmetric (K, n, n) blocks.

    BLAS threads are limited to one: measured on G1 (485 blocks of 41 x 41) on this shared
    2-core machine, 0.07 s single-threaded against 3.2 s CPU with OpenBLAS's threads.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        lam, vec = np.linalg.eigh(blocks)
    else:
        with threadpool_limits(limits=1, user_api="blas"):
            lam, vec = np.linalg.eigh(blocks)
    return (vec * np.maximum(lam, 0.0)[:, None, :]) @ vec.transpose(0, 2, 1)


def psd_shift(blocks: np.ndarray) -> np.ndarray:
    """Per block the smallest ``delta >= 0`` making ``block + delta I`` PSD [-]."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        lam = np.linalg.eigvalsh(blocks)
    else:
        with threadpool_limits(limits=1, user_api="blas"):
            lam = np.linalg.eigvalsh(blocks)
    return np.maximum(-lam[:, 0], 0.0)


class ConvexifiedHessian(ca.Callback):
    """``hess_lag(x, p, lam_f, lam_g) -> triu(H)`` with PSD-projected sample blocks.

    Args:
        n: Number of variables.
        n_g: Number of constraints.
        block_values: ``(w, lam_g) -> (nnz, N_T)`` values of the per-sample frame Hessian
            blocks (local triplets ``rows``, ``cols`` over z_t, full symmetric pattern).
        rows, cols: Local triplets of those values.
        smap: :meth:`Layout.sample_map` ``(index, weight)``.
        exact: ``(w, lam_f, lam_g) -> triu`` of the remaining (exact) part, with sparsity.
    """

    def __init__(
        self, n, n_g, block_values, rows, cols, smap, exact: ca.Function, mode: str = "project"
    ) -> None:
        ca.Callback.__init__(self)
        self.mode = mode
        self.n, self.n_g = n, n_g
        self.block_values, self.exact = block_values, exact
        idx, wt = smap
        self.nt, self.nz = idx.shape[0], idx.shape[1]
        self.rows, self.cols = np.asarray(rows), np.asarray(cols)
        if mode == "project":  # every entry of the (dense) projected blocks
            full_r, full_c = np.meshgrid(np.arange(self.nz), np.arange(self.nz), indexing="ij")
            n_src = self.nz * self.nz
        else:  # shift: the diagonal of each block (the exact part carries the blocks)
            full_r = full_c = np.arange(self.nz)[None, :]
            n_src = self.nz
        r, c, w, src = block_hessian_entries(idx, wt, full_r.ravel(), full_c.ravel())
        ex = exact.sparsity_out(0)
        er, ec = (np.asarray(v, np.int64) for v in ex.get_triplet())
        lin = np.concatenate([c * n + r, ec * n + er])
        uniq, target = np.unique(lin, return_inverse=True)
        self.pattern_rows, self.pattern_cols = uniq % n, uniq // n
        m = len(r)
        self.scatter = sp.csr_matrix((w, (target[:m], src)), shape=(len(uniq), self.nt * n_src))
        self.exact_scatter = sp.csr_matrix(
            (np.ones(len(er)), (target[m:], np.arange(len(er)))), shape=(len(uniq), len(er))
        )
        indptr = np.searchsorted(self.pattern_cols, np.arange(n + 1))
        self.sparsity = ca.Sparsity(n, n, indptr.tolist(), self.pattern_rows.tolist())
        self.construct("hess_lag_convexified", {"enable_fd": False})

    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ["x", "p", "lam_f", "lam_g"][i]

    def get_name_out(self, i):
        return "triu_hess_gamma_x_x"

    def get_sparsity_in(self, i):
        sizes = (self.n, 0, 1, self.n_g)
        return ca.Sparsity.dense(sizes[i], 1)

    def get_sparsity_out(self, i):
        return self.sparsity

    def eval(self, arg):
        x, lam_f, lam_g = arg[0], arg[2], arg[3]
        vals = np.array(self.block_values(x, lam_g))  # (nnz, N_T)
        dense = np.zeros((self.nt, self.nz, self.nz))
        dense[:, self.rows, self.cols] = vals.T
        if self.mode == "project":
            extra = psd_projection(dense).ravel()
        else:
            extra = np.repeat(psd_shift(dense), self.nz)
        ex = np.array(self.exact(x, [], lam_f, lam_g).nonzeros())
        nz = self.scatter @ extra + self.exact_scatter @ ex
        return [ca.DM(self.sparsity, nz)]


__all__ = ["ConvexifiedHessian", "psd_projection"]
