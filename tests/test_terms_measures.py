"""Each constraint term on hand-made inputs with known answers: numeric measures (a sole tilted,
lifted, slid or yawed by a known amount, a CoM or ZMP at a known distance from a support edge,
torques at a known ratio), violations, ``within`` at and just beyond the tolerance, tolerance
lines, labels, tolerance fields, and the hooks' residual values and bounds.

Fast (numbers and small CasADi expressions; the robot is loaded once).
"""

import dataclasses
import warnings

import casadi as ca
import numpy as np
import pytest

from casretarget.base.errors import ConfigError
from casretarget.config.settings import Tolerances
from casretarget.robots.model import SIDES, contact_free_joints, load_robot
from casretarget.smoothing import constraints as C
from casretarget.smoothing.constraints import (
    EXACT,
    ComInSupport,
    ConstraintTerm,
    FootFixed,
    FootFlat,
    FootOnGround,
    FootStance,
    FrameContext,
    JointLimits,
    JointVelocityLimits,
    LegTorqueLimits,
    Residual,
    Samples,
    SplineContext,
    StaticTorqueLimits,
    WindowContext,
    ZmpInSupport,
    build_terms,
    default_penalty_weights,
    default_terms,
    edge_distances,
    support_margins,
    support_quad,
    term_types,
    worst_abs,
    yaw_of,
)

# Corners of a 0.2 m x 0.06 m sole rectangle, asymmetric about the sole centre on purpose
# (support_quad uses the largest |coordinate|).
CORNERS = np.array([[0.1, 0.03, 0.0], [-0.08, 0.03, 0.0], [-0.08, -0.02, 0.0], [0.06, -0.02, 0.0]])
FEET = {"left": (0.0, 0.1, 0.0), "right": (0.0, -0.1, 0.0)}
# The quad of FEET: right-back, right-front, left-front, left-back.
QUAD = np.array([[-0.1, -0.13], [0.1, -0.13], [0.1, 0.13], [-0.1, 0.13]])


@pytest.fixture(scope="module")
def robot():
    return load_robot("g1")


def num(x) -> np.ndarray:
    """A constant CasADi expression as a flat float array."""
    return np.array(ca.evalf(ca.DM(x) if isinstance(x, (int, float)) else x)).ravel()


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def samples(robot, n=5, **kw) -> Samples:
    """Feet flat at rest side by side, CoM at rest over the middle; ``kw`` overrides."""
    t = kw.pop("time", np.linspace(0.0, 0.4, n))
    n = len(t)
    eye = np.tile(np.eye(3), (n, 1, 1))
    q = np.tile((robot.q_min + robot.q_max) / 2, (n, 1))
    args = dict(
        robot=robot,
        time=t,
        rotations={"left": eye.copy(), "right": eye.copy()},
        positions={
            "left": np.tile([0.0, 0.1, 0.0], (n, 1)),
            "right": np.tile([0.0, -0.1, 0.0], (n, 1)),
        },
        com=np.tile([0.0, 0.0, 0.7], (n, 1)),
        support=[QUAD] * n,
        gravity=np.zeros((n, robot.model.nv)),
        joints=q,
        velocities=np.zeros_like(q),
    )
    args.update(kw)
    return Samples(**args)


def frame_ctx(rot=None, pos=None, com=(0.0, 0.0, 0.7), feet=FEET, torques=None, support=None):
    rot = rot or {s: np.eye(3) for s in SIDES}
    pos = pos or {"left": [0.0, 0.1, 0.0], "right": [0.0, -0.1, 0.0]}
    return FrameContext(
        soles={s: (ca.DM(rot[s]), ca.DM(pos[s])) for s in SIDES},
        com=ca.DM(com),
        feet=feet,
        corners={s: CORNERS for s in SIDES},
        torques=torques or {},
        support_torques=support,
    )


def test_registry_kinds_and_penalty_weights():
    assert list(term_types()) == [
        "joint_limit",
        "joint_velocity",
        "foot_height",
        "foot_tilt",
        "foot_slip",
        "com_support",
        "zmp_support",
        "foot_stance",
        "static_torque",
        "leg_torque",
        "end_velocity",
        "torque",
        "foot_wrench",
    ]
    assert default_penalty_weights() == {
        "joint_velocity": 1e2,
        "foot_height": 1e5,
        "foot_tilt": 1e8,
        "foot_slip": 1e12,
        "com_support": 1e5,
        "zmp_support": 1e5,
        "foot_stance": 1e4,
        "static_torque": 1e-1,
        "leg_torque": 1e-1,
        "end_velocity": 1e2,
        "torque": 1e-1,
        "foot_wrench": 1e-2,
    }
    supported = ["leg_torque", "torque"]
    assert [t.kind for t in C.TERM_TYPES if t.needs_support_torques] == supported
    assert [t.kind for t in C.TERM_TYPES if t.needs_weight_split] == ["foot_wrench"]
    assert [t.kind for t in C.TERM_TYPES if t.lagged] == ["torque", "foot_wrench"]
    assert EXACT == 1e-6


