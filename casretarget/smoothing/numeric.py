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
from casretarget.base.pool import in_pair
from casretarget.smoothing.derivatives import BufferedFunction, buffered_map, compiled, threads

__all__ = ["JacobianOperator", "NumericRows"]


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
        self.fmap = buffered_map(cc(fn), self.nt)
        self.jmap = buffered_map(cc(blocks["frame_jac"][0]), self.nt)
        wfn = blocks["window"] if lay.lifted_com else None
        self.wmap = self.jwmap = None
        if wfn is not None:
            self.n_gw = int(wfn.size1_out(0))
            self.wmap = buffered_map(cc(wfn), self.nt - 2)
            self.jwmap = buffered_map(cc(blocks["window_jac"][0]), self.nt - 2)
        self.m = int(nlp.g.numel())
        self.first_linear, lin = nlp.linear_rows
        self.linear = None
        if lin is not None:
            self.linear = BufferedFunction(ca.Function("linear_rows", [nlp.w], [lin]))
        self.com0 = min((b.start for b in nlp.blocks if b.kind == "com_lift"), default=None)
        self._full: tuple | None = None  # the whole Jacobian's scatter: see :meth:`jacobian`
        self._scaled: tuple | None = None  # (row scale, its scaled scatter): see jacobian
        self._objective(nlp)
        self.basis = nlp.spline.basis(nlp.time)
        self.basis_t = sp.csr_matrix(self.basis.T)  # scipy's .T is a new object per call
        self._compile = cc
        self._op: dict | None = None  # set-up of :meth:`operator`, on its first call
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
        q = self.basis @ c  # nlp.spline.evaluate(c, nlp.time), the basis kept (0.46 ms each)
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
        if self._full is None:  # on first use: the interior point needs only its rest rows
            scatter, indices, indptr, self.sources = self.nlp.jacobian_scatter()
            # int32 (the pattern fits): with int64 scipy scans the 0.9 M indices on every
            # construction of the CSR (G1 squat: ~0.5 ms per Jacobian)
            self._full = (scatter, indices.astype(np.int32), indptr.astype(np.int32))
        parts = self._parts(x, lambda: self.frame_jacobian(x))
        scatter, indices, indptr = self._full
        if row_scale is not None:
            if self._scaled is None or self._scaled[0] is not row_scale:
                per_nnz = np.repeat(row_scale, np.diff(indptr))
                self._scaled = (row_scale, sp.csr_matrix(sp.diags(per_nnz) @ scatter))
            scatter = self._scaled[1]
        data = scatter @ np.concatenate(parts)
        jac = sp.csr_matrix((data, indices, indptr), shape=(self.m, self.lay.n))
        jac.has_sorted_indices = True  # the pattern of the MX jac_g: sorted by construction
        return jac

    def _parts(self, x: np.ndarray, frame_values) -> list[np.ndarray]:
        """The values of every Jacobian source (:attr:`sources`, the scatter matrix's column
        blocks) at ``x``; ``frame_values()`` gives the frame Jacobian's, None leaves it out
        (the operator keeps that block dense)."""
        parts = []
        for src in self.sources:
            if isinstance(src, np.ndarray):
                parts.append(src)
            elif src == "frame_jac":
                if frame_values is not None:
                    parts.append(frame_values())
            elif src == "window_jac":
                _, _, feet_t, _, com = self.inputs(x)
                nw = self.nt - 2
                assert self.jwmap is not None
                parts.append(self.jwmap(com[:, :-2], com[:, 1:-1], com[:, 2:], feet_t[:, :nw])[0])
            elif isinstance(src, tuple) and src[0] == "feet":
                feet = np.asarray(x, float)[self.lay.feet0 :]
                parts.append(np.asarray(src[1](feet), float).ravel())
            else:
                raise SolverError(f"numeric rows: no numeric source for Jacobian part {src!r}")
        return parts

    # --- the Jacobian as an operator (the interior point) -------------------------------

    def operator(self, x: np.ndarray, row_scale: np.ndarray) -> JacobianOperator:
        """``diag(row_scale) dg/dx`` at ``x`` as a :class:`JacobianOperator` (no CSR of the
        frame rows is assembled), valid until the next-but-one call (its dense blocks live in
        one of two alternating buffers: a copy cost 0.48 ms on the G1 squat)."""
        op = self._op if self._op is not None else self._operator_setup()
        base, q, feet_t, _, _ = self.inputs(x)
        op["turn"] = 1 - op["turn"]  # two buffers: an operator outlives the next call
        jt = op["jdmaps"][op["turn"]](base, q, feet_t)[0].reshape(self.nt, op["nz"], -1)
        parts = self._parts(x, None)  # frame rows only: not in the rest
        if op.get("scale") is not row_scale:
            per_nnz = np.repeat(row_scale[op["rest_rows"]], np.diff(op["rest_indptr"]))
            op["scatter"] = sp.csr_matrix(sp.diags(per_nnz) @ op["rest_scatter"])
            op["frame_scale"], op["scale"] = row_scale[op["frame_rows"]], row_scale
        rest = sp.csr_matrix(
            (op["scatter"] @ np.concatenate(parts), op["rest_indices"], op["rest_indptr"]),
            shape=(len(op["rest_rows"]), self.lay.n),
        )
        rest.has_sorted_indices = True
        return JacobianOperator(self, jt, rest, op)

    def _operator_setup(self) -> dict:
        """Row map, dense frame-Jacobian function and the rest rows' scatter of
        :meth:`operator`."""
        from casretarget.smoothing.nlp import sample_blocks

        lay, nt, n_gf = self.lay, self.nt, self.n_gf
        if lay.nx != 6 + (3 if lay.lifted_com else 0):
            raise SolverError("numeric rows: the Jacobian operator needs the reduced layout")
        t = np.arange(nt)[:, None]
        frame_rows = [np.arange(n_gf)[None, :] * nt + t]
        if lay.lifted_com:
            frame_rows.append(self.com0 + 3 * t + np.arange(3)[None, :])
        fr = np.hstack(frame_rows)  # (N_T, rows of a sample's block)
        mask = np.ones(self.m, bool)
        mask[fr.ravel()] = False
        rest_rows = np.flatnonzero(mask)
        rest_scatter, rest_indices, rest_indptr, self.sources = self.nlp.jacobian_scatter(rest_rows)
        offsets = np.cumsum([0] + [self._source_size(s) for s in self.sources])
        k = next(
            (i for i, v in enumerate(self.sources) if isinstance(v, str) and v == "frame_jac"), -1
        )
        n_frame = offsets[k + 1] - offsets[k] if k >= 0 else 0
        if n_frame and rest_scatter[:, offsets[k] : offsets[k + 1]].nnz:
            raise SolverError("numeric rows: a rest row depends on the frame Jacobian")
        if n_frame:  # its columns dropped: the frame Jacobian's values are not needed
            others = np.r_[0 : offsets[k], offsets[k + 1] : offsets[-1]]
            rest_scatter = sp.csr_matrix(rest_scatter[:, others])
        jfn, jr, jc = sample_blocks(self.nlp)["frame_jac"]
        dense = dense_frame_jacobian(jfn, jr, jc, fr.shape[1], lay.lifted_com)
        self._op = {
            "frame_rows": fr, "rest_rows": rest_rows, "rest_scatter": rest_scatter,
            "rest_indices": rest_indices.astype(np.int32), "turn": 0,
            "rest_indptr": rest_indptr.astype(np.int32),
            "jdmaps": [buffered_map(self._compile(dense), nt) for _ in range(2)],
            "nz": 12 + lay.n_joints + (3 if lay.lifted_com else 0),
        }  # fmt: skip
        return self._op

    def _source_size(self, src) -> int:
        """Number of values a Jacobian source contributes (see :meth:`jacobian`)."""
        if isinstance(src, np.ndarray):
            return len(src)
        if isinstance(src, tuple):
            return int(src[1].nnz_out(0))
        fn = self.jmap if src == "frame_jac" else self.jwmap
        assert fn is not None
        return len(fn.outs[0])


