"""The squared-hinge penalty solvers: derivatives, continuation, agreement with Ipopt."""

import numpy as np
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.config.problem import problem_from_dict
from casretarget.pipeline import prepare_input
from casretarget.robots.model import load_robot
from casretarget.smoothing import penalty as P
from casretarget.smoothing.constraints import default_terms
from casretarget.smoothing.nlp import build_nlp
from casretarget.smoothing.solvers import solve

TOL = {
    "foot_height_m": 0.001,
    "foot_tilt_deg": 0.5,
    "foot_slip_m": 0.001,
    "foot_yaw_deg": 0.5,
    "com_margin_m": 0.02,
}
TINY = {
    "name": "tiny_squat",
    "robot": "g1",
    "input": {
        "synthetic": {"kind": "squat", "duration_s": 1.0, "depth_deg": 40.0},
        "joint_map": "g1_opensim",
    },
    "dt": 0.04,
    "n_basis": 6,
    "tolerances": TOL,
}


def _nlp(tol: dict | None = None):
    problem = problem_from_dict({**TINY, "tolerances": tol or TOL})
    robot = load_robot(problem.robot)
    mapped, _ = prepare_input(problem, robot)
    t = mapped.time
    spline = UniformCubicBSpline(float(t[0]), float(t[-1]), problem.n_basis)
    terms = default_terms(robot, problem.tolerances)
    return build_nlp(robot, spline, t, mapped.joints, mapped.weights, terms)


@pytest.fixture(scope="module")
def nlp():
    return _nlp()


def test_gradient_matches_finite_differences(nlp):
    prob = P.PenaltyProblem(nlp)
    prob.set_lambda({k: 3.0 for k in prob.kinds})
    z = P._start(nlp, prob)
    st = prob.evaluate(z)
    assert st.h.any()  # the start violates some rows, so the hinge terms are exercised
    rng = np.random.default_rng(0)
    for _ in range(3):
        d = rng.standard_normal(len(z)) * 1e-2
        eps = 1e-5
        fd = (prob.evaluate(z + eps * d, False).phi - prob.evaluate(z - eps * d, False).phi) / (
            2 * eps
        )
        assert fd == pytest.approx(st.grad @ d, rel=1e-5, abs=1e-8)


def test_objective_matches_nlp_and_violation_is_in_tolerance_units(nlp):
    prob = P.PenaltyProblem(nlp)
    z = P._start(nlp, prob)
    w = nlp.unreduce(z)
    st = prob.evaluate(z, derivatives=False)
    assert st.f == pytest.approx(float(prob.f_fun(w)[0]))
    # independent: foot height rows, |z_sole| - tol divided by tol
    g = np.array(nlp.jac_g(w, [])[0]).ravel()
    for b in nlp.blocks:
        if b.kind == "foot_height":
            expect = np.maximum(np.abs(g[b.start : b.stop]) - TOL["foot_height_m"], 0) / 1e-3
            assert np.allclose(st.viol[b.start : b.stop], expect)


def test_gauss_newton_matrix_is_the_hessian_where_residuals_are_linear(nlp):
    """With every hinge inactive phi = f, a quadratic in the lifted variables: the
    Gauss-Newton matrix must reproduce gradient differences exactly (up to the CoM map)."""
    prob = P.PenaltyProblem(nlp)
    prob.set_lambda({k: 0.0 for k in prob.kinds})
    z = P._start(nlp, prob)
    st = prob.evaluate(z)
    n = prob.gn_matrix(st)
    d = np.zeros(len(z))
    d[: prob.n_c] = np.random.default_rng(1).standard_normal(prob.n_c) * 1e-4
    st2 = prob.evaluate(z + d)
    assert np.allclose(st2.grad - st.grad, n @ d, rtol=1e-3, atol=1e-9 * np.abs(st.grad).max())


@pytest.fixture(scope="module")
def results(nlp):
    return {name: solve(nlp, name) for name in ("penalty", "penalty-gn")}


@pytest.mark.parametrize("name", ["penalty", "penalty-gn"])
def test_continuation_stops_when_within_tolerance(nlp, results, name):
    r = results[name]
    info = r.options["penalty"]
    assert r.success and info["within_tolerance"], (r.status, info["max_violation"])
    assert all(v <= 0 for v in info["max_violation"].values())
    assert info["rounds"] == len(info["iterations"]) < P.DEFAULTS["max_rounds"]
    # it stopped at the first round inside: the previous round was still outside
    if info["rounds"] > 1:
        assert info["lambda_final"] != {k: P.DEFAULTS["lambda0"] for k in info["lambda_final"]}
    # independent check of the constraints at the returned point
    g = np.array(nlp.jac_g(r.w, [])[0]).ravel()
    n_r = min(b.start for b in nlp.blocks if b.kind in P.LIFT_KINDS)
    assert np.all(g[:n_r] <= nlp.ubg[:n_r] + 1e-12) and np.all(g[:n_r] >= nlp.lbg[:n_r] - 1e-12)
    c = r.w[: nlp.n_coef]
    assert np.all(c >= nlp.lbw[: nlp.n_coef]) and np.all(c <= nlp.ubw[: nlp.n_coef])
    assert {"iter", "objective", "inf_pr", "round"} <= set(r.history.columns)


def test_fixed_lambda_stays_outside_and_continuation_ends_inside(nlp, results):
    fixed = solve(nlp, "penalty-gn", {"max_rounds": 1})  # lambda0 held: one round
    info = fixed.options["penalty"]
    assert not info["within_tolerance"] and not fixed.success
    assert max(info["max_violation"].values()) > 0
    cont = results["penalty-gn"]  # same start and lambda0, lambda raised where outside
    assert cont.success and cont.options["penalty"]["within_tolerance"]
    assert cont.options["penalty"]["rounds"] > 1


def test_penalty_gn_agrees_with_ipopt_when_constraints_are_inactive():
    """Loose tolerances: no row is active at the optimum, so both solve the same
    least-squares problem."""
    loose = {**TOL, "foot_height_m": 1.0, "foot_slip_m": 1.0, "foot_tilt_deg": 60.0}
    loose.update({"foot_yaw_deg": 60.0, "com_margin_m": -1.0})
    nlp = _nlp(loose)
    ip = solve(nlp, "ipopt")
    gn = solve(nlp, "penalty-gn", {"gtol": 1e-12, "ftol": 1e-14})
    assert ip.success and gn.success
    assert gn.options["penalty"]["rounds"] == 1
    c_ip, c_gn = ip.w[: nlp.n_coef], gn.w[: nlp.n_coef]
    assert np.abs(c_ip - c_gn).max() < 1e-4
    f_ip = float(P.PenaltyProblem(nlp).f_fun(ip.w)[0])
    f_gn = float(P.PenaltyProblem(nlp).f_fun(gn.w)[0])
    assert f_gn == pytest.approx(f_ip, rel=1e-4)


def test_unknown_option_and_kind_are_named(nlp):
    from casretarget.base.errors import ConfigError, SolverError

    # unknown keys are caught by the options registry, naming the valid ones
    with pytest.raises(ConfigError, match="lambda_zero.*valid: ftol, growth"):
        solve(nlp, "penalty-gn", {"lambda_zero": 1.0})
    with pytest.raises(SolverError, match="foot_height"):
        solve(nlp, "penalty-gn", {"lambda": {"foot_heigth": 1.0}})