def test_base_term_hooks_are_empty():
    t = ConstraintTerm()
    assert t.active is True
    assert type(ConstraintTerm.from_tolerances(None, Tolerances())) is ConstraintTerm
    assert t.frame(None) is None and t.spline(None) is None and t.window(None) is None
    assert t.feet(None) is None and t.coefficient_bounds(3) is None
    assert t.torque_joints() == [] and t.labels() == [] and t.measure(None) == {}
    assert t.violation({}) == {} and t.within({}) == {} and t.tolerance_lines() == {}
    assert ConstraintTerm.kind == "" and ConstraintTerm.penalty_weight is None
    assert ConstraintTerm.tolerance_fields == () and not ConstraintTerm.needs_support_torques


def test_build_terms_reads_a_mapping_and_default_terms_drop_inactive(robot):
    terms = build_terms(None, {"foot_height_m": 0.004, "zmp_margin_m": 0.03})
    assert [type(t) for t in terms] == list(C.TERM_TYPES)
    by = {t.kind: t for t in terms}
    assert by["foot_height"].tol_m == 0.004 and by["zmp_support"].margin_m == 0.03
    assert by["com_support"].margin_m == 0.02  # default
    with pytest.raises(ConfigError):
        build_terms(None, {"foot_height_mm": 1.0})
    kinds = [t.kind for t in default_terms(robot)]
    off = ("zmp_support", "leg_torque", "torque", "foot_wrench")
    assert kinds == [k for k in term_types() if k not in off]
    switched_on = {"zmp_margin_m": 0.0, "leg_torque_ratio": 0.0, "end_velocity_rad_s": 0.0,
                   "torque_ratio": 0.0, "cop_margin_m": 0.0}  # fmt: skip
    kinds = [t.kind for t in default_terms(robot, switched_on)]
    assert kinds == list(term_types())


def test_worst_abs_and_yaw_of():
    res = {"a": np.array([0.1, -0.5]), "b": np.array([0.3]), "c": np.array([-9.0])}
    assert worst_abs(res, ["a", "b"]) == 0.5 and isinstance(worst_abs(res, ["b"]), float)
    r = np.stack([rot_z(0.3), rot_z(-2.0), rot_z(3.0)])
    assert np.allclose(yaw_of(r), [0.3, -2.0, 3.0])
    assert np.isclose(yaw_of(rot_z(1.0) @ rot_x(0.4)), 1.0)  # roll about the sole x axis


# --- foot height ---------------------------------------------------------------------------


def test_foot_on_ground(robot):
    t = FootOnGround.from_tolerances(None, Tolerances(foot_height_m=0.004))
    assert t == FootOnGround(tol_m=0.004) and FootOnGround().tol_m == 1e-3
    assert t.kind == "foot_height" and t.tolerance_fields == ("foot_height_m",)
    pos = {"left": [0.3, 0.1, 0.002], "right": [0.0, -0.1, -0.005]}
    g, lb, ub = t.frame(frame_ctx(pos=pos))
    assert np.allclose(num(g), [0.002, -0.005])
    assert np.array_equal(lb, [-0.004, -0.004]) and np.array_equal(ub, [0.004, 0.004])
    assert t.labels() == ["foot_height_left", "foot_height_right"]
    s = samples(robot, n=3)
    s.positions["left"][:, 2] = [0.001, -0.003, 0.002]
    m = t.measure(s)
    assert list(m) == ["foot_height_left_m", "foot_height_right_m"]
    assert np.array_equal(m["foot_height_left_m"], [0.001, -0.003, 0.002])
    m["foot_height_right_m"][0] = 1.0  # a copy, not a view of the samples
    assert s.positions["right"][0, 2] == 0.0
    m = t.measure(s)
    assert t.violation(m) == {"foot_height_m": 0.003}
    m["foot_height_right_m"][1] = 0.007
    assert t.violation(m) == {"foot_height_m": 0.007}
    assert t.within({"foot_height_m": 1.05 * 0.004}) == {"foot_height_m": True}
    assert t.within({"foot_height_m": 1.051 * 0.004}) == {"foot_height_m": False}
    assert t.within({"foot_height_m": 0.0045}, slack=1.1) == {"foot_height_m": False}
    assert t.tolerance_lines() == {"foot_height_left_m": 0.004, "foot_height_right_m": 0.004}


# --- foot tilt -----------------------------------------------------------------------------


