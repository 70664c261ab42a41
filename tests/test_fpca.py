"""Tests of the multivariate FPCA (casretarget.fpca.analysis) and motion alignment (alignment)."""

from __future__ import annotations

import numpy as np
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import CasretargetError, ConfigError
from casretarget.fpca.alignment import align_on_landmark, linear_time_normalise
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

T0, T1 = 0.0, 2.0
N_LEAD = 4  # components with well separated eigenvalues in the synthetic data


def _motions(seed=0, n=30, nb=14, nj=3, stds=(3.0, 1.5, 0.7, 0.3), noise=0.02):
    """Random smooth multivariate curves: mean + a few random modes + small noise."""
    rng = np.random.default_rng(seed)
    basis = UniformCubicBSpline(T0, T1, nb)
    mean = rng.normal(size=(nb, nj))
    modes = rng.normal(size=(len(stds), nb, nj))
    z = rng.normal(size=(n, len(stds))) * np.asarray(stds)
    c = mean + np.einsum("nk,kaj->naj", z, modes) + noise * rng.normal(size=(n, nb, nj))
    return basis, c


def _dense_pca(basis, coeffs, t, w):
    """Plain PCA of the quadrature-weighted samples sqrt(w) * (x - mean), joints concatenated."""
    x = np.stack([basis.evaluate(ci, t) for ci in coeffs])  # (N, N_T, N_J)
    x = x - x.mean(axis=0)
    big = (np.sqrt(w)[None, :, None] * x).transpose(0, 2, 1).reshape(len(coeffs), -1)
    u, s, _ = np.linalg.svd(big, full_matrices=False)
    return u * s, s**2 / np.sum(s**2)


def _trapezoid(n):
    t = np.linspace(T0, T1, n)
    w = np.full(n, t[1] - t[0])
    w[[0, -1]] *= 0.5
    return t, w


def _gauss_per_knot_interval(basis, n_gl=4):
    x, w = np.polynomial.legendre.leggauss(n_gl)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    starts = basis.t0 + np.arange(basis.n_basis - 3) * basis.h
    return (starts[:, None] + x * basis.h).ravel(), np.tile(w * basis.h, len(starts))


def _score_errors(ref_scores, ref_ratio, fpca, k=N_LEAD):
    corr = [abs(np.corrcoef(ref_scores[:, i], fpca.scores_[:, i])[0, 1]) for i in range(k)]
    sign = np.sign(np.sum(ref_scores[:, :k] * fpca.scores_[:, :k], axis=0))
    score_err = np.max(np.abs(ref_scores[:, :k] * sign - fpca.scores_[:, :k]))
    ratio_err = np.max(np.abs(ref_ratio[:k] - fpca.explained_variance_ratio_[:k]))
    return min(corr), score_err / np.max(np.abs(fpca.scores_[:, 0])), ratio_err


# ------------------------------------------------------------------------------ FPCA vs PCA
def test_matches_dense_pca_as_trapezoid_grid_is_refined():
    basis, c = _motions()
    fpca = MultivariateFPCA().fit(c, basis)
    results = []
    for n in (26, 101, 401):
        ref_scores, ref_ratio = _dense_pca(basis, c, *_trapezoid(n))
        results.append(_score_errors(ref_scores, ref_ratio, fpca))
    corr, score_err, ratio_err = map(np.array, zip(*results, strict=True))
    # Trapezoid error is O(h^2): each 4x refinement cuts the errors by ~16.
    assert np.all(np.diff(score_err) < 0) and np.all(np.diff(ratio_err) < 0)
    assert np.all(score_err[1:] / score_err[:-1] < 0.1)
    assert corr[-1] > 0.999999 and np.all(corr > 0.999)
    assert ratio_err[-1] < 1e-5 and np.all(ratio_err < 1e-3)
    assert score_err[-1] < 1e-5


