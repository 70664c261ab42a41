"""Plane geometry of support polygons: convex hull and signed distance to a polygon [m];
the floating base's pose vector ``[x, y, z, roll, pitch, yaw]``.

Used by the independent evaluation, the constraint terms' measures, the NLP and the MuJoCo
check; it lives on the ground floor so that none imports another for it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def base_to_pose(base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 6) [x y z roll pitch yaw] -> positions (N, 3) [m], quaternions (N, 4) xyzw."""
    base = np.atleast_2d(base)
    return base[:, :3], Rotation.from_euler("xyz", base[:, 3:]).as_quat()


def pose_to_base(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Inverse of :func:`base_to_pose`."""
    return np.hstack([pos, Rotation.from_quat(quat).as_euler("xyz")])


def interpolate_base(ts: np.ndarray, base: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The floating base (N, 6) [x y z roll pitch yaw] of samples ``ts`` [s] at times ``t``
    [s] within them: a cubic spline through the samples (not-a-knot), the angles unwrapped
    first. Why cubic: the base between constraint samples 2-6 frames apart stays as smooth as
    the joint spline (linear interpolation would put a kink in its velocity at each sample,
    an acceleration spike in the inverse dynamics)."""
    from scipy.interpolate import CubicSpline

    base = np.array(base, float)
    if len(ts) < 2:
        return np.repeat(base[:1], len(t), 0)
    base[:, 3:] = np.unwrap(base[:, 3:], axis=0)
    return CubicSpline(np.asarray(ts, float), base, axis=0)(np.asarray(t, float))


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise, no repeated end (monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points, float)})
    if len(pts) <= 2:
        return np.array(pts, float).reshape(-1, 2)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], float)


def polygon_margin(p: np.ndarray, poly: np.ndarray) -> float:
    """Signed distance of point ``p`` to convex polygon ``poly`` (ccw): positive inside."""
    p = np.asarray(p, float)
    if len(poly) == 0:
        return float("nan")
    if len(poly) == 1:
        return -float(np.linalg.norm(p - poly[0]))
    a, b = poly, np.roll(poly, -1, axis=0)
    e = b - a
    ap = p - a
    seg_len2 = np.maximum((e**2).sum(1), 1e-300)
    s = np.clip((ap * e).sum(1) / seg_len2, 0.0, 1.0)
    dist = np.sqrt(((ap - s[:, None] * e) ** 2).sum(1)).min()
    if len(poly) >= 3:
        side = e[:, 0] * ap[:, 1] - e[:, 1] * ap[:, 0]
        if np.all(side >= 0):
            return float(dist)
    return -float(dist)