def test_foot_flat(robot):
    t = FootFlat.from_tolerances(None, Tolerances(foot_tilt_deg=2.0))
    assert np.isclose(t.tol_rad, np.deg2rad(2.0)) and np.isclose(FootFlat().tol_rad, np.pi / 360)
    assert t.kind == "foot_tilt" and t.tolerance_fields == ("foot_tilt_deg",)
    rot = {"left": rot_z(0.7) @ rot_x(0.1), "right": rot_x(-0.25)}
    g, lb, ub = t.frame(frame_ctx(rot=rot))
    assert np.allclose(num(g), np.sin([0.1, 0.25]) ** 2)
    assert np.array_equal(lb, [-np.inf, -np.inf])
    assert np.allclose(ub, np.sin(np.deg2rad(2.0)) ** 2) and ub.shape == (2,)
    assert t.labels() == ["foot_tilt_left", "foot_tilt_right"]
    s = samples(robot, n=4)
    s.rotations["left"] = np.stack([rot_x(a) for a in (0.0, 0.1, -0.3, 0.2)])
    r = np.tile(np.eye(3), (4, 1, 1))
    r[1, 2, 2] = 1.0 + 1e-12  # rounding above 1: 0, not NaN
    r[2, 2, 2] = -1.0 - 1e-12  # upside down: pi
    r[3, 2, 2] = np.cos(0.05)
    s.rotations["right"] = r
    m = t.measure(s)
    assert list(m) == ["foot_tilt_left_rad", "foot_tilt_right_rad"]
    assert np.allclose(m["foot_tilt_left_rad"], [0.0, 0.1, 0.3, 0.2])
    assert np.allclose(m["foot_tilt_right_rad"], [0.0, 0.0, np.pi, 0.05])
    assert t.violation(m) == {"foot_tilt_rad": pytest.approx(np.pi)}
    m["foot_tilt_right_rad"][2] = 0.0
    assert t.violation(m) == {"foot_tilt_rad": pytest.approx(0.3)}
    tol = np.deg2rad(2.0)
    assert t.within({"foot_tilt_rad": 1.05 * tol}) == {"foot_tilt_rad": True}
    assert t.within({"foot_tilt_rad": 1.051 * tol}) == {"foot_tilt_rad": False}
    assert t.within({"foot_tilt_rad": 1.1 * tol}, slack=1.2) == {"foot_tilt_rad": True}
    lines = t.tolerance_lines()
    assert lines == {"foot_tilt_left_rad": tol, "foot_tilt_right_rad": tol}
    assert all(type(v) is float for v in lines.values())


# --- foot slip and yaw ---------------------------------------------------------------------


def test_foot_fixed_frame_hook():
    t = FootFixed.from_tolerances(None, Tolerances(foot_slip_m=0.002, foot_yaw_deg=4.0))
    assert t == FootFixed(tol_m=0.002, tol_yaw_rad=np.deg2rad(4.0))
    assert FootFixed().tol_m == 1e-3 and np.isclose(FootFixed().tol_yaw_rad, np.pi / 360)
    assert t.tolerance_fields == ("foot_slip_m", "foot_yaw_deg") and t.kind == "foot_slip"
    # left sole 3 mm / 4 mm off its pose (5 mm) and yawed 0.3 rad more; right sole on it
    rot = {"left": rot_z(0.5) @ rot_x(0.0), "right": rot_z(-0.1)}
    pos = {"left": [0.103, 0.196, 0.01], "right": [-0.02, -0.1, 0.0]}
    feet = {"left": (0.1, 0.2, 0.2), "right": (-0.02, -0.1, -0.1)}
    g, lb, ub = t.frame(frame_ctx(rot=rot, pos=pos, feet=feet))
    assert np.allclose(num(g), [0.005**2, np.sin(0.3), 0.0, 0.0])
    y = np.sin(np.deg2rad(2.0))
    assert np.allclose(ub, [(0.49 * 0.002) ** 2, y, (0.49 * 0.002) ** 2, y])
    assert np.array_equal(lb[[0, 2]], [-np.inf, -np.inf]) and np.allclose(lb[[1, 3]], -y)
    g, _, _ = t.frame(frame_ctx(rot={"left": rot_z(0.1), "right": rot_z(-0.5)}, feet=feet))
    assert np.allclose(num(g)[[1, 3]], [np.sin(-0.1), np.sin(-0.4)])
    assert t.labels() == ["foot_slip_left", "foot_yaw_left", "foot_slip_right", "foot_yaw_right"]


def test_foot_fixed_measure(robot):
    t = FootFixed(tol_m=0.002, tol_yaw_rad=0.05)
    s = samples(robot, n=3)
    s.positions["left"] = np.array([[0.1, 0.2, 0.0], [0.103, 0.204, 0.5], [0.1, 0.199, -0.3]])
    s.rotations["left"] = np.stack([rot_z(a) for a in (np.pi - 0.1, -np.pi + 0.1, np.pi - 0.4)])
    s.rotations["right"] = np.stack([rot_z(a) @ rot_x(0.2) for a in (0.2, 0.25, 0.1)])
    m = t.measure(s)
    assert list(m) == ["foot_slip_left_m", "foot_yaw_left_rad", "foot_slip_right_m"] + [
        "foot_yaw_right_rad"
    ]
    assert np.allclose(m["foot_slip_left_m"], [0.0, 0.005, 0.001])  # height ignored
    assert np.allclose(m["foot_yaw_left_rad"], [0.0, 0.2, -0.3])  # wrapped across +-pi
    assert np.allclose(m["foot_slip_right_m"], 0.0)
    assert np.allclose(m["foot_yaw_right_rad"], [0.0, 0.05, -0.1])
    mv = t.violation(m)
    assert mv == {"foot_slip_m": pytest.approx(0.005), "foot_yaw_rad": pytest.approx(0.3)}
    m["foot_slip_left_m"][1] = 0.0
    m["foot_slip_right_m"][2] = 0.0015
    assert t.violation(m)["foot_slip_m"] == pytest.approx(0.0015)
    assert t.within({"foot_slip_m": 1.05 * 0.002, "foot_yaw_rad": 9.0}) == {"foot_slip_m": True}
    assert t.within({"foot_slip_m": 1.051 * 0.002}) == {"foot_slip_m": False}
    assert t.within({"foot_slip_m": 0.0023}, slack=1.2) == {"foot_slip_m": True}
    lines = t.tolerance_lines()
    assert lines == {
        "foot_slip_left_m": 0.002,
        "foot_yaw_left_rad": 0.05,
        "foot_slip_right_m": 0.002,
        "foot_yaw_right_rad": 0.05,
    }
    assert type(FootFixed(tol_yaw_rad=np.float64(0.05)).tolerance_lines()["foot_yaw_left_rad"]) is (
        float
    )


