"""The objective, rows ``g(x)`` and Jacobian of a reduced-formulation NLP, evaluated
numerically from the compiled per-sample blocks (no MX graph of the whole problem).

Why: the interior point and the penalty solvers evaluated ``g`` and its Jacobian through MX
functions of the whole problem, whose per-sample calls run in CasADi's SX virtual machine.
Measured on the G1 squat (485 samples), per evaluation: Jacobian 27 ms (MX) against 2.5 ms
for the same blocks compiled, plus a sparse scatter; rows 6 ms. The blocks here are the ones
the build already made (:func:`casretarget.smoothing.nlp.sample_blocks`), compiled once per
robot and set of terms (:func:`casretarget.smoothing.derivatives.compiled`); the Jacobian
values go to their CSR slots with the constant scatter of
:meth:`casretarget.smoothing.derivatives.SparseAssembler.csr_scatter`. The rows after the
frame and window rows (spline rows, linear in the coefficients, and the few foot-pose rows)
stay one small MX function.

Row layout (as :func:`casretarget.smoothing.nlp.build_nlp` builds it): frame residual k of
sample t at ``k N_T + t``; window residual k of window t at ``w0 + k (N_T - 2) + t``; the
linear and foot-pose rows; the CoM tie ``com(x_t) - c_t`` at ``c0 + 3 t + i``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casretarget.base.errors import SolverError
from casretarget.smoothing.derivatives import BufferedFunction, compiled

__all__ = ["NumericRows"]


class NumericRows:
    """``f``, ``g`` and ``dg/dx`` of a reduced-formulation NLP at numeric points.

    Args:
        nlp: A :class:`~casretarget.smoothing.nlp.RetargetingNLP` built with
            ``formulation="reduced"``.
        compile_blocks: Evaluate the per-sample blocks as compiled C (else interpreted).
    """

    def __init__(self, nlp, compile_blocks: bool = True) -> None:
        from casretarget.smoothing.nlp import sample_blocks

        lay = nlp.layout
        if lay.lifted_q:
            raise SolverError("numeric rows need the reduced formulation")
        self.nlp, self.lay, self.nt = nlp, lay, lay.n_frames
        cc = compiled if compile_blocks else (lambda fn: fn)
        blocks = sample_blocks(nlp)
        fn = nlp.frame_function
        self.n_gf = int(fn.size1_out(0))
        self.fmap = BufferedFunction(cc(fn).map(self.nt))
        self.jmap = BufferedFunction(cc(blocks["frame_jac"][0]).map(self.nt))
        wfn = blocks["window"] if lay.lifted_com else None
        self.wmap = self.jwmap = None
        if wfn is not None:
            self.n_gw = int(wfn.size1_out(0))
            self.wmap = BufferedFunction(cc(wfn).map(self.nt - 2))
            self.jwmap = BufferedFunction(cc(blocks["window_jac"][0]).map(self.nt - 2))
        self.m = int(nlp.g.numel())
        self.first_linear, lin = nlp.linear_rows
        self.linear = None
        if lin is not None:
            self.linear = BufferedFunction(ca.Function("linear_rows", [nlp.w], [lin]))
        self.com0 = min((b.start for b in nlp.blocks if b.kind == "com_lift"), default=None)
        self.scatter, indices, indptr, self.sources = nlp.jacobian_scatter()
        # int32 (the pattern fits): with int64 scipy scans the 0.9 M indices on every
        # construction of the CSR (G1 squat: ~0.5 ms per Jacobian)
        self.indices, self.indptr = indices.astype(np.int32), indptr.astype(np.int32)
        self._scaled: tuple | None = None  # (row scale, its scaled scatter): see jacobian
        self._objective(nlp)
        self._last_x: np.ndarray | None = None
        self._frame_jac: np.ndarray | None = None
        self._inputs: tuple = ()

    def _objective(self, nlp) -> None:
        """The objective is quadratic: ``f(x) = f(0) + grad f(0)^T x + x^T H_f x / 2``."""
        self.hf = sp.csr_matrix(sp.coo_matrix(nlp.objective_hessian))
        n = int(nlp.w.numel())
        grad = ca.Function("grad0", [nlp.w], [ca.gradient(nlp.f, nlp.w)])
        self.gf0 = np.array(grad(np.zeros(n))).ravel()
        self.f0 = float(ca.Function("f0", [nlp.w], [nlp.f])(np.zeros(n)))

    # --- the per-sample inputs ---------------------------------------------------------

    def inputs(self, x: np.ndarray):
        """``(base (6, N_T), q (N_J, N_T), feet tiled (6, N_T), feet (6,), CoM (3, N_T) or
        None)`` at ``x`` (the CoM: the lifted variables), kept for the last ``x``: rows,
        Jacobian and the condensed Newton matrix ask at the same point."""
        if self._last_x is not None and np.array_equal(x, self._last_x):
            return self._inputs
        lay, nlp = self.lay, self.nlp
        x = np.array(x, float, copy=True)  # the kept views must not follow the caller's array
        c, base, feet = nlp.unpack(x)
        q = nlp.spline.evaluate(c, nlp.time)
        f = feet.ravel()
        com = None
        if lay.lifted_com:
            xs = np.asarray(x, float)[lay.samples].reshape(self.nt, lay.nx)
            com = xs[:, lay.com_offset : lay.com_offset + 3].T
        self._inputs = (base.T, q.T, np.tile(f[:, None], (1, self.nt)), f, com)
        self._frame_jac = None
        self._last_x = x
        return self._inputs

    def frame_jacobian(self, x: np.ndarray) -> np.ndarray:
        """Nonzeros of every sample's frame Jacobian block (column-major per sample), kept
        for the last ``x`` (the condensed Newton matrix asks at the same point)."""
        base, q, feet_t, _, _ = self.inputs(x)
        if self._frame_jac is None:
            self._frame_jac = self.jmap(base, q, feet_t)[0]
        return self._frame_jac

    # --- evaluations --------------------------------------------------------------------

    def f(self, x: np.ndarray) -> float:
        """Objective (unscaled)."""
        return float(self.f0 + self.gf0 @ x + 0.5 * x @ (self.hf @ x))

    def grad(self, x: np.ndarray) -> np.ndarray:
        """Objective gradient (unscaled)."""
        return self.hf @ x + self.gf0

    def g(self, x: np.ndarray) -> np.ndarray:
        """All rows (unscaled), in the NLP's order."""
        nt, n_gf = self.nt, self.n_gf
        base, q, feet_t, _, com = self.inputs(x)
        g_fr, com_fr = self.fmap(base, q, feet_t)
        out = np.empty(self.m)
        out[: n_gf * nt] = g_fr.reshape(n_gf, nt, order="F").ravel()
        start = n_gf * nt
        if self.wmap is not None:
            nw = nt - 2
            win = self.wmap(com[:, :-2], com[:, 1:-1], com[:, 2:], feet_t[:, :nw])[0]
            out[start : start + self.n_gw * nw] = win.reshape(self.n_gw, nw, order="F").ravel()
        if self.linear is not None:
            lin = self.linear(x)[0]
            out[self.first_linear : self.first_linear + len(lin)] = lin
        if self.com0 is not None:
            out[self.com0 : self.com0 + 3 * nt] = com_fr - com.ravel(order="F")
        return out

    def jacobian(self, x: np.ndarray, row_scale: np.ndarray | None = None) -> sp.csr_matrix:
        """``dg/dx`` (CSR, the pattern of the MX ``jac_g``, explicit zeros kept), its rows
        multiplied by ``row_scale`` if given (folded into the scatter matrix once per scale
        vector: the interior point's scaled Jacobian without a pass over its 0.9 M values)."""
        parts = []
        feet = None
        for src in self.sources:
            if isinstance(src, np.ndarray):
                parts.append(src)
            elif src == "frame_jac":
                parts.append(self.frame_jacobian(x))
            elif src == "window_jac":
                _, _, feet_t, _, com = self.inputs(x)
                nw = self.nt - 2
                assert self.jwmap is not None
                parts.append(self.jwmap(com[:, :-2], com[:, 1:-1], com[:, 2:], feet_t[:, :nw])[0])
            elif isinstance(src, tuple) and src[0] == "feet":
                if feet is None:
                    feet = np.asarray(x, float)[self.lay.feet0 :]
                parts.append(np.asarray(src[1](feet), float).ravel())
            else:
                raise SolverError(f"numeric rows: no numeric source for Jacobian part {src!r}")
        scatter = self.scatter
        if row_scale is not None:
            if self._scaled is None or self._scaled[0] is not row_scale:
                per_nnz = np.repeat(row_scale, np.diff(self.indptr))
                self._scaled = (row_scale, sp.csr_matrix(sp.diags(per_nnz) @ self.scatter))
            scatter = self._scaled[1]
        data = scatter @ np.concatenate(parts)
        jac = sp.csr_matrix((data, self.indices, self.indptr), shape=(self.m, self.lay.n))
        jac.has_sorted_indices = True  # the pattern of the MX jac_g: sorted by construction
        return jac
