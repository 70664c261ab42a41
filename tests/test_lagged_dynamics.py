"""Whole-body dynamic torques and per-sole wrenches by lagged rounds (issue: dynamic feasibility).

The rows of :class:`TorqueLimits` (quasi-static torques) and :class:`FootWrench` (the CoM's
weight split between the soles) are models; the lagged rounds (:mod:`casretarget.check.lagged`)
shift their bounds by the exact whole-body inverse dynamics minus the model at the previous
solution. Checked here: the model rows equal the numeric quasi-static ones, the exact rows are
the inverse dynamics (Pinocchio's RNEA), the rows' signs mean what the measure says, a fast
sway that static balance accepts is rejected per sole, and a solve whose first answer is
dynamically outside ends within after its rounds.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_feedforward import sway

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.check.evaluation import sample_trajectory
from casretarget.check.feedforward import plan_feedforward
from casretarget.config.problem import problem_from_dict
from casretarget.config.settings import Tolerances
from casretarget.pipeline import planned_columns, prepare_input, report_dict, smooth
from casretarget.robots.model import SIDES, load_robot
from casretarget.smoothing.constraints import (
    ComInSupport,
    TorqueLimits,
    default_terms,
    yaw_of,
)
from casretarget.smoothing.nlp import frame_function, pose_to_base
from casretarget.smoothing.solvers import solve

TOL = Tolerances(torque_ratio=0.9, cop_margin_m=0.01)


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


@pytest.fixture(scope="module")
def fast(g1):
    tr = sway(g1, amplitude=0.2, period=0.4)
    return tr, sample_trajectory(g1, tr)


def _terms(robot, tol=TOL) -> dict:
    return {t.kind: t for t in default_terms(robot, tol)}


def test_exact_rows_are_the_inverse_dynamics(g1, fast):
    tr, s = fast
    plan = plan_feedforward(g1, tr)
    terms = _terms(g1)
    np.testing.assert_allclose(terms["torque"].exact_rows(s), plan.torques, atol=1e-8)
    foot = terms["foot_wrench"]
    np.testing.assert_allclose(foot.exact_rows(s), foot._rows(s, plan.wrenches), atol=1e-8)
    np.testing.assert_allclose(s.wrenches, plan.wrenches, atol=1e-8)


def test_model_rows_are_the_quasi_static_rows(g1, fast):
    """The NLP's frame rows of both terms equal the numeric quasi-static ones: the torques
    (SX whole-body statics) and the sole rows (the CoM's weight split between the foot poses,
    :func:`weight_split`, exact where the foot poses are the soles' own)."""
    tr, s = fast
    terms = _terms(g1)
    fn, _ = frame_function(g1, [terms["torque"], terms["foot_wrench"]])
    base = pose_to_base(tr.base_pos, tr.base_quat)
    static = terms["foot_wrench"]._rows(s, s.static_wrenches)
    for k in (0, 17, 60):
        f = np.r_[[np.r_[s.positions[x][k, :2], yaw_of(s.rotations[x][k])] for x in SIDES]]
        assert np.abs(s.positions["left"][k, 2]) < 1e-9  # the sway keeps the soles down
        g = np.array(fn(base[k], tr.joints[k], f.ravel())[0]).ravel()
        np.testing.assert_allclose(g[: g1.n_joints], s.support_torques[k], atol=1e-6)
        np.testing.assert_allclose(g[g1.n_joints :], static[k], atol=1e-6)


def test_wrench_rows_hold_exactly_when_the_measure_says_so(g1):
    """Random sole wrenches: the CoP rows within bounds iff the CoP margin >= the margin, the
    friction rows iff each tangential component <= mu / sqrt(2) f_z."""
    rng, term = np.random.default_rng(3), _terms(g1)["foot_wrench"]
    n = 400
    s = sample_trajectory(g1, sway(g1, amplitude=0.0, period=1.0, n=n))
    wrench = np.zeros((n, 2, 6))
    wrench[:, :, 2] = rng.uniform(20, 300, (n, 2))
    wrench[:, :, :2] = rng.normal(0, 0.5, (n, 2, 2)) * wrench[:, :, 2:3]
    wrench[:, :, 3:5] = rng.normal(0, 0.05, (n, 2, 2)) * wrench[:, :, 2:3]
    s.wrenches = wrench
    rows = term._rows(s, wrench)
    lo, hi = (b.reshape(2, 9)[0] for b in term._bounds())
    lo[0] = 0.0  # the load row tested apart
    inside = (rows.reshape(n, 2, 9) >= lo - 1e-9) & (rows.reshape(n, 2, 9) <= hi + 1e-9)
    m = term.measure(s)
    for i, side in enumerate(SIDES):
        assert (inside[:, i, 5:].all(1) == (m[f"foot_cop_margin_{side}_m"] >= 0.01 - 1e-12)).all()
        local = np.einsum("nji,nj->ni", s.rotations[side], wrench[:, i, :3])
        fric = (np.abs(local[:, :2]) <= term.friction / np.sqrt(2) * local[:, 2:3]).all(1)
        assert (inside[:, i, 1:5].all(1) == fric).all()
    assert 0.1 < inside[:, :, 5:].all(2).mean() < 0.9  # both outcomes were drawn


def test_fast_sway_is_rejected_per_sole_and_accepted_statically(g1, fast):
    _, s = fast
    slow = sample_trajectory(g1, sway(g1, amplitude=0.2, period=2.0))
    foot, com = _terms(g1)["foot_wrench"], ComInSupport(margin_m=0.02)

    def accepts(term, samples):
        return all(term.within(term.violation(term.measure(samples))).values())

    assert accepts(com, s) and not accepts(foot, s)
    assert accepts(com, slow) and accepts(foot, slow)
    assert foot.violation(foot.measure(s))["foot_cop_min_margin_m"] < 0.0  # off the sole


def test_torque_measure_reads_every_joint_and_the_report_checks_it(g1, fast):
    tr, s = fast
    ratio = TorqueLimits.from_tolerances(g1, TOL).measure(s)["torque_ratio"]
    lim = g1.effort_max
    np.testing.assert_allclose(ratio, np.max(np.abs(s.dynamic_torques) / lim, axis=1))
    planned = planned_columns(plan_feedforward(g1, tr), g1)["planned_torque_ratio"]
    np.testing.assert_allclose(ratio, planned, atol=1e-9)  # residuals.csv's two columns agree
    # the report's check has no robot: the ratio alone decides (also for the leg torques)
    off = TorqueLimits.from_tolerances(None, TOL)
    assert off.within({"torque_ratio": 0.95}) == {"torque_ratio": False}
    assert off.within({"torque_ratio": 0.5}) == {"torque_ratio": True}


FAST = {
    "name": "fast_squat",
    "robot": "g1",
    "input": {"synthetic": {"kind": "squat", "duration_s": 1.2, "depth_deg": 70.0},
              "joint_map": "g1_opensim"},
    "dt": 0.02,
    "n_basis": 10,
    "solver": {"name": "interior-point", "options": {"compile": "no"}},
}  # fmt: skip


@pytest.mark.parametrize("solver", ["interior-point", "ipopt"])
def test_rounds_bring_a_fast_squat_within_its_dynamic_torque_limit(solver):
    """A torque ratio that the quasi-static solve meets but its inverse dynamics do not: the
    rounds shift the rows by the lag until the exact measure is within (measured on the way:
    without the term 0.404, limit 0.392; interior point 46 iterations, then one round of 15:
    0.386; Ipopt 76 + 21: 0.385)."""
    base = problem_from_dict(FAST)
    free = smooth(base, solver)
    ratio = 0.97 * free.max_violation["torque_ratio"]
    statics = max(free.max_violation["leg_torque_ratio"], free.max_violation["static_torque_ratio"])
    assert statics < ratio  # the quasi-static rows leave room
    raw = {**FAST, "tolerances": {"torque_ratio": round(ratio, 4)}}
    r = smooth(problem_from_dict(raw), solver)
    rep = report_dict(r)
    dyn = rep["solver"]["dynamics"]
    assert r.solve.success and dyn["within"] and dyn["rounds"] >= 1
    assert r.max_violation["torque_ratio"] <= 1.01 * round(ratio, 4)
    assert rep["within_tolerance"]["torque_ratio"]
    assert rep["solver"]["iterations"] == sum(dyn["iterations"])


def test_leaving_the_lagged_rows_curvature_out_keeps_the_solution(monkeypatch):
    """The Hessian blocks without the lagged rows' second derivatives (the torque rows active
    here: the limit is below the quasi-static torques) reach the same optimum of the same NLP
    as with them: only the steps change, not the KKT conditions. One solve each, no rounds
    (rounds may differ in number, and with them the bounds)."""
    import casretarget.smoothing.nlp as nlp_module

    problem = problem_from_dict({**FAST, "tolerances": {"torque_ratio": 0.3}})
    robot = load_robot("g1")
    mapped, _ = prepare_input(problem, robot)
    t = mapped.time
    spline = UniformCubicBSpline(float(t[0]), float(t[-1]), problem.n_basis)
    terms = default_terms(robot, problem.tolerances)
    out = {}
    for exact in (False, True):
        monkeypatch.setattr(nlp_module, "LAGGED_CURVATURE", exact)
        for key in [k for k in nlp_module._SYMBOLIC_CACHE if k[0] == "frame_hess"]:
            monkeypatch.delitem(nlp_module._SYMBOLIC_CACHE, key)
        nlp = nlp_module.build_nlp(robot, spline, t, mapped.joints, mapped.weights, terms,
                                   formulation="reduced", hessian="blocks")  # fmt: skip
        res = solve(nlp, "interior-point", {"compile": "no"})
        g = np.array(nlp.reduced(nlp.reduce(res.w))[2]).ravel()
        block = next(b for b in nlp.blocks if b.kind == "torque")
        rows = slice(block.start, block.stop)
        active = np.isclose(np.abs(g[rows]), nlp.ubg[rows], rtol=1e-3)
        out[exact] = (res, float(nlp.reduced(nlp.reduce(res.w))[0]), int(active.sum()))
    (gn, f_gn, act), (ex, f_ex, _) = out[False], out[True]
    assert gn.success and ex.success and act > 0  # torque rows at their bound
    assert f_gn == pytest.approx(f_ex, rel=1e-5)


def test_a_round_that_does_not_solve_keeps_the_last_solution(monkeypatch):
    """A torque limit the fast squat's first solve meets on the model rows (statics) but not
    on the exact ones (0.407 > 0.4 measured): a round is needed, and it does not solve
    (made to fail here: which margin a real solver fails on moves with its settings). The
    run keeps and reports the first solution, says which round failed, and is not within its
    dynamics."""
    import dataclasses

    import casretarget.pipeline as pipeline
    from casretarget.check import lagged

    def failing(nlp, solve, result, trajectory, *args, **kwargs):
        def fail():
            attempt = solve()
            return dataclasses.replace(attempt, success=False, status="Maximum_Iterations_Exceeded")

        return lagged.run_rounds(nlp, fail, result, trajectory, *args, **kwargs)

    monkeypatch.setattr(pipeline, "run_rounds", failing)
    opts = {"compile": "no", "fallback": "none"}
    # on every frame: with the default constraint samples the first solve's exact ratio is
    # 0.401, within the limit's 1 %, and no round is needed
    raw = {**FAST, "solver": {"name": "interior-point", "options": opts},
           "tolerances": {"torque_ratio": 0.4}, "constraint_dt": "frames"}  # fmt: skip
    r = smooth(problem_from_dict(raw))
    rep = report_dict(r)
    dyn = rep["solver"]["dynamics"]
    assert dyn["failed"] == "Maximum_Iterations_Exceeded" and dyn["rounds"] == 1
    assert not dyn["within"] and len(dyn["measures"]) == 1
    assert r.solve.success  # the kept solution's own status
    assert r.max_violation["torque_ratio"] == pytest.approx(dyn["measures"][0]["torque_ratio"])
    assert r.max_violation["torque_ratio"] > 0.4
    assert not rep["within_tolerance"]["torque_ratio"]
    assert rep["solver"]["iterations"] == sum(dyn["iterations"])