# --- support polygon -----------------------------------------------------------------------


def test_support_quad_corners():
    quad = np.array([num(p) for p in support_quad(FEET, {s: CORNERS for s in SIDES})])
    assert np.allclose(quad, QUAD)
    feet = {"left": (0.0, 0.1, np.pi / 2), "right": (0.05, -0.1, -np.pi / 2)}
    quad = np.array([num(p) for p in support_quad(feet, {s: CORNERS for s in SIDES})])
    # left turned +90 deg: front (0.1, 0.03) -> (-0.03, 0.1); right turned -90 deg:
    # front (0.1, -0.03) -> (-0.03, -0.1), back (-0.1, -0.03) -> (-0.03, 0.1)
    expect = [[0.05 - 0.03, -0.1 + 0.1], [0.05 - 0.03, -0.1 - 0.1], [-0.03, 0.2], [-0.03, 0.0]]
    assert np.allclose(quad, expect)


def test_edge_distances_and_support_margins():
    rect = [ca.DM([0.0, 0.0]), ca.DM([2.0, 0.0]), ca.DM([2.0, 1.0]), ca.DM([0.0, 1.0])]
    d = num(edge_distances(ca.DM([0.5, 0.3]), rect))
    assert np.allclose(d, [0.3, 1.5, 0.7, 0.5])
    d = num(edge_distances(ca.DM([3.0, -1.0]), rect))
    assert np.allclose(d, [-1.0, -1.0, 2.0, 3.0])
    tri = [ca.DM([0.0, 0.0]), ca.DM([1.0, 0.0]), ca.DM([0.0, 1.0])]
    assert np.allclose(num(edge_distances(ca.DM([0.1, 0.2]), tri)), [0.2, 0.7 / np.sqrt(2), 0.1])
    pts = np.array([[0.0, 0.0], [0.08, 0.0], [0.0, 0.2], [0.3, 0.13]])
    assert np.allclose(support_margins(pts, [QUAD] * 4), [0.1, 0.02, -0.07, -0.2])
    with pytest.raises(ValueError):
        support_margins(pts, [QUAD] * 3)


# --- CoM -----------------------------------------------------------------------------------


def test_com_in_support(robot):
    t = ComInSupport.from_tolerances(None, Tolerances(com_margin_m=0.035))
    assert t == ComInSupport(margin_m=0.035) and ComInSupport().margin_m == 0.02
    assert t.kind == "com_support" and t.tolerance_fields == ("com_margin_m",)
    g, lb, ub = t.frame(frame_ctx(com=(0.03, -0.05, 0.9)))
    assert np.allclose(num(g), [0.08, 0.07, 0.18, 0.13])  # right, front, left, back
    assert np.array_equal(lb, [0.035] * 4) and np.array_equal(ub, [np.inf] * 4)
    assert t.labels() == ["com_margin_right", "com_margin_front", "com_margin_left"] + [
        "com_margin_back"
    ]
    s = samples(robot, n=3, com=np.array([[0.02, 0.0, 0.7], [0.12, 0.0, 0.7], [0.0, 0.1, 0.3]]))
    m = t.measure(s)
    assert list(m) == ["com_margin_m"] and np.allclose(m["com_margin_m"], [0.08, -0.02, 0.03])
    assert t.violation(m) == {
        "com_outside_support_m": pytest.approx(0.02),
        "com_min_margin_m": pytest.approx(-0.02),
    }
    mv = t.violation({"com_margin_m": np.array([0.05, 0.01])})
    assert mv == {"com_outside_support_m": 0.0, "com_min_margin_m": 0.01}
    assert t.within({"com_outside_support_m": EXACT}) == {"com_outside_support_m": True}
    assert t.within({"com_outside_support_m": 1.01 * EXACT}) == {"com_outside_support_m": False}
    assert t.tolerance_lines() == {"com_margin_m": 0.035}


# --- ZMP -----------------------------------------------------------------------------------


def test_zmp_window_hook():
    t = ZmpInSupport.from_tolerances(None, Tolerances(zmp_margin_m=0.015))
    assert t == ZmpInSupport(margin_m=0.015) and t.gravity == 9.81 and t.min_support_ratio == 0.1
    assert ZmpInSupport().margin_m == 0.01 and t.tolerance_fields == ("zmp_margin_m",)
    assert t.kind == "zmp_support" and t.frame(frame_ctx()) is None
    dt = 0.1
    # a_x = 1 m/s^2, a_y = -0.5, a_z = 0.19: ZMP = CoM - 0.5 * a_xy / 10 at z = 0.5 m
    c = np.array([0.01, 0.02, 0.5])
    prev = c - np.array([0.0, 0.0, 0.0])
    nxt = c + np.array([1.0, -0.5, 0.19]) * dt**2
    ctx = WindowContext(ca.DM(prev), ca.DM(c), ca.DM(nxt), FEET, {s: CORNERS for s in SIDES}, dt)
    g, lb, ub = t.window(ctx)
    zmp = c[:2] - 0.5 * np.array([1.0, -0.5]) / 10.0
    assert np.allclose(zmp, [-0.04, 0.045])
    assert np.allclose(num(g), [0.13 + 0.045, 0.1 + 0.04, 0.13 - 0.045, 0.1 - 0.04])
    assert np.array_equal(lb, [0.015] * 4) and np.array_equal(ub, [np.inf] * 4)
    assert t.labels() == ["zmp_margin_right", "zmp_margin_front", "zmp_margin_left"] + [
        "zmp_margin_back"
    ]
    assert ZmpInSupport(margin_m=0.0).active and not ZmpInSupport(margin_m=-0.01).active


