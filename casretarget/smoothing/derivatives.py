"""Exact Lagrangian Hessian and constraint Jacobian of the retargeting NLP, assembled from
per-sample SX blocks.

CasADi's automatic Hessian of the MX graph differentiates the mapped kinematics once per
colour of the Hessian sparsity, which costs ~0.7 ms per sample and iteration on G1; and
``expand=True`` (one big SX graph) evaluates fast but takes ~0.07 s per sample to build. Here
each sample's Hessian block is one small SX function (symbolic second derivatives of the
frame residuals, CoM and window residuals), mapped over samples, and scattered into the upper
triangle with one constant sparse matrix: fast to build and to evaluate. The objective is
quadratic, so its Hessian is a constant computed once. Lifting equalities and spline terms are
linear and contribute nothing. The constraint Jacobian is assembled the same way: per-sample
SX Jacobian blocks of the frame and window residuals plus the constant Jacobian of the linear
rows (lifting ties, spline terms), computed once.
"""

from __future__ import annotations

import contextlib
from typing import Any, cast

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casretarget.smoothing.kernels import build_library, cache_dir, compiler, load


def block_function(z_parts: list, lam: list, expr: ca.SX, name: str):
    """SX function (parts..., lams...) -> nonzeros of the Hessian of expr w.r.t. the parts."""
    z = ca.vertcat(*z_parts)
    h = ca.hessian(expr, z)[0]
    rows, cols = h.sparsity().get_triplet()
    nz = ca.vertcat(*cast(list, h.nonzeros())) if h.nnz() else ca.SX.zeros(0, 1)
    return ca.Function(name, [*z_parts, *lam], [nz]), np.array(rows, int), np.array(cols, int)


def sparse_dm(m: sp.spmatrix) -> ca.DM:
    """scipy sparse -> CasADi DM with the same sparsity (``ca.DM(scipy)`` is ~100x slower)."""
    m = sp.csc_matrix(m)
    m.sort_indices()
    sparsity = ca.Sparsity(m.shape[0], m.shape[1], m.indptr.tolist(), m.indices.tolist())
    return ca.DM(sparsity, m.data.tolist())


def jacobian_block(z_parts: list, expr: ca.SX, name: str):
    """SX function (parts...) -> nonzeros of the Jacobian of expr w.r.t. the parts."""
    j = ca.jacobian(expr, ca.vertcat(*z_parts))
    rows, cols = j.sparsity().get_triplet()
    nz = ca.vertcat(*cast(list, j.nonzeros())) if j.nnz() else ca.SX.zeros(0, 1)
    return ca.Function(name, z_parts, [nz]), np.array(rows, int), np.array(cols, int)