def test_matches_dense_pca_exactly_with_gauss_quadrature_per_knot_interval():
    # 4-point Gauss-Legendre per knot interval integrates products of cubics exactly.
    basis, c = _motions(seed=1)
    fpca = MultivariateFPCA().fit(c, basis)
    ref_scores, ref_ratio = _dense_pca(basis, c, *_gauss_per_knot_interval(basis))
    corr, score_err, ratio_err = _score_errors(ref_scores, ref_ratio, fpca)
    assert 1.0 - corr < 1e-12 and score_err < 1e-9 and ratio_err < 1e-12
    n = len(c) - 1
    np.testing.assert_allclose(
        fpca.explained_variance_[: n - 1], (ref_scores**2).sum(0)[: n - 1] / n, rtol=1e-8
    )


def test_matches_scikit_fda_on_one_joint():
    pytest.importorskip("skfda")
    try:
        from skfda import FDataGrid
        from skfda.preprocessing.dim_reduction import FPCA
    except TypeError as exc:  # scikit-fda 0.10.1 with multimethod >= 2 (GAA-UAM/scikit-fda#710)
        pytest.skip(f"scikit-fda cannot be imported here (multimethod>=2?): {exc}")
    basis, c = _motions(seed=2)
    c1 = c[:, :, :1]
    ours = MultivariateFPCA(N_LEAD).fit(c1, basis)
    errs = []
    for n in (51, 201):  # skfda integrates with Simpson weights on the grid
        t = np.linspace(T0, T1, n)
        fd = FDataGrid(np.stack([basis.evaluate(ci[:, 0], t) for ci in c1]), grid_points=t)
        sk = FPCA(n_components=N_LEAD).fit(fd)
        corr, score_err, ratio_err = _score_errors(
            sk.transform(fd), sk.explained_variance_ratio_, ours
        )
        assert corr > 0.999 and ratio_err < 1e-3
        errs.append((score_err, ratio_err))
    assert errs[1][0] < errs[0][0] and errs[1][1] < errs[0][1]
    assert errs[1][1] < 1e-5


# ------------------------------------------------------------------------ FPCA properties
def test_components_orthonormal_in_gram_inner_product():
    basis, c = _motions()
    fpca = MultivariateFPCA().fit(c, basis)
    g = basis.gram()
    th = fpca.components_
    ip = np.einsum("kaj,ab,lbj->kl", th, g, th)
    np.testing.assert_allclose(ip, np.eye(fpca.n_components_), atol=1e-9)
    assert fpca.inner_product(th[0], th[0]) == pytest.approx(1.0)


def test_shapes_roundtrip_and_spectrum():
    basis, c = _motions()
    n, nb, nj = c.shape
    fpca = MultivariateFPCA().fit(c, basis)
    k = n - 1
    assert fpca.n_components_ == k
    assert fpca.mean_.shape == (nb, nj) and fpca.components_.shape == (k, nb, nj)
    assert fpca.scores_.shape == (n, k) and fpca.singular_values_.shape == (k,)
    np.testing.assert_allclose(fpca.mean_, c.mean(axis=0))
    assert fpca.explained_variance_ratio_.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(fpca.explained_variance_) <= 1e-12)
    np.testing.assert_allclose(fpca.singular_values_**2 / (n - 1), fpca.explained_variance_)
    np.testing.assert_allclose(fpca.transform(c), fpca.scores_, atol=1e-10)
    np.testing.assert_allclose(fpca.inverse_transform(fpca.transform(c)), c, atol=1e-10)
    np.testing.assert_allclose(fpca.transform(c[3]), fpca.scores_[3], atol=1e-10)
    np.testing.assert_allclose(fpca.inverse_transform(fpca.scores_[3]), c[3], atol=1e-10)
    # Truncation: partial reconstructions get better with more components.
    errs = [np.abs(fpca.inverse_transform(fpca.scores_, m) - c).max() for m in (1, 2, 3, 4, k)]
    assert np.all(np.diff(errs) < 0) and errs[-1] < 1e-10
    np.testing.assert_allclose(fpca.fit_transform(c, basis), fpca.scores_)


