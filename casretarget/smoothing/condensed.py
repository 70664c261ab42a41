"""The condensed Newton matrix ``K = W + J^T S J`` of the reduced NLP, assembled per sample.

Why: forming ``J^T S J`` with scipy from the assembled Jacobian (0.91 M nonzeros on the G1
squat) and the sparse Hessian cost 0.11 s + 0.07 s per interior-point iteration, more than the
factorisation. Every frame row of sample t depends only on ``z_t = [base_t, q_t, feet, c_t]``
(6 + N_J + 6 + 3 variables), so its part of K is the small dense matrix

    M_t = H_t + J_t^T S_t J_t     (z-space, 44 x 44 on G1),

carried to the coefficients by ``q_t = B_t C``: the q-q part of K on the 4 coefficient blocks
active in knot interval k is ``sum_{t in k} (b_t b_t^T) (x) M_t,qq``, one small matrix product
per interval. Window rows (the ZMP term over three samples' CoM) are handled the same way
over ``[c_{t-1}, c_t, c_{t+1}, feet]``; the remaining rows (linear spline rows, foot-pose rows)
are few and go through scipy. The pattern of K is fixed, so each evaluation scatters values
into the slots found at the first one, already in the factorisation's order.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casretarget.base.errors import SolverError
from casretarget.base.pool import in_pair
from casretarget.smoothing.derivatives import buffered_map, compiled, threads

__all__ = ["CondensedAssembly", "first_basis"]


def unique_pairs(major: np.ndarray, minor: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(major * n + minor, return_inverse=True)`` by a counting sort on ``major``
    and small sorts within each (scipy's ``coo_tocsr`` and ``csr_sort_indices``). Why: the
    global sort of the pattern's ~6 M entries was the largest part of the first K on the
    full trial (argsort 0.15 s of 0.75 s); on random pairs of that size 0.86 -> 0.51 s."""
    from scipy.sparse import _sparsetools

    m = len(major)
    ptr, minor_s, src = np.empty(n + 1, np.int64), np.empty(m, np.int64), np.empty(m, np.int64)
    _sparsetools.coo_tocsr(n, n, m, np.asarray(major, np.int64), np.asarray(minor, np.int64),
                           np.arange(m, dtype=np.int64), ptr, minor_s, src)  # fmt: skip
    _sparsetools.csr_sort_indices(n, ptr, minor_s, src)
    major_s = np.repeat(np.arange(n, dtype=np.int64), np.diff(ptr))
    new = np.ones(m, bool)
    if m > 1:
        new[1:] = (minor_s[1:] != minor_s[:-1]) | (major_s[1:] != major_s[:-1])
    inverse = np.empty(m, np.int64)
    inverse[src] = np.cumsum(new) - 1
    return major_s[new] * n + minor_s[new], inverse


def first_basis(basis: sp.csr_matrix) -> np.ndarray:
    """Index of the first active basis function of every sample (row of the basis matrix
    ``B``; each row holds the up to 4 nonzeros of a cubic B-spline)."""
    b = sp.csr_matrix(basis)
    b.sort_indices()
    counts = np.diff(b.indptr)
    if np.any(counts == 0):
        raise SolverError("condensed assembly: a sample without an active basis function")
    return b.indices[b.indptr[:-1]].astype(np.int64)


def _dense(vals: np.ndarray, rows: np.ndarray, cols: np.ndarray, shape) -> np.ndarray:
    """Mapped block nonzeros ``(nnz, N)`` (column-major per sample) -> dense ``(N, *shape)``."""
    vals = np.asarray(vals).reshape(len(rows), -1, order="F")
    out = np.zeros((vals.shape[1], *shape))
    out[:, rows, cols] = vals.T
    return out


def full(lower: sp.csc_matrix) -> sp.csc_matrix:
    """The symmetric matrix whose lower triangle is ``lower``."""
    return (lower + lower.T - sp.diags(lower.diagonal())).tocsc()


def quadratic(lower: sp.csc_matrix, v: np.ndarray) -> float:
    """``v^T K v`` of the symmetric K whose lower triangle is ``lower``."""
    return float(2.0 * v @ (lower @ v) - (lower.diagonal() * v) @ v)


