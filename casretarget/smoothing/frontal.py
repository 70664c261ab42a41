"""Cholesky factorisation of the condensed Newton matrix with one dense front per knot interval.

In the time order of :func:`casretarget.smoothing.interior.time_order` the variables come in
groups: the per-sample variables of the samples whose first active basis function is k, then
the coefficient block c_k. Eliminating a group only couples variables that are still to come
and already coupled to it: the next three coefficient blocks, the first samples of the next
group (base smoothing, window rows) and the feet. So each group is eliminated with dense
LAPACK on a *front* of ~300 variables on G1 (its own ~180 plus those), and the Schur
complement of the rest is carried to the next front. Measured on the G1 squat (5,241
variables, 1.26 M nonzeros): SuperLU in the same order 0.083 s; see
``results/bench/speed.md`` for this one.

With two arms (:func:`~casretarget.smoothing.interior.time_groups` with ``arms``) the order
is a tree instead of one chain: arm A runs forward in time to the middle knot interval, arm B
back from the end, and both carry their Schur complements into a small separator (three
coefficient blocks and two samples, then the feet). The arms share no entry of K, so the
kernel factorises and solves them on two threads. Measured (same process, alternating, the
whole interior-point solve): G1 squat 1.52 -> 1.30-1.45 s, TALOS 1.54 -> 1.35-1.41 s, full
trial (2,603 frames) 10.08 -> 8.74-8.98 s; identical iterations and objectives.

A failed dense Cholesky (LAPACK ``potrf``, ``info > 0``) means K is not positive definite:
the caller's inertia correction then adds ``delta I``.

The numeric loops run in C when a C compiler is found (``frontal_kernel.c``, compiled once
into the cache directory of the compiled blocks, BLAS / LAPACK taken from scipy's own
``cython_blas`` / ``cython_lapack``): the Python loop spends a third of a factorisation and
most of a solve between its ~60 fronts' LAPACK calls. Without a compiler, the same
operations run through ``scipy.linalg.lapack`` (the two agree to rounding: test).
"""

from __future__ import annotations

import ctypes

import numpy as np
import scipy.sparse as sp
from scipy.linalg import blas, lapack

__all__ = ["FrontalCholesky", "kernel"]

_KERNEL: list = []  # [library or None], once per process


def _capsule_address(module, name: str) -> int:
    """Address of a scipy ``cython_blas`` / ``cython_lapack`` routine (its PyCapsule)."""
    capsule = module.__pyx_capi__[name]
    get_name = ctypes.pythonapi.PyCapsule_GetName
    get_name.restype, get_name.argtypes = ctypes.c_char_p, [ctypes.py_object]
    get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
    get_pointer.restype = ctypes.c_void_p
    get_pointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
    return int(get_pointer(capsule, get_name(capsule)))


def kernel():
    """The C kernel (``ctypes`` library with its BLAS set), or None: no compiler, compiling
    failed, or ``$CASRETARGET_NO_KERNEL`` set."""
    if not _KERNEL:
        from casretarget.smoothing.kernels import load

        lib = load("frontal_kernel.c")
        if lib is not None:
            try:
                import scipy.linalg.cython_blas as cb
                import scipy.linalg.cython_lapack as cl

                lib.cr_set_blas(
                    *[
                        ctypes.c_void_p(_capsule_address(m, n))
                        for m, n in (
                            (cl, "dpotrf"),
                            (cb, "dtrsm"),
                            (cb, "dsyrk"),
                            (cb, "dtrsv"),
                            (cb, "dgemv"),
                        )
                    ]
                )
                lib.cr_factor.restype = ctypes.c_int
                lib.cr_solve.restype = None
            except (OSError, AttributeError, KeyError):
                lib = None
        _KERNEL.append(lib)
    return _KERNEL[0]


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.c_void_p)


