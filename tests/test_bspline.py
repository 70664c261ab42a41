"""B-spline basis: partition of unity, derivatives, polynomial reproduction, Gram matrix."""

# The methods are annotated np.ndarray but take any array-like; these tests pass lists.
# mypy: disable-error-code="arg-type"

import numpy as np
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import ConfigError

SPLINE = UniformCubicBSpline(0.3, 4.1, 30)


def test_partition_of_unity_and_sparsity():
    t = np.linspace(SPLINE.t0, SPLINE.t1, 1001)
    b = SPLINE.basis(t)
    assert b.shape == (1001, 30)
    assert np.abs(np.asarray(b.sum(axis=1)).ravel() - 1).max() < 1e-14
    assert (b.getnnz(axis=1) <= 4).all()
    assert b.min() >= 0
    for d in (1, 2):  # derivatives of a partition of unity sum to zero
        assert np.abs(np.asarray(SPLINE.basis(t, d).sum(axis=1))).max() < 1e-10


@pytest.mark.parametrize("deriv", [1, 2, 3])
def test_derivatives_match_finite_differences(deriv):
    rng = np.random.default_rng(0)
    c = rng.normal(size=(30, 3))
    t = np.linspace(SPLINE.t0 + 0.01, SPLINE.t1 - 0.01, 357)
    t = t[np.abs(((t - SPLINE.t0) / SPLINE.h) % 1) > 1e-3]  # away from knots (deriv 3 jumps)
    e = 1e-5
    fd = (SPLINE.evaluate(c, t + e, deriv - 1) - SPLINE.evaluate(c, t - e, deriv - 1)) / (2 * e)
    assert np.abs(fd - SPLINE.evaluate(c, t, deriv)).max() < 1e-4 * max(1, np.abs(fd).max())


def test_least_squares_reproduces_cubics_exactly():
    t = np.linspace(SPLINE.t0, SPLINE.t1, 400)
    y = np.column_stack([1 + 2 * t - 0.5 * t**2 + 0.1 * t**3, np.sin(0.0 * t) + 3])
    c = SPLINE.fit(t, y)
    assert np.abs(SPLINE.evaluate(c, t) - y).max() < 1e-9
    t_fine = np.linspace(SPLINE.t0, SPLINE.t1, 1234)
    y_fine = 1 + 2 * t_fine - 0.5 * t_fine**2 + 0.1 * t_fine**3
    assert np.abs(SPLINE.evaluate(c[:, 0], t_fine) - y_fine).max() < 1e-9


@pytest.mark.parametrize("deriv", [0, 1, 2])
def test_gram_matrix_matches_fine_quadrature(deriv):
    n = 200_001
    t = np.linspace(SPLINE.t0, SPLINE.t1, n)
    w = np.full(n, (t[1] - t[0]))
    w[[0, -1]] /= 2  # trapezoid
    b = SPLINE.basis(t, deriv).toarray()
    g_num = b.T @ (w[:, None] * b)
    g = SPLINE.gram(deriv)
    assert np.allclose(g, g.T)
    assert np.abs(g - g_num).max() < 1e-6 * np.abs(g).max()


def test_convex_hull_bounds_hold_at_all_times():
    rng = np.random.default_rng(1)
    c = rng.uniform(-1, 2, size=30)
    q = SPLINE.evaluate(c, np.linspace(SPLINE.t0, SPLINE.t1, 5000))
    assert q.min() >= c.min() - 1e-12 and q.max() <= c.max() + 1e-12


def test_nan_samples_are_skipped_by_fit():
    t = np.linspace(SPLINE.t0, SPLINE.t1, 300)
    y = np.cos(t)
    y_gap = y.copy()
    y_gap[100:130] = np.nan
    c = SPLINE.fit(t, y_gap)
    assert np.abs(SPLINE.evaluate(c, t) - y).max() < 1e-4


def test_round_trip_and_bad_definitions():
    assert UniformCubicBSpline.from_dict(SPLINE.to_dict()) == SPLINE
    with pytest.raises(ConfigError, match="n_basis"):
        UniformCubicBSpline(0, 1, 3)
    with pytest.raises(ConfigError, match="t1 > t0"):
        UniformCubicBSpline(1, 1, 10)
    with pytest.raises(ValueError, match="outside"):
        SPLINE.basis([5.0])


