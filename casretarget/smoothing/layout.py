"""Index arithmetic of the retargeting NLP's decision vector, in one place.

``w = [vec(C), x_1 .. x_NT, feet]`` with ``vec(C)`` column-major (joint-major: coefficient k
of joint j at ``j N_B + k``), ``x_t = [base_t (6), q_t (N_J, lifted formulation only),
c_t (3, when the CoM is lifted)]`` and ``feet = [x_l, y_l, yaw_l, x_r, y_r, yaw_r]``.

Two formulations share it:

* ``lifted``: q_t is a variable tied by ``q_t - B_t C = 0`` (KKT ~50k rows on G1, 485
  samples).
* ``reduced``: q_t = B_t C substituted. The per-sample derivative blocks over
  ``z_t = [base_t, q_t, feet]`` are carried to w by the chain rule through the sparse basis:
  each q-entry of a block lands on the (at most) 4 coefficients active at sample t with
  weight ``B_tk`` (Jacobian) or ``B_tk B_tl`` (Hessian). :meth:`Layout.sample_map` gives
  that map; :class:`casretarget.smoothing.derivatives.SparseAssembler` applies it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

FORMULATIONS = ("reduced", "lifted")


@dataclass(frozen=True)
class Layout:
    """Where each variable lives in ``w``.

    Attributes:
        n_basis: N_B.
        n_joints: N_J.
        n_frames: N_T.
        lifted_q: q_t are variables (lifted formulation).
        lifted_com: c_t are variables (needed by window terms and the CoM-acceleration cost).
    """

    n_basis: int
    n_joints: int
    n_frames: int
    lifted_q: bool
    lifted_com: bool

    @property
    def n_coef(self) -> int:
        """N_B N_J."""
        return self.n_basis * self.n_joints

    @property
    def nx(self) -> int:
        """Variables per sample."""
        return 6 + (self.n_joints if self.lifted_q else 0) + (3 if self.lifted_com else 0)

    @property
    def feet0(self) -> int:
        """Index of the first foot variable."""
        return self.n_coef + self.nx * self.n_frames

    @property
    def n(self) -> int:
        """Length of w."""
        return self.feet0 + 6

    @property
    def samples(self) -> slice:
        """The per-sample block of w (reshape to (N_T, nx))."""
        return slice(self.n_coef, self.feet0)

    @property
    def q_offset(self) -> int:
        """Offset of q_t inside x_t (lifted only)."""
        return 6

    @property
    def com_offset(self) -> int:
        """Offset of c_t inside x_t (when lifted)."""
        return 6 + (self.n_joints if self.lifted_q else 0)

    def coef_index(self, k, j):
        """Index of coefficient k of joint j."""
        return np.asarray(j) * self.n_basis + np.asarray(k)

    def sample_index(self, t, i):
        """Index of entry i of x_t."""
        return self.n_coef + np.asarray(t) * self.nx + np.asarray(i)

    def com_index(self, t, i):
        """Index of CoM coordinate i of sample t (lifted CoM)."""
        return self.sample_index(t, self.com_offset + np.asarray(i))

    def sample_map(self, basis: sp.spmatrix) -> tuple[np.ndarray, np.ndarray]:
        """Chain rule from a per-sample block over ``z_t = [base_t, q_t, feet]`` to w.

        Args:
            basis: Basis matrix B (N_T x N_B) [-].

        Returns:
            ``(index, weight)``, each (N_T, 12 + N_J, 4): local entry i of sample t is
            ``sum_m weight[t, i, m] * w[index[t, i, m]]`` (unused slots have weight 0).
        """
        nt, nj = self.n_frames, self.n_joints
        nz = 12 + nj
        idx = np.zeros((nt, nz, 4), np.int64)
        wt = np.zeros((nt, nz, 4))
        t = np.arange(nt)[:, None]
        idx[:, :6, 0] = self.sample_index(t, np.arange(6)[None, :])
        idx[:, 6 + nj :, 0] = self.feet0 + np.arange(6)[None, :]
        wt[:, :6, 0] = wt[:, 6 + nj :, 0] = 1.0
        if self.lifted_q:
            idx[:, 6 : 6 + nj, 0] = self.sample_index(t, 6 + np.arange(nj)[None, :])
            wt[:, 6 : 6 + nj, 0] = 1.0
            return idx, wt
        b = sp.csr_matrix(basis)
        b.sort_indices()
        for s in range(nt):
            ks, vs = b.indices[b.indptr[s] : b.indptr[s + 1]], b.data[b.indptr[s] : b.indptr[s + 1]]
            m = len(ks)
            idx[s, 6 : 6 + nj, :m] = self.coef_index(ks[None, :], np.arange(nj)[:, None])
            wt[s, 6 : 6 + nj, :m] = vs[None, :]
        return idx, wt


def block_jacobian_entries(
    index: np.ndarray, weight: np.ndarray, cols: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Global columns, weights and sources of a mapped per-sample Jacobian block.

    Args:
        index, weight: :meth:`Layout.sample_map` (N_T, n_z, 4).
        cols: Local column of each of the block's nnz entries.

    Returns:
        ``(cols, weights, source)`` each (N_T, nnz, 4); ``source = e + nnz t`` indexes the
        mapped block values ``vec(vals)`` (nnz x N_T, column-major).
    """
    nt, nnz = index.shape[0], len(cols)
    src = np.arange(nnz)[None, :, None] + nnz * np.arange(nt)[:, None, None]
    return index[:, cols, :], weight[:, cols, :], np.broadcast_to(src, (nt, nnz, 4))


def block_hessian_entries(
    index: np.ndarray, weight: np.ndarray, rows: np.ndarray, cols: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Global (row, col), weights and sources of a mapped per-sample Hessian block.

    ``H_w += sum_t P_t^T H_t P_t`` entry by entry: local (a, b) goes to every
    ``(index[t, a, m], index[t, b, n])`` with weight ``weight[t, a, m] weight[t, b, n]``.
    Only upper-triangle entries with nonzero weight are returned.
    """
    nt, nnz = index.shape[0], len(rows)
    k = int(max(1, (weight != 0).sum(axis=2).max()))  # slots in use: 1 lifted, 4 reduced
    ra, wa = index[:, rows, :k, None], weight[:, rows, :k, None]
    cb, wb = index[:, cols, None, :k], weight[:, cols, None, :k]
    r = np.broadcast_to(ra, (nt, nnz, k, k))
    c = np.broadcast_to(cb, (nt, nnz, k, k))
    w = wa * wb
    src = np.broadcast_to(
        np.arange(nnz)[None, :, None, None] + nnz * np.arange(nt)[:, None, None, None],
        (nt, nnz, k, k),
    )
    keep = (w != 0) & (r <= c)
    return r[keep], c[keep], w[keep], src[keep]


__all__ = ["FORMULATIONS", "Layout", "block_hessian_entries", "block_jacobian_entries"]