class SparseAssembler:
    """Collects (values, global rows, global cols) contributions into one sparse MX matrix.

    Values are MX columns (symbolic blocks) or numeric arrays (constant entries); entries at the
    same position are summed. With ``upper=True`` (Hessians: the blocks are symmetric) only the
    upper triangle is kept.
    """

    def __init__(self, n_rows: int, n_cols: int, upper: bool = False) -> None:
        self.shape = (n_rows, n_cols)
        self.upper = upper
        self.values: list = []
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.weights: list[np.ndarray] = []
        self.sources: list[np.ndarray] = []
        self.numerics: list = []

    def add(
        self,
        values,
        rows: np.ndarray,
        cols: np.ndarray,
        weights: np.ndarray | None = None,
        source: np.ndarray | None = None,
        numeric=None,
    ) -> None:
        """Entry e of the matrix gets ``weights[e] * values[source[e]]`` at (rows[e], cols[e]).

        Without ``weights``/``source``: ``values`` has one entry per position. Weighted,
        repeated sources carry the chain rule through a linear map (the reduced formulation:
        ``q_t = B_t C`` sends one q-entry of a sample block to the 4 active coefficients).
        ``numeric``: how a numeric evaluator gets the same values without CasADi's MX graph
        (a key it knows, see :mod:`casretarget.smoothing.numeric`); numeric ``values`` are
        their own.
        """
        self._cached_pattern = None
        # kept as given (broadcast views of the per-sample blocks' index arrays): raveled only
        # where used (the G1 squat's frame Jacobian, 1.1 M entries, cost 29 ms of copies in
        # every build although the interior point reads only its rest rows)
        rows = np.asarray(rows, np.int64)
        cols = np.asarray(cols, np.int64)
        w = np.ones(rows.size) if weights is None else np.asarray(weights, float)
        s = np.arange(rows.size) if source is None else np.asarray(source, np.int64)
        if not rows.shape == cols.shape == w.shape == s.shape:
            rows, cols, w, s = rows.ravel(), cols.ravel(), w.ravel(), s.ravel()
        self.values.append(values)
        self.rows.append(rows)
        self.cols.append(cols)
        self.weights.append(w)
        self.sources.append(s)
        if numeric is None and not isinstance(values, ca.MX):
            numeric = np.asarray(values, float).ravel()
        self.numerics.append(numeric)

    def _pattern(self):
        """``(rows, indptr, scatter, parts)``: CSC pattern of the assembled matrix, the constant
        sparse map from the stacked values to its nonzeros, and the values as MX columns
        (computed once: no contribution is added after the first call)."""
        if getattr(self, "_cached_pattern", None) is None:
            self._cached_pattern = self._make_pattern()
        return self._cached_pattern

    def _make_pattern(self):
        rr, cc, wt, src, n_values = self._entries()
        # Pattern and slot of each entry in the CSC nonzeros, by one sort of the linear index.
        uniq, target = np.unique(cc * self.shape[0] + rr, return_inverse=True)
        p_rows, p_cols = uniq % self.shape[0], uniq // self.shape[0]
        indptr = np.searchsorted(p_cols, np.arange(self.shape[1] + 1))
        scatter = sp.csr_matrix((wt, (target, src)), shape=(len(uniq), n_values))
        parts = [
            v if isinstance(v, ca.MX) else ca.MX(ca.DM(np.asarray(v, float).reshape(-1, 1)))
            for v in self.values
        ]
        return p_rows, indptr, scatter, parts

    def _entries(self, within: np.ndarray | None = None):
        """``(rows, cols, weights, sources, number of values)`` of the kept entries; with
        ``within`` (sorted rows), only the entries of those rows (selected part by part: the
        full trial's frame Jacobian, 4.6 M entries, was concatenated whole for the interior
        point's few rest rows, 0.3 s)."""
        offsets = np.cumsum([0] + [_numel(v) for v in self.values])
        mask = None
        if within is not None:
            mask = np.zeros(self.shape[0], bool)
            mask[within] = True
        parts = []
        for r, c, w, s, o in zip(self.rows, self.cols, self.weights, self.sources,
                                 offsets[:-1], strict=True):  # fmt: skip
            if mask is not None:
                sel = mask[r]
                if not sel.all():
                    r, c, w, s = r[sel], c[sel], w[sel], s[sel]
            parts.append((r.ravel(), c.ravel(), w.ravel(), s.ravel() + o))
        if not parts:
            empty = np.zeros(0, np.int64)
            return empty, empty, np.zeros(0), empty, int(offsets[-1])
        r, c, wt, src = (np.concatenate(x) for x in zip(*parts, strict=True))
        keep = (r <= c) if self.upper else np.ones(len(r), bool)
        keep &= wt != 0
        return r[keep], c[keep], wt[keep], src[keep], int(offsets[-1])

    def csr_scatter(self, rows: np.ndarray | None = None):
        """``(scatter, indices, indptr, numerics)``: the assembled matrix in CSR order,
        ``data = scatter @ concatenate(values)``, and each part's numeric source (see
        :meth:`add`). The same slots as :meth:`matrix`, sorted by row. ``rows`` (sorted):
        only those rows, in that order (``indptr`` over them; on the G1 squat the 1.7k
        nonzeros of the interior point's rest rows in ~10 ms against ~110 ms for all)."""
        rr, cc, wt, src, n_values = self._entries(rows)
        n_rows = self.shape[0]
        if rows is not None:
            pos = np.searchsorted(rows, rr)
            sel = (pos < len(rows)) & (rows[np.minimum(pos, len(rows) - 1)] == rr)
            rr, cc, wt, src, n_rows = pos[sel], cc[sel], wt[sel], src[sel], len(rows)
        uniq, target = np.unique(rr * self.shape[1] + cc, return_inverse=True)
        indices, p_rows = uniq % self.shape[1], uniq // self.shape[1]
        indptr = np.searchsorted(p_rows, np.arange(n_rows + 1))
        scatter = sp.csr_matrix((wt, (target, src)), shape=(len(uniq), n_values))
        return scatter, indices, indptr, list(self.numerics)

    def matrix(self) -> ca.MX:
        """The assembled sparse MX matrix: ``nz = S @ vertcat(values)``, S constant sparse."""
        p_rows, indptr, scatter, parts = self._pattern()
        nz = ca.mtimes(sparse_dm(scatter.tocsc()), ca.vertcat(*parts))
        sparsity = ca.Sparsity(*self.shape, indptr.tolist(), p_rows.tolist())
        return ca.MX(sparsity, nz)

    def numeric(self, inputs: list) -> NumericAssembly:
        """The same matrix evaluated numerically: CasADi gives the stacked block values, scipy
        applies the scatter (measured on the G1 squat, 485 samples: the MX ``jac_g`` costs
        0.16 s per evaluation, nearly all in the scatter product inside CasADi)."""
        p_rows, indptr, scatter, parts = self._pattern()
        fn = ca.Function("block_values", inputs, [ca.vertcat(*parts)])
        return NumericAssembly(fn, scatter, p_rows, indptr, self.shape)


