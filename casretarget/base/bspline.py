"""Uniform cubic B-spline basis on an interval ``[t0, t1]``.

The basis has ``n_basis`` functions with knot spacing ``h = (t1 - t0) / (n_basis - 3)``.
Knots are uniform and extend three spacings past each end (``tau_k = t0 + (k - 3) h``,
``k = 0 .. n_basis + 3``), so that exactly ``n_basis`` functions are non-zero on the
interval and they sum to one everywhere on it (partition of unity, no clamping). Basis
function ``i`` is the cardinal cubic B-spline centred on ``t0 + (i - 1) h``. Because every
``q(t) = sum_i c_i b_i(t)`` is a convex combination of four consecutive coefficients,
bounds on the coefficients bound ``q`` at all times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from casretarget.base.errors import ConfigError

# 4-point Gauss-Legendre on [0, 1]: exact for polynomials of degree <= 7 (products of cubics).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def _cardinal(x: np.ndarray, deriv: int) -> np.ndarray:
    """Cardinal cubic B-spline (support [-2, 2]) or its derivative, in units of the spacing."""
    a = np.abs(x)
    s = np.sign(x)
    inner = a < 1.0
    outer = (a >= 1.0) & (a < 2.0)
    out = np.zeros_like(x, dtype=float)
    if deriv == 0:
        out[inner] = 2.0 / 3.0 - a[inner] ** 2 + 0.5 * a[inner] ** 3
        out[outer] = (2.0 - a[outer]) ** 3 / 6.0
    elif deriv == 1:
        out[inner] = s[inner] * (-2.0 * a[inner] + 1.5 * a[inner] ** 2)
        out[outer] = -s[outer] * 0.5 * (2.0 - a[outer]) ** 2
    elif deriv == 2:
        out[inner] = -2.0 + 3.0 * a[inner]
        out[outer] = 2.0 - a[outer]
    elif deriv == 3:
        out[inner] = 3.0 * s[inner]
        out[outer] = -s[outer]
    else:
        raise ValueError(f"derivative order {deriv} not supported (valid: 0, 1, 2, 3)")
    return out


@dataclass(frozen=True)
class UniformCubicBSpline:
    """Uniform cubic B-spline basis.

    Attributes:
        t0: Start of the interval [s].
        t1: End of the interval [s].
        n_basis: Number of basis functions N_B (>= 4).
    """

    t0: float
    t1: float
    n_basis: int

    def __post_init__(self) -> None:
        if int(self.n_basis) != self.n_basis or self.n_basis < 4:
            raise ConfigError(f"n_basis must be an integer >= 4, got {self.n_basis!r}")
        if not self.t1 > self.t0:
            raise ConfigError(f"spline interval must have t1 > t0, got [{self.t0}, {self.t1}]")

    @property
    def h(self) -> float:
        """Knot spacing [s]."""
        return (self.t1 - self.t0) / (self.n_basis - 3)

    @property
    def knots(self) -> np.ndarray:
        """All ``n_basis + 4`` knots [s], three past each end of the interval."""
        return self.t0 + (np.arange(self.n_basis + 4) - 3) * self.h

    @property
    def centres(self) -> np.ndarray:
        """Centre of each basis function [s]."""
        return self.t0 + (np.arange(self.n_basis) - 1) * self.h

    def _local(self, t: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tol = 1e-9 * max(1.0, abs(self.t1 - self.t0))
        if np.any(t < self.t0 - tol) or np.any(t > self.t1 + tol):
            raise ValueError(
                f"times outside the spline interval [{self.t0}, {self.t1}]: [{t.min()}, {t.max()}]"
            )
        return (np.clip(t, self.t0, self.t1) - self.t0) / self.h

    def basis(self, t: np.ndarray, deriv: int = 0) -> sp.csr_matrix:
        """Basis matrix ``B[k, i] = d^deriv b_i(t_k) / dt^deriv`` (sparse, N_T x N_B).

        Args:
            t: Sample times [s] inside the interval.
            deriv: Derivative order 0..3.

        Returns:
            Sparse CSR matrix with at most four non-zeros per row [1/s^deriv].
        """
        u = self._local(t)
        seg = np.minimum(np.floor(u).astype(int), self.n_basis - 4)
        rows, cols, vals = [], [], []
        for off in range(4):
            i = seg + off
            x = u - (i - 1 - 0.0)  # distance to centre of basis i in spacings: u - (i - 1)
            val = _cardinal(x - 0.0, deriv) / self.h**deriv
            rows.append(np.arange(u.size))
            cols.append(i)
            vals.append(val)
        b = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(u.size, self.n_basis),
        )
        b.eliminate_zeros()
        return b

    def evaluate(self, coefficients: np.ndarray, t: np.ndarray, deriv: int = 0) -> np.ndarray:
        """Evaluate ``sum_i c_i b_i^(deriv)(t)``.

        Args:
            coefficients: Array (N_B,) or (N_B, N_J).
            t: Sample times [s].
            deriv: Derivative order.

        Returns:
            Values (N_T,) or (N_T, N_J) [unit of c / s^deriv].
        """
        return self.basis(t, deriv) @ np.asarray(coefficients, dtype=float)

    def gram(self, deriv: int = 0) -> np.ndarray:
        """Exact Gram matrix ``G[i, j] = int_{t0}^{t1} b_i^(d)(t) b_j^(d)(t) dt``.

        Computed with 4-point Gauss-Legendre per knot interval, exact for these piecewise
        polynomials.

        Args:
            deriv: Derivative order d (0 for the L2 inner product, 2 for roughness).

        Returns:
            Dense symmetric (N_B, N_B) matrix [s^(1 - 2 d)].
        """
        n_int = self.n_basis - 3
        starts = self.t0 + np.arange(n_int) * self.h
        t = (starts[:, None] + _GL_X[None, :] * self.h).ravel()
        w = np.tile(_GL_W * self.h, n_int)
        b = self.basis(t, deriv).toarray()
        return b.T @ (w[:, None] * b)

    def fit(
        self,
        t: np.ndarray,
        values: np.ndarray,
        weights: np.ndarray | None = None,
        roughness: float = 0.0,
        rest_at_ends: bool = False,
    ) -> np.ndarray:
        """Weighted least-squares coefficients, optionally with a roughness penalty.

        Minimises ``sum_k w_k ||B_k c - y_k||^2 + roughness * c^T G2 c`` column by column.
        NaN values get zero weight.

        Args:
            t: Sample times [s].
            values: Samples (N_T,) or (N_T, N_J).
            weights: Optional weights (N_T,) or (N_T, N_J).
            roughness: Weight of the integrated squared second derivative.
            rest_at_ends: Subject to zero first and second derivatives at ``t[0]`` and
                ``t[-1]`` (equality-constrained least squares), as a plan that starts and
                ends at rest (:class:`~casretarget.smoothing.constraints.RestAtEnds`).

        Returns:
            Coefficients (N_B,) or (N_B, N_J).
        """
        y = np.asarray(values, dtype=float)
        squeeze = y.ndim == 1
        y = y.reshape(len(y), -1)
        w = (
            np.ones_like(y)
            if weights is None
            else np.broadcast_to(np.asarray(weights, float).reshape(len(y), -1), y.shape).copy()
        )
        w = np.where(np.isfinite(y), w, 0.0)
        y = np.where(np.isfinite(y), y, 0.0)
        # the sparse basis (4 nonzeros per row): the dense B^T W B per joint cost 4 GFLOP on
        # the 2603-frame trial (N_B 165), 0.12 s on a quiet machine and 2-3 s with another
        # job on the second core (OpenBLAS's threads contending)
        b = sp.csr_matrix(self.basis(t))
        bt = sp.csr_matrix(b.T)
        g2 = self.gram(2) if roughness > 0 else 0.0
        out = np.empty((self.n_basis, y.shape[1]))
        ends = np.asarray(t, float)[[0, -1]]
        eq = np.vstack([self.basis(ends, 1).toarray(), self.basis(ends, 2).toarray()])
        n, m = self.n_basis, len(eq) if rest_at_ends else 0
        for j in range(y.shape[1]):
            a = (bt @ b.multiply(w[:, j, None])).toarray() + roughness * g2 + 1e-12 * np.eye(n)
            rhs = bt @ (w[:, j] * y[:, j])
            if m:  # KKT of the equality-constrained fit (lstsq: rank-deficient for N_B < 8)
                kkt = np.block([[a, eq.T], [eq, np.zeros((m, m))]])
                out[:, j] = np.linalg.lstsq(kkt, np.r_[rhs, np.zeros(m)], rcond=None)[0][:n]
            else:
                out[:, j] = np.linalg.solve(a, rhs)
        return out[:, 0] if squeeze else out

    def to_dict(self) -> dict:
        """Definition for ``report.json`` (enough to re-evaluate the spline)."""
        return {
            "kind": "uniform_cubic_bspline",
            "t0_s": self.t0,
            "t1_s": self.t1,
            "n_basis": self.n_basis,
            "spacing_s": self.h,
            "knots_s": self.knots.tolist(),
            "ends": "uniform knots extended 3 spacings past each end (no clamping)",
        }

    @classmethod
    def from_dict(cls, d: dict) -> UniformCubicBSpline:
        """Inverse of :meth:`to_dict`."""
        return cls(float(d["t0_s"]), float(d["t1_s"]), int(d["n_basis"]))