def test_scores_are_inner_products_with_components():
    basis, c = _motions(seed=3)
    fpca = MultivariateFPCA(3).fit(c, basis)
    d = c[5] - fpca.mean_
    expected = [fpca.inner_product(d, th) for th in fpca.components_]
    np.testing.assert_allclose(fpca.scores_[5], expected, atol=1e-10)
    # scores are uncorrelated with variances lambda_k
    cov = np.cov(fpca.scores_.T)
    np.testing.assert_allclose(cov, np.diag(fpca.explained_variance_), atol=1e-9)


def test_n_components_int_float_and_components_for():
    basis, c = _motions()
    full = MultivariateFPCA().fit(c, basis)
    cum = np.cumsum(full.explained_variance_ratio_)
    assert MultivariateFPCA(2).fit(c, basis).n_components_ == 2
    for frac in (0.5, 0.9, 0.99, 0.999, 1.0):
        k = MultivariateFPCA(frac).fit(c, basis).n_components_
        assert cum[k - 1] >= frac - 1e-9 and (k == 1 or cum[k - 2] < frac)
        assert full.components_for(frac) == k
    part = MultivariateFPCA(2).fit(c, basis)
    # ratios are over the total variance, so truncation does not renormalise them
    np.testing.assert_allclose(part.explained_variance_ratio_, full.explained_variance_ratio_[:2])
    np.testing.assert_allclose(part.scores_, full.scores_[:, :2])
    with pytest.raises(ConfigError, match="fit with more components"):
        part.components_for(0.9999)
    assert n_components_for([0.5, 0.3, 0.2], 0.8) == 2


def test_sign_convention_is_deterministic():
    basis, c = _motions(seed=4)
    a = MultivariateFPCA(5).fit(c, basis)
    b = MultivariateFPCA(5).fit(c[::-1].copy(), basis)  # same data, other order
    for th_a, th_b in zip(a.components_, b.components_, strict=True):
        flat = th_a.ravel()
        assert flat[np.argmax(np.abs(flat))] > 0
        np.testing.assert_allclose(th_a, th_b, atol=1e-8)


def test_input_validation():
    basis, c = _motions(n=5)
    with pytest.raises(ConfigError, match="at least 2 motions"):
        MultivariateFPCA().fit(c[:1], basis)
    with pytest.raises(ConfigError, match="n_basis=14"):
        MultivariateFPCA().fit(c[:, :10], basis)
    with pytest.raises(ConfigError, match=r"\(N_motions, N_B, N_J\)"):
        MultivariateFPCA().fit(c[:, :, 0], basis)
    with pytest.raises(ConfigError, match="at most 4 components"):
        MultivariateFPCA(5).fit(c, basis)
    with pytest.raises(ConfigError, match=r"\(0, 1\]"):
        MultivariateFPCA(1.5).fit(c, basis)
    bad = c.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ConfigError, match="NaN"):
        MultivariateFPCA().fit(bad, basis)
    with pytest.raises(CasretargetError, match="not fitted"):
        MultivariateFPCA().transform(c)
    fpca = MultivariateFPCA(2).fit(c, basis)
    with pytest.raises(ConfigError, match="joints"):
        fpca.transform(c[:, :, :2])
    with pytest.raises(ConfigError, match="only 2 components"):
        fpca.inverse_transform(np.zeros((1, 3)))
    with pytest.raises(ConfigError, match="out of range"):
        fpca.inverse_transform(np.zeros((1, 2)), n_components=3)


# ------------------------------------------------------------- synthesis & classification
def _labelled(seed=5, per_class=8):
    """Three classes separated along the first modes."""
    rng = np.random.default_rng(seed)
    basis = UniformCubicBSpline(T0, T1, 12)
    modes = rng.normal(size=(3, 12, 2))
    centres = np.array([[4.0, 0.0, 0.0], [0.0, 4.0, 0.0], [-3.0, -3.0, 1.0]])
    z = np.repeat(centres, per_class, axis=0) + 0.5 * rng.normal(size=(3 * per_class, 3))
    c = np.einsum("nk,kaj->naj", z, modes) + 0.01 * rng.normal(size=(3 * per_class, 12, 2))
    labels = np.repeat(["walk", "kick", "wave"], per_class).tolist()
    return basis, c, labels