class NumericAssembly:
    """``evaluate(*inputs) -> scipy CSC`` of a :class:`SparseAssembler` (see ``numeric``)."""

    def __init__(self, fn: ca.Function, scatter: sp.csr_matrix, rows, indptr, shape) -> None:
        self.fn, self.scatter, self.shape = BufferedFunction(fn), scatter, shape
        self.rows, self.indptr = np.asarray(rows, np.int32), np.asarray(indptr, np.int32)

    def evaluate(self, *args) -> sp.csc_matrix:
        vals = self.fn(*args)[0]
        return sp.csc_matrix((self.scatter @ vals, self.rows, self.indptr), shape=self.shape)


def _numel(v) -> int:
    return int(v.numel()) if isinstance(v, ca.MX) else int(np.asarray(v).size)


class HessianAssembler(SparseAssembler):
    """Symmetric contributions -> ``hess_lag`` for ``nlpsol``."""

    def __init__(self, n: int) -> None:
        super().__init__(n, n, upper=True)

    def build(self, w: ca.MX, lam_f: ca.MX, lam_g: ca.MX) -> ca.Function:
        """``hess_lag(x, p, lam_f, lam_g) -> triu(H)`` for ``nlpsol``."""
        h = self.matrix()
        p = ca.MX.sym("p", 0, 1)
        return ca.Function(
            "hess_lag",
            [w, p, lam_f, lam_g],
            [h],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )


def jacobian_function(w: ca.MX, g: ca.MX, asm: SparseAssembler) -> ca.Function:
    """``jac_g(x, p) -> (g, jac_g_x)`` for ``nlpsol`` from an assembled Jacobian."""
    p = ca.MX.sym("p", 0, 1)
    return ca.Function("jac_g", [w, p], [g, asm.matrix()], ["x", "p"], ["g", "jac_g_x"])