def test_definition_dict_names_the_knots():
    d = SPLINE.to_dict()
    h = (4.1 - 0.3) / 27
    assert d["kind"] == "uniform_cubic_bspline" and d["n_basis"] == 30
    assert d["t0_s"] == 0.3 and d["t1_s"] == 4.1 and d["spacing_s"] == pytest.approx(h)
    knots = np.array(d["knots_s"])
    assert knots.shape == (34,)
    np.testing.assert_allclose(knots, 0.3 + (np.arange(34) - 3) * h, rtol=0, atol=1e-12)
    assert knots[3] == pytest.approx(0.3) and knots[-4] == pytest.approx(4.1)
    assert d["ends"] == "uniform knots extended 3 spacings past each end (no clamping)"
    np.testing.assert_allclose(SPLINE.centres, 0.3 + (np.arange(30) - 1) * h, atol=1e-12)
    assert isinstance(UniformCubicBSpline.from_dict({**d, "n_basis": "30"}).n_basis, int)


def test_basis_values_at_knots_and_midpoints_are_the_cardinal_spline():
    """Hand values of the cubic B-spline: at a knot (1/6, 2/3, 1/6), slopes (+-1/2)/h,
    curvature (1, -2, 1)/h^2; at a mid-point, third derivatives (-1, 3, -3, 1)/h^3."""
    s = UniformCubicBSpline(0.0, 2.0, 6)  # h = 2/3
    h = s.h
    for t, first in ((0.0, 0), (2 * h, 2), (2.0, 3)):
        row = s.basis([t]).toarray().ravel()
        np.testing.assert_allclose(row[first : first + 3], [1 / 6, 2 / 3, 1 / 6], atol=1e-15)
        assert row.sum() == pytest.approx(1.0) and np.count_nonzero(row) == 3
        d1 = s.basis([t], 1).toarray().ravel()
        np.testing.assert_allclose(d1[first : first + 3], [-0.5 / h, 0, 0.5 / h], atol=1e-12)
        d2 = s.basis([t], 2).toarray().ravel()
        np.testing.assert_allclose(d2[first : first + 3], [1 / h**2, -2 / h**2, 1 / h**2])
    mid = s.basis([0.5 * h], 3).toarray().ravel()
    np.testing.assert_allclose(mid[:4], np.array([-1, 3, -3, 1]) / h**3)
    mid0 = s.basis([0.5 * h]).toarray().ravel()
    np.testing.assert_allclose(mid0[:4], [1 / 48, 23 / 48, 23 / 48, 1 / 48])
    with pytest.raises(ValueError, match=r"derivative order 4 not supported \(valid: 0, 1, 2, 3\)"):
        s.basis([0.5], 4)
    # third derivatives jump at knots but stay finite there
    assert np.isfinite(s.basis([0.0, h, 2 * h, 2.0], 3).toarray()).all()
    # the smallest basis (N_B = 4: one knot interval) is a valid cubic
    four = UniformCubicBSpline(0.0, 1.0, 4)
    np.testing.assert_allclose(four.basis([0.0]).toarray(), [[1 / 6, 2 / 3, 1 / 6, 0]])
    # the matrix has N_B columns even when the samples touch only the first functions
    assert s.basis([0.0, 0.1]).shape == (2, 6) and four.basis([0.0]).shape == (1, 4)


def test_times_at_and_just_past_the_ends():
    s = UniformCubicBSpline(1.0, 3.0, 8)
    tol = 1e-9 * 2.0
    inside = s.basis([1.0 - 0.5 * tol, 3.0 + 0.5 * tol]).toarray()  # rounding: clipped
    np.testing.assert_allclose(inside, s.basis([1.0, 3.0]).toarray())
    for bad in (1.0 - 1.5 * tol, 3.0 + 1.5 * tol):
        with pytest.raises(ValueError, match=r"times outside the spline interval \[1.0, 3.0\]"):
            s.basis([bad])
    big = UniformCubicBSpline(0.0, 1000.0, 8)  # tolerance scales with the interval
    big.basis([1000.0 + 5e-7])
    with pytest.raises(ValueError):
        big.basis([1000.0 + 5e-6])
    assert s.evaluate(np.arange(8.0), 2.0).shape == (1,)
    short = UniformCubicBSpline(0.0, 0.5, 5)  # intervals < 1 s keep a 1e-9 s tolerance
    short.basis([0.5 + 0.5e-9])
    with pytest.raises(ValueError):
        short.basis([0.5 + 1.5e-9])