def test_synthesize_endpoints_reproduce_representatives():
    basis, c, labels = _labelled()
    fpca = MultivariateFPCA().fit(c, basis)
    reps = class_representatives(fpca.scores_, labels)
    assert list(reps) == ["walk", "kick", "wave"]
    lab = np.array(labels)
    for name, rep in reps.items():
        np.testing.assert_allclose(rep, fpca.scores_[lab == name].mean(axis=0))
    walk_c = c[lab == "walk"].mean(axis=0)  # mean of the class in function space
    kick_c = c[lab == "kick"].mean(axis=0)
    np.testing.assert_allclose(
        synthesize(fpca, reps["walk"], reps["kick"], 1.0), walk_c, atol=1e-10
    )
    np.testing.assert_allclose(
        synthesize(fpca, reps["walk"], reps["kick"], 0.0), kick_c, atol=1e-10
    )
    # the map is affine: u = 0.5 lands on the midpoint
    mid = synthesize(fpca, reps["walk"], reps["kick"], 0.5)
    np.testing.assert_allclose(mid, 0.5 * (walk_c + kick_c), atol=1e-10)
    # with fewer components it is the truncated reconstruction
    three = synthesize(fpca, reps["walk"], reps["kick"], 1.0, n_components=3)
    np.testing.assert_allclose(three, fpca.inverse_transform(reps["walk"][:3]))
    assert three.shape == (12, 2)
    with pytest.raises(ConfigError, match=r"\[0, 1\]"):
        synthesize(fpca, reps["walk"], reps["kick"], 1.5)
    with pytest.raises(ConfigError, match="equal length"):
        synthesize(fpca, reps["walk"], reps["kick"][:2], 0.5)


def test_nearest_centroid_loo_accuracy():
    basis, c, labels = _labelled()
    fpca = MultivariateFPCA().fit(c, basis)
    assert nearest_centroid_loo_accuracy(fpca.scores_, labels, 3) == 1.0
    shuffled = list(np.random.default_rng(0).permutation(labels))
    assert nearest_centroid_loo_accuracy(fpca.scores_, shuffled, 3) < 0.7
    # hand-checked tiny case: the lone 'b' has no centroid when held out -> wrong
    s = np.array([[0.0], [0.2], [5.0], [5.2], [10.0]])
    assert nearest_centroid_loo_accuracy(s, ["a", "a", "c", "c", "b"], 1) == pytest.approx(0.8)
    with pytest.raises(ConfigError, match="out of range"):
        nearest_centroid_loo_accuracy(fpca.scores_, labels, 99)
    with pytest.raises(ConfigError, match="labels"):
        nearest_centroid_loo_accuracy(fpca.scores_, labels[:-1], 2)


# ------------------------------------------------------------------------------ alignment
def _pulse(t):
    """Two joints, a smooth function of time relative to the landmark."""
    return np.column_stack([np.exp(-(t**2)), np.tanh(t)])