class FrontalCholesky:
    """Symbolic set-up on a fixed CSC pattern and group boundaries; numeric factorisations.

    Args:
        indptr, indices: CSC pattern of the full symmetric matrix, in elimination order.
        groups: ``(start, stop)`` of each group, consecutive and covering ``range(n)``.
        arms: ``(a, b)``: groups ``[0, a)`` and ``[a, b)`` are two chains sharing no entry
            of the matrix, both carried into the chain ``[b, ...)``
            (:func:`~casretarget.smoothing.interior.time_groups` with ``arms``); the kernel
            runs them on two threads. None: one chain.

    Raises:
        ValueError: The arms share an entry (the first arm's Schur complement reaches the
            second's variables).
    """

    def __init__(
        self, indptr: np.ndarray, indices: np.ndarray, groups, arms: tuple[int, int] | None = None
    ) -> None:
        n = len(indptr) - 1
        self.n = n
        cols = np.repeat(np.arange(n), np.diff(indptr))
        rows = np.asarray(indices)
        owner_var = np.empty(n, np.int64)
        for g, (a, b) in enumerate(groups):
            owner_var[a:b] = g
        owner = owner_var[np.minimum(rows, cols)]  # the group eliminating the earlier variable
        lower = rows >= cols  # LAPACK reads the lower triangles only: the upper ones not filled
        self.groups = list(groups)
        ng = len(self.groups)
        if arms is not None and not 0 < arms[0] < arms[1] < ng:
            raise ValueError(f"frontal Cholesky: arms {arms} do not split {ng} groups")
        self.arms = arms
        # each front's Schur complement goes to its parent: the next group, except the
        # first arm's last (to the root chain's first)
        self.children: list[list[int]] = [[g - 1] if g else [] for g in range(ng)]
        if arms is not None:
            self.children[arms[0]], self.children[arms[1]] = [], [arms[1] - 1, arms[0] - 1]
        self.fronts: list[np.ndarray] = []
        self.fill: list[tuple[np.ndarray, np.ndarray]] = []  # (dst flat index, src slot)
        self.carry: list[list[tuple[int, np.ndarray]]] = []  # (child, flat positions)
        # A lower triangle (what the interior point passes): each group's entries are its
        # columns, one range of the data; its later variables marked, not sorted (set-up
        # 122 -> 24 ms on the G1 squat's K, same process). A full matrix: masks over all entries.
        ranged = bool(np.all(lower)) and bool(np.all(np.diff(owner) >= 0))
        bounds = np.searchsorted(owner, np.arange(ng + 1)) if ranged else None
        for g, (a, b) in enumerate(groups):
            rest = [self.fronts[c][groups[c][1] - groups[c][0] :] for c in self.children[g]]
            if bounds is not None:
                mine = np.arange(bounds[g], bounds[g + 1])
                mark = np.zeros(n, bool)
                mark[rows[mine]] = True
                for r in rest:
                    mark[r] = True
                later = np.flatnonzero(mark[b:]) + b
            else:
                touch = owner == g
                mine = np.flatnonzero(touch & lower)
                both = np.flatnonzero(touch)
                later = np.unique(np.concatenate([rows[both], cols[both], *rest]))
                later = later[later >= b]
            front = np.r_[np.arange(a, b), later]
            nf = len(front)
            pos = np.full(n, -1, np.int64)
            pos[front] = np.arange(nf)
            self.fronts.append(front)
            # column-major (LAPACK) flat index of (row, col), row >= col in the front
            self.fill.append((pos[rows[mine]] + pos[cols[mine]] * nf, mine))
            carry = []
            for c, r in zip(self.children[g], rest, strict=True):
                cpos = pos[r]
                if np.any(cpos < 0):
                    raise ValueError("frontal Cholesky: the arms share an entry of the matrix")
                if np.any(np.diff(cpos) <= 0):  # the carried lower triangle must stay lower
                    raise ValueError("frontal Cholesky: the carried variables are not in order")
                carry.append((c, (cpos[:, None] + cpos[None, :] * nf).ravel(order="F")))
            self.carry.append(carry)
        # The slots a front reads are the columns of its group: one contiguous range of the
        # CSC data (read as a slice: 2.5 -> 1.4 ms per factorisation on the G1 squat)
        self.ranges = [
            (int(src[0]), int(src[0]) + len(src))
            if len(src) and np.array_equal(src, np.arange(src[0], src[0] + len(src)))
            else None
            for _, src in self.fill
        ]
        self.factors: list[tuple[np.ndarray, np.ndarray]] = []
        self.plan: dict | None = None
        self.lib = None
        self.threads = 1

    def use_kernel(self, on: bool = True, threads: int = 1) -> bool:
        """Run :meth:`factor` and :meth:`solve` in the C kernel when ``on`` and it is
        available (see :func:`kernel`), the two arms on ``threads`` (1 or 2) threads;
        returns whether the kernel is used."""
        self.lib = kernel() if on else None
        self.threads = threads
        if self.lib is not None and self.plan is None:
            self.plan = self._plan()
        return self.lib is not None

    def _plan(self) -> dict:
        """The kernel's arrays: front sizes and offsets, fill and carry entries, later
        variables (the same operations as the Python loop)."""
        no = np.array([b - a for a, b in self.groups], np.int32)
        nf = np.array([len(f) for f in self.fronts], np.int32)
        off = np.r_[0, np.cumsum(nf.astype(np.int64) ** 2)]
        c_src, c_dst = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
        for g in range(1, len(self.groups)):
            n, src, dst = int(nf[g]), [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
            for c in self.children[g]:
                pn, po = int(nf[c]), int(no[c])
                r = pn - po
                cpos = np.searchsorted(self.fronts[g], self.fronts[c][po:])
                i, j = np.tril_indices(r)
                src.append(off[c] + (po + i) + (po + j) * pn)  # flat in `work`
                dst.append(cpos[i] + cpos[j] * n)
            c_src.append(np.concatenate(src))
            c_dst.append(np.concatenate(dst))
        later = [
            f[b - a :].astype(np.int64) for (a, b), f in zip(self.groups, self.fronts, strict=True)
        ]

        def ptr(parts) -> np.ndarray:
            return np.r_[0, np.cumsum([len(x) for x in parts])].astype(np.int64)

        ga, gb = self.arms or (0, 0)
        plan: dict = {
            "a": np.array([a for a, _ in self.groups], np.int32), "no": no, "nf": nf,
            "off": off[:-1].astype(np.int64), "work": np.zeros(int(off[-1])),
            "fill_ptr": ptr([d for d, _ in self.fill]),
            "fill_dst": np.concatenate([d for d, _ in self.fill]).astype(np.int64),
            "fill_src": np.concatenate([s for _, s in self.fill]).astype(np.int64),
            "carry_ptr": ptr(c_src), "carry_src": np.concatenate(c_src).astype(np.int64),
            "carry_dst": np.concatenate(c_dst).astype(np.int64),
            "later_ptr": ptr(later), "later_idx": np.concatenate(later),
            "tmp": np.zeros(max(1, int((nf - no).max()))),
            "tmp2": np.zeros(max(1, int((nf - no).max()))),
            "acc": np.zeros(max(1, self.n - (self.groups[gb][0] if self.arms else self.n))),
        }  # fmt: skip
        ng = ctypes.c_int(len(self.groups))  # the calls' fixed arguments, built once
        plan["factor_args"] = (
            ng, *(_ptr(plan[k]) for k in ("no", "nf", "off", "work", "fill_ptr", "fill_dst",
                                          "fill_src", "carry_ptr", "carry_src", "carry_dst")),
        )  # fmt: skip
        plan["solve_args"] = (
            ng, *(_ptr(plan[k]) for k in ("a", "no", "nf", "off", "work", "later_ptr",
                                          "later_idx", "tmp", "tmp2", "acc")),
            ctypes.c_long(self.n), ctypes.c_int(ga), ctypes.c_int(gb),
        )  # fmt: skip
        return plan

    def _factor_kernel(self, data: np.ndarray, delta: float) -> bool:
        p = self.plan
        assert p is not None and self.lib is not None
        data = np.ascontiguousarray(data, float)
        a = p["factor_args"]
        ga, gb = self.arms or (0, 0)
        return (
            self.lib.cr_factor(
                *a[:8],
                _ptr(data),
                *a[8:],
                ctypes.c_double(delta),
                ctypes.c_int(ga),
                ctypes.c_int(gb),
                ctypes.c_int(self.threads),
            )  # fmt: skip
            == 0
        )

    def _solve_kernel(self, rhs: np.ndarray) -> np.ndarray:
        p = self.plan
        assert p is not None and self.lib is not None
        z = np.array(rhs, float)
        a = p["solve_args"]
        self.lib.cr_solve(*a[:8], _ptr(z), *a[8:], ctypes.c_int(self.threads))
        return z

    @classmethod
    def from_matrix(
        cls, k: sp.csc_matrix, groups, arms: tuple[int, int] | None = None
    ) -> FrontalCholesky:
        """Set up on the pattern of ``k`` (CSC, full symmetric or its lower triangle,
        elimination order)."""
        k = sp.csc_matrix(k)
        k.sort_indices()
        return cls(k.indptr, k.indices, groups, arms)

    def factor(self, data: np.ndarray, delta: float = 0.0) -> bool:
        """Factorise the matrix with nonzeros ``data`` (the set-up pattern) plus ``delta I``;
        False when it is not positive definite.

        Each front is column-major and holds its lower triangle only (``potrf``, ``trsm`` and
        ``syrk`` read no other): measured on the G1 squat's matrix, 25.5 ms against 30 ms
        with full fronts, ``np.ix_`` and a general product for the Schur complement."""
        if self.lib is not None:
            return self._factor_kernel(data, delta)
        factors = []
        schur: dict[int, np.ndarray] = {}  # trailing blocks not yet carried to their parent
        for g, ((a, b), front, (dst, src), carry, rng) in enumerate(
            zip(self.groups, self.fronts, self.fill, self.carry, self.ranges, strict=True)
        ):
            nf, no = len(front), b - a
            flat = np.zeros(nf * nf)
            flat[dst] = data[rng[0] : rng[1]] if rng is not None else data[src]
            for c, cpos in carry:
                flat[cpos] += schur.pop(c).ravel(order="F")
            f = flat.reshape(nf, nf, order="F")
            if delta:
                f[np.arange(no), np.arange(no)] += delta
            l11, info = lapack.dpotrf(f[:no, :no], lower=1, clean=1)
            if info != 0:
                return False
            if nf == no:
                l21 = np.zeros((0, no))
            else:  # L21 = A21 L11^-T, rest - L21 L21^T (lower triangle)
                l21 = blas.dtrsm(1.0, l11, f[no:, :no], side=1, lower=1, trans_a=1)
                schur[g] = blas.dsyrk(-1.0, l21, beta=1.0, c=f[no:, no:], lower=1)
            factors.append((l11, l21))
        self.factors = factors
        return True

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve with the last factorisation (vectors in elimination order; LAPACK ``trtrs``
        directly: scipy's ``solve_triangular`` wrapper cost 40 us per call, 62 calls per solve)."""
        if self.lib is not None:
            return self._solve_kernel(rhs)
        z = np.array(rhs, float)
        for (a, b), front, (l11, l21) in zip(self.groups, self.fronts, self.factors, strict=True):
            zo = lapack.dtrtrs(l11, z[a:b], lower=1)[0]
            z[a:b] = zo
            z[front[b - a :]] -= l21 @ zo
        for (a, b), front, (l11, l21) in zip(
            reversed(self.groups), reversed(self.fronts), reversed(self.factors), strict=True
        ):
            z[a:b] = lapack.dtrtrs(l11, z[a:b] - l21.T @ z[front[b - a :]], lower=1, trans=1)[0]
        return z