def test_zmp_measure_known_accelerations(robot):
    t = ZmpInSupport(margin_m=0.0)
    time = np.array([0.0, 0.1, 0.3, 0.4, 0.6])
    com = np.tile([0.0, 0.0, 0.5], (5, 1))
    # sample 1: x'' = (0 - 2 * 0.02 + 0) / (0.2 * 0.1) = -2 m/s^2 -> ZMP x = 0.5 * 2 / 9.81
    com[1, 0] = 0.02
    # sample 3: z'' = -0.85 g (support 0.15 g, defined), y'' = 0.3
    dz = 0.85 * 9.81 * 0.1 * 0.2 / 2  # raised at one sample: accelerating downwards
    com[3, 2] += dz
    com[3, 1] = -0.3 * 0.02 / 2
    s = samples(robot, time=time, com=com)
    m = t.measure(s)["zmp_margin_m"]
    assert np.isnan(m[[0, 4]]).all() and np.isfinite(m[1:4]).all()
    zx = 0.02 + 0.5 * 2.0 / 9.81
    assert np.isclose(m[1], 0.1 - zx)
    zy = com[3, 1] - com[3, 2] * 0.3 / (0.15 * 9.81)
    assert np.isclose(zy, -0.122, atol=1e-3) and np.isclose(m[3], 0.13 + zy)
    # sample 2, between a 0.2 s and a 0.1 s step: a = (c_3 - 2 c_2 + c_1) / (0.1 * 0.2)
    a2 = (com[3] - 2 * com[2] + com[1]) / 0.02
    assert np.allclose(a2, [1.0, -0.15, 0.85 * 9.81 / 2])
    z2 = -0.5 * a2[:2] / (a2[2] + 9.81)
    assert np.isclose(m[2], 0.1 + z2[0])  # nearest edge: the back one
    com[3, 2] = 0.5 + 0.95 * 9.81 * 0.1 * 0.2 / 2  # support 0.05 g: undefined
    m = t.measure(samples(robot, time=time, com=com))["zmp_margin_m"]
    assert np.isnan(m[3]) and np.isfinite(m[1:3]).all()
    for n in (1, 2):
        short = t.measure(samples(robot, n=n))["zmp_margin_m"]
        assert short.shape == (n,) and np.isnan(short).all()
    three = t.measure(samples(robot, n=3))["zmp_margin_m"]
    assert np.isnan(three[[0, 2]]).all() and np.isclose(three[1], 0.1)
    heavy = dataclasses.replace(t, gravity=2 * 9.81)
    m = heavy.measure(samples(robot, time=time, com=com))["zmp_margin_m"]
    assert np.isfinite(m[3])  # support 1.05 g of 2 g: defined
    fussy = dataclasses.replace(t, min_support_ratio=0.2)
    com[3, 2] = 0.5 + dz
    assert np.isnan(fussy.measure(samples(robot, time=time, com=com))["zmp_margin_m"][3])


def test_zmp_undefined_exactly_at_the_support_threshold(robot):
    """Vertical support force exactly ``min_support_ratio`` of the weight: not enough."""
    t = ZmpInSupport(margin_m=0.0, gravity=10.0, min_support_ratio=0.5)
    com = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.625], [0.0, 0.0, 1.0]])  # c_z'' = -5 exactly
    m = t.measure(samples(robot, time=np.array([0.0, 0.5, 1.0]), com=com))["zmp_margin_m"]
    assert np.isnan(m).all()
    com[1, 2] = 1.62  # c_z'' = -4.96: defined
    m = t.measure(samples(robot, time=np.array([0.0, 0.5, 1.0]), com=com))["zmp_margin_m"]
    assert np.isclose(m[1], 0.1)


def test_violations_read_null_entries_as_nan():
    """Residual columns with null (None) entries, as a NaN comes back from JSON."""
    zmp = ZmpInSupport().violation({"zmp_margin_m": [None, 0.05, None, -0.01, None]})
    assert zmp == {
        "zmp_outside_support_m": 0.01,
        "zmp_min_margin_m": -0.01,
        "zmp_undefined_samples": 1,
    }
    leg = LegTorqueLimits().violation({"leg_torque_ratio": [None, 0.3, None]})
    assert leg == {"leg_torque_ratio": 0.3}
    assert LegTorqueLimits().violation({"leg_torque_ratio": [None]}) == {"leg_torque_ratio": None}