def test_align_on_landmark_synchronises_pads_and_trims():
    dt = 0.01
    # (start, end, landmark) of each motion, in its own clock [s]
    specs = [(0.0, 2.0, 1.0), (0.3, 3.0, 2.0), (1.0, 2.2, 1.5)]
    times = [np.round(np.arange(a, b + dt / 2, dt), 10) for a, b, _ in specs]
    values = [_pulse(t - lm) for t, (_, _, lm) in zip(times, specs, strict=True)]
    t_common, aligned, info = align_on_landmark(times, values, [s[2] for s in specs], dt)
    # defaults: medians of time before (1.0, 1.7, 0.5) and after (1.0, 1.0, 0.7)
    assert info["window_s"] == pytest.approx([-1.0, 1.0])
    assert info["landmark_common_s"] == pytest.approx(1.0)
    assert len(t_common) == 201 and t_common[0] == 0.0
    assert t_common[-1] == pytest.approx(2.0)
    il = int(round(info["landmark_common_s"] / dt))
    for a, (_, _, lm), t in zip(aligned, specs, times, strict=True):
        assert a.shape == (201, 2)
        np.testing.assert_allclose(a[il], _pulse(np.array([0.0]))[0], atol=1e-12)
        # inside each motion's range the aligned curve is the original, shifted
        inside = (t_common - 1.0 + lm >= t[0] - 1e-9) & (t_common - 1.0 + lm <= t[-1] + 1e-9)
        np.testing.assert_allclose(a[inside], _pulse(t_common[inside] - 1.0), atol=1e-12)
    # motion 2 starts 0.5 s after the window start and ends 0.3 s before its end: padded
    a2 = aligned[2]
    np.testing.assert_array_equal(a2[:50], np.repeat(values[2][:1], 50, axis=0))
    np.testing.assert_array_equal(a2[-30:], np.repeat(values[2][-1:], 30, axis=0))
    assert info["padded_s"][2] == pytest.approx([0.5, 0.3])
    assert info["trimmed_s"][2] == pytest.approx([0.0, 0.0])
    # motion 1 has 0.7 s cut at its start; motion 0 fits exactly
    assert info["trimmed_s"][1] == pytest.approx([0.7, 0.0])
    assert info["padded_s"][1] == pytest.approx([0.0, 0.0])
    assert info["padded_s"][0] == pytest.approx([0.0, 0.0])
    assert info["trimmed_s"][0] == pytest.approx([0.0, 0.0])
    assert info["method"] == "landmark" and info["landmarks_s"] == [1.0, 2.0, 1.5]
    assert info["windows_local_s"][1] == pytest.approx([1.0, 3.0])


def test_align_on_landmark_explicit_window_and_errors():
    dt = 0.02
    t = np.arange(0.0, 1.0 + dt / 2, dt)
    v = np.column_stack([t, t**2])
    t_common, aligned, info = align_on_landmark([t, t + 5.0], [v, v], [0.4, 5.4], dt, 0.1, 0.2)
    assert len(t_common) == 16 and info["duration_s"] == pytest.approx(0.3)
    np.testing.assert_allclose(aligned[0], aligned[1], atol=1e-12)
    np.testing.assert_allclose(aligned[0][:, 0], 0.3 + t_common, atol=1e-12)
    assert info["trimmed_s"][0] == pytest.approx([0.3, 0.4])
    with pytest.raises(ConfigError, match="outside its time range"):
        align_on_landmark([t], [v], [2.0], dt)
    with pytest.raises(ConfigError, match="landmarks for"):
        align_on_landmark([t, t], [v, v], [0.5], dt)
    with pytest.raises(ConfigError, match="does not match"):
        align_on_landmark([t], [v[:-1]], [0.5], dt)
    with pytest.raises(ConfigError, match="dt"):
        align_on_landmark([t], [v], [0.5], 0.0)


def test_linear_time_normalise():
    times = [np.linspace(0.0, 1.0, 51), np.linspace(2.0, 4.0, 81), np.linspace(0.0, 1.5, 31)]
    values = [np.column_stack([(t - t[0]) / (t[-1] - t[0])]) for t in times]  # 0 -> 1 ramps
    t_common, aligned = linear_time_normalise(times, values, 61)
    assert t_common[-1] == pytest.approx(1.5) and len(t_common) == 61
    for a in aligned:
        assert a.shape == (61, 1)
        np.testing.assert_allclose(a[:, 0], t_common / 1.5, atol=1e-12)
    _, _, info = linear_time_normalise(times, values, 61, return_info=True)
    assert info["method"] == "linear"
    assert info["time_scale"] == pytest.approx([1 / 1.5, 2 / 1.5, 1.0])
    with pytest.raises(ConfigError, match="n_samples"):
        linear_time_normalise(times, values, 1)


