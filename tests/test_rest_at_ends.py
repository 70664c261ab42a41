"""The motion starts and ends at rest (RestAtEnds, ``end_velocity_rad_s`` and
``end_acceleration_rad_s2``): its rows are the spline's first and second derivatives at the
end samples, and a solve with the term leaves the ends at rest while the same problem
without it does not."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.config.problem import TOLERANCE_DEFAULTS
from casretarget.config.settings import Tolerances
from casretarget.robots.model import load_robot
from casretarget.smoothing.constraints import RestAtEnds, SplineContext, default_terms
from casretarget.smoothing.nlp import build_nlp
from casretarget.smoothing.solvers import solve


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


def test_rows_are_the_joint_velocities_at_the_first_and_last_sample():
    spline, t = UniformCubicBSpline(0.0, 2.0, 9), np.linspace(0.0, 2.0, 41)
    c0 = np.random.default_rng(0).standard_normal((9, 3))
    c = ca.MX.sym("c", 9, 3)
    ctx = SplineContext(c, ca.DM(spline.basis(t)), ca.DM(spline.basis(t, 1)), spline.h)
    res = RestAtEnds(limit=0.2).spline(ctx)
    g = np.array(ca.Function("g", [c], [res.g])(c0)).ravel()
    qd = spline.evaluate(c0, t[[0, -1]], deriv=1)  # (2, 3): start and end
    np.testing.assert_allclose(g, qd.T.ravel(), rtol=1e-12, atol=1e-12)  # joint-major
    np.testing.assert_array_equal(res.ub, 0.2)
    np.testing.assert_array_equal(res.lb, -0.2)


def test_acceleration_rows_are_the_second_derivatives_at_the_ends():
    spline, t = UniformCubicBSpline(0.0, 2.0, 9), np.linspace(0.0, 2.0, 41)
    c0 = np.random.default_rng(1).standard_normal((9, 3))
    c = ca.MX.sym("c", 9, 3)
    ends = ca.DM(spline.basis(t[[0, -1]], 2).toarray())
    ctx = SplineContext(c, ca.DM(spline.basis(t)), ca.DM(spline.basis(t, 1)), spline.h, ends)
    res = RestAtEnds(limit=-1.0, acceleration=0.3).spline(ctx)
    g = np.array(ca.Function("g", [c], [res.g])(c0)).ravel()
    qdd = spline.evaluate(c0, t[[0, -1]], deriv=2)
    np.testing.assert_allclose(g, qdd.T.ravel(), rtol=1e-12, atol=1e-12)  # joint-major
    np.testing.assert_array_equal(res.ub, 0.3)
    both = RestAtEnds(limit=0.2, acceleration=0.3).spline(ctx)
    assert both.g.numel() == 12 and np.array_equal(both.ub, np.r_[[0.2] * 6, [0.3] * 6])


def test_on_by_default_and_switched_off_by_negative_limits():
    assert Tolerances().end_velocity_rad_s == 0.05
    assert Tolerances().end_acceleration_rad_s2 == 0.15
    assert RestAtEnds.from_tolerances(None, Tolerances()).active
    off = Tolerances(end_velocity_rad_s=-1.0, end_acceleration_rad_s2=-1.0)
    assert not RestAtEnds.from_tolerances(None, off).active
    assert RestAtEnds.from_tolerances(None, Tolerances(end_velocity_rad_s=-1.0)).active
    assert RestAtEnds(limit=0.0).within({}) == {
        "end_speed_rad_s": False, "end_acceleration_rad_s2": True
    }  # fmt: skip
    assert RestAtEnds(limit=-1.0, acceleration=0.1).within({"end_acceleration_rad_s2": 0.2}) == {
        "end_speed_rad_s": True, "end_acceleration_rad_s2": False
    }  # fmt: skip


def _nlp(robot, end_velocity: float, end_acceleration: float = -1.0):
    t = np.arange(40) * 0.02
    q = np.tile(robot.standing[7:], (40, 1)) + 0.15 * np.sin(4 * t)[:, None]  # moving at t0
    tol = {**TOLERANCE_DEFAULTS, "end_velocity_rad_s": end_velocity,
           "end_acceleration_rad_s2": end_acceleration}  # fmt: skip
    return build_nlp(
        robot, UniformCubicBSpline(t[0], t[-1], 8), t, q, np.ones_like(q),
        default_terms(robot, tol), formulation="reduced",
    )  # fmt: skip


@pytest.mark.parametrize("solver", ["interior-point", "ipopt"])
def test_a_solve_starts_and_ends_at_rest(g1, solver):
    """The target moves at 0.6 rad/s at t0: without the term the plan starts at that speed,
    with it at rest (to the solver's tolerance), every other row still within bounds."""
    speeds = {}
    for limit in (-1.0, 0.0):
        nlp = _nlp(g1, limit)
        r = solve(nlp, solver, {})
        assert r.success, r.status
        c, _, _ = nlp.unpack(r.w)
        speeds[limit] = np.abs(nlp.spline.evaluate(c, nlp.time[[0, -1]], deriv=1)).max()
    assert speeds[-1.0] > 0.3
    assert speeds[0.0] < 1e-6


def test_a_solve_starts_without_a_jerk(g1):
    """The target accelerates at 2.4 rad/s^2 at t0 and ends moving: with the acceleration
    rows at 0, the plan's acceleration at both ends is 0 (to the solver's tolerance)."""
    acc = {}
    for limit in (-1.0, 0.0):
        nlp = _nlp(g1, 0.05, limit)
        r = solve(nlp, "interior-point", {})
        assert r.success, r.status
        c, _, _ = nlp.unpack(r.w)
        acc[limit] = np.abs(nlp.spline.evaluate(c, nlp.time[[0, -1]], deriv=2)).max()
    assert acc[-1.0] > 0.3
    assert acc[0.0] < 1e-5
