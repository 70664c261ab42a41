"""Every registered constraint term: hooks checked against finite differences, shapes, labels,
tolerance fields and its numeric measure (as mink's tests/test_jacobians.py does per task).

A new term added to :data:`casretarget.smoothing.constraints.TERM_TYPES` is picked up here
without further edits.
"""

import dataclasses

import casadi as ca
import numpy as np
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.config.settings import Tolerances
from casretarget.robots.model import SIDES, load_robot
from casretarget.robots.symbolic import rpy_to_rot
from casretarget.smoothing.constraints import (
    TERM_TYPES,
    FrameContext,
    Residual,
    Samples,
    SplineContext,
    WindowContext,
    build_terms,
    default_penalty_weights,
    default_terms,
)

TOL = Tolerances(  # all active
    zmp_margin_m=0.0,
    leg_torque_ratio=0.9,
    end_velocity_rad_s=0.0,
    torque_ratio=0.9,
    cop_margin_m=0.01,
)
IDS = [t.kind for t in TERM_TYPES]
# Terms without a frame hook (their residuals live on windows, the spline or the foot poses).
WINDOW_OR_SPLINE_ONLY = {
    "zmp_support", "joint_limit", "joint_velocity", "foot_stance", "end_velocity",
}  # fmt: skip


@pytest.fixture(scope="module")
def robot():
    return load_robot("g1")


@pytest.fixture(scope="module")
def terms(robot):
    return {t.kind: t for t in build_terms(robot, TOL)}


def fd_jacobian_check(x: ca.SX | ca.MX, res: Residual, x0: np.ndarray, h: float = 1e-6):
    """The symbolic Jacobian of ``res.g`` against central finite differences at ``x0``."""
    n = res.g.numel()
    assert res.lb.shape == (n,) and res.ub.shape == (n,)
    assert np.all(res.lb <= res.ub)
    f = ca.Function("g", [x], [res.g])
    jf = ca.Function("j", [x], [ca.jacobian(res.g, x)])
    jac = np.array(jf(x0))
    fd = np.zeros_like(jac)
    for i in range(len(x0)):
        e = np.zeros(len(x0))
        e[i] = h
        fd[:, i] = (np.array(f(x0 + e)) - np.array(f(x0 - e))).ravel() / (2 * h)
    scale = max(1.0, np.abs(jac).max())
    assert np.allclose(jac, fd, rtol=1e-5, atol=1e-6 * scale), np.abs(jac - fd).max()


def feet_near(rng, soles_xy=((0.0, 0.12), (0.0, -0.12))):
    """Random foot poses (x, y, yaw) near a side-by-side stance."""
    out = []
    for x, y in soles_xy:
        out += [
            x + 0.01 * rng.standard_normal(),
            y + 0.01 * rng.standard_normal(),
            0.1 * rng.standard_normal(),
        ]
    return np.array(out)


@pytest.mark.parametrize("kind", IDS)
def test_frame_and_window_hooks_match_finite_differences(kind, terms, robot):
    term, rng = terms[kind], np.random.default_rng(0)
    rpy = {s: ca.SX.sym(f"rpy_{s}", 3) for s in SIDES}
    pos = {s: ca.SX.sym(f"p_{s}", 3) for s in SIDES}
    com, feet = ca.SX.sym("com", 3), ca.SX.sym("feet", 6)
    tq = {j: ca.SX.sym(f"tau_{j}") for j in term.torque_joints()}
    support = ca.SX.sym("support", robot.n_joints) if term.needs_support_torques else None
    extra = [support] if support is not None else []
    x = ca.vertcat(*rpy.values(), *pos.values(), com, feet, *tq.values(), *extra)
    ctx = FrameContext(
        soles={s: (rpy_to_rot(rpy[s]), pos[s]) for s in SIDES},
        com=com,
        feet={"left": (feet[0], feet[1], feet[2]), "right": (feet[3], feet[4], feet[5])},
        corners={s: robot.soles[s].corners() for s in SIDES},
        torques=tq,
        support_torques=support,
    )
    f0 = feet_near(rng)
    x0 = np.concatenate(
        [
            0.05 * rng.standard_normal(6),
            [f0[0], f0[1], 0.001, f0[3], f0[4], -0.001],
            [0.02, 0.0, 0.7] + 0.01 * rng.standard_normal(3),
            f0,
            rng.standard_normal(len(tq)),
            10 * rng.standard_normal(robot.n_joints if support is not None else 0),
        ]
    )
    out = term.frame(ctx)
    assert out is not None or term.kind in WINDOW_OR_SPLINE_ONLY, term.kind
    if out is not None:
        assert isinstance(out, Residual)
        assert len(term.labels()) == out.g.numel()
        fd_jacobian_check(x, out, x0)
    cp, c, cn = (ca.SX.sym(n, 3) for n in ("com_prev", "com", "com_next"))
    wctx = WindowContext(cp, c, cn, ctx.feet, ctx.corners, 0.01)
    out = term.window(wctx)
    if out is not None:
        assert isinstance(out, Residual)
        assert len(term.labels()) == out.g.numel()
        xw = ca.vertcat(cp, c, cn, feet)
        c0 = np.array([0.02, 0.0, 0.7])
        x0w = np.concatenate([c0 + 1e-4 * rng.standard_normal(3) for _ in range(3)] + [f0])
        fd_jacobian_check(xw, out, x0w, h=1e-7)