_DENSE: dict = {}  # id(jfn), rows, lifted -> (jfn, function): kept alive


def dense_frame_jacobian(jfn, jr, jc, m_rows: int, lifted: bool) -> ca.Function:
    """SX function ``(base, q, feet) -> J_t`` (dense, ``m_rows x nz``) of one sample: the
    first ``m_rows`` rows of the frame Jacobian block over ``z_t = [base, q, feet, (c_t)]``
    (the CoM rows' ``-I`` on the lifted ``c_t`` included). Its output is column-major: the
    mapped buffer reshapes to ``(N_T, nz, m_rows)``, i.e. ``J_t^T``."""
    hit = _DENSE.get((id(jfn), m_rows, lifted))
    if hit is not None and hit[0] is jfn:
        return hit[1]
    ins = [ca.SX.sym(n, jfn.nnz_in(i)) for i, n in enumerate(("b", "q", "f"))]
    nz0 = sum(int(jfn.nnz_in(i)) for i in range(3))
    keep = np.flatnonzero(jr < m_rows)
    jac = ca.SX(m_rows, nz0)
    jnz = jfn(*ins)
    for e in keep:  # a few hundred entries, once per robot and terms
        jac[int(jr[e]), int(jc[e])] = jnz[int(e)]
    if lifted:
        jac = ca.horzcat(jac, ca.vertcat(ca.SX(m_rows - 3, 3), -ca.SX.eye(3)))
    out = ca.Function("frame_jac_dense", ins, [ca.densify(jac)])
    _DENSE[(id(jfn), m_rows, lifted)] = (jfn, out)
    return out


