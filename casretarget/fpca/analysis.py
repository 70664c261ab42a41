"""Multivariate functional PCA of joint trajectories in a B-spline basis.

Every motion is a vector of joint curves ``q_j(t) = sum_i c_{i,j} b_i(t)``, ``j = 1..N_J``,
all in the same :class:`~casretarget.base.bspline.UniformCubicBSpline` basis, so a motion is its
coefficient array ``c`` (N_B, N_J). Multivariate functions get the inner product

    <f, g> = sum_j int f_j(t) g_j(t) dt = vec(c_f)^T (I_J kron G) vec(c_g),

with ``G = basis.gram()`` the exact Gram matrix of the basis. With the Cholesky factor
``G = L L^T`` the map ``c -> L^T c`` (applied joint by joint) is an isometry from functions
to plain Euclidean vectors, so the covariance operator eigenproblem becomes an ordinary PCA:

* ``Z^(n) = L^T (c^(n) - mean)`` flattened to a row of ``Y`` (N x P, ``P = N_B N_J``);
* SVD ``Y = U S V^T``; eigenvalues ``lambda_k = s_k^2 / (N - 1)``;
* principal function coefficients ``theta_k = L^-T v_k`` (so ``<xi_k, xi_l> = delta_kl``);
* scores ``f_k^(n) = <xi_k, q^(n) - mean> = (c^(n) - mean)^T (I kron G) theta_k = (U S)_nk``.

The covariance of N centred motions has rank at most ``N - 1``, so at most
``min(N - 1, P)`` components exist. Explained variance ratios are over the total variance
``sum_k lambda_k = ||Y||_F^2 / (N - 1)`` of all components, whatever number is kept.

Sign convention: each principal function's coefficient of largest magnitude (of
``sqrt(w_j) theta_k`` with joint weights, below) is positive, which makes the decomposition
deterministic (and, when standardised, independent of the joints' units).

Two options change what "variance" means (both default off, the plain FPCA above):

* ``centring="group"`` (within-group, e.g. within-subject FPCA): ``fit(..., groups=g)``
  subtracts each group's own mean function (over all its motions, whatever their class)
  instead of the grand mean, so the components describe how motions differ *within* a
  subject and the subjects' individual offsets (limb lengths, arm carriage, habits) do not
  take the leading components. The covariance is the pooled within-group one (``N - G``
  degrees of freedom for ``G`` groups); ``mean_`` is still the grand mean and
  :meth:`~MultivariateFPCA.inverse_transform` rebuilds ``mean_ + sum f_k xi_k`` (a motion
  relative to the grand mean, i.e. of an average subject) unless a group is named.
* joint weights: the inner product becomes ``<f, g>_w = sum_j w_j int f_j g_j dt``
  (``joint_weights``), and ``standardise=True`` multiplies them by ``1 / sd_j^2`` with
  ``sd_j`` the RMS standard deviation of joint j over time in the centred training data,
  floored at ``standardise_floor * median_j(sd_j)`` so nearly constant joints (e.g. unmapped
  wrists) are not blown up. Whitening is then ``sqrt(w_j) L^T c_j``; ``components_`` stay in
  the joints' own units and are orthonormal in ``<., .>_w``.

New motions are synthesised by blending two score vectors (``f = u f_a + (1 - u) f_b``)
and mapping back with :meth:`MultivariateFPCA.inverse_transform` (:func:`synthesize`).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import CasretargetError, ConfigError

_RATIO_TOL = 1e-9


def n_components_for(explained_variance_ratio: np.ndarray, var_fraction: float) -> int:
    """Smallest number of components whose cumulative explained variance reaches a fraction.

    Args:
        explained_variance_ratio: Ratios of the components, leading first (K,).
        var_fraction: Target fraction in (0, 1].

    Returns:
        Smallest K with ``sum(ratio[:K]) >= var_fraction`` (up to a 1e-9 tolerance).

    Raises:
        ConfigError: If the fraction is outside (0, 1] or the given ratios cannot reach it.
    """
    f = float(var_fraction)
    if not 0.0 < f <= 1.0:
        raise ConfigError(f"variance fraction must be in (0, 1], got {var_fraction!r}")
    cum = np.cumsum(np.asarray(explained_variance_ratio, dtype=float))
    hit = np.flatnonzero(cum >= f - _RATIO_TOL)
    if hit.size == 0:
        reached = float(cum[-1]) if cum.size else 0.0
        raise ConfigError(
            f"{cum.size} components explain only {reached:.6f} of the variance, "
            f"less than the requested {f}; fit with more components"
        )
    return int(hit[0]) + 1


class MultivariateFPCA:
    """Multivariate functional PCA of B-spline joint trajectories (scikit-learn style).

    Args:
        n_components: ``int`` = number of components kept; ``float`` in (0, 1] = smallest
            number reaching that fraction of the total variance; ``None`` = all
            ``min(N - 1, N_B N_J)`` components (``min(N - G, N_B N_J)`` with G groups).
        centring: ``"grand"`` (subtract the mean over all motions) or ``"group"`` (subtract
            each group's mean; :meth:`fit` then needs ``groups``).
        standardise: Weight every joint by ``1 / sd_j^2`` (module docstring).
        standardise_floor: Floor of ``sd_j`` as a fraction of the median ``sd_j``.
        joint_weights: Positive weights (N_J,) of the joints in the inner product (default
            1); multiplied by the standardisation weights if both are given.

    Attributes (after :meth:`fit`):
        basis_: The basis of all coefficient arrays.
        mean_: Coefficients of the grand mean motion (N_B, N_J).
        group_means_: ``{group: mean coefficients (N_B, N_J)}`` (``centring="group"``, else
            empty).
        dof_: Degrees of freedom of the covariance, ``N - 1`` or ``N - G``.
        joint_sd_: RMS standard deviation over time of each joint in the centred training
            data (N_J,) [unit of q].
        joint_weights_: Weights ``w_j`` of the inner product actually used (N_J,).
        components_: Coefficients ``theta_k`` of the principal functions, orthonormal in the
            weighted inner product (K, N_B, N_J).
        explained_variance_: Eigenvalues ``lambda_k`` of the covariance operator (K,)
            [unit of w q^2 s].
        explained_variance_ratio_: ``lambda_k`` over the total variance of all components (K,).
        singular_values_: Singular values ``s_k = sqrt(dof_ lambda_k)`` (K,).
        scores_: FPC scores of the training motions (N, K) [unit of q * s^0.5].
        n_components_: Number K of components kept.
        n_samples_: Number N of training motions.
        total_variance_: Total variance ``sum_k lambda_k`` over all components.
    """

    def __init__(
        self,
        n_components: int | float | None = None,
        centring: str = "grand",
        standardise: bool = False,
        standardise_floor: float = 0.1,
        joint_weights: np.ndarray | None = None,
    ) -> None:
        self.n_components = n_components
        self.centring = centring
        self.standardise = standardise
        self.standardise_floor = standardise_floor
        self.joint_weights = joint_weights

    # ------------------------------------------------------------------ fitting
    def fit(
        self,
        coefficients: np.ndarray,
        basis: UniformCubicBSpline,
        groups: Sequence[Hashable] | None = None,
    ) -> MultivariateFPCA:
        """Fit the principal functions of a set of motions.

        Args:
            coefficients: Coefficient arrays of N >= 2 motions (N, N_B, N_J).
            basis: The basis all motions are expressed in (``N_B == basis.n_basis``).
            groups: N group labels (e.g. subjects); needed for ``centring="group"``,
                ignored otherwise.

        Returns:
            ``self``.

        Raises:
            ConfigError: Wrong shapes, too few motions, basis size mismatch, non-finite
                values or an invalid ``n_components``.
        """
        if not isinstance(basis, UniformCubicBSpline):
            raise ConfigError(f"basis must be a UniformCubicBSpline, got {type(basis).__name__}")
        c = _as_coefficients(coefficients, basis.n_basis, what="coefficients")
        n, nb, nj = c.shape
        if n < 2:
            raise ConfigError(f"FPCA needs at least 2 motions, got {n}")
        if self.centring not in ("grand", "group"):
            raise ConfigError(
                f"centring must be 'grand' or 'group', got {self.centring!r} (valid: grand, group)"
            )
        self.basis_ = basis
        self._gram = basis.gram()
        self._chol = np.linalg.cholesky(self._gram)  # G = L L^T, L lower triangular
        self.mean_ = c.mean(axis=0)
        d, dof = self._centre(c, groups)
        self.dof_ = dof
        self.joint_weights_ = self._weights(d, nj)
        y = self._whiten(d)  # (N, P)
        u, s, vt = np.linalg.svd(y, full_matrices=False)
        k_max = min(dof, nb * nj)
        u, s, vt = u[:, :k_max], s[:k_max], vt[:k_max]
        eigval = s**2 / dof
        total = float(np.sum(y**2) / dof)
        ratio = eigval / total if total > 0 else np.zeros_like(eigval)
        k = self._resolve_k(ratio, k_max)

        theta = self._unwhiten(vt)  # (k_max, N_B, N_J)
        flat = (theta * np.sqrt(self.joint_weights_)).reshape(k_max, -1)  # unit-free if weighted
        sign = np.sign(flat[np.arange(k_max), np.argmax(np.abs(flat), axis=1)])
        sign[sign == 0] = 1.0
        theta *= sign[:, None, None]
        u = u * sign[None, :]

        self.n_samples_ = n
        self.n_components_ = k
        self.total_variance_ = total
        self.components_ = theta[:k]
        self.explained_variance_ = eigval[:k]
        self.explained_variance_ratio_ = ratio[:k]
        self.singular_values_ = s[:k]
        self.scores_ = u[:, :k] * s[None, :k]
        return self

    def _centre(self, c: np.ndarray, groups: Sequence[Hashable] | None) -> tuple[np.ndarray, int]:
        """Deviations from the grand mean or the group means, and their degrees of freedom.

        Sets ``group_means_`` (empty for grand centring).
        """
        n = len(c)
        self.group_means_ = {}
        if self.centring != "group":
            return c - self.mean_, n - 1
        if groups is None:
            raise ConfigError("centring='group' needs groups=[one label per motion] in fit()")
        g = list(groups)
        if len(g) != n:
            raise ConfigError(f"{len(g)} group labels for {n} motions")
        for lab in dict.fromkeys(g):
            self.group_means_[lab] = c[[x == lab for x in g]].mean(axis=0)
        d = c - np.stack([self.group_means_[x] for x in g])
        dof = n - len(self.group_means_)
        if dof < 1:
            raise ConfigError(
                f"centring='group' with {len(self.group_means_)} groups of {n} motions leaves "
                "no within-group variance (every group has one motion)"
            )
        return d, dof

    def fit_transform(self, coefficients: np.ndarray, basis: UniformCubicBSpline) -> np.ndarray:
        """:meth:`fit` and return the training scores (N, K)."""
        return self.fit(coefficients, basis).scores_

    # --------------------------------------------------------------- transforms
    def transform(
        self, coefficients: np.ndarray, groups: Sequence[Hashable] | None = None
    ) -> np.ndarray:
        """FPC scores ``<xi_k, q - mean>_w`` of motions in the fitted basis.

        Args:
            coefficients: (N, N_B, N_J), or one motion (N_B, N_J).
            groups: With ``centring="group"``: the motions' groups (N labels, or one label
                for one motion); each motion is centred on its group's training mean. Without
                (or for ``centring="grand"``) motions are centred on the grand mean.

        Returns:
            Scores (N, K), or (K,) for one motion.
        """
        self._check_fitted()
        single = np.ndim(coefficients) == 2
        c = _as_coefficients(
            np.asarray(coefficients, dtype=float)[None] if single else coefficients,
            self.basis_.n_basis,
            what="coefficients",
        )
        if c.shape[2] != self.mean_.shape[1]:
            raise ConfigError(
                f"coefficients have {c.shape[2]} joints, the FPCA was fitted on "
                f"{self.mean_.shape[1]}"
            )
        d = c - self._centres(groups, len(c), single)
        gtheta = np.einsum("ab,kbj->kaj", self._gram, self.components_)  # (K, N_B, N_J)
        scores = np.einsum("naj,kaj->nk", d * self.joint_weights_, gtheta)
        return scores[0] if single else scores

    def inverse_transform(
        self,
        scores: np.ndarray,
        n_components: int | None = None,
        groups: Sequence[Hashable] | None = None,
    ) -> np.ndarray:
        """Coefficients ``mean + sum_{k < m} f_k theta_k`` from scores.

        Args:
            scores: (N, K') or one score vector (K',), ``K' <= n_components_``.
            n_components: Number m of leading components to use (default: all K' given).
                With all components a training motion is reproduced exactly (with
                ``centring="group"``: when its group is given).
            groups: With ``centring="group"``: add these groups' means instead of the grand
                mean (N labels, or one label for one score vector).

        Returns:
            Coefficients (N, N_B, N_J), or (N_B, N_J) for one score vector.
        """
        self._check_fitted()
        f = np.asarray(scores, dtype=float)
        single = f.ndim == 1
        f = np.atleast_2d(f)
        if f.ndim != 2:
            raise ConfigError(f"scores must be (N, K) or (K,), got shape {np.shape(scores)}")
        if f.shape[1] > self.n_components_:
            raise ConfigError(
                f"scores have {f.shape[1]} columns, the FPCA has only "
                f"{self.n_components_} components"
            )
        m = f.shape[1] if n_components is None else self._check_m(n_components)
        if m > f.shape[1]:
            raise ConfigError(f"n_components={m} but the scores have only {f.shape[1]} columns")
        if not np.all(np.isfinite(f[:, :m])):
            raise ConfigError("scores contain NaN or infinite values")
        centre = self._centres(groups, len(f), single)
        out = centre + np.einsum("nk,kaj->naj", f[:, :m], self.components_[:m])
        return out[0] if single else out

    def components_for(self, var_fraction: float) -> int:
        """Smallest number of the kept components reaching ``var_fraction`` of the variance.

        Raises:
            ConfigError: If the kept components cannot reach it (refit with more).
        """
        self._check_fitted()
        return n_components_for(self.explained_variance_ratio_, var_fraction)

    def inner_product(self, coeffs_a: np.ndarray, coeffs_b: np.ndarray) -> float:
        """``<f, g>_w = sum_j w_j int f_j g_j dt`` of two coefficient arrays (N_B, N_J)."""
        self._check_fitted()
        a = np.asarray(coeffs_a, dtype=float)
        b = np.asarray(coeffs_b, dtype=float)
        return float(np.sum(a * (self._gram @ b) * self.joint_weights_))

    def to_dict(self) -> dict:
        """Summary for ``report.json`` (spectrum and sizes, no arrays of coefficients)."""
        self._check_fitted()
        weighted = self.standardise or self.joint_weights is not None
        return {
            "method": "multivariate FPCA, L2 inner product sum_j "
            + ("w_j " if weighted else "")
            + "int f_j g_j dt",
            "centring": self.centring,
            "n_groups": len(self.group_means_) if self.centring == "group" else None,
            "dof": self.dof_,
            "standardise": bool(self.standardise),
            "standardise_floor": self.standardise_floor if self.standardise else None,
            "joint_sd": self.joint_sd_.tolist(),
            "joint_weights": self.joint_weights_.tolist(),
            "n_samples": self.n_samples_,
            "n_basis": self.basis_.n_basis,
            "n_joints": int(self.mean_.shape[1]),
            "n_components": self.n_components_,
            "explained_variance": self.explained_variance_.tolist(),
            "explained_variance_ratio": self.explained_variance_ratio_.tolist(),
            "cumulative_ratio": np.cumsum(self.explained_variance_ratio_).tolist(),
            "total_variance": self.total_variance_,
            "sign_convention": "largest-|coefficient| entry of sqrt(w_j) theta_k positive",
        }

    # ----------------------------------------------------------------- helpers
    def _weights(self, d: np.ndarray, nj: int) -> np.ndarray:
        """Joint weights of the inner product from the centred training data ``d``."""
        duration = self.basis_.t1 - self.basis_.t0
        var = np.einsum("naj,ab,nbj->j", d, self._gram, d) / (self.dof_ * duration)
        self.joint_sd_ = np.sqrt(np.maximum(var, 0.0))
        w = np.ones(nj)
        if self.joint_weights is not None:
            uw = np.asarray(self.joint_weights, dtype=float).ravel()
            if uw.shape != (nj,) or not np.all(np.isfinite(uw)) or np.any(uw <= 0):
                raise ConfigError(
                    f"joint_weights must be {nj} finite numbers > 0, got shape {uw.shape}"
                )
            w = w * uw
        if self.standardise:
            fl = float(self.standardise_floor)
            if not (np.isfinite(fl) and fl > 0):
                raise ConfigError(f"standardise_floor must be > 0, got {self.standardise_floor!r}")
            med = float(np.median(self.joint_sd_))
            if med > 0:
                w = w / np.maximum(self.joint_sd_, fl * med) ** 2
        return w

    def _centres(self, groups, n: int, single: bool) -> np.ndarray:
        """Mean function each of n motions is measured from (n, N_B, N_J)."""
        if groups is None or self.centring != "group":
            return np.broadcast_to(self.mean_, (n, *self.mean_.shape))
        g = [groups] if single and (isinstance(groups, str) or np.ndim(groups) == 0) else groups
        g = list(g)
        if len(g) != n:
            raise ConfigError(f"{len(g)} group labels for {n} motions")
        bad = [x for x in g if x not in self.group_means_]
        if bad:
            raise ConfigError(
                f"unknown groups {sorted(set(map(str, bad)))}; fitted groups: "
                f"{[str(x) for x in self.group_means_]}"
            )
        return np.stack([self.group_means_[x] for x in g])

    def _whiten(self, c: np.ndarray) -> np.ndarray:
        """``sqrt(w_j) L^T c_j`` per motion and joint, flattened to (N, N_B * N_J)."""
        z = np.einsum("ba,nbj->naj", self._chol, c)  # (L^T c)[a] = sum_b L[b, a] c[b]
        z = z * np.sqrt(self.joint_weights_)
        return z.reshape(len(c), -1)

    def _unwhiten(self, v: np.ndarray) -> np.ndarray:
        """``L^-T v_j / sqrt(w_j)`` for rows of v (K, N_B * N_J) -> (K, N_B, N_J)."""
        nb, nj = self.mean_.shape
        v3 = v.reshape(len(v), nb, nj).transpose(1, 0, 2).reshape(nb, -1)
        th = sla.solve_triangular(self._chol.T, v3, lower=False)
        th = th.reshape(nb, len(v), nj).transpose(1, 0, 2)
        return (th / np.sqrt(self.joint_weights_)).copy()

    def _resolve_k(self, ratio: np.ndarray, k_max: int) -> int:
        nc = self.n_components
        if nc is None:
            return k_max
        if isinstance(nc, bool):
            raise ConfigError(f"n_components must be an int, a float or None, got {nc!r}")
        if isinstance(nc, (int, np.integer)):
            if not 1 <= nc <= k_max:
                raise ConfigError(
                    f"n_components={nc} out of range: these data have at most {k_max} "
                    "components (min(N - 1, N_B * N_J))"
                )
            return int(nc)
        if isinstance(nc, (float, np.floating)):
            if not 0.0 < nc <= 1.0:
                raise ConfigError(
                    f"n_components as a variance fraction must be in (0, 1], got {nc!r}"
                )
            return n_components_for(ratio, float(nc))
        raise ConfigError(f"n_components must be an int, a float or None, got {nc!r}")

    def _check_m(self, m: int) -> int:
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)):
            raise ConfigError(f"n_components must be an integer, got {m!r}")
        if not 1 <= m <= self.n_components_:
            raise ConfigError(
                f"n_components={m} out of range 1..{self.n_components_} (components kept)"
            )
        return int(m)

    def _check_fitted(self) -> None:
        if not hasattr(self, "components_"):
            raise CasretargetError("MultivariateFPCA is not fitted yet; call fit() first")


def synthesize(
    fpca: MultivariateFPCA,
    scores_a: np.ndarray,
    scores_b: np.ndarray,
    u: float,
    n_components: int | None = None,
) -> np.ndarray:
    """Blend two motions in FPC score space and map back to coefficients.

    ``f = u f_a + (1 - u) f_b`` (``u = 1`` gives motion a, ``u = 0`` motion b), then
    ``c = mean + sum_{k < m} f_k theta_k``.

    Args:
        fpca: A fitted :class:`MultivariateFPCA`.
        scores_a: Scores of motion / class representative a (K',).
        scores_b: Scores of b (K',).
        u: Blend weight in [0, 1].
        n_components: Number m of leading components used (default all given).

    Returns:
        Coefficients (N_B, N_J) in ``fpca.basis_``.
    """
    a = np.asarray(scores_a, dtype=float)
    b = np.asarray(scores_b, dtype=float)
    if a.ndim != 1 or a.shape != b.shape:
        raise ConfigError(
            f"scores_a and scores_b must be 1-D of equal length, got {a.shape} and {b.shape}"
        )
    u = float(u)
    if not (np.isfinite(u) and 0.0 <= u <= 1.0):
        raise ConfigError(f"blend weight u must be in [0, 1], got {u!r}")
    return fpca.inverse_transform(u * a + (1.0 - u) * b, n_components)


def class_representatives(
    scores: np.ndarray, labels: Sequence[Hashable]
) -> dict[Hashable, np.ndarray]:
    """Mean score vector of each class (its representative), in order of first appearance.

    Args:
        scores: (N, K).
        labels: N class labels.

    Returns:
        ``{label: mean score (K,)}``.
    """
    f, lab = _scores_labels(scores, labels)
    out: dict[Hashable, np.ndarray] = {}
    for c in dict.fromkeys(lab):
        out[c] = f[[x == c for x in lab]].mean(axis=0)
    return out


def nearest_centroid_loo_accuracy(
    scores: np.ndarray, labels: Sequence[Hashable], n_components: int
) -> float:
    """Leave-one-out nearest-centroid accuracy in the first ``n_components`` scores.

    Each motion is held out, class centroids are recomputed from the remaining motions and
    the motion is assigned to the nearest (Euclidean) centroid. A class whose only member is
    the held-out motion has no centroid then, so such a motion always counts as wrong. The
    scores usually come from an FPCA fitted on all motions (the held-out one included), so
    this is a separability figure of the score space, not a true generalisation estimate.

    Args:
        scores: (N, K).
        labels: N labels.
        n_components: Number of leading scores used (1..K).

    Returns:
        Fraction of motions classified correctly, in [0, 1].
    """
    f, lab = _scores_labels(scores, labels)
    if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)):
        raise ConfigError(f"n_components must be an integer, got {n_components!r}")
    if not 1 <= n_components <= f.shape[1]:
        raise ConfigError(f"n_components={n_components} out of range 1..{f.shape[1]}")
    f = f[:, :n_components]
    classes = list(dict.fromkeys(lab))
    idx = np.array([classes.index(x) for x in lab])
    sums = np.zeros((len(classes), f.shape[1]))
    np.add.at(sums, idx, f)
    counts = np.bincount(idx, minlength=len(classes)).astype(float)
    correct = 0
    for i in range(len(f)):
        s = sums.copy()
        cnt = counts.copy()
        s[idx[i]] -= f[i]
        cnt[idx[i]] -= 1
        ok = cnt > 0
        cent = s[ok] / cnt[ok, None]
        pred = np.flatnonzero(ok)[np.argmin(np.sum((cent - f[i]) ** 2, axis=1))]
        correct += int(pred == idx[i])
    return correct / len(f)


def loo_refit_nearest_centroid_accuracy(
    coefficients: np.ndarray,
    basis: UniformCubicBSpline,
    labels: Sequence[Hashable],
    n_components: Sequence[int] = (1, 2, 3),
    groups: Sequence[Hashable] | None = None,
    **fpca_params,
) -> dict[int, float | None]:
    """Leave-one-out nearest-centroid accuracy with everything refitted without the motion.

    Stricter than :func:`nearest_centroid_loo_accuracy` on the scores of one FPCA of all
    motions: for every held-out motion the FPCA (mean, group means, standardisation
    weights, components) is fitted on the other motions only, the held-out motion is
    projected with :meth:`MultivariateFPCA.transform` (centred on its group's mean over the
    *other* motions of that group, or the grand mean if it was the group's only motion) and
    assigned to the nearest class centroid of the other motions' scores.

    Args:
        coefficients: (N, N_B, N_J).
        basis: Their basis.
        labels: N class labels.
        n_components: Numbers of leading scores to evaluate.
        groups: N group labels (for ``centring="group"``).
        **fpca_params: :class:`MultivariateFPCA` parameters (``centring``, ``standardise``...).

    Returns:
        ``{k: accuracy}`` (None where k exceeds the components of some refit).
    """
    c = np.asarray(coefficients, dtype=float)
    lab = list(labels)
    if len(lab) != len(c):
        raise ConfigError(f"{len(lab)} labels for {len(c)} motions")
    grp = list(groups) if groups is not None else None
    ks = [int(k) for k in n_components]
    correct = dict.fromkeys(ks, 0)
    valid = dict.fromkeys(ks, True)
    params: dict[str, Any] = {**fpca_params, "n_components": None}
    for i in range(len(c)):
        keep = [j for j in range(len(c)) if j != i]
        g_tr = [grp[j] for j in keep] if grp is not None else None
        f = MultivariateFPCA(**params).fit(c[keep], basis, groups=g_tr)
        g_i = grp[i] if grp is not None and grp[i] in f.group_means_ else None
        s_i = f.transform(c[i], groups=None if g_i is None else [g_i])
        lab_tr = [lab[j] for j in keep]
        classes = list(dict.fromkeys(lab_tr))
        for k in ks:
            if k > f.n_components_:
                valid[k] = False
                continue
            cent = np.stack(
                [f.scores_[[x == cl for x in lab_tr], :k].mean(axis=0) for cl in classes]
            )
            pred = classes[int(np.argmin(np.sum((cent - s_i[:k]) ** 2, axis=1)))]
            correct[k] += int(pred == lab[i])
    return {k: (correct[k] / len(c) if valid[k] else None) for k in ks}


def silhouette(scores: np.ndarray, labels: Sequence[Hashable], n_components: int) -> float:
    """Mean silhouette coefficient of the classes in the first ``n_components`` scores.

    ``s_i = (b_i - a_i) / max(a_i, b_i)`` with ``a_i`` the mean Euclidean distance to the
    other members of its class and ``b_i`` the smallest mean distance to another class;
    1 = tight separate classes, 0 = overlapping, < 0 = mixed up. Motions alone in their class
    count 0 (as in scikit-learn).
    """
    f, lab = _scores_labels(scores, labels)
    f = f[:, :n_components]
    dist = np.sqrt(np.sum((f[:, None] - f[None]) ** 2, axis=2))
    lab_arr = np.array([str(x) for x in lab])
    classes = list(dict.fromkeys(lab_arr))
    if len(classes) < 2:
        raise ConfigError("silhouette needs at least 2 classes")
    out = np.zeros(len(f))
    for i in range(len(f)):
        same = lab_arr == lab_arr[i]
        if same.sum() < 2:
            continue
        a = dist[i, same].sum() / (same.sum() - 1)
        b = min(dist[i, lab_arr == c].mean() for c in classes if c != lab_arr[i])
        out[i] = (b - a) / max(a, b) if max(a, b) > 0 else 0.0
    return float(out.mean())


def fisher_ratio(scores: np.ndarray, labels: Sequence[Hashable], n_components: int) -> float:
    """``trace(S_B) / trace(S_W)`` of the classes in the first ``n_components`` scores.

    Between-class scatter ``S_B = sum_c n_c (m_c - m)(m_c - m)^T``, within-class scatter
    ``S_W = sum_c sum_{i in c} (f_i - m_c)(f_i - m_c)^T``; larger = better separated.
    """
    f, lab = _scores_labels(scores, labels)
    f = f[:, :n_components]
    lab_arr = np.array([str(x) for x in lab])
    m = f.mean(axis=0)
    sb = sw = 0.0
    for c in dict.fromkeys(lab_arr):
        fc = f[lab_arr == c]
        sb += len(fc) * float(np.sum((fc.mean(axis=0) - m) ** 2))
        sw += float(np.sum((fc - fc.mean(axis=0)) ** 2))
    return sb / sw if sw > 0 else float("inf")


def _scores_labels(scores: np.ndarray, labels: Sequence[Hashable]) -> tuple[np.ndarray, list]:
    f = np.asarray(scores, dtype=float)
    if f.ndim != 2:
        raise ConfigError(f"scores must be (N, K), got shape {f.shape}")
    lab = list(labels)
    if len(lab) != len(f):
        raise ConfigError(f"{len(lab)} labels for {len(f)} score rows")
    if len(f) == 0:
        raise ConfigError("no scores given")
    return f, lab


def _as_coefficients(coefficients: np.ndarray, n_basis: int, what: str) -> np.ndarray:
    c = np.asarray(coefficients, dtype=float)
    if c.ndim != 3:
        raise ConfigError(
            f"{what} must be (N_motions, N_B, N_J), got shape {np.shape(coefficients)}"
        )
    if c.shape[1] != n_basis:
        raise ConfigError(
            f"{what} have {c.shape[1]} basis coefficients per joint but the basis has "
            f"n_basis={n_basis}"
        )
    if c.shape[2] < 1:
        raise ConfigError(f"{what} have no joints (shape {c.shape})")
    if not np.all(np.isfinite(c)):
        raise ConfigError(f"{what} contain NaN or infinite values")
    return c