# ------------------------------------------------------- subject centring, standardisation
def _subjects_dominate(seed=0, n_subj=3, reps=5, nb=12, nj=3):
    """Subject offsets (std 4) dominate a small class effect (+-0.6) and noise (0.15)."""
    rng = np.random.default_rng(seed)
    basis = UniformCubicBSpline(T0, T1, nb)
    mean = rng.normal(size=(nb, nj))
    subj_modes = rng.normal(size=(2, nb, nj))
    class_mode = rng.normal(size=(nb, nj))
    coefs, labels, groups = [], [], []
    for s in range(n_subj):
        offset = np.einsum("k,kaj->aj", 4.0 * rng.normal(size=2), subj_modes)
        for cls, sign in (("sym", -1.0), ("asym", 1.0)):
            for _ in range(reps):
                coefs.append(
                    mean + offset + sign * 0.6 * class_mode + 0.15 * rng.normal(size=(nb, nj))
                )
                labels.append(cls)
                groups.append(f"s{s}")
    return basis, np.stack(coefs), labels, groups


def test_subject_centring_separates_classes_that_grand_centring_mixes():
    basis, c, labels, groups = _subjects_dominate()
    grand = MultivariateFPCA().fit(c, basis)
    within = MultivariateFPCA(centring="group").fit(c, basis, groups=groups)
    # grand: the subject offsets take FPC1/FPC2, the classes overlap there
    assert nearest_centroid_loo_accuracy(grand.scores_, labels, 2) < 0.75
    assert nearest_centroid_loo_accuracy(within.scores_, labels, 2) == 1.0
    assert nearest_centroid_loo_accuracy(within.scores_, labels, 1) == 1.0
    assert fisher_ratio(within.scores_, labels, 2) > 5 * fisher_ratio(grand.scores_, labels, 2)
    assert silhouette(within.scores_, labels, 2) > 0.5 > silhouette(grand.scores_, labels, 2)
    # also when the held-out motion is excluded from its subject mean and from the FPCA
    strict = loo_refit_nearest_centroid_accuracy(
        c, basis, labels, (1, 2), groups=groups, centring="group"
    )
    assert strict == {1: 1.0, 2: 1.0}
    strict_grand = loo_refit_nearest_centroid_accuracy(c, basis, labels, (2,))
    assert strict_grand[2] < 0.75