class JacobianOperator:
    """The scaled Jacobian ``diag(s) dg/dx`` at one point as an operator: ``J @ v``,
    ``J.T @ u`` and the CSR of rows that are not frame rows (``J[rows]``).

    The frame (and CoM) rows of sample t depend on ``z_t = [base_t, q_t = B_t C, feet,
    c_t]`` only; their block is kept dense, ``J_t^T`` (N_T, nz, rows), and applied by one
    batched product, the coefficients reached through the basis B. Why: the CSR of the whole
    Jacobian (0.9 M nonzeros on G1, the q part repeated for the 4 active coefficients) cost
    5 ms to scatter per iteration and 1.0 / 1.4 ms per product ``J v`` / ``J^T u``, measured
    on the G1 squat; see :meth:`__matmul__` for the operator's.
    """

    def __init__(self, rows: NumericRows, jt: np.ndarray, rest: sp.csr_matrix, op: dict):
        self.rows, self.jt, self.rest, self.op = rows, jt, rest, op
        self.rest_t: sp.csr_matrix | None = None
        self.shape = (rows.m, rows.lay.n)

    @property
    def T(self) -> _Adjoint:  # noqa: N802 (scipy's name)
        """The adjoint: ``J.T @ u``."""
        return _Adjoint(self)

    def __getitem__(self, rows: np.ndarray) -> sp.csr_matrix:
        """CSR of ``rows`` (rows that are not frame rows only)."""
        pos = np.searchsorted(self.op["rest_rows"], rows)
        if np.any(pos >= len(self.op["rest_rows"])) or np.any(self.op["rest_rows"][pos] != rows):
            raise SolverError("Jacobian operator: only the rest rows are kept as a CSR")
        return self.rest[pos]

    def row_abs_max(self) -> np.ndarray:
        """``max_j |J_ij|`` of every row (what the CSR's ``abs(J).max(axis=1)`` gives: a
        q-entry of sample t reaches the coefficients as ``b_t[a] dg/dq``, and the largest
        product is the largest ``|b_t|`` times the largest ``|dg/dq|``)."""
        nj = self.rows.lay.n_joints
        a = np.abs(self.jt)  # (N_T, nz, rows)
        bmax = abs(self.rows.basis).max(axis=1).toarray().ravel()
        q = a[:, 6 : 6 + nj].max(axis=1) * bmax[:, None]
        other = np.maximum(a[:, :6].max(axis=1), a[:, 6 + nj :].max(axis=1))
        out = np.zeros(self.shape[0])
        out[self.op["frame_rows"]] = np.maximum(q, other) * np.abs(self.op["frame_scale"])
        if self.rest.nnz:
            out[self.op["rest_rows"]] = abs(self.rest).max(axis=1).toarray().ravel()
        return out

    def __matmul__(self, v: np.ndarray) -> np.ndarray:
        """``J v``."""
        lay, nj = self.rows.lay, self.rows.lay.n_joints
        xs = v[lay.samples].reshape(lay.n_frames, lay.nx)
        z = np.empty((lay.n_frames, self.jt.shape[1]))
        z[:, :6] = xs[:, :6]
        z[:, 6 : 6 + nj] = self.rows.basis @ v[: lay.n_coef].reshape(nj, lay.n_basis).T
        z[:, 6 + nj : 12 + nj] = v[lay.feet0 :]
        z[:, 12 + nj :] = xs[:, 6:]
        out = np.empty(self.shape[0])
        jz = _halves(lambda a, b: np.matmul(z[a:b, None, :], self.jt[a:b])[:, 0, :], len(z))
        out[self.op["frame_rows"]] = jz * self.op["frame_scale"]
        out[self.op["rest_rows"]] = self.rest @ v
        return out

    def rmatvec(self, u: np.ndarray) -> np.ndarray:
        """``J^T u``."""
        lay, nj = self.rows.lay, self.rows.lay.n_joints
        ut = u[self.op["frame_rows"]] * self.op["frame_scale"]
        gz = _halves(lambda a, b: np.matmul(self.jt[a:b], ut[a:b, :, None])[:, :, 0], len(ut))
        if self.rest_t is None:  # scipy's .T: a new object per call (0.13 ms in the solve)
            self.rest_t = sp.csr_matrix(self.rest.T)
        out = self.rest_t @ u[self.op["rest_rows"]]
        out[: lay.n_coef] += (self.rows.basis_t @ gz[:, 6 : 6 + nj]).T.ravel()
        xs = out[lay.samples].reshape(lay.n_frames, lay.nx)  # a view: added in place
        xs[:, :6] += gz[:, :6]
        xs[:, 6:] += gz[:, 12 + nj :]
        out[lay.feet0 :] += gz[:, 6 + nj : 12 + nj].sum(0)
        return out


# Shorter clips keep one thread: measured (4 alternating solves each) the G1 squat (485
# samples) 1.38 s without the halves, 1.44 s with them, the demo (401) 0.99 / 1.02 s (the
# hand-off costs what the halves save); the full trial (2603) 2.1 -> 1.3 ms per product.
HALVES_MIN_SAMPLES = 1000


def _halves(product, n: int) -> np.ndarray:
    """``product(0, n)`` over the samples as two halves, the first on a second thread when
    the kernels may use two. Why: the batched products read the whole ``(N_T, nz, rows)``
    block (29 MB on the full trial); measured there 2.1 -> 1.3 ms per product."""
    if n < HALVES_MIN_SAMPLES or threads() < 2:
        return product(0, n)
    h = n // 2
    a, b = in_pair(lambda: product(0, h), lambda: product(h, n), True)
    return np.concatenate([a, b])


class _Adjoint:
    """``J.T`` of a :class:`JacobianOperator` (``J.T @ u``)."""

    def __init__(self, op: JacobianOperator) -> None:
        self.op = op

    def __matmul__(self, u: np.ndarray) -> np.ndarray:
        return self.op.rmatvec(u)