def _sx_block(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray, nz) -> ca.SX:
    """The SX matrix with nonzeros ``nz`` at ``(rows, cols)`` (column-major, as
    ``get_triplet`` gives them)."""
    sparsity = ca.Sparsity.triplet(n_rows, n_cols, rows.tolist(), cols.tolist())
    r, c = sparsity.get_triplet()
    if list(r) != rows.tolist() or list(c) != cols.tolist():
        raise SolverError("condensed assembly: block nonzeros not in column-major order")
    return ca.SX(sparsity, nz)


_NEWTON_BLOCKS: dict = {}  # (id(jfn), id(hfn), ...) -> (jfn, hfn, function): kept alive


def newton_block(jfn, jr, jc, hfn, hr, hc, m_rows: int, lifted: bool, hessian: bool):
    """SX function ``(base, q, feet, lam, lam_c, w) -> M_t`` (dense, symmetric) of one
    sample: ``H_t + J_t^T diag(w) J_t`` over ``z_t = [base, q, feet, (c_t)]``, ``J_t`` the
    first ``m_rows`` rows of the frame Jacobian block (plus ``-I`` on the lifted CoM ``c_t``
    of the CoM rows), ``H_t`` the frame Hessian block (left out when ``hessian`` is False).

    Why one function: the product in numpy on the dense ``J_t`` (485 x 32 x 44 on G1) and
    the scatter of the Jacobian and Hessian nonzeros into dense buffers cost 11 ms per
    evaluation; here the product runs on the nonzeros of ``J_t``, its lower triangle only
    (mirrored): 45k instructions against 57k for the full product. Measured on the G1 squat
    (compiled, 1 BLAS thread, same process): 14.9 -> 8.2 ms per evaluation. ``ca.cse`` (the
    Jacobian's and the Hessian's common subexpressions shared: 40k instructions) gave
    7.95 ms, gcc -O1 finds most of them, and cost 0.33 s of set-up per process: not used.
    Thread maps (``map(n, "thread", 2)``) ran serially (G1 solve 1.99 -> 2.18 s); two
    halves in Python threads bought 0.264 -> 0.217 s of a ~2.1 s solve. The compiled block
    is now evaluated by the map kernel (:class:`~casretarget.smoothing.derivatives.
    CompiledMap`: a C loop, the second half on a second thread), which measured 10 % off a
    whole solve.

    Cached per block functions (their digest for :func:`compiled` is computed once).
    """
    key = (id(jfn), id(hfn), m_rows, lifted, hessian)
    hit = _NEWTON_BLOCKS.get(key)
    if hit is not None and hit[0] is jfn and hit[1] is hfn:
        return hit[2]
    nz0 = int(jfn.nnz_in(0) + jfn.nnz_in(1) + jfn.nnz_in(2))
    ins = [ca.SX.sym(n, jfn.nnz_in(i)) for i, n in enumerate(("b", "q", "f"))]
    lam, lam_c = ca.SX.sym("lg", hfn.nnz_in(3)), ca.SX.sym("lc", hfn.nnz_in(4))
    w = ca.SX.sym("w", m_rows)
    keep = np.flatnonzero(jr < m_rows)
    jnz = jfn(*ins)
    jac = _sx_block(m_rows, nz0, jr[keep], jc[keep], jnz[keep.tolist()])
    hess = _sx_block(nz0, nz0, hr, hc, hfn(*ins, lam, lam_c))
    if lifted:
        jac = ca.horzcat(jac, ca.vertcat(ca.SX(m_rows - 3, 3), -ca.SX.eye(3)))
        hess = ca.diagcat(hess, ca.SX(3, 3))
    m = ca.mtimes(jac.T, ca.mtimes(ca.diag(w), jac))
    if hessian:
        m = m + hess
    m = ca.densify(ca.tril(m) + ca.tril(m, False).T)
    out = ca.Function("frame_newton", [*ins, lam, lam_c, w], [m])
    _NEWTON_BLOCKS[key] = (jfn, hfn, out)
    return out


