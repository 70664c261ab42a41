"""Exact tests of casretarget.fpca.analysis (MultivariateFPCA and the score-space measures).

The FPCA is checked against an independent dense implementation: the eigen-decomposition
(``eigh``, not an SVD) of the covariance of the coefficient vectors whitened by the Cholesky
factor of the Gram matrix, joints concatenated in another order than the module's, with
the sign convention applied afterwards. Every error message is matched in full.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import CasretargetError, ConfigError
from casretarget.fpca.analysis import (
    MultivariateFPCA,
    class_representatives,
    fisher_ratio,
    loo_refit_nearest_centroid_accuracy,
    n_components_for,
    nearest_centroid_loo_accuracy,
    silhouette,
    synthesize,
)

T0, T1 = 0.5, 2.0  # duration 1.5 s, so a missing division by the duration shows


def _raises(exc, message):
    """pytest.raises matching the whole message."""
    return pytest.raises(exc, match="^" + re.escape(message) + "$")


def _data(seed=0, n=7, nb=6, nj=2, scale=1.0):
    rng = np.random.default_rng(seed)
    basis = UniformCubicBSpline(T0, T1, nb)
    stds = np.linspace(2.0, 0.5, nb * nj).reshape(nb, nj)  # well separated eigenvalues
    c = scale * (rng.normal(size=(nb, nj)) + stds * rng.normal(size=(n, nb, nj)))
    return basis, c


def _reference(c, basis, w=None, groups=None):
    """Dense FPCA: eigh of the covariance of sqrt(w_j) L^T (c_j - mean_j), joint-major."""
    n, nb, nj = c.shape
    w = np.ones(nj) if w is None else np.asarray(w, dtype=float)
    gram = basis.gram()
    chol = np.linalg.cholesky(gram)
    if groups is None:
        d, dof = c - c.mean(axis=0), n - 1
    else:
        g = np.asarray(groups)
        d = c.copy()
        for lab in set(groups):
            d[g == lab] -= c[g == lab].mean(axis=0)
        dof = n - len(set(groups))
    y = np.stack(
        [np.concatenate([np.sqrt(w[j]) * chol.T @ di[:, j] for j in range(nj)]) for di in d]
    )
    cov = y.T @ y / dof
    lam, vec = np.linalg.eigh(cov)
    k = min(dof, nb * nj)
    lam, vec = lam[::-1][:k], vec[:, ::-1][:, :k]
    theta = np.zeros((k, nb, nj))
    for i in range(k):
        for j in range(nj):
            theta[i, :, j] = np.linalg.solve(chol.T, vec[j * nb : (j + 1) * nb, i]) / np.sqrt(w[j])
        flat = (theta[i] * np.sqrt(w)).ravel()
        if flat[np.argmax(np.abs(flat))] < 0:
            theta[i] = -theta[i]
    scores = np.einsum("naj,ab,kbj->nk", d * w, gram, theta)
    return {"lam": lam, "theta": theta, "scores": scores, "total": np.trace(cov), "dof": dof}


def _check_against_reference(f, ref, atol=1e-9):
    k = f.n_components_
    scale = np.sqrt(ref["lam"][0])
    np.testing.assert_allclose(f.explained_variance_, ref["lam"][:k], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(f.total_variance_, ref["total"], rtol=1e-12)
    np.testing.assert_allclose(
        f.explained_variance_ratio_, ref["lam"][:k] / ref["total"], atol=1e-12
    )
    np.testing.assert_allclose(f.singular_values_, np.sqrt(ref["dof"] * ref["lam"][:k]), rtol=1e-9)
    np.testing.assert_allclose(f.components_, ref["theta"][:k], atol=atol)
    np.testing.assert_allclose(f.scores_, ref["scores"][:, :k], atol=atol * scale)
    assert f.dof_ == ref["dof"]


# ------------------------------------------------------------------ FPCA vs dense reference
def test_fit_matches_dense_reference_all_components():
    basis, c = _data()
    f = MultivariateFPCA().fit(c, basis)
    ref = _reference(c, basis)
    assert f.n_components_ == 6 and f.n_samples_ == 7 and f.dof_ == 6
    assert f.basis_ is basis and f.group_means_ == {}
    np.testing.assert_allclose(f.mean_, c.mean(axis=0), rtol=1e-14)
    _check_against_reference(f, ref)
    assert f.explained_variance_ratio_.sum() == pytest.approx(1.0, abs=1e-12)
    assert f.components_.shape == (6, 6, 2) and f.scores_.shape == (7, 6)
    # all components: training motions rebuilt exactly; components orthonormal
    np.testing.assert_allclose(f.inverse_transform(f.scores_), c, atol=1e-10)
    ip = np.einsum("kaj,ab,lbj->kl", f.components_, basis.gram(), f.components_)
    np.testing.assert_allclose(ip, np.eye(6), atol=1e-10)
    np.testing.assert_allclose(f.scores_.sum(axis=0), 0.0, atol=1e-10)
    np.testing.assert_allclose(f.fit_transform(c, basis), ref["scores"], atol=1e-9)


def test_more_motions_than_coefficients_caps_components_at_p():
    basis, c = _data(seed=1, n=12, nb=4, nj=2)
    f = MultivariateFPCA().fit(c, basis)
    assert f.n_components_ == 8 and f.dof_ == 11
    _check_against_reference(f, _reference(c, basis))
    assert f.explained_variance_ratio_.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(f.inverse_transform(f.transform(c)), c, atol=1e-10)
    with _raises(
        ConfigError,
        "n_components=9 out of range: these data have at most 8 components (min(N - 1, N_B * N_J))",
    ):
        MultivariateFPCA(9).fit(c, basis)
    assert MultivariateFPCA(8).fit(c, basis).n_components_ == 8


def test_small_total_variance_ratios_still_sum_to_one():
    basis, c = _data(seed=2, scale=1e-3)  # total variance << 1
    f = MultivariateFPCA(2).fit(c, basis)
    ref = _reference(c, basis)
    assert ref["total"] < 1e-3
    _check_against_reference(f, ref)
    full = MultivariateFPCA().fit(c, basis)
    assert full.explained_variance_ratio_.sum() == pytest.approx(1.0, abs=1e-12)


def test_joint_weights_match_dense_reference_and_sign_convention():
    basis, c = _data(seed=3, nj=3)
    w = np.array([1.0, 50.0, 0.02])
    f = MultivariateFPCA(joint_weights=w).fit(c, basis)
    ref = _reference(c, basis, w)
    _check_against_reference(f, ref)
    np.testing.assert_allclose(f.joint_weights_, w)
    for th in f.components_:
        flat = (th * np.sqrt(w)).ravel()
        assert flat[np.argmax(np.abs(flat))] > 0
    ip = np.array([[f.inner_product(a, b) for b in f.components_] for a in f.components_])
    np.testing.assert_allclose(ip, np.eye(f.n_components_), atol=1e-9)
    np.testing.assert_allclose(f.transform(c), f.scores_, atol=1e-9)
    np.testing.assert_allclose(f.inverse_transform(f.scores_), c, atol=1e-9)
    # 2-D weights are flattened; user weights times the standardisation weights
    g = MultivariateFPCA(joint_weights=w[None, :]).fit(c, basis)
    np.testing.assert_allclose(g.scores_, f.scores_, atol=1e-12)
    s = MultivariateFPCA(joint_weights=w, standardise=True).fit(c, basis)
    sd = MultivariateFPCA().fit(c, basis).joint_sd_
    np.testing.assert_allclose(s.joint_weights_, w / sd**2, rtol=1e-12)
    _check_against_reference(s, _reference(c, basis, w / sd**2))


def test_uniform_weights_scale_the_spectrum():
    basis, c = _data(seed=4)
    f1 = MultivariateFPCA().fit(c, basis)
    f4 = MultivariateFPCA(joint_weights=[4.0, 4.0]).fit(c, basis)
    np.testing.assert_allclose(f4.explained_variance_, 4.0 * f1.explained_variance_, rtol=1e-10)
    np.testing.assert_allclose(f4.components_, 0.5 * f1.components_, atol=1e-10)
    np.testing.assert_allclose(f4.scores_, 2.0 * f1.scores_, atol=1e-9)
    np.testing.assert_allclose(f4.explained_variance_ratio_, f1.explained_variance_ratio_)


def test_joint_sd_is_rms_sd_over_time():
    basis, c = _data(seed=5, nj=3)
    f = MultivariateFPCA().fit(c, basis)
    d = c - c.mean(axis=0)
    t, w = _gauss(basis)
    x = np.stack([basis.evaluate(di, t) for di in d])  # (N, T, J)
    var = np.einsum("t,ntj->j", w, x**2) / (len(c) - 1) / (T1 - T0)
    np.testing.assert_allclose(f.joint_sd_, np.sqrt(var), rtol=1e-12)
    np.testing.assert_allclose(f.joint_weights_, np.ones(3))
    fs = MultivariateFPCA(standardise=True).fit(c, basis)
    np.testing.assert_allclose(fs.joint_weights_, 1.0 / var, rtol=1e-12)


def _gauss(basis):
    x, w = np.polynomial.legendre.leggauss(4)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    starts = basis.t0 + np.arange(basis.n_basis - 3) * basis.h
    return (starts[:, None] + x * basis.h).ravel(), np.tile(w * basis.h, len(starts))


def test_inner_product_is_the_weighted_integral():
    basis, c = _data(seed=6, nj=3)
    w = np.array([2.0, 0.5, 3.0])
    f = MultivariateFPCA(joint_weights=w).fit(c, basis)
    t, q = _gauss(basis)
    fa, fb = basis.evaluate(c[0], t), basis.evaluate(c[1], t)
    expect = float(np.einsum("t,tj,tj,j->", q, fa, fb, w))
    assert f.inner_product(c[0], c[1]) == pytest.approx(expect, rel=1e-12)
    assert f.inner_product(c[0].tolist(), c[1].tolist()) == pytest.approx(expect, rel=1e-12)
    assert isinstance(f.inner_product(c[0], c[1]), float)


def test_standardise_floor_and_zero_median():
    basis, c = _data(seed=7, nj=3)
    c[:, :, 2] = c[:1, :, 2] + 1e-9 * c[:, :, 2]  # nearly constant joint
    f = MultivariateFPCA(standardise=True, standardise_floor=0.5).fit(c, basis)
    sd = f.joint_sd_
    floor = 0.5 * np.median(sd)
    assert sd[2] < floor < min(sd[:2])
    np.testing.assert_allclose(f.joint_weights_, 1.0 / np.maximum(sd, floor) ** 2, rtol=1e-12)
    # two constant joints: median sd 0, weights stay 1
    c0 = c.copy()
    c0[:, :, 1:] = np.round(8.0 * c[:1, :, 1:]) / 8.0  # dyadic: the mean is exact
    f0 = MultivariateFPCA(standardise=True).fit(c0, basis)
    np.testing.assert_array_equal(f0.joint_sd_[1:], 0.0)
    np.testing.assert_array_equal(f0.joint_weights_, np.ones(3))
    for bad in (0.0, -1.0, np.nan, np.inf):
        with _raises(ConfigError, f"standardise_floor must be > 0, got {bad!r}"):
            MultivariateFPCA(standardise=True, standardise_floor=bad).fit(c, basis)
    MultivariateFPCA(standardise=False, standardise_floor=0.0).fit(c, basis)  # unused: fine


def test_constant_curves_have_zero_variance():
    basis, c = _data(seed=8, n=4)
    c[:] = np.round(8.0 * c[0]) / 8.0  # dyadic: the mean is exact
    f = MultivariateFPCA().fit(c, basis)
    assert f.n_components_ == 3 and f.total_variance_ == 0.0
    np.testing.assert_array_equal(f.explained_variance_, 0.0)
    np.testing.assert_array_equal(f.explained_variance_ratio_, 0.0)
    np.testing.assert_array_equal(f.scores_, 0.0)
    np.testing.assert_array_equal(f.joint_sd_, 0.0)
    np.testing.assert_allclose(f.inverse_transform(f.scores_), c, atol=1e-12)
    fs = MultivariateFPCA(standardise=True).fit(c, basis)
    np.testing.assert_array_equal(fs.joint_weights_, np.ones(2))
    with _raises(
        ConfigError,
        "3 components explain only 0.000000 of the variance, less than the requested 0.5; "
        "fit with more components",
    ):
        MultivariateFPCA(0.5).fit(c, basis)


def test_two_motions_one_component():
    basis, c = _data(seed=9, n=2)
    f = MultivariateFPCA().fit(c, basis)
    assert f.n_components_ == 1 and f.dof_ == 1
    diff = c[1] - c[0]
    norm = np.sqrt(np.einsum("aj,ab,bj->", diff, basis.gram(), diff))
    theta = diff / norm
    flat = theta.ravel()
    theta *= np.sign(flat[np.argmax(np.abs(flat))])
    np.testing.assert_allclose(f.components_[0], theta, atol=1e-12)
    assert f.explained_variance_[0] == pytest.approx(norm**2 / 2, rel=1e-12)
    assert f.explained_variance_ratio_[0] == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(np.abs(f.scores_[:, 0]), norm / 2, rtol=1e-12)
    np.testing.assert_allclose(f.inverse_transform(f.scores_), c, atol=1e-12)


def test_sign_convention_independent_of_order_and_scores_follow():
    basis, c = _data(seed=10)
    a = MultivariateFPCA().fit(c, basis)
    b = MultivariateFPCA().fit(c[::-1].copy(), basis)
    np.testing.assert_allclose(a.components_, b.components_, atol=1e-9)
    np.testing.assert_allclose(a.scores_, b.scores_[::-1], atol=1e-9)
    np.testing.assert_allclose(a.transform(c), a.scores_, atol=1e-10)


# --------------------------------------------------------------------- n_components / params
def test_params_are_stored_unchanged():
    w = [1.0, 2.0]
    f = MultivariateFPCA(3, "group", True, 0.25, w)
    assert f.n_components == 3 and f.centring == "group" and f.standardise is True
    assert f.standardise_floor == 0.25 and f.joint_weights is w
    d = MultivariateFPCA()
    assert d.n_components is None and d.centring == "grand" and d.standardise is False
    assert d.standardise_floor == 0.1 and d.joint_weights is None


def test_n_components_validation_messages():
    basis, c = _data(seed=11, n=5)  # at most 4 components
    assert MultivariateFPCA(np.int64(4)).fit(c, basis).n_components_ == 4
    assert type(MultivariateFPCA(np.int64(2)).fit(c, basis).n_components_) is int
    assert MultivariateFPCA(1).fit(c, basis).n_components_ == 1
    for nc in (0, 5, -1):
        with _raises(
            ConfigError,
            f"n_components={nc} out of range: these data have at most 4 components "
            "(min(N - 1, N_B * N_J))",
        ):
            MultivariateFPCA(nc).fit(c, basis)
    for nc in (True, False, "3", [2]):
        with _raises(ConfigError, f"n_components must be an int, a float or None, got {nc!r}"):
            MultivariateFPCA(nc).fit(c, basis)
    for nc in (0.0, 1.5, -0.5):
        with _raises(
            ConfigError, f"n_components as a variance fraction must be in (0, 1], got {nc!r}"
        ):
            MultivariateFPCA(nc).fit(c, basis)
    assert MultivariateFPCA(1.0).fit(c, basis).n_components_ == 4
    assert MultivariateFPCA(np.float64(1.0)).fit(c, basis).n_components_ == 4
    full = MultivariateFPCA().fit(c, basis)
    r0 = float(full.explained_variance_ratio_[0])
    assert MultivariateFPCA(r0).fit(c, basis).n_components_ == 1
    assert MultivariateFPCA(r0 + 1e-6).fit(c, basis).n_components_ == 2


def test_n_components_for_exact():
    assert n_components_for([0.5, 0.3, 0.2], 0.8) == 2
    assert n_components_for([0.5, 0.3, 0.2], 0.5) == 1
    assert n_components_for([0.5, 0.3, 0.2], 0.5 + 1e-7) == 2
    assert n_components_for([0.5, 0.3, 0.2], 1.0) == 3
    assert n_components_for(np.array([0.6, 0.4 - 5e-10]), 1.0) == 2  # within 1e-9
    assert n_components_for([0.25, 0.25], 0.5 + 5e-10) == 2
    assert n_components_for([0.5 - 1e-9], 0.5) == 1  # exactly at the tolerance
    assert type(n_components_for([1.0], 1.0)) is int
    with _raises(
        ConfigError,
        "3 components explain only 0.700000 of the variance, less than the requested 0.9; "
        "fit with more components",
    ):
        n_components_for([0.4, 0.2, 0.1], 0.9)
    with _raises(
        ConfigError,
        "2 components explain only 0.999998 of the variance, less than the requested 1.0; "
        "fit with more components",
    ):
        n_components_for([0.6, 0.4 - 2e-6], 1.0)
    with _raises(
        ConfigError,
        "0 components explain only 0.000000 of the variance, less than the requested 0.5; "
        "fit with more components",
    ):
        n_components_for([], 0.5)
    for bad in (0, -0.1, 1.0001, np.nan):
        with _raises(ConfigError, f"variance fraction must be in (0, 1], got {bad!r}"):
            n_components_for([1.0], bad)


def test_components_for_uses_kept_ratios():
    basis, c = _data(seed=12)
    f = MultivariateFPCA(3).fit(c, basis)
    cum = np.cumsum(f.explained_variance_ratio_)
    assert f.components_for(cum[1]) == 2
    assert f.components_for(cum[2]) == 3
    with pytest.raises(ConfigError, match="^3 components explain only "):
        f.components_for(min(1.0, cum[2] + 1e-3))


# -------------------------------------------------------------------------- input checks
def test_fit_input_messages():
    basis, c = _data(seed=13, n=4)
    with _raises(ConfigError, "basis must be a UniformCubicBSpline, got str"):
        MultivariateFPCA().fit(c, "basis")
    with _raises(ConfigError, "FPCA needs at least 2 motions, got 1"):
        MultivariateFPCA().fit(c[:1], basis)
    with _raises(ConfigError, "coefficients must be (N_motions, N_B, N_J), got shape (4, 6)"):
        MultivariateFPCA().fit(c[:, :, 0], basis)
    with _raises(
        ConfigError,
        "coefficients have 5 basis coefficients per joint but the basis has n_basis=6",
    ):
        MultivariateFPCA().fit(c[:, :5], basis)
    with _raises(ConfigError, "coefficients have no joints (shape (4, 6, 0))"):
        MultivariateFPCA().fit(c[:, :, :0], basis)
    for v in (np.nan, np.inf, -np.inf):
        bad = c.copy()
        bad[1, 2, 1] = v
        with _raises(ConfigError, "coefficients contain NaN or infinite values"):
            MultivariateFPCA().fit(bad, basis)
    with _raises(
        ConfigError,
        "centring must be 'grand' or 'group', got 'subject' (valid: grand, group)",
    ):
        MultivariateFPCA(centring="subject").fit(c, basis)
    for w in ([1.0], [1.0, 0.0], [1.0, -2.0], [1.0, np.nan], [1.0, np.inf], [1.0, 1.0, 1.0]):
        shape = np.asarray(w).shape
        with _raises(ConfigError, f"joint_weights must be 2 finite numbers > 0, got shape {shape}"):
            MultivariateFPCA(joint_weights=w).fit(c, basis)
    MultivariateFPCA().fit(c.tolist(), basis)  # nested lists are fine


def test_not_fitted_messages():
    basis, c = _data(seed=14, n=3)
    f = MultivariateFPCA()
    msg = "MultivariateFPCA is not fitted yet; call fit() first"
    for call in (
        lambda: f.transform(c),
        lambda: f.inverse_transform(np.zeros(2)),
        lambda: f.components_for(0.5),
        lambda: f.inner_product(c[0], c[0]),
        lambda: f.to_dict(),
    ):
        with _raises(CasretargetError, msg):
            call()


def test_transform_shapes_and_messages():
    basis, c = _data(seed=15, n=6)
    f = MultivariateFPCA(3).fit(c, basis)
    new = c + 0.3
    expect = np.einsum("naj,ab,kbj->nk", new - f.mean_, basis.gram(), f.components_)
    np.testing.assert_allclose(f.transform(new), expect, atol=1e-10)
    one = f.transform(new[2])
    assert one.shape == (3,)
    np.testing.assert_allclose(one, expect[2], atol=1e-10)
    np.testing.assert_allclose(f.transform(new[2].tolist()), expect[2], atol=1e-10)
    assert f.transform(new[:1]).shape == (1, 3)
    with _raises(ConfigError, "coefficients have 1 joints, the FPCA was fitted on 2"):
        f.transform(c[:, :, :1])
    with _raises(
        ConfigError,
        "coefficients have 5 basis coefficients per joint but the basis has n_basis=6",
    ):
        f.transform(c[0, :5])
    with _raises(ConfigError, "coefficients must be (N_motions, N_B, N_J), got shape (6,)"):
        f.transform(c[0, :, 0])


def test_inverse_transform_shapes_truncation_and_messages():
    basis, c = _data(seed=16, n=6)
    f = MultivariateFPCA(3).fit(c, basis)
    s = f.scores_
    expect2 = f.mean_ + np.einsum("nk,kaj->naj", s[:, :2], f.components_[:2])
    np.testing.assert_allclose(f.inverse_transform(s, 2), expect2, atol=1e-12)
    np.testing.assert_allclose(f.inverse_transform(s[:, :2]), expect2, atol=1e-12)
    np.testing.assert_allclose(f.inverse_transform(s[1], np.int64(2)), expect2[1], atol=1e-12)
    assert f.inverse_transform(s[1]).shape == (6, 2)
    assert f.inverse_transform(s[1:2]).shape == (1, 6, 2)
    np.testing.assert_allclose(f.inverse_transform(s[1].tolist(), 2), expect2[1], atol=1e-12)
    np.testing.assert_allclose(f.inverse_transform(np.zeros(1)), f.mean_, atol=0)
    # NaN only in columns past m is fine
    s_nan = s.copy()
    s_nan[:, 2] = np.nan
    np.testing.assert_allclose(f.inverse_transform(s_nan, 2), expect2, atol=1e-12)
    for v in (np.nan, np.inf):
        bad = s.copy()
        bad[0, 1] = v
        with _raises(ConfigError, "scores contain NaN or infinite values"):
            f.inverse_transform(bad, 2)
    with _raises(ConfigError, "scores must be (N, K) or (K,), got shape (1, 6, 3)"):
        f.inverse_transform(s[None])
    with _raises(ConfigError, "scores have 4 columns, the FPCA has only 3 components"):
        f.inverse_transform(np.zeros((2, 4)))
    with _raises(ConfigError, "n_components=3 but the scores have only 2 columns"):
        f.inverse_transform(np.zeros((2, 2)), 3)
    for m in (0, 4, -1):
        with _raises(ConfigError, f"n_components={m} out of range 1..3 (components kept)"):
            f.inverse_transform(s, m)
    for m in (True, 2.0, "2"):
        with _raises(ConfigError, f"n_components must be an integer, got {m!r}"):
            f.inverse_transform(s, m)


# ------------------------------------------------------------------------- group centring
def _grouped(seed=17):
    basis, c = _data(seed=seed, n=9, nb=5, nj=2)
    groups = ["a", "a", "b", "b", "b", "c", "c", "c", "c"]
    c[np.array(groups) == "b"] += 3.0
    return basis, c, groups


def test_group_centring_matches_reference():
    basis, c, groups = _grouped()
    f = MultivariateFPCA(centring="group").fit(c, basis, groups=groups)
    ref = _reference(c, basis, groups=groups)
    assert ref["dof"] == 6 and f.n_components_ == 6
    _check_against_reference(f, ref)
    assert list(f.group_means_) == ["a", "b", "c"]
    np.testing.assert_allclose(f.mean_, c.mean(axis=0))
    g = np.array(groups)
    for lab, m in f.group_means_.items():
        np.testing.assert_allclose(m, c[g == lab].mean(axis=0), rtol=1e-14)
    np.testing.assert_allclose(f.transform(c, groups=groups), f.scores_, atol=1e-9)
    np.testing.assert_allclose(f.inverse_transform(f.scores_, groups=groups), c, atol=1e-9)
    # without groups: the grand mean
    np.testing.assert_allclose(
        f.transform(c),
        np.einsum("naj,ab,kbj->nk", c - f.mean_, basis.gram(), f.components_),
        atol=1e-9,
    )
    np.testing.assert_allclose(
        f.inverse_transform(f.scores_),
        f.mean_ + np.einsum("nk,kaj->naj", f.scores_, f.components_),
        atol=1e-12,
    )
    # joint sd from the within-group deviations, dof N - G
    t, q = _gauss(basis)
    d = c - np.stack([f.group_means_[x] for x in groups])
    x = np.stack([basis.evaluate(di, t) for di in d])
    sd = np.sqrt(np.einsum("t,ntj->j", q, x**2) / 6 / (T1 - T0))
    np.testing.assert_allclose(f.joint_sd_, sd, rtol=1e-12)
    # one motion: a single label (str) or a list of one
    np.testing.assert_allclose(f.transform(c[3], groups="b"), f.scores_[3], atol=1e-9)
    np.testing.assert_allclose(f.transform(c[3], groups=["b"]), f.scores_[3], atol=1e-9)
    np.testing.assert_allclose(f.transform(c[3:4], groups=["b"]), f.scores_[3:4], atol=1e-9)
    np.testing.assert_allclose(f.inverse_transform(f.scores_[3], groups="b"), c[3], atol=1e-9)
    # a string of several one-character labels is a sequence of labels
    np.testing.assert_allclose(f.transform(c[[0, 2]], groups="ab"), f.scores_[[0, 2]], atol=1e-9)


def test_group_labels_other_than_strings_and_grand_ignores_groups():
    basis, c, groups = _grouped(seed=18)
    ints = [{"a": 0, "b": 1, "c": 2}[x] for x in groups]
    f = MultivariateFPCA(centring="group").fit(c, basis, groups=ints)
    np.testing.assert_allclose(f.transform(c[4], groups=1), f.scores_[4], atol=1e-9)
    np.testing.assert_allclose(f.transform(c[4], groups=np.int64(1)), f.scores_[4], atol=1e-9)
    np.testing.assert_allclose(f.inverse_transform(f.scores_[4], groups=1), c[4], atol=1e-9)
    lo = MultivariateFPCA(centring="group").fit(c, basis, groups=[x * 2 for x in groups])
    np.testing.assert_allclose(lo.inverse_transform(lo.scores_[4], groups="bb"), c[4], atol=1e-9)
    g = MultivariateFPCA().fit(c, basis, groups=groups)
    ref = MultivariateFPCA().fit(c, basis)
    assert g.group_means_ == {} and g.dof_ == 8
    np.testing.assert_allclose(g.scores_, ref.scores_)
    np.testing.assert_allclose(g.transform(c, groups=groups), ref.scores_, atol=1e-10)
    np.testing.assert_allclose(g.inverse_transform(ref.scores_, groups=["zz"] * 9), c, atol=1e-9)


def test_group_centring_messages_and_one_dof():
    basis, c, groups = _grouped(seed=19)
    with _raises(ConfigError, "centring='group' needs groups=[one label per motion] in fit()"):
        MultivariateFPCA(centring="group").fit(c, basis)
    with _raises(ConfigError, "8 group labels for 9 motions"):
        MultivariateFPCA(centring="group").fit(c, basis, groups=groups[:-1])
    with _raises(
        ConfigError,
        "centring='group' with 3 groups of 3 motions leaves no within-group variance "
        "(every group has one motion)",
    ):
        MultivariateFPCA(centring="group").fit(c[:3], basis, groups=["a", "b", "c"])
    one = MultivariateFPCA(centring="group").fit(c[:3], basis, groups=["a", "a", "b"])
    assert one.dof_ == 1 and one.n_components_ == 1
    f = MultivariateFPCA(centring="group").fit(c, basis, groups=groups)
    with _raises(ConfigError, "unknown groups ['x', 'y']; fitted groups: ['a', 'b', 'c']"):
        f.transform(c[:3], groups=["y", "a", "x"])
    with _raises(ConfigError, "unknown groups ['x']; fitted groups: ['a', 'b', 'c']"):
        f.transform(c[:2], groups=["x", "x"])
    with _raises(ConfigError, "2 group labels for 3 motions"):
        f.transform(c[:3], groups=["a", "b"])
    with _raises(ConfigError, "1 group labels for 2 motions"):
        f.inverse_transform(f.scores_[:2], groups=["a"])


# ----------------------------------------------------------------------------------- to_dict
def test_to_dict_exact():
    basis, c, groups = _grouped(seed=20)
    f = MultivariateFPCA(2).fit(c, basis)
    d = f.to_dict()
    assert d == {
        "method": "multivariate FPCA, L2 inner product sum_j int f_j g_j dt",
        "centring": "grand",
        "n_groups": None,
        "dof": 8,
        "standardise": False,
        "standardise_floor": None,
        "joint_sd": f.joint_sd_.tolist(),
        "joint_weights": [1.0, 1.0],
        "n_samples": 9,
        "n_basis": 5,
        "n_joints": 2,
        "n_components": 2,
        "explained_variance": f.explained_variance_.tolist(),
        "explained_variance_ratio": f.explained_variance_ratio_.tolist(),
        "cumulative_ratio": np.cumsum(f.explained_variance_ratio_).tolist(),
        "total_variance": f.total_variance_,
        "sign_convention": "largest-|coefficient| entry of sqrt(w_j) theta_k positive",
    }
    assert type(d["n_joints"]) is int
    s = MultivariateFPCA(centring="group", standardise=True, standardise_floor=0.3)
    ds = s.fit(c, basis, groups=groups).to_dict()
    assert ds["method"] == "multivariate FPCA, L2 inner product sum_j w_j int f_j g_j dt"
    assert ds["centring"] == "group" and ds["n_groups"] == 3 and ds["dof"] == 6
    assert ds["standardise"] is True and ds["standardise_floor"] == 0.3
    assert ds["joint_weights"] == s.joint_weights_.tolist()
    dw = MultivariateFPCA(joint_weights=[1.0, 2.0]).fit(c, basis).to_dict()
    assert dw["method"] == "multivariate FPCA, L2 inner product sum_j w_j int f_j g_j dt"
    assert dw["standardise"] is False and dw["standardise_floor"] is None
    assert MultivariateFPCA(standardise=1).fit(c, basis).to_dict()["standardise"] is True


# ----------------------------------------------------------------------------- synthesis
def test_synthesize_exact_and_messages():
    basis, c = _data(seed=21)
    f = MultivariateFPCA(4).fit(c, basis)
    a, b = f.scores_[0], f.scores_[1]
    for u in (0.0, 0.3, 1.0):
        expect = f.mean_ + np.einsum("k,kaj->aj", u * a + (1 - u) * b, f.components_)
        np.testing.assert_allclose(synthesize(f, a, b, u), expect, atol=1e-12)
    two = f.mean_ + np.einsum("k,kaj->aj", 0.3 * a[:2] + 0.7 * b[:2], f.components_[:2])
    np.testing.assert_allclose(synthesize(f, a, b, 0.3, 2), two, atol=1e-12)
    np.testing.assert_allclose(
        synthesize(f, a.tolist(), b.tolist(), "0.3"), synthesize(f, a, b, 0.3)
    )
    for u in (-0.1, 1.1, np.nan, np.inf):
        with _raises(ConfigError, f"blend weight u must be in [0, 1], got {float(u)!r}"):
            synthesize(f, a, b, u)
    with _raises(
        ConfigError, "scores_a and scores_b must be 1-D of equal length, got (4,) and (3,)"
    ):
        synthesize(f, a, b[:3], 0.5)
    with _raises(
        ConfigError, "scores_a and scores_b must be 1-D of equal length, got (2, 4) and (2, 4)"
    ):
        synthesize(f, f.scores_[:2], f.scores_[:2], 0.5)


# --------------------------------------------------------------- score-space measures
def test_class_representatives_order_and_means():
    s = np.array([[1.0, 2.0], [3.0, 4.0], [10.0, 0.0], [5.0, 6.0]])
    reps = class_representatives(s, ["z", "a", "z", "a"])
    assert list(reps) == ["z", "a"]
    np.testing.assert_array_equal(reps["z"], [5.5, 1.0])
    np.testing.assert_array_equal(reps["a"], [4.0, 5.0])
    with _raises(ConfigError, "scores must be (N, K), got shape (4,)"):
        class_representatives(s[:, 0], ["a"] * 4)
    with _raises(ConfigError, "3 labels for 4 score rows"):
        class_representatives(s, ["a"] * 3)
    with _raises(ConfigError, "no scores given"):
        class_representatives(np.zeros((0, 2)), [])


def test_nearest_centroid_loo_exact():
    # 2-D: along the first score alone point 2 is nearer class 'a'; with both, class 'b'
    s = np.array([[0.0, 0.0], [1.0, 0.0], [1.2, 5.0], [3.0, 5.0], [3.0, 5.2]])
    lab = ["a", "a", "b", "b", "b"]
    assert nearest_centroid_loo_accuracy(s, lab, 2) == 1.0
    assert nearest_centroid_loo_accuracy(s, lab, np.int64(1)) == pytest.approx(0.8)
    # a lone class member is wrong when held out; ties go to the first class
    s1 = np.array([[0.0], [2.0], [1.0], [9.0]])
    assert nearest_centroid_loo_accuracy(s1, ["a", "b", "a", "c"], 1) == pytest.approx(0.5)
    assert nearest_centroid_loo_accuracy(s1, ["a", "a", "b", "b"], 1) == pytest.approx(0.5)
    for k in (0, 3):
        with _raises(ConfigError, f"n_components={k} out of range 1..2"):
            nearest_centroid_loo_accuracy(s, lab, k)
    for k in (True, 1.0):
        with _raises(ConfigError, f"n_components must be an integer, got {k!r}"):
            nearest_centroid_loo_accuracy(s, lab, k)


def _loo_brute(c, basis, labels, ks, groups=None, **params):
    out = {}
    for k in ks:
        correct, valid = 0, True
        for i in range(len(c)):
            keep = [j for j in range(len(c)) if j != i]
            gtr = None if groups is None else [groups[j] for j in keep]
            f = MultivariateFPCA(**params).fit(c[keep], basis, groups=gtr)
            if k > f.n_components_:
                valid = False
                break
            own = groups is not None and groups[i] in (gtr or [])
            gi = [groups[i]] if own and params.get("centring") == "group" else None
            si = f.transform(c[i][None], groups=gi)[0, :k]
            lt = [labels[j] for j in keep]
            classes = list(dict.fromkeys(lt))
            cent = [f.scores_[[x == cl for x in lt], :k].mean(axis=0) for cl in classes]
            pred = classes[int(np.argmin([np.sum((m - si) ** 2) for m in cent]))]
            correct += pred == labels[i]
        out[k] = correct / len(c) if valid else None
    return out


def test_loo_refit_matches_brute_force():
    rng = np.random.default_rng(22)
    basis = UniformCubicBSpline(T0, T1, 5)
    mode = rng.normal(size=(5, 2))
    labels = ["p", "q", "p", "q", "p", "q", "r"]
    shift = {"p": -0.5, "q": 0.5, "r": 0.0}
    c = np.stack([shift[x] * mode + 0.6 * rng.normal(size=(5, 2)) for x in labels])
    groups = ["s", "s", "t", "t", "u", "u", "v"]  # 'v' alone: held out, it has no group mean
    got = loo_refit_nearest_centroid_accuracy(c, basis, labels, (6, 1, 2, 5))  # any order
    assert got == _loo_brute(c, basis, labels, (1, 2, 5, 6))
    assert list(got) == [6, 1, 2, 5]
    assert got[6] is None and got[5] is not None
    assert list(loo_refit_nearest_centroid_accuracy(c, basis, labels)) == [1, 2, 3]
    got_g = loo_refit_nearest_centroid_accuracy(
        c, basis, labels, (1, 2), groups=groups, centring="group", standardise=True
    )
    assert got_g == _loo_brute(
        c, basis, labels, (1, 2), groups=groups, centring="group", standardise=True
    )
    got_3 = loo_refit_nearest_centroid_accuracy(c[:4], basis, labels[:4], (1, 2, 3))
    assert got_3 == _loo_brute(c[:4], basis, labels[:4], (1, 2, 3))
    assert got_3[3] is None and got_3[2] is not None
    with _raises(ConfigError, "6 labels for 7 motions"):
        loo_refit_nearest_centroid_accuracy(c, basis, labels[:-1])


def test_silhouette_matches_scikit_learn():
    metrics = pytest.importorskip("sklearn.metrics")
    rng = np.random.default_rng(23)
    s = rng.normal(size=(11, 3))
    lab = ["d"] + ["a"] * 4 + ["b"] * 4 + ["c"] * 2  # 'd' alone: counts 0
    s[1:5] += 3.0
    for k in (1, 2, 3):
        expect = metrics.silhouette_score(s[:, :k], lab)
        assert silhouette(s, lab, k) == pytest.approx(expect, rel=1e-12)
    # labels compared as strings; coincident points of two classes count 0
    assert silhouette(np.zeros((4, 1)), [1, 1, 2, 2], 1) == 0.0
    with _raises(ConfigError, "silhouette needs at least 2 classes"):
        silhouette(s, ["a"] * 11, 2)


def test_fisher_ratio_exact():
    s = np.array([[0.0, 0.0], [1.0, 4.0], [10.0, 0.0], [11.0, 4.0]])
    lab = ["a", "a", "b", "b"]
    # first score: S_B = 4 * 5^2 = 100, S_W = 4 * 0.25 = 1
    assert fisher_ratio(s, lab, 1) == pytest.approx(100.0, rel=1e-14)
    # both: S_B = 100 + 0, S_W = 1 + 4 * 2^2 = 17
    assert fisher_ratio(s, lab, 2) == pytest.approx(100.0 / 17.0, rel=1e-14)
    assert fisher_ratio(np.array([[0.0], [0.0], [1.0], [1.0]]), lab, 1) == float("inf")
    assert fisher_ratio(np.array([[0.0], [1.0], [3.0], [4.0]]), [0, 0, 1, 1], 1) == 9.0
    # three classes of unequal size, against the traces of the scatter matrices
    rng = np.random.default_rng(24)
    s3 = rng.normal(size=(9, 3)) + np.repeat([[0.0, 0, 0], [2, 1, 0], [5, 0, 1]], [2, 3, 4], 0)
    lab3 = np.repeat(["x", "y", "z"], [2, 3, 4])
    for k in (1, 3):
        x = s3[:, :k]
        sb = sum(np.sum(lab3 == c) * np.sum((x[lab3 == c].mean(0) - x.mean(0)) ** 2) for c in "xyz")
        sw = sum(np.sum((x[lab3 == c] - x[lab3 == c].mean(0)) ** 2) for c in "xyz")
        assert fisher_ratio(s3, lab3.tolist(), k) == pytest.approx(sb / sw, rel=1e-12)


def test_numeric_text_is_read_as_numbers():
    """Array-likes of numeric strings (e.g. cells of a CSV) are converted with float()."""
    basis, c = _data(seed=25, n=5)
    f = MultivariateFPCA(3).fit(c, basis)

    def txt(x):
        return np.asarray(x).astype(str)  # shortest round-trip repr of every float

    assert n_components_for(["0.5", "0.25", "0.25"], "1.0") == 3
    np.testing.assert_array_equal(MultivariateFPCA(3).fit(txt(c), basis).scores_, f.scores_)
    assert f.inner_product(txt(c[0]), txt(c[1])) == f.inner_product(c[0], c[1])
    np.testing.assert_array_equal(
        f.inverse_transform(txt(f.scores_)), f.inverse_transform(f.scores_)
    )
    a, b = f.scores_[0], f.scores_[1]
    np.testing.assert_array_equal(synthesize(f, txt(a), txt(b), 0.5), synthesize(f, a, b, 0.5))
    w = MultivariateFPCA(joint_weights=["2.0", "0.5"]).fit(c, basis)
    np.testing.assert_array_equal(w.joint_weights_, [2.0, 0.5])
    reps = class_representatives(txt(f.scores_), list("ppqqq"))
    np.testing.assert_array_equal(reps["p"], f.scores_[:2].mean(axis=0))