@pytest.mark.parametrize("kind", IDS)
def test_spline_and_feet_hooks_match_finite_differences(kind, terms, robot):
    term, rng = terms[kind], np.random.default_rng(1)
    spline = UniformCubicBSpline(0.0, 1.0, 6)
    t = np.linspace(0.0, 1.0, 21)
    c = ca.MX.sym("c", 6, robot.n_joints)
    ctx = SplineContext(c, ca.DM(spline.basis(t)), ca.DM(spline.basis(t, 1)), spline.h)
    out = term.spline(ctx)
    if out is not None:
        assert isinstance(out, Residual)
        fd_jacobian_check(ca.vec(c), out, 0.3 * rng.standard_normal(c.numel()))
    feet = ca.MX.sym("feet", 6)
    out = term.feet(feet)
    if out is not None:
        assert isinstance(out, Residual)
        fd_jacobian_check(feet, out, feet_near(rng))
    box = term.coefficient_bounds(6)
    if box is not None:
        assert box[0].shape == box[1].shape == (6, robot.n_joints)
        assert np.all(box[0] <= box[1])


def test_registry_kinds_weights_and_tolerance_fields():
    kinds = [t.kind for t in TERM_TYPES]
    assert len(set(kinds)) == len(kinds) and all(kinds)
    read = {f for t in TERM_TYPES for f in t.tolerance_fields}
    assert read == set(Tolerances.keys())  # every tolerance is read by a term, and exists
    assert set(default_penalty_weights()) <= set(kinds)


@pytest.mark.parametrize("kind", IDS)
def test_term_reads_its_declared_tolerance_fields(kind, robot):
    cls = {t.kind: t for t in TERM_TYPES}[kind]
    base = cls.from_tolerances(robot, TOL)
    for name in cls.tolerance_fields:
        changed = dataclasses.replace(TOL, **{name: 2 * getattr(TOL, name) + 0.5})
        assert cls.from_tolerances(robot, changed) != base, name


def test_zmp_term_off_for_negative_margin(robot):
    kinds = {t.kind for t in default_terms(robot, Tolerances())}
    assert "zmp_support" not in kinds
    assert "zmp_support" in {t.kind for t in default_terms(robot, TOL)}
    assert len(build_terms(robot, Tolerances())) == len(TERM_TYPES)


def synthetic_samples(robot, n=7, tilt=0.1, height=0.003, slip=0.004):
    """Samples with known sole tilt [rad], height [m], slip [m] of the left foot."""
    t = np.linspace(0.0, 0.6, n)
    r = np.tile(np.eye(3), (n, 1, 1))
    rl = r.copy()
    rl[:, 1, 1] = rl[:, 2, 2] = np.cos(tilt)
    rl[:, 2, 1], rl[:, 1, 2] = np.sin(tilt), -np.sin(tilt)
    pl = np.tile([0.0, 0.12, 0.0], (n, 1))
    pl[:, 2] = height
    pl[:, 0] = np.linspace(0.0, slip, n)
    pr = np.tile([0.0, -0.12, 0.0], (n, 1))
    hull = np.array([[-0.1, -0.16], [0.1, -0.16], [0.1, 0.16], [-0.1, 0.16]])
    com = np.tile([0.03, 0.0, 0.7], (n, 1))
    q = np.tile((robot.q_min + robot.q_max) / 2, (n, 1))
    return Samples(
        robot,
        t,
        {"left": rl, "right": r},
        {"left": pl, "right": pr},
        com,
        [hull] * n,
        np.zeros((n, robot.model.nv)),
        q,
        np.zeros_like(q),
    )