class CondensedAssembly:
    """Evaluates ``K`` (time-ordered CSC, its lower triangle: :func:`full` gives the whole
    matrix) for the interior point.

    Why the lower triangle only: the fronts read no other, and the entries to sum and store
    halve (measured on the G1 squat: summing 5.1 -> 1.9 ms, CSC 1.7 -> 0.4 ms per iteration).

    Args:
        nlp: The reduced-formulation :class:`~casretarget.smoothing.nlp.RetargetingNLP`.
        perm: Elimination order (``perm[i]`` is the variable eliminated i-th).
        sf: Objective scale.
        sg: Row scales.
        convexify: Project each sample's Hessian block onto the PSD cone (K is then positive
            semidefinite by construction: no inertia correction).
        compile_blocks: Evaluate the per-sample blocks as compiled C
            (:func:`~casretarget.smoothing.derivatives.compiled`).
        rows: The solver's :class:`~casretarget.smoothing.numeric.NumericRows`, whose frame
            Jacobian at the same point is reused (else evaluated here).
    """

    def __init__(
        self,
        nlp,
        perm: np.ndarray,
        sf: float,
        sg: np.ndarray,
        convexify: bool = False,
        compile_blocks: bool = False,
        rows=None,
    ) -> None:
        from casretarget.smoothing.nlp import sample_blocks

        lay = nlp.layout
        blocks = sample_blocks(nlp)
        self.nlp, self.lay, self.sf, self.sg = nlp, lay, sf, sg
        self.convexify = convexify
        self.nt, self.nj = lay.n_frames, lay.n_joints
        wfn = blocks["window"]
        self.jfn, self.jr, self.jc = blocks["frame_jac"]
        self.hfn, self.hr, self.hc = blocks["frame_hess"]
        self.n_gf = int(nlp.frame_function.size1_out(0))
        self.feet_rows, self.window_cols = blocks["feet_rows"], blocks["window_cols"]
        cc = compiled if compile_blocks else (lambda f: f)
        self.rows = rows
        self.m_rows = self.n_gf + (3 if lay.lifted_com else 0)
        fused = newton_block(self.jfn, self.jr, self.jc, self.hfn, self.hr, self.hc,
                             self.m_rows, lay.lifted_com, not convexify)  # fmt: skip
        self.bmap = buffered_map(cc(fused), self.nt)
        self.hmap = buffered_map(cc(self.hfn), self.nt) if convexify else None
        self.wfn = wfn if lay.lifted_com else None
        if self.wfn is not None:
            self.jw, self.wr, self.wc = blocks["window_jac"]
            self.hw, self.hwr, self.hwc = blocks["window_hess"]
            self.jwmap = buffered_map(cc(self.jw), self.nt - 2)
            self.hwmap = buffered_map(cc(self.hw), self.nt - 2)
        self.inv = np.empty_like(perm)
        self.inv[perm] = np.arange(len(perm))
        self._rows()
        self._basis()
        self._sample_map()
        self._interval_setup()
        self._feet_terms()
        self.slots: np.ndarray | None = None
        self.parallel = threads() > 1

    # --- set-up ---------------------------------------------------------------------------

    def _rows(self) -> None:
        """Global row of every per-sample and per-window residual; the rest."""
        nlp, lay, nt, n_gf = self.nlp, self.lay, self.nt, self.n_gf
        t = np.arange(nt)[:, None]
        rows = [np.arange(n_gf)[None, :] * nt + t]
        if lay.lifted_com:
            c0 = min(b.start for b in nlp.blocks if b.kind == "com_lift")
            rows.append(c0 + 3 * t + np.arange(3)[None, :])
        self.frame_rows = np.hstack(rows)  # (N_T, n_gf [+ 3])
        used = [self.frame_rows.ravel()]
        if self.wfn is not None:
            nw = nt - 2
            w0 = min(b.start for b in nlp.blocks if b.per_frame and b.first_sample == 1)
            nwr = self.wfn.size1_out(0)
            self.window_rows = w0 + np.arange(nwr)[None, :] * nw + np.arange(nw)[:, None]
            used.append(self.window_rows.ravel())
        mask = np.ones(int(nlp.g.numel()), bool)
        mask[np.concatenate(used)] = False
        self.rest_rows = np.flatnonzero(mask)

    def _basis(self) -> None:
        """First active basis index and the 4 basis values of every sample."""
        b = sp.csr_matrix(self.nlp.spline.basis(self.nlp.time))
        self.k0 = first_basis(b)
        row = np.repeat(np.arange(self.nt), np.diff(b.indptr))
        self.bv = np.zeros((self.nt, 4))
        self.bv[row, b.indices - self.k0[row]] = b.data
        self.intervals = [np.flatnonzero(self.k0 == k) for k in np.unique(self.k0)]
        # Samples are in time order, so each interval's samples are a contiguous range.
        self.ranges = [(int(i[0]), int(i[-1]) + 1) for i in self.intervals]
        if any(b - a != len(i) for (a, b), i in zip(self.ranges, self.intervals, strict=True)):
            raise SolverError("condensed assembly: samples are not in time order")

    def _feet_terms(self) -> None:
        """Hessian functions of the rows on the foot poses alone (``foot_stance``)."""
        from casretarget.smoothing.derivatives import block_function

        self.feet_terms = []
        for b, gfe, fsx in self.feet_rows:
            lam = ca.SX.sym("ls", gfe.numel())
            fh, r, c = block_function([fsx], [lam], ca.dot(lam, gfe), "feet_hess")
            self.feet_terms.append((b.start, b.stop, fh, r, c))

    # --- evaluation ---------------------------------------------------------------------

    def _sample_blocks(self, x, y_s: np.ndarray, sig: np.ndarray) -> np.ndarray:
        """``M_t`` (N_T, nz, nz) over ``z_t = [base, q, feet, (c_t)]``: one call of the
        compiled :func:`newton_block` mapped over the samples (its output buffer, valid until
        the next call)."""
        nt, n_gf = self.nt, self.n_gf
        nz = 12 + self.nj + (3 if self.lay.lifted_com else 0)
        base, q, feet_t = self.rows.inputs(x)[:3] if self.rows else self.nlp.frame_inputs(x)
        lam = y_s[self.frame_rows]
        lam_c = lam[:, n_gf:].T if self.lay.lifted_com else np.zeros((3, nt))
        weights = (sig * self.sg**2)[self.frame_rows]  # rows scaled by sg
        args = (base, q, feet_t, lam[:, :n_gf].T, lam_c)
        out = self.bmap(*args, weights.T)[0].reshape(nt, nz, nz)  # symmetric: [t, col, row]
        if self.convexify:  # each sample's curvature projected onto the PSD cone
            assert self.hmap is not None
            nz0 = 12 + self.nj
            hess = np.zeros((nt, nz, nz))
            hess[:, :nz0, :nz0] = _dense(self.hmap(*args)[0], self.hr, self.hc, (nz0, nz0))
            lam_h, vec = np.linalg.eigh(hess)
            out += np.matmul(vec * np.maximum(lam_h, 0.0)[:, None, :], vec.transpose(0, 2, 1))
        return out

    def _sample_map(self) -> None:
        """Where the entries of the dense blocks ``M_t`` go in K, as ``(source, row, col,
        weight)`` with ``source`` the flat position in the ``(N_T, nz, nz)`` buffer: x-x,
        feet-x and feet-feet (summed over the samples) with weight 1, q-x to the coefficients
        (k0 + a, j) with weight ``b_t[a]``; both triangles (the summing matrix keeps the
        lower one; q-x given in the lower one). The q-q and q-feet parts go through
        :meth:`_interval_values`.

        Why a map instead of values: the summing matrix reads the block buffer itself, so the
        ~0.6 M values of these parts (G1) are neither sliced out, weighted nor concatenated
        each iteration (measured, G1 squat: 4.2 ms of 19.5 ms per assembly)."""
        lay, nj, nt = self.lay, self.nj, self.nt
        nz0 = 12 + nj
        nz = nz0 + (3 if lay.lifted_com else 0)
        xi = np.r_[np.arange(6), np.arange(nz0, nz)]  # base, lifted CoM
        xcols = lay.sample_index(
            np.arange(nt)[:, None],
            np.r_[np.arange(6), lay.com_offset + np.arange(len(xi) - 6)][None, :],
        )
        qi, fi = 6 + np.arange(nj), 6 + nj + np.arange(6)  # q and feet in z_t
        fcols = lay.feet0 + np.arange(6)
        t = np.arange(nt)
        coef = lay.coef_index(self.k0[:, None, None] + np.arange(4)[None, :, None],
                              np.arange(nj)[None, None, :])  # (N_T, 4, nj)  # fmt: skip
        parts: list[Any] = [  # (buffer [t, a, b], row, col, weight): a and b index z_t
            ((t[:, None, None], xi[None, :, None], xi[None, None, :]),
             xcols[:, :, None], xcols[:, None, :], 1.0),
            ((t[:, None, None], fi[None, :, None], xi[None, None, :]),
             fcols[None, :, None], xcols[:, None, :], 1.0),
            ((t[:, None, None], fi[None, :, None], fi[None, None, :]),
             fcols[None, :, None], fcols[None, None, :], 1.0),
            ((t[:, None, None, None], qi[None, None, :, None], xi[None, None, None, :]),
             coef[..., None], xcols[:, None, None, :], self.bv[:, :, None, None]),
        ]  # fmt: skip
        out = []
        for (tt, a, b), r, c, w in parts:
            src = (tt * nz + a) * nz + b
            arrays = np.broadcast_arrays(src, np.asarray(r), np.asarray(c), np.asarray(w, float))
            out.append([v.ravel() for v in arrays])
        # q-x holds one triangle: put it in the lower one of the elimination order (a
        # separator sample is eliminated after a coefficient it touches: time_groups, arms)
        src, r, c, w = out[-1]
        swap = self.inv[r] < self.inv[c]
        out[-1] = [src, np.where(swap, c, r), np.where(swap, r, c), w]
        self.direct = tuple(np.concatenate([o[i] for o in out]) for i in range(4))
        self.n_block = nt * nz * nz

    def _interval_setup(self) -> None:
        """Padded per-interval sample indices and basis weights for :meth:`_interval_values`
        (every interval as long as the longest; padding rows weighted 0)."""
        lens = [e - a for a, e in self.ranges]
        n_int, width = len(self.ranges), max(lens)
        self.pad_idx = np.zeros((n_int, width), np.int64)
        self.pad_b = np.zeros((n_int, 4, width))
        self.combos = [(a, b) for a in range(4) for b in range(a + 1)]  # coefficient blocks
        self.pad_bb = np.zeros((n_int, len(self.combos), width))
        for i, (a, e) in enumerate(self.ranges):
            self.pad_idx[i] = a
            self.pad_idx[i, : e - a] = np.arange(a, e)
            bv = self.bv[a:e]
            self.pad_b[i, :, : e - a] = bv.T
            for p, (ka, kb) in enumerate(self.combos):
                self.pad_bb[i, p, : e - a] = bv[:, ka] * bv[:, kb]

    def _interval_values(self, m: np.ndarray, lo: int, hi: int) -> list[np.ndarray]:
        """q-q (the coefficient blocks ``a >= b`` only: :meth:`_interval_pattern` puts each
        in the lower triangle)
        and q-feet parts of K, one batched product over the knot intervals: ``sum_t b_t[a]
        b_t[b] M_t,qq`` and ``sum_t b_t[a] M_t,qf``.

        Why batched and lower: 30 products per interval in a Python loop, all 16 block pairs,
        cost 3.2 ms on the G1 squat, this 1.5 ms (same process). ``lo:hi``: the knot
        intervals to compute (their values are consecutive in the output)."""
        nj, n_int = self.nj, hi - lo
        qs, fs = slice(6, 6 + nj), slice(6 + nj, 12 + nj)
        idx = self.pad_idx[lo:hi]
        width = idx.shape[1]
        mqq = m[:, qs, qs][idx].reshape(n_int, width, nj * nj)
        mqf = m[:, qs, fs][idx].reshape(n_int, width, nj * 6)
        return [np.matmul(self.pad_bb[lo:hi], mqq).ravel(),
                np.matmul(self.pad_b[lo:hi], mqf).ravel()]  # fmt: skip

    def _interval_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of :meth:`_interval_values`, all intervals at once (a loop over the
        intervals and block pairs cost 118 ms on the full trial's 198 intervals)."""
        lay, nj = self.lay, self.nj
        k0 = self.k0[[a for a, _ in self.ranges]]
        cf = lay.coef_index(k0[:, None, None] + np.arange(4)[None, :, None],
                            np.arange(nj)[None, None, :])  # (intervals, 4, nj)  # fmt: skip
        ka, kb = (np.array(v) for v in zip(*self.combos, strict=True))
        rq, cq = np.broadcast_arrays(cf[:, ka, :, None], cf[:, kb, None, :])
        fcols = lay.feet0 + np.arange(6)
        rf, cf_ = np.broadcast_arrays(fcols[None, None, None, :], cf[:, :, :, None])
        rows = np.concatenate([rq.ravel(), rf.ravel()])
        cols = np.concatenate([cq.ravel(), cf_.ravel()])
        # Of the off-diagonal coefficient blocks (a > b) only one of each pair of symmetric
        # entries is computed: put it in the lower triangle of the elimination order (where
        # an arm runs back in time, c_{k+1} is eliminated before c_k: time_groups with arms).
        # The diagonal blocks and the feet rows hold both triangles or the lower one already.
        off_q = np.broadcast_to((ka != kb)[None, :, None, None], rq.shape).ravel()
        off = np.concatenate([off_q, np.zeros(rf.size, bool)])
        swap = off & (self.inv[rows] < self.inv[cols])
        return np.where(swap, cols, rows), np.where(swap, rows, cols)

    def _window_entries(self, y_s: np.ndarray, sig: np.ndarray, x: np.ndarray):
        """(rows, cols, values) of the window blocks over ``[c_{t-1}, c_t, c_{t+1}, feet]``."""
        lay, nw = self.lay, self.nt - 2
        xs = x[lay.samples].reshape(lay.n_frames, lay.nx)
        cw = xs[:, lay.com_offset : lay.com_offset + 3].T  # lifted CoM
        feet = np.tile(x[lay.feet0 :][:, None], (1, nw))
        ins = (cw[:, :-2], cw[:, 1:-1], cw[:, 2:], feet)
        nwr = self.window_rows.shape[1]
        jac = _dense(self.jwmap(*ins)[0], self.wr, self.wc, (nwr, 15))
        jac *= self.sg[self.window_rows][:, :, None]
        hess = _dense(self.hwmap(*ins, y_s[self.window_rows].T)[0], self.hwr, self.hwc, (15, 15))
        m = hess + np.matmul(jac.transpose(0, 2, 1), sig[self.window_rows][:, :, None] * jac)
        if self.slots is not None:
            return [], [], [m.ravel()]
        cols = self.window_cols(np.arange(15))  # (nw, 15)
        return [np.broadcast_to(cols[:, :, None], m.shape).ravel()], \
            [np.broadcast_to(cols[:, None, :], m.shape).ravel()], [m.ravel()]  # fmt: skip

    def _rest_pairs(self, jac: sp.csr_matrix) -> None:
        """Entry pairs (same row) of the remaining rows' Jacobian: ``J^T S J`` on a fixed
        pattern (scipy's product drops zeros, which would move every later slot)."""
        jr = jac[self.rest_rows]
        lens = np.diff(jr.indptr).astype(np.int64)
        sq = lens**2  # every ordered pair of a row's entries (a row-major meshgrid per row)
        pr = np.repeat(np.arange(len(lens)), sq)
        p = np.arange(int(sq.sum())) - np.repeat(np.cumsum(sq) - sq, sq)
        start, length = np.repeat(jr.indptr[:-1].astype(np.int64), sq), np.repeat(lens, sq)
        ki, kj = start + p // np.maximum(length, 1), start + p % np.maximum(length, 1)
        cat = [pr, jr.indices[ki], jr.indices[kj], ki, kj]
        self.rest = tuple(cat)
        self.rest_nnz = jr.nnz

    def _rest_entries(self, jac: sp.csr_matrix, y_s: np.ndarray, sig: np.ndarray, x):
        """Objective Hessian, foot-pose rows' Hessian and ``J^T S J`` of the remaining rows."""
        hf = sp.coo_matrix(self.nlp.objective_hessian)
        jr = jac[self.rest_rows]
        if jr.nnz != self.rest_nnz:
            raise SolverError("interior point: the Jacobian's pattern changed")
        pr, pi, pj, ki, kj = self.rest
        jsj = jr.data[ki] * sig[self.rest_rows][pr] * jr.data[kj]
        rows, cols, vals = [hf.row, pi], [hf.col, pj], [self.sf * hf.data, jsj]
        feet = x[self.lay.feet0 :]
        for start, stop, fh, r, c in self.feet_terms:
            rows.append(self.lay.feet0 + r)
            cols.append(self.lay.feet0 + c)
            vals.append(np.asarray(fh(feet, y_s[start:stop])).ravel())
        return rows, cols, vals

    def matrix(
        self, x: np.ndarray, y: np.ndarray, jac: sp.csr_matrix, sig: np.ndarray, diag: np.ndarray
    ) -> sp.csc_matrix:
        """K at ``x`` with row multipliers ``y`` and barrier weights ``sig`` (scaled rows),
        plus ``diag`` on the diagonal, in the elimination order.

        Args:
            x: Reduced variables.
            y: Multipliers of the scaled rows.
            jac: Scaled Jacobian (for the remaining rows).
            sig: Weight of each row in ``J^T S J``.
            diag: Added to the diagonal (bound weights, Hessian correction).
        """
        if self.slots is None:
            self._rest_pairs(jac)
            self._pattern(x, jac)
        _, vals, data = self._entries(x, y, jac, sig, diag, with_block=True)
        (ra, sa), (rb, sb) = self.summing_halves
        add_a, add_b = in_pair(lambda: sa @ vals, lambda: sb @ vals, self.parallel)
        data[ra] += add_a
        data[rb] += add_b
        k = sp.csc_matrix((data, *self.pattern), shape=(self.lay.n, self.lay.n))
        k.has_sorted_indices = True  # the pattern is sorted by construction
        return k

    def _entries(self, x, y, jac, sig, diag, with_block: bool = False):
        """The blocks ``M_t`` (see :meth:`_sample_map`), the other values concatenated (fixed
        order and length: :meth:`_rest_pattern` gives their rows and columns) and, with
        ``with_block``, the blocks' sums into K's slots (``block_halves @ M``, else None).

        The block sums and the first half of the knot intervals' values are computed on a
        second thread while this one does the other half and the remaining rows (numpy and
        scipy release the GIL there). Measured on the full trial (2603 frames), one K:
        53 -> 43 ms (the block sums and rest sums also split by rows)."""
        y_s = self.sg * y  # multipliers of the unscaled rows
        m = self._sample_blocks(x, y_s, sig)
        n_int, flat = len(self.ranges), m.reshape(-1)
        half = n_int // 2

        def first():
            blk = self.block_halves[0] @ flat if with_block else None
            return blk, self._interval_values(m, 0, half)

        def second():
            blk = self.block_halves[1] @ flat if with_block else None
            parts = self._interval_values(m, half, n_int)
            more = self._window_entries(y_s, sig, x)[2] if self.wfn is not None else []
            return blk, parts, more + self._rest_entries(jac, y_s, sig, x)[2]

        (blk_a, (qq_a, qf_a)), (blk_b, (qq_b, qf_b), more) = in_pair(first, second, self.parallel)
        blk = np.concatenate([blk_a, blk_b]) if with_block else None
        return m, np.concatenate([qq_a, qq_b, qf_a, qf_b, *more, diag]), blk

    def _rest_pattern(self, x: np.ndarray, jac: sp.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the values after the blocks (see :meth:`_entries`)."""
        y0, sig0 = np.zeros(len(self.sg)), np.zeros(len(self.sg))
        r_i, c_i = self._interval_pattern()
        rows, cols = [r_i], [c_i]
        if self.wfn is not None:
            r, c, _ = self._window_entries(y0, sig0, x)
            rows, cols = rows + r, cols + c
        r, c, _ = self._rest_entries(jac, y0, sig0, x)
        n = self.lay.n
        return np.concatenate([*rows, *r, np.arange(n)]), np.concatenate([*cols, *c, np.arange(n)])

    def _pattern(self, x: np.ndarray, jac: sp.csr_matrix) -> None:
        """Slots of the entries in the time-ordered CSC pattern of K, structural zeros of the
        dense sample blocks dropped (found at a random point near ``x`` with random multipliers
        and weights: at the start itself, yaw = 0 zeroes some second derivatives; measured on
        the G1 squat: 1.30 M slots, 1.26 M structurally nonzero, SuperLU 0.12 -> 0.08 s)."""
        rng = np.random.default_rng(0)
        m, n = len(self.sg), self.lay.n
        xp = x + 1e-2 * rng.uniform(0.5, 1.0, n)
        mp, probe, _ = self._entries(xp, rng.normal(size=m), jac, rng.uniform(1, 2, m),
                                  rng.uniform(1, 2, n))  # fmt: skip
        src, r_b, c_b, w_b = self.direct
        r_r, c_r = self._rest_pattern(x, jac)
        rows, cols = np.r_[r_b, r_r], np.r_[c_b, c_r]
        nb = len(src)
        values = np.r_[w_b * mp.reshape(-1)[src], probe]
        # the lower triangle in the time order: row eliminated no earlier than the column
        i_r, i_c = self.inv[rows], self.inv[cols]
        low = np.flatnonzero(i_r >= i_c)
        uniq, self.slots = unique_pairs(i_c[low], i_r[low], n)
        keep = np.bincount(self.slots, weights=np.abs(values[low]), minlength=len(uniq)) > 0
        kept = uniq[keep]
        # data = block_halves @ M + summing @ values: each kept slot the weighted sum of its
        # entries (CSR products: 5.5 ms against 8.0 ms for bincount + mask on the G1 squat's
        # 1.56 M entries); upper-triangle entries and structural zeros have no slot (the
        # slots renumbered before the CSR is built, no row selection after it: first K 138 ->
        # 130 ms on the G1 squat, same process).
        on = keep[self.slots]
        slot = (np.cumsum(keep) - 1)[self.slots[on]]
        low = low[on]
        blk = low < nb
        lb, lr = low[blk], low[~blk]
        # the block sums in two halves of K's slots, one per thread (see _entries)
        hb, s_b, w_lb, src_lb = len(kept) // 2, slot[blk], w_b[lb], src[lb]
        self.block_halves = tuple(
            sp.csr_matrix((w_lb[h], (s_b[h] - off, src_lb[h])), shape=(size, self.n_block))
            for h, off, size in ((s_b < hb, 0, hb), (s_b >= hb, hb, len(kept) - hb))
        )
        summing = sp.csr_matrix(
            (np.ones(len(lr)), (slot[~blk], lr - nb)), shape=(len(kept), len(probe))
        )
        # only the slots it reaches (G1: 0.1 M of 0.63 M): the product's cost was its rows
        # (2.5 -> 0.35 ms)
        self.summing_rows = np.flatnonzero(np.diff(summing.indptr))
        self.summing = summing[self.summing_rows]
        hs = len(self.summing_rows) // 2  # and these in two halves of their rows
        self.summing_halves = ((self.summing_rows[:hs], self.summing[:hs]),
                               (self.summing_rows[hs:], self.summing[hs:]))  # fmt: skip
        # int32 (the pattern fits): with int64 scipy scans the indices on every construction
        # (0.53 -> 0.03 ms on the G1 squat)
        self.pattern = ((kept % n).astype(np.int32),
                        np.searchsorted(kept // n, np.arange(n + 1)).astype(np.int32))  # fmt: skip
