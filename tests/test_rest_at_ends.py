"""The motion starts and ends at rest (RestAtEnds, ``end_velocity_rad_s`` and
``end_acceleration_rad_s2``): its rows are the spline's first and second derivatives at the
end samples, and a solve with the term leaves the ends at rest while the same problem
without it does not. The floating base's rows (``end_base_*``) are finite differences of the
base poses at the ends; a solve with them on holds the base within them, and the measure
agrees with the rows."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.trajectory import Trajectory
from casretarget.check.evaluation import sample_trajectory
from casretarget.cli import readable
from casretarget.config.problem import TOLERANCE_DEFAULTS
from casretarget.config.settings import Tolerances
from casretarget.robots.model import load_robot
from casretarget.smoothing.constraints import (
    RestAtEnds,
    SplineContext,
    default_terms,
    end_differences,
)
from casretarget.smoothing.nlp import base_to_pose, build_nlp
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
    joint_keys = ("end_speed_rad_s", "end_acceleration_rad_s2")
    within = RestAtEnds(limit=0.0).within({})
    assert {k: within[k] for k in joint_keys} == {
        "end_speed_rad_s": False, "end_acceleration_rad_s2": True
    }  # fmt: skip
    within = RestAtEnds(limit=-1.0, acceleration=0.1).within({"end_acceleration_rad_s2": 0.2})
    assert {k: within[k] for k in joint_keys} == {
        "end_speed_rad_s": True, "end_acceleration_rad_s2": False
    }  # fmt: skip


def test_base_rows_off_by_default():
    """Measured (RestAtEnds' docstring): the base rows made g1_sit_to_stand's CoP prediction
    worse in every setting, so they are off unless a problem switches them on."""
    tol = Tolerances()
    assert tol.end_base_speed_m_s < 0 and tol.end_base_rate_rad_s < 0
    assert tol.end_base_acceleration_m_s2 < 0 and tol.end_base_angular_acceleration_rad_s2 < 0
    assert not hasattr(tol, "end_base_window_s") and RestAtEnds().base_window_s == 0.1
    term = RestAtEnds.from_tolerances(None, tol)
    assert (term.base_speed, term.base_rate, term.base_acceleration) == (-1.0, -1.0, -1.0)
    assert not set(term.tolerance_lines()) & {"end_base_speed_m_s", "end_base_window_s"}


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


# --- the floating base at the ends (end_base_*) -------------------------------------------

BASE_ON = {
    "end_base_speed_m_s": 0.005,
    "end_base_rate_rad_s": 0.01,
    "end_base_acceleration_m_s2": 0.1,
    "end_base_angular_acceleration_rad_s2": 0.2,
}
BASE_OFF = dict.fromkeys(
    ("end_base_speed_m_s", "end_base_rate_rad_s", "end_base_acceleration_m_s2",
     "end_base_angular_acceleration_rad_s2"), -1.0,
)  # fmt: skip


def _base_ctx(nt: int = 21, dt: float = 0.01):
    spline, t = UniformCubicBSpline(0.0, (nt - 1) * dt, 6), np.arange(nt) * dt
    c, b = ca.MX.sym("c", 6, 2), ca.MX.sym("b", 6, nt)
    ctx = SplineContext(c, ca.DM(spline.basis(t)), ca.DM(spline.basis(t, 1)), spline.h,
                        None, b, t)  # fmt: skip
    return ctx, t, b


def test_base_rows_are_finite_differences_of_the_base_at_the_ends():
    """Speed rows: (b_1 - b_0) / dt and (b_N-1 - b_N-2) / dt; acceleration rows: the central
    second differences on samples 1..k and N-2..N-1-k (k = window / dt), each axis."""
    ctx, t, b = _base_ctx()
    dt, n = 0.01, len(t)
    b0 = np.random.default_rng(2).standard_normal((6, n))
    term = RestAtEnds(base_speed=0.1, base_rate=0.2, base_acceleration=0.3,
                      base_angular_acceleration=0.4, base_window_s=0.03)  # fmt: skip
    res = term.spline(ctx)
    g = np.array(ca.Function("g", [b], [res.g])(b0)).ravel()
    v = np.stack([b0[:, 1] - b0[:, 0], b0[:, -1] - b0[:, -2]], axis=1) / dt  # (6, 2)
    centres = [1, 2, 3, n - 2, n - 3, n - 4]
    a = np.stack([b0[:, i + 1] - 2 * b0[:, i] + b0[:, i - 1] for i in centres], axis=1) / dt**2
    want = np.concatenate([v[:3].ravel(), v[3:].ravel(), a[:3].ravel(), a[3:].ravel()])
    np.testing.assert_allclose(g, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    np.testing.assert_array_equal(res.ub, np.r_[[0.1] * 6, [0.2] * 6, [0.3] * 18, [0.4] * 18])
    np.testing.assert_array_equal(res.lb, -res.ub)


def test_end_differences_on_non_uniform_times():
    t = np.array([0.0, 0.01, 0.03, 0.04, 0.07])
    x = 1.0 + 2.0 * t + 3.0 * t**2  # a parabola: exact second difference 6
    d1, d2 = end_differences(t, window=2)
    np.testing.assert_allclose(d1 @ x, [(x[1] - x[0]) / 0.01, (x[4] - x[3]) / 0.03], rtol=1e-12)
    np.testing.assert_allclose(d2 @ x, 6.0, rtol=1e-9)
    assert d2.shape == (4, 5) and end_differences(t[:2], window=3)[1].shape == (0, 2)


def test_base_rows_off_and_semantics():
    """Negative bounds: no base rows; the window counts at least one acceleration row."""
    ctx, t, _ = _base_ctx()
    assert RestAtEnds().spline(ctx) is None and not RestAtEnds().active
    only_speed = RestAtEnds(base_speed=0.01).spline(ctx)
    assert only_speed is not None and only_speed.g.numel() == 6
    acc = RestAtEnds(base_acceleration=0.1, base_window_s=0.0).spline(ctx)
    assert acc is not None and acc.g.numel() == 6  # samples 0..2 and N-3..N-1, 3 axes
    assert RestAtEnds(base_angular_acceleration=0.1).active
    keys = ("end_base_speed_m_s", "end_base_rate_rad_s", "end_base_acceleration_m_s2",
            "end_base_angular_acceleration_rad_s2")  # fmt: skip
    off = RestAtEnds.from_tolerances(None, Tolerances(**BASE_OFF))
    assert all(off.within({}).get(k) for k in keys)  # off: within whatever the value
    on = RestAtEnds.from_tolerances(None, Tolerances(**BASE_ON))
    assert not any(on.within({}).get(k) for k in keys)  # on, not measured: not within
    assert set(on.tolerance_lines()) >= set(keys) and not set(off.tolerance_lines()) & set(keys)
    assert readable("end_base_acceleration_m_s2", 0.1) == "end_base_acceleration 100 mm/s^2"
    assert readable("end_base_speed_m_s", 0.005) == "end_base_speed 5 mm/s"


def _base_nlp(robot, base: dict):
    t = np.arange(40) * 0.02
    q = np.tile(robot.standing[7:], (40, 1)) + 0.15 * np.sin(4 * t)[:, None]  # moving at t0
    tol = {**TOLERANCE_DEFAULTS, **base}
    terms = default_terms(robot, tol)
    nlp = build_nlp(robot, UniformCubicBSpline(t[0], t[-1], 8), t, q, np.ones_like(q), terms,
                    formulation="reduced")  # fmt: skip
    return nlp, next(x for x in terms if isinstance(x, RestAtEnds))


def test_a_solve_holds_the_base_at_rest_at_the_ends_and_the_measure_agrees(g1):
    """The joints' rows alone leave the base moving at the ends; with the base rows on, the
    interior point's plan has base speed and acceleration at the ends within the bounds, and
    the numeric measure (from the trajectory's quaternions) equals the rows."""
    measured = {}
    for name, base in (("off", BASE_OFF), ("on", BASE_ON)):
        nlp, term = _base_nlp(g1, base)
        r = solve(nlp, "interior-point", {})
        assert r.success, r.status
        c, b, _ = nlp.unpack(r.w)
        pos, quat = base_to_pose(b)
        joints = nlp.spline.evaluate(c, nlp.time)
        traj = Trajectory(nlp.time, pos, quat, joints, list(g1.joint_names), nlp.spline, c)
        plain = RestAtEnds()  # as the report measures: no tolerances read
        mv = plain.violation(plain.measure(sample_trajectory(g1, traj)))
        measured[name] = mv
        if name == "on":
            d1, d2 = end_differences(nlp.time, term._window(nlp.time))
            want = {
                "end_base_speed_m_s": np.abs(d1 @ b[:, :3]).max(),
                "end_base_rate_rad_s": np.abs(d1 @ b[:, 3:]).max(),
                "end_base_acceleration_m_s2": np.abs(d2 @ b[:, :3]).max(),
                "end_base_angular_acceleration_rad_s2": np.abs(d2 @ b[:, 3:]).max(),
            }
            for k, v in want.items():
                assert mv[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
                assert v <= BASE_ON[k] * (1 + 1e-6), k
            assert all(term.within(mv).values())
    assert measured["off"]["end_base_speed_m_s"] > 2 * BASE_ON["end_base_speed_m_s"]
    assert measured["off"]["end_base_acceleration_m_s2"] > BASE_ON["end_base_acceleration_m_s2"]