def test_measures_give_known_values_on_a_constructed_trajectory(terms, robot):
    s = synthetic_samples(robot)
    cols = {}
    for term in terms.values():
        m = term.measure(s)
        assert all(v.shape == (len(s.time),) for v in m.values())
        assert not set(m) & set(cols)  # each column owned by one term
        cols.update(m)
    assert np.allclose(cols["foot_tilt_left_rad"], 0.1) and np.allclose(
        cols["foot_tilt_right_rad"], 0
    )
    assert np.allclose(cols["foot_height_left_m"], 0.003)
    assert np.isclose(cols["foot_slip_left_m"][-1], 0.004)
    assert np.allclose(cols["com_margin_m"], 0.07)  # 10 cm front edge - 3 cm
    assert np.allclose(cols["zmp_margin_m"][1:-1], 0.07)  # CoM at rest: ZMP = CoM
    assert np.isnan(cols["zmp_margin_m"][[0, -1]]).all()
    mv = {}
    for term in terms.values():
        mv.update(term.violation(cols))
    assert np.isclose(mv["foot_tilt_rad"], 0.1) and np.isclose(mv["foot_slip_m"], 0.004)
    within = {}
    for term in terms.values():
        within.update(term.within(mv))
    assert not within["foot_tilt_rad"] and not within["foot_height_m"]
    assert within["com_outside_support_m"] and within["joint_limit_rad"]


@pytest.mark.parametrize("kind", ["foot_height", "foot_tilt"])
def test_frame_hook_agrees_with_measure(kind, terms, robot):
    """The symbolic residual at a constructed pose equals the measure (squared for the tilt)."""
    term, s = terms[kind], synthetic_samples(robot, n=3, tilt=0.2, height=0.002)
    ctx = FrameContext(
        soles={side: (ca.DM(s.rotations[side][0]), ca.DM(s.positions[side][0])) for side in SIDES},
        com=ca.DM(s.com[0]),
        feet={"left": (0.0, 0.12, 0.0), "right": (0.0, -0.12, 0.0)},
        corners={side: robot.soles[side].corners() for side in SIDES},
    )
    g = np.array(ca.evalf(term.frame(ctx).g)).ravel()
    m = term.measure(s)
    expect = np.array([m[c][0] for c in m])
    assert np.allclose(g, np.sin(expect) ** 2 if kind == "foot_tilt" else expect)


def test_zmp_undefined_without_support_force_is_nan_and_counted(terms, robot):
    """A CoM falling faster than gravity at one sample: no vertical support force, no ZMP.

    The cart-table formula divides by g + c_z''; the measure reports NaN there and counts it,
    it never turns it into metres (it gave 268 m on jittery results).
    """
    from casretarget.check.evaluation import violation_columns

    zmp = terms["zmp_support"]
    s = synthetic_samples(robot, n=7)
    dt = s.time[1] - s.time[0]
    s.com = s.com.copy()
    s.com[3, 2] += 9.81 * dt**2  # c_z'' = -2 g at sample 3, +g at 2 and 4
    m = zmp.measure(s)["zmp_margin_m"]
    assert np.isnan(m[3]) and np.isfinite(m[[1, 2, 4, 5]]).all()
    mv = zmp.violation({"zmp_margin_m": m})
    assert mv["zmp_undefined_samples"] == 1
    assert np.isfinite(mv["zmp_outside_support_m"])  # from the defined samples only
    assert zmp.within(mv) == {"zmp_outside_support_m": False}  # active term: not within
    off = dataclasses.replace(zmp, margin_m=-1.0)
    assert off.within(mv) == {"zmp_outside_support_m": True}
    cols = violation_columns({"com_min_margin_m": 0.05, **mv})
    assert cols["min_com_margin_m"] == cols["max_com_min_margin_m"] == 0.05  # old name kept
    assert cols["zmp_undefined_samples"] == 1 and "max_zmp_undefined_samples" not in cols