class BufferedFunction:
    """A CasADi function evaluated through :meth:`casadi.Function.buffer` into preallocated
    numpy arrays.

    Why: converting outputs to numpy costs more than evaluating them (measured: 35 ms for a
    mapped function with 461k output values through ``np.asarray(f(x))``, 5 ms through the
    buffer). Inputs are copied column-major into the buffers; outputs are returned as 1-D
    views of the nonzeros (column-major), valid until the next call.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self.ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i in range(fn.n_in()):
            if fn.nnz_in(i) != fn.numel_in(i):
                raise ValueError(f"{fn.name()}: input {i} is sparse")
        self.buf, self.eval = fn.buffer()
        buf: Any = self.buf  # the stubs ask for a size the Python binding does not take
        for i, a in enumerate(self.ins):
            buf.set_arg(i, memoryview(a))  # type: ignore[arg-type]
        for i, a in enumerate(self.outs):
            buf.set_res(i, memoryview(a))  # type: ignore[arg-type]

    def __call__(self, *args) -> list[np.ndarray]:
        for dst, a in zip(self.ins, args, strict=True):
            dst[:] = np.asarray(a, float).ravel(order="F")
        self.eval()
        return self.outs


class CompiledMap:
    """A compiled per-sample function evaluated over ``n`` samples by casretarget's map kernel
    (``map_kernel.c``): the interface and results of ``BufferedFunction(mapped(fn, n))``
    (inputs copied column-major into buffers, outputs 1-D views of the nonzeros, valid until
    the next call), the generated C function called once per sample, the second half of the
    samples on a second thread when this process may use two cores
    (``$CASRETARGET_THREADS``, default the CPUs it may run on; a pool's workers get 1).

    Why: CasADi's ``map`` of an external function cost 26 ms to build (frame Newton block, 485
    samples) in every process, and its serial evaluation leaves the second core idle (its
    thread map ran serially here). Measured (same process, alternating, quiet 2-core
    machine; same iterates and objectives to 12 digits): interior-point solve G1 squat
    1.622 s with CasADi's map, 1.601 s with this kernel on one thread, 1.464 s on two; TALOS
    1.643 / 1.600 / 1.494 s; full trial (2603 frames) 10.48 / 10.08 / 9.16 s.
    """

    MIN_SPLIT = 32  # samples: fewer run on one thread (a thread start costs ~50 us)

    def __init__(self, fn: ca.Function, so: str, n: int, lib) -> None:
        import ctypes

        self.fn, self.n, self.lib = fn, n, lib
        for i in range(fn.n_in()):
            if fn.nnz_in(i) != fn.numel_in(i):
                raise ValueError(f"{fn.name()}: input {i} is sparse")
        self.so = ctypes.CDLL(so)  # kept loaded with the map
        f = getattr(self.so, fn.name())
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(self.so, fn.name() + "_work")(*[ctypes.byref(x) for x in sizes])
        self.sz_arg, self.sz_res, sz_iw, sz_w = (int(x.value) for x in sizes)
        self.in_nnz = np.array([fn.nnz_in(i) for i in range(fn.n_in())], dtype=np.int64)
        self.out_nnz = np.array([fn.nnz_out(i) for i in range(fn.n_out())], dtype=np.int64)
        self.ins = [np.zeros(int(k) * n) for k in self.in_nnz]
        self.outs = [np.zeros(int(k) * n) for k in self.out_nnz]
        self.in_ptrs = (ctypes.c_void_p * len(self.ins))(*[a.ctypes.data for a in self.ins])
        self.out_ptrs = (ctypes.c_void_p * len(self.outs))(*[a.ctypes.data for a in self.outs])
        self.iw = [np.zeros(max(sz_iw, 1), dtype=np.int64) for _ in range(2)]
        self.w = [np.zeros(max(sz_w, 1)) for _ in range(2)]
        self.threads = 2 if n >= self.MIN_SPLIT and threads() >= 2 else 1
        ptr = ctypes.c_void_p
        # every argument is fixed for the life of the map (the buffers are): built once
        self.args = (
            ctypes.cast(f, ptr), ctypes.c_int(n), ctypes.c_int(len(self.ins)), self.in_ptrs,
            ptr(self.in_nnz.ctypes.data), ctypes.c_int(len(self.outs)), self.out_ptrs,
            ptr(self.out_nnz.ctypes.data), ctypes.c_long(self.sz_arg),
            ctypes.c_long(self.sz_res), ptr(self.iw[0].ctypes.data), ptr(self.w[0].ctypes.data),
            ptr(self.iw[1].ctypes.data), ptr(self.w[1].ctypes.data), ctypes.c_int(self.threads),
        )  # fmt: skip

    def __call__(self, *args) -> list[np.ndarray]:
        for dst, a in zip(self.ins, args, strict=True):
            dst[:] = np.asarray(a, float).ravel(order="F")
        if self.lib.cr_map(*self.args):
            raise RuntimeError(f"{self.fn.name()}: the compiled evaluation failed")
        return self.outs


def threads() -> int:
    """Threads the compiled kernels may use: ``$CASRETARGET_THREADS``, else the cores."""
    import os

    from casretarget.base.pool import cpu_count

    return int(os.environ.get("CASRETARGET_THREADS") or cpu_count())


def buffered_map(fn: ca.Function, n: int):
    """``fn`` evaluated over ``n`` samples into buffers: by the map kernel when ``fn`` came
    from :func:`compiled` and the kernel is available (:class:`CompiledMap`), else
    ``BufferedFunction(mapped(fn, n))``."""
    hit = _SO_PATHS.get(id(fn))
    if hit is not None and hit[0] is fn:
        lib = load("map_kernel.c")
        if lib is not None:
            return CompiledMap(fn, hit[1], n, lib)
    return BufferedFunction(mapped(fn, n))


_SO_PATHS: dict[int, tuple[ca.Function, str]] = {}  # id(compiled fn) -> (fn, its library)


COMPILE_FLAGS = ("-O1", "-fPIC", "-shared")  # -O1: 4 s gcc, 3.0 ms; -O0: 0.9 s, 7.4 ms;
# -O2: 13 s, 2.7 ms; interpreted 47 ms (G1 frame Hessian block mapped over 485 samples)


_LOADED: dict[int, tuple[ca.Function, ca.Function]] = {}  # id(fn) -> (fn, compiled fn)


def compiled(fn: ca.Function) -> ca.Function:
    """``fn`` as C code compiled once with the machine's compiler and kept on disk under a
    digest of the function (its serialised form), the flags and the CasADi version; later runs
    with the same robot and terms load it. Falls back to ``fn`` itself (interpreted) when no
    compiler is found or compiling fails.

    In one process a function already loaded is returned without its digest (serialising
    the G1 blocks took 35 ms per solve; the blocks are cached per robot and terms, so an FPCA
    worker or a batch meets the same function objects again)."""
    hit = _LOADED.get(id(fn))
    if hit is not None and hit[0] is fn:
        return hit[1]
    out = _compile(fn)
    _LOADED[id(fn)] = (fn, out)  # fn kept alive with it: its id cannot be reused
    return out


_MAPPED: dict[tuple[int, int], tuple[ca.Function, ca.Function]] = {}


def mapped(fn: ca.Function, n: int) -> ca.Function:
    """``fn.map(n)``, kept per function object and n (``map`` cost ~11 ms per call on the G1
    blocks, ~10 calls per interior-point solve of the same robot and terms)."""
    hit = _MAPPED.get((id(fn), n))
    if hit is not None and hit[0] is fn:
        return hit[1]
    out = fn.map(n)
    _MAPPED[(id(fn), n)] = (fn, out)  # fn kept alive with it: its id cannot be reused
    return out


def _structure_key(fn: ca.Function) -> str:
    """A cheap key of ``fn``'s shape (name, instructions, nodes, in/out sparsity, CasADi
    version, flags): not a proof of identity, see :func:`_agrees`."""
    import hashlib

    parts = [fn.name(), str(fn.n_instructions()), str(fn.n_nodes()), " ".join(COMPILE_FLAGS),
             getattr(ca, "__version__", "?")]  # fmt: skip
    parts += [fn.sparsity_in(i).serialize() for i in range(fn.n_in())]
    parts += [fn.sparsity_out(i).serialize() for i in range(fn.n_out())]
    return hashlib.sha1("|".join(parts).encode()).hexdigest()[:20]


def _agrees(fn: ca.Function, ext: ca.Function) -> bool:
    """``ext`` (a compiled library) and ``fn`` give the same outputs at a random point
    (relative 1e-10): what lets a library found by :func:`_structure_key` be used without
    serialising ``fn`` for its digest."""
    rng = np.random.default_rng(0)
    args = [
        ca.DM(fn.sparsity_in(i), rng.uniform(-0.3, 0.3, fn.nnz_in(i))) for i in range(fn.n_in())
    ]
    try:
        ref, got = fn.call(args), ext.call(args)
    except RuntimeError:
        return False
    for r_dm, g_dm in zip(ref, got, strict=True):
        r, g = np.asarray(r_dm.nonzeros()), np.asarray(g_dm.nonzeros())
        scale = max(1.0, float(np.nanmax(np.abs(r), initial=0.0)))
        if r.shape != g.shape or not np.allclose(r, g, rtol=1e-10, atol=1e-10 * scale,
                                                 equal_nan=True):  # fmt: skip
            return False
    return True


def _compile(fn: ca.Function) -> ca.Function:
    """Compiled ``fn`` from the cache (see :func:`compiled`).

    The library's name carries the digest of ``fn``'s serialised form. Serialising costs
    16 ms per block on G1 (63 ms of the four blocks, ~4 % of a whole G1 solve): a *hint*
    file under the cheap :func:`_structure_key` names the library last used for that shape,
    which is loaded and checked against ``fn`` at a random point instead; a missing hint,
    library or disagreement falls back to the digest."""
    import hashlib
    import os

    if compiler() is None:
        return fn
    hint = cache_dir() / f"{fn.name()}_{_structure_key(fn)}.hint"
    try:
        so = hint.parent / hint.read_text().strip()
        if so.suffix == ".so" and so.exists():
            ext = _external(fn, so)
            if _agrees(fn, ext):
                return ext
    except (OSError, RuntimeError):
        pass
    key = hashlib.sha1(
        f"{getattr(ca, '__version__', '?')}|{' '.join(COMPILE_FLAGS)}|{fn.serialize()}".encode()
    ).hexdigest()[:20]
    so = cache_dir() / f"{fn.name()}_{key}.so"

    def write_source(tmp: str) -> str:
        src = f"{fn.name()}_{key}.c"
        # casadi_int stated (it is CasADi's default): the map kernel calls with long long
        cg = ca.CodeGenerator(src, {"with_header": False, "casadi_int": "long long int"})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        return os.path.join(tmp, src)

    if not build_library(so, COMPILE_FLAGS, write_source, ("-lm",)):
        return fn
    from casretarget.base.atomic import atomic_write_text

    with contextlib.suppress(OSError):  # no hint: the next process serialises again
        atomic_write_text(hint, so.name)
    return _external(fn, so)


def _external(fn: ca.Function, so) -> ca.Function:
    """The library ``so`` as ``fn``'s compiled twin, registered for the map kernel."""
    ext = ca.external(fn.name(), str(so))
    _SO_PATHS[id(ext)] = (ext, str(so))
    return ext