def test_zmp_violation_and_within():
    t = ZmpInSupport(margin_m=0.02)
    nan = np.nan
    mv = t.violation({"zmp_margin_m": np.array([nan, 0.05, -0.03, 0.01, nan])})
    assert mv == {
        "zmp_outside_support_m": 0.03,
        "zmp_min_margin_m": -0.03,
        "zmp_undefined_samples": 0,
    }
    mv = t.violation({"zmp_margin_m": np.array([nan, 0.05, nan, 0.01, nan])})
    assert mv == {
        "zmp_outside_support_m": 0.0,
        "zmp_min_margin_m": 0.01,
        "zmp_undefined_samples": 1,
    }
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no all-NaN warning from nanmin
        mv = t.violation({"zmp_margin_m": [nan, nan, nan, nan]})
    assert mv == {
        "zmp_outside_support_m": 0.0,
        "zmp_min_margin_m": None,
        "zmp_undefined_samples": 2,
    }
    assert t.within({"zmp_outside_support_m": EXACT}) == {"zmp_outside_support_m": True}
    assert t.within({"zmp_outside_support_m": 1.01 * EXACT}) == {"zmp_outside_support_m": False}
    ok = {"zmp_outside_support_m": 0.0, "zmp_undefined_samples": 0}
    assert t.within(ok) == {"zmp_outside_support_m": True}
    assert t.within(ok | {"zmp_undefined_samples": 1}) == {"zmp_outside_support_m": False}
    off = ZmpInSupport(margin_m=-0.5)
    assert off.within({"zmp_outside_support_m": 1.0}) == {"zmp_outside_support_m": True}
    assert t.tolerance_lines() == {"zmp_margin_m": 0.02}
    assert off.tolerance_lines() == {"zmp_margin_m": 0.0}


# --- torques -------------------------------------------------------------------------------


def test_static_torque_limits_terms_and_hook(robot):
    t = StaticTorqueLimits.from_tolerances(None, Tolerances(static_torque_ratio=0.6))
    assert t == StaticTorqueLimits(joints=[], limits=[], ratio=0.6)
    assert StaticTorqueLimits().ratio == 0.8 and t.frame(frame_ctx()) is None
    assert t.torque_joints() == [] and t.labels() == []
    assert t.kind == "static_torque" and t.tolerance_fields == ("static_torque_ratio",)
    t = StaticTorqueLimits.from_tolerances(robot, Tolerances(static_torque_ratio=0.6))
    free = contact_free_joints(robot)
    assert t.joints == free and t.ratio == 0.6
    assert np.array_equal(t.limits, [robot.effort_max[robot.joint_index(j)] for j in free])
    assert t.torque_joints() == free and t.torque_joints() is not t.joints
    assert t.labels() == [f"static_torque_{j}" for j in free]
    small = StaticTorqueLimits(joints=["a", "b"], limits=[10.0, 50.0], ratio=0.5)
    g, lb, ub = small.frame(frame_ctx(torques={"b": ca.DM(3.0), "a": ca.DM(-2.0)}))
    assert np.allclose(num(g), [-2.0, 3.0])
    assert np.array_equal(lb, [-5.0, -25.0]) and np.array_equal(ub, [5.0, 25.0])


def test_static_torque_limits_measure(robot, monkeypatch):
    t = StaticTorqueLimits(ratio=0.6)
    model = robot.model
    free = contact_free_joints(robot)
    iv = [model.joints[model.getJointId(j)].idx_v for j in free]
    lim = robot.effort_max[[v - 6 for v in iv]]
    grav = np.zeros((3, model.nv))
    grav[:, :6] = 1e4  # the floating base never counts
    grav[0, iv[0]] = -0.5 * lim[0]
    grav[1, iv[-1]] = 0.25 * lim[-1]
    grav[1, iv[0]] = 0.2 * lim[0]
    legs = [i for i in range(6, model.nv) if i not in iv]
    grav[2, legs] = 1e3  # leg joints carry the robot: not this term
    s = samples(robot, n=3, gravity=grav)
    m = t.measure(s)
    assert list(m) == ["static_torque_ratio"]
    assert np.allclose(m["static_torque_ratio"], [0.5, 0.25, 0.0])
    assert t.violation(m) == {"static_torque_ratio": 0.5}
    assert t.within({"static_torque_ratio": 1.01 * 0.6}) == {"static_torque_ratio": True}
    assert t.within({"static_torque_ratio": 1.011 * 0.6}) == {"static_torque_ratio": False}
    # 1 %, not ``slack``: exact kinematics
    assert t.within({"static_torque_ratio": 0.61}, slack=2.0) == {"static_torque_ratio": False}
    assert t.tolerance_lines() == {"static_torque_ratio": 0.6}
    monkeypatch.setattr(C, "contact_free_joints", lambda r: [])
    m = t.measure(s)["static_torque_ratio"]
    assert np.array_equal(m, [0.0, 0.0, 0.0])