def test_group_centring_algebra():
    basis, c, labels, groups = _subjects_dominate(seed=1)
    f = MultivariateFPCA(centring="group").fit(c, basis, groups=groups)
    n_groups = len(set(groups))
    assert f.dof_ == len(c) - n_groups
    assert f.n_components_ == len(c) - n_groups
    np.testing.assert_allclose(f.mean_, c.mean(axis=0))
    g = np.array(groups)
    for s, m in f.group_means_.items():
        np.testing.assert_allclose(m, c[g == s].mean(axis=0))
    # scores are inner products with the within-group deviations; all components rebuild
    np.testing.assert_allclose(f.transform(c, groups=groups), f.scores_, atol=1e-9)
    np.testing.assert_allclose(f.inverse_transform(f.scores_, groups=groups), c, atol=1e-9)
    # without groups: relative to the grand mean (balanced design -> class means exactly)
    reps = class_representatives(f.scores_, labels)
    lab = np.array(labels)
    for cls, v in reps.items():
        np.testing.assert_allclose(f.inverse_transform(v), c[lab == cls].mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(f.scores_.sum(axis=0), 0.0, atol=1e-9)
    gram = basis.gram()
    ip = np.einsum("kaj,ab,lbj->kl", f.components_, gram, f.components_)
    np.testing.assert_allclose(ip, np.eye(f.n_components_), atol=1e-9)
    with pytest.raises(ConfigError, match="groups"):
        MultivariateFPCA(centring="group").fit(c, basis)
    with pytest.raises(ConfigError, match="unknown groups"):
        f.transform(c[0], groups="nobody")
    with pytest.raises(ConfigError, match="centring"):
        MultivariateFPCA(centring="subject").fit(c, basis)
    with pytest.raises(ConfigError, match="no within-group variance"):
        MultivariateFPCA(centring="group").fit(c[:3], basis, groups=["a", "b", "c"])


def test_standardise_is_invariant_to_joint_units_and_weights_are_orthonormal():
    basis, c = _motions(seed=3, n=20, nj=3)
    c2 = c.copy()
    c2[:, :, 1] *= 100.0  # joint 1 in other units (e.g. centi-radians)
    f1 = MultivariateFPCA(standardise=True).fit(c, basis)
    f2 = MultivariateFPCA(standardise=True).fit(c2, basis)
    np.testing.assert_allclose(f1.scores_, f2.scores_, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(f1.explained_variance_ratio_, f2.explained_variance_ratio_)
    np.testing.assert_allclose(f2.joint_sd_[1], 100.0 * f1.joint_sd_[1], rtol=1e-10)
    # weights = 1 / sd^2; sd = RMS over time of the joint's standard deviation
    np.testing.assert_allclose(f1.joint_weights_, 1.0 / f1.joint_sd_**2)
    d = c - c.mean(axis=0)
    t = np.linspace(T0, T1, 4001)
    x = np.stack([basis.evaluate(ci, t) for ci in d])  # (N, T, J)
    sd_direct = np.sqrt(np.trapezoid(np.sum(x**2, axis=0) / (len(c) - 1), t, axis=0) / (T1 - T0))
    np.testing.assert_allclose(f1.joint_sd_, sd_direct, rtol=1e-5)
    # components orthonormal in the weighted inner product, scores = weighted products
    for f, cc in ((f1, c), (f2, c2)):
        ip = np.array([[f.inner_product(a, b) for b in f.components_] for a in f.components_])
        np.testing.assert_allclose(ip, np.eye(f.n_components_), atol=1e-8)
        np.testing.assert_allclose(f.transform(cc), f.scores_, atol=1e-8)
        np.testing.assert_allclose(f.inverse_transform(f.scores_), cc, atol=1e-7 * np.abs(cc).max())
    # the floor keeps an almost constant joint from being blown up
    c3 = c.copy()
    c3[:, :, 2] = c3[:1, :, 2] + 1e-9 * c3[:, :, 2]
    f3 = MultivariateFPCA(standardise=True, standardise_floor=0.1).fit(c3, basis)
    assert f3.joint_weights_[2] == pytest.approx(1.0 / (0.1 * np.median(f3.joint_sd_)) ** 2)
    # explicit joint weights multiply
    fw = MultivariateFPCA(joint_weights=[1.0, 2.0, 0.5]).fit(c, basis)
    np.testing.assert_allclose(fw.joint_weights_, [1.0, 2.0, 0.5])
    with pytest.raises(ConfigError, match="joint_weights"):
        MultivariateFPCA(joint_weights=[1.0, 0.0, 1.0]).fit(c, basis)


def test_silhouette_and_fisher_ratio_hand_checked():
    s = np.array([[0.0], [1.0], [10.0], [11.0]])
    lab = ["a", "a", "b", "b"]
    # a_i = 1, b_i = mean distance to the other class: 10.5 (for 0 and 11), 9.5 (for 1 and 10)
    expect = np.mean([(10.5 - 1) / 10.5, (9.5 - 1) / 9.5, (9.5 - 1) / 9.5, (10.5 - 1) / 10.5])
    assert silhouette(s, lab, 1) == pytest.approx(expect)
    # S_B = 2 * 5^2 * 2 = 100, S_W = 4 * 0.25 = 1
    assert fisher_ratio(s, lab, 1) == pytest.approx(100.0)
