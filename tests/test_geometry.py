"""casretarget.base.geometry against independent implementations: SciPy's Qhull for the hull,
brute-force edge sampling and matplotlib's point-in-polygon for the signed margin.

Fast; also the test set of ``tools/mutation.py`` for this module.
"""

# The functions are annotated np.ndarray but take any array-like; these tests pass lists.
# mypy: disable-error-code="arg-type"
from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path as MplPath
from scipy.spatial import ConvexHull

from casretarget.base.geometry import convex_hull, polygon_margin


def _area(poly: np.ndarray) -> float:
    """Signed shoelace area [m^2]: positive for counter-clockwise vertices."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _brute_margin(p, poly, n: int = 4001) -> float:
    """Distance to the densely sampled boundary, signed by matplotlib's inside test."""
    a, b = poly, np.roll(poly, -1, axis=0)
    s = np.linspace(0, 1, n)[:, None, None]
    pts = (a + s * (b - a)).reshape(-1, 2)
    d = np.linalg.norm(pts - p, axis=1).min()
    inside = MplPath(poly).contains_point(p)
    return d if inside else -d


def test_hull_matches_qhull_on_random_clouds():
    rng = np.random.default_rng(11)
    for _ in range(50):
        pts = rng.normal(size=(rng.integers(3, 40), 2)) * rng.uniform(0.01, 1.0)
        hull = convex_hull(pts)
        ref = ConvexHull(pts)
        np.testing.assert_allclose(
            sorted(map(tuple, hull)), sorted(map(tuple, pts[ref.vertices])), atol=0
        )
        assert _area(hull) == pytest.approx(ref.volume, rel=1e-12)  # ccw: positive area
        assert len(hull) == len(ref.vertices)
        # no repeated end point; starts at the lexicographically smallest point
        assert len({tuple(v) for v in hull}) == len(hull)
        assert tuple(hull[0]) == min(map(tuple, pts))


def test_hull_drops_collinear_and_duplicate_points():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    extra = np.array([[0.5, 0], [1, 0.5], [0.5, 1], [0, 0.5], [0.5, 0.5], [0, 0], [1, 1]])
    hull = convex_hull(np.vstack([square, extra]))
    np.testing.assert_array_equal(hull, [[0, 0], [1, 0], [1, 1], [0, 1]])
    line = convex_hull(np.array([[0, 0], [1, 1], [2, 2], [0.5, 0.5]]))
    np.testing.assert_array_equal(line, [[0, 0], [2, 2]])


def test_hull_of_few_points():
    assert convex_hull(np.zeros((0, 2))).shape == (0, 2)
    np.testing.assert_array_equal(convex_hull([[3.0, 4.0]]), [[3.0, 4.0]])
    np.testing.assert_array_equal(convex_hull([[3.0, 4.0], [3.0, 4.0]]), [[3.0, 4.0]])
    np.testing.assert_array_equal(convex_hull([[1.0, 0.0], [0.0, 0.0]]), [[0, 0], [1, 0]])
    tri = convex_hull([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(tri, [[0, 0], [1, 0], [0, 1]])


def test_margin_matches_brute_force_inside_and_outside():
    rng = np.random.default_rng(5)
    for _ in range(20):
        poly = convex_hull(rng.uniform(-0.2, 0.2, size=(12, 2)))
        for p in rng.uniform(-0.4, 0.4, size=(15, 2)):
            m = polygon_margin(p, poly)
            assert m == pytest.approx(_brute_margin(p, poly), abs=2e-4)


def test_margin_exact_values_on_a_rectangle():
    rect = convex_hull(np.array([[0, 0], [2, 0], [2, 1], [0, 1]], float))
    assert polygon_margin([1.0, 0.5], rect) == pytest.approx(0.5)  # centre: nearest edge
    assert polygon_margin([0.2, 0.5], rect) == pytest.approx(0.2)
    assert polygon_margin([1.0, 0.9], rect) == pytest.approx(0.1)
    assert polygon_margin([3.0, 0.5], rect) == pytest.approx(-1.0)
    assert polygon_margin([3.0, 2.0], rect) == pytest.approx(-np.sqrt(2.0))  # corner
    assert polygon_margin([-0.3, -0.4], rect) == pytest.approx(-0.5)
    assert polygon_margin([1.0, 1.0], rect) == 0.0  # on the boundary
    assert polygon_margin([1.0, -1e-9], rect) == pytest.approx(-1e-9, abs=1e-15)
    assert polygon_margin(np.array([1.0, 1e-9]), rect) == pytest.approx(1e-9, abs=1e-15)


def test_margin_of_degenerate_polygons():
    assert np.isnan(polygon_margin([0.0, 0.0], np.zeros((0, 2))))
    assert polygon_margin([3.0, 4.0], np.array([[0.0, 0.0]])) == pytest.approx(-5.0)
    seg = np.array([[0.0, 0.0], [2.0, 0.0]])
    # a segment has no inside: always minus the distance
    assert polygon_margin([1.0, 0.0], seg) == 0.0
    assert polygon_margin([1.0, 0.5], seg) == pytest.approx(-0.5)
    assert polygon_margin([3.0, 0.0], seg) == pytest.approx(-1.0)
    assert polygon_margin([-1.0, 1.0], seg) == pytest.approx(-np.sqrt(2.0))
    assert isinstance(polygon_margin([1.0, 0.5], seg), float)
    twice = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # zero-length edge
    assert polygon_margin([0.2, 0.2], twice) == pytest.approx(0.2)


def test_margin_of_a_single_vertex_and_a_triangle():
    assert polygon_margin([4.0, 5.0], np.array([[1.0, 1.0]])) == pytest.approx(-5.0)
    tri = convex_hull(np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]]))
    assert len(tri) == 3
    assert polygon_margin([0.5, 1.0], tri) == pytest.approx(0.5)  # inside a triangle: > 0
    assert polygon_margin([2.0, 2.0], tri) == pytest.approx(-np.sqrt(2.0) / 2)