def test_leg_torque_limits_terms_and_hook(robot):
    t = LegTorqueLimits.from_tolerances(None, Tolerances(leg_torque_ratio=0.7))
    assert t == LegTorqueLimits(ratio=0.7) and t.joints == [] and not t.active
    assert LegTorqueLimits().ratio == -1.0 and t.tolerance_fields == ("leg_torque_ratio",)
    assert t.kind == "leg_torque" and LegTorqueLimits.needs_support_torques
    t = LegTorqueLimits.from_tolerances(robot, Tolerances(leg_torque_ratio=0.7))
    free = set(contact_free_joints(robot))
    legs = [j for j in robot.joint_names if j not in free]
    assert t.joints == legs and t.indices == [robot.joint_index(j) for j in legs]
    assert t.limits == [robot.effort_max[i] for i in t.indices] and t.ratio == 0.7
    assert t.labels() == [f"leg_torque_{j}" for j in legs]
    assert t.active and dataclasses.replace(t, ratio=0.0).active
    assert not dataclasses.replace(t, ratio=-0.01).active
    small = LegTorqueLimits(joints=["a", "b"], indices=[2, 0], limits=[10.0, 40.0], ratio=0.5)
    sup = ca.DM([1.0, 2.0, 3.0])
    g, lb, ub = small.frame(frame_ctx(support=sup))
    assert np.allclose(num(g), [3.0, 1.0])
    assert np.array_equal(lb, [-5.0, -20.0]) and np.array_equal(ub, [5.0, 20.0])
    assert small.frame(frame_ctx()) is None  # no support torques built
    assert dataclasses.replace(small, ratio=-1.0).frame(frame_ctx(support=sup)) is None
    assert dataclasses.replace(small, joints=[]).frame(frame_ctx(support=sup)) is None


def test_leg_torque_limits_measure(robot):
    t = LegTorqueLimits(joints=["a", "b", "c"], indices=[3, 1, 0], limits=[10.0, 20.0, 0.0])
    t.ratio = 0.5
    tau = np.array([[1e3, 4.0, 9.0, -2.0], [1e3, -10.0, 9.0, 1.0], [0.0, 0.0, 9.0, 0.0]])
    s = samples(robot, n=3, support_torques=tau)
    m = t.measure(s)
    assert list(m) == ["leg_torque_ratio"]
    assert np.allclose(m["leg_torque_ratio"], [0.2, 0.5, 0.0])  # limit 0: not bounded
    small = dataclasses.replace(t, limits=[10.0, 0.5, 0.0])
    assert np.allclose(small.measure(s)["leg_torque_ratio"], [8.0, 20.0, 0.0])
    m = t.measure(samples(robot, n=3))
    assert m["leg_torque_ratio"].shape == (3,) and np.isnan(m["leg_torque_ratio"]).all()
    m = dataclasses.replace(t, indices=[]).measure(s)
    assert np.isnan(m["leg_torque_ratio"]).all()
    assert t.violation({"leg_torque_ratio": [0.2, np.nan, 0.4]}) == {"leg_torque_ratio": 0.4}
    assert t.violation({"leg_torque_ratio": [np.nan, np.nan]}) == {"leg_torque_ratio": None}
    assert t.within({"leg_torque_ratio": 1.01 * 0.5}) == {"leg_torque_ratio": True}
    assert t.within({"leg_torque_ratio": 1.011 * 0.5}) == {"leg_torque_ratio": False}
    assert t.within({"leg_torque_ratio": 0.51}, slack=2.0) == {"leg_torque_ratio": False}
    assert t.within({"leg_torque_ratio": None}) == {"leg_torque_ratio": False}
    assert t.within({}) == {"leg_torque_ratio": False}
    off = dataclasses.replace(t, ratio=-1.0)
    assert off.within({"leg_torque_ratio": 9.0}) == {"leg_torque_ratio": True}
    assert off.within({}) == {"leg_torque_ratio": True}
    assert t.tolerance_lines() == {"leg_torque_ratio": 0.5} and off.tolerance_lines() == {}


# --- stance, joint limits, joint velocities ------------------------------------------------


def test_foot_stance_feet_hook():
    t = FootStance.from_tolerances(None, Tolerances(stance_offset_m=0.03, toe_out_deg=10.0))
    assert t == FootStance(max_offset_m=0.03, max_toe_out_rad=np.deg2rad(10.0))
    d = FootStance()
    assert (d.max_offset_m, d.min_width_m) == (0.02, 0.1)
    assert np.isclose(d.max_toe_out_rad, np.deg2rad(20.0))
    assert t.tolerance_fields == ("stance_offset_m", "toe_out_deg") and t.kind == "foot_stance"
    feet = ca.MX.sym("feet", 6)
    g, lb, ub = t.feet(feet)
    f = ca.Function("f", [feet], [g])
    assert np.allclose(num(f([0.01, 0.1, 0.1, -0.01, -0.12, -0.1])), [0.02, 0.22, 0.2])
    # heading +90 deg: fore-aft is +y, lateral is -x
    h = np.pi / 2
    assert np.allclose(num(f([0.2, 0.05, h + 0.1, 0.0, 0.0, h - 0.1])), [0.05, -0.2, 0.2])
    # heading 30 deg, left foot 0.2 m to the left of the right one along it
    a = np.deg2rad(30.0)
    x = [-0.2 * np.sin(a), 0.2 * np.cos(a), a, 0.0, 0.0, a]
    assert np.allclose(num(f(x)), [0.0, 0.2, 0.0])
    t2 = np.deg2rad(10.0) * 2
    assert np.allclose(lb, [-0.03, 0.1, -t2]) and np.allclose(ub, [0.03, np.inf, t2])
    assert t.frame(frame_ctx()) is None and t.labels() == []