def test_fit_with_weights_and_roughness_solves_the_normal_equations():
    """Independent solution of min sum w (Bc - y)^2 + lam c'G2c by least squares on the
    stacked system [sqrt(w) B; sqrt(lam) L] with L'L = G2."""
    s = UniformCubicBSpline(0.0, 2.0, 9)
    rng = np.random.default_rng(4)
    t = np.sort(rng.uniform(0, 2, 80))
    y = np.column_stack([np.sin(3 * t), t**2]) + rng.normal(0, 0.05, (80, 2))
    w = rng.uniform(0.2, 3.0, (80, 2))
    lam = 1e-2
    b = s.basis(t).toarray()
    ev, vec = np.linalg.eigh(s.gram(2))
    root = (vec * np.sqrt(np.clip(ev, 0, None))) @ vec.T
    c = s.fit(t, y, w, roughness=lam)
    for j in range(2):
        a = np.vstack([np.sqrt(w[:, j, None]) * b, np.sqrt(lam) * root])
        rhs = np.r_[np.sqrt(w[:, j]) * y[:, j], np.zeros(9)]
        ref = np.linalg.lstsq(a, rhs, rcond=None)[0]
        np.testing.assert_allclose(c[:, j], ref, rtol=1e-6, atol=1e-8)
    # one weight per sample broadcasts to every column; a 1-D series gives 1-D coefficients
    c1 = s.fit(t, y, w[:, 0])
    np.testing.assert_allclose(c1, s.fit(t, y, np.column_stack([w[:, 0]] * 2)), rtol=1e-12)
    c0 = s.fit(t, y[:, 0], w[:, 0])
    assert c0.shape == (9,)
    np.testing.assert_allclose(c0, c1[:, 0], rtol=1e-12)
    # roughness smooths: the fitted curve's curvature integral falls as lam grows
    g2 = s.gram(2)
    rough = [s.fit(t, y[:, 0], roughness=r) for r in (0.0, 1e-3, 1e-1)]
    energy = [float(x @ g2 @ x) for x in rough]
    assert energy[0] > energy[1] > energy[2]
    # zero weights drop samples exactly like removing them
    keep = rng.uniform(size=80) > 0.3
    np.testing.assert_allclose(
        s.fit(t, y[:, 0], keep.astype(float)), s.fit(t[keep], y[keep, 0]), rtol=1e-8, atol=1e-10
    )


def test_default_gram_is_the_l2_inner_product():
    """Partition of unity: 1' G 1 = int 1 dt = t1 - t0; with one column c = t the inner
    product is int t^2 dt (cubics are reproduced)."""
    g = SPLINE.gram()
    assert g.sum() == pytest.approx(4.1 - 0.3, rel=1e-12)
    c = SPLINE.fit(np.linspace(0.3, 4.1, 200), np.linspace(0.3, 4.1, 200))
    assert c @ g @ c == pytest.approx((4.1**3 - 0.3**3) / 3, rel=1e-9)
    np.testing.assert_allclose(SPLINE.gram(0), g)


def test_fit_at_rest_has_zero_end_derivatives_and_is_the_constrained_least_squares():
    """``rest_at_ends``: first and second derivatives 0 at both ends, and the coefficients
    are the least-squares ones over the null space of those four rows (computed here
    independently with scipy)."""
    from scipy.linalg import lstsq, null_space

    t = np.linspace(0.0, 2.0, 81)
    y = np.sin(3 * t) + 0.4 * t
    sp_ = UniformCubicBSpline(0.0, 2.0, 12)
    c = sp_.fit(t, y, rest_at_ends=True)
    for d in (1, 2):
        np.testing.assert_allclose(sp_.evaluate(c, t[[0, -1]], d), 0.0, atol=1e-9)
    b = sp_.basis(t).toarray()
    ends = t[[0, -1]]
    eq = np.vstack([sp_.basis(ends, 1).toarray(), sp_.basis(ends, 2).toarray()])
    z = null_space(eq)
    ref = z @ lstsq(b @ z, y)[0]
    np.testing.assert_allclose(c, ref, atol=1e-8)
    free = sp_.fit(t, y)
    assert np.sum((b @ free - y) ** 2) < np.sum((b @ c - y) ** 2)
