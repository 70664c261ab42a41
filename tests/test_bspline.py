"""B-spline basis: partition of unity, derivatives, polynomial reproduction, Gram matrix."""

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