def test_joint_limits(robot):
    t = JointLimits.from_tolerances(robot, Tolerances())
    assert t.kind == "joint_limit" and t.penalty_weight is None and t.tolerance_fields == ()
    lo, hi = t.coefficient_bounds(3)
    assert np.array_equal(lo, np.tile(robot.q_min, (3, 1)))
    assert np.array_equal(hi, np.tile(robot.q_max, (3, 1)))
    msg = "joint limits: built without a robot, no q_min/q_max"
    for bad in (JointLimits.from_tolerances(None, Tolerances()), JointLimits(q_min=robot.q_min)):
        with pytest.raises(ConfigError, match=f"^{msg}$"):
            bad.coefficient_bounds(3)
    with pytest.raises(ConfigError, match=f"^{msg}$"):
        JointLimits(q_max=robot.q_max).bounds(2)
    s = samples(robot, n=3)
    q = s.joints
    q[0, 4] = robot.q_min[4] + 0.01
    q[1, 7] = robot.q_max[7] + 0.03
    q[2, 2] = robot.q_max[2] - 0.2  # every other joint in the middle, >= 0.26 rad inside
    m = t.measure(s)
    assert list(m) == ["joint_limit_margin_rad"]
    assert np.allclose(m["joint_limit_margin_rad"], [0.01, -0.03, 0.2])
    assert t.violation(m) == {"joint_limit_rad": pytest.approx(0.03)}
    assert t.violation({"joint_limit_margin_rad": np.array([0.2, 0.1])}) == {"joint_limit_rad": 0.0}
    assert t.within({"joint_limit_rad": EXACT}) == {"joint_limit_rad": True}
    assert t.within({"joint_limit_rad": 1.01 * EXACT}) == {"joint_limit_rad": False}
    assert t.tolerance_lines() == {"joint_limit_margin_rad": 0.0}


def test_joint_velocity_limits_spline_hook():
    with pytest.raises(ConfigError) as e:
        JointVelocityLimits(on="knots")
    assert str(e.value) == "unknown joint velocity mode 'knots' (valid: coefficients, samples)"
    t = JointVelocityLimits.from_tolerances(None, Tolerances(velocity_scale=0.5))
    assert t == JointVelocityLimits(v_max=None, scale=0.5) and t.on == "coefficients"
    assert t.kind == "joint_velocity" and t.tolerance_fields == ("velocity_scale",)
    t = JointVelocityLimits(v_max=np.array([2.0, 4.0]), scale=0.5)
    c = ca.MX.sym("c", 3, 2)
    coef = np.array([[0.0, 1.0], [0.1, 0.7], [0.4, 0.7]])
    basis = ca.DM(np.eye(3))
    dbasis = ca.DM([[1.0, -1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]])
    g, lb, ub = t.spline(SplineContext(c, basis, dbasis, 0.5))
    val = num(ca.Function("g", [c], [g])(coef))
    assert np.allclose(val, [0.2, 0.6, -0.6, 0.0])  # (c_i - c_{i-1}) / h, joint-major
    assert np.array_equal(ub, [1.0, 1.0, 2.0, 2.0]) and np.array_equal(lb, -ub)
    ts = dataclasses.replace(t, on="samples")
    g, lb, ub = ts.spline(SplineContext(c, basis, dbasis, 0.5))
    val = num(ca.Function("g", [c], [g])(coef))
    assert np.allclose(val, np.concatenate([np.array(dbasis) @ coef[:, 0], [0.3, 1.4, 0.7, 2.4]]))
    assert np.array_equal(ub, [1.0] * 4 + [2.0] * 4) and np.array_equal(lb, -ub)
    assert JointVelocityLimits(v_max=np.array([2.0])).scale == 1.0


def test_joint_velocity_limits_measure(robot):
    t = JointVelocityLimits.from_tolerances(robot, Tolerances(velocity_scale=0.5))
    assert np.array_equal(t.v_max, robot.v_max)
    s = samples(robot, n=3)
    v = s.velocities
    v[0, 3] = robot.v_max[3] - 0.5  # scale 0.5 does not count: the robot's own limit
    v[1, 5] = -(robot.v_max[5] + 0.25)
    v[2] = robot.v_max - 2.0
    v[2, 1] = -(robot.v_max[1] - 1.5)
    m = t.measure(s)
    assert list(m) == ["joint_velocity_margin_rad_s"]
    assert np.allclose(m["joint_velocity_margin_rad_s"], [0.5, -0.25, 1.5])
    assert t.violation(m) == {"joint_velocity_rad_s": pytest.approx(0.25)}
    ok = t.violation({"joint_velocity_margin_rad_s": np.array([1.0, 0.5])})
    assert ok == {"joint_velocity_rad_s": 0.0}
    assert t.within({"joint_velocity_rad_s": EXACT}) == {"joint_velocity_rad_s": True}
    assert t.within({"joint_velocity_rad_s": 1.01 * EXACT}) == {"joint_velocity_rad_s": False}
    assert t.tolerance_lines() == {"joint_velocity_margin_rad_s": 0.0}


def test_residual_is_a_named_triple():
    r = Residual(ca.DM([1.0]), np.zeros(1), np.ones(1))
    g, lb, ub = r
    assert r._fields == ("g", "lb", "ub") and lb is r.lb and ub is r.ub
