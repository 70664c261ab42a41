"""The squared-hinge penalty solvers: derivatives, continuation, agreement with Ipopt."""

import casadi as ca
import numpy as np
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import SolverError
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
    "end_velocity_rad_s": -1.0,  # the settings these tests were measured on (before #16)
    "end_acceleration_rad_s2": -1.0,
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


def _nlp(tol: dict | None = None, com_acceleration: float = 0.0):
    problem = problem_from_dict({**TINY, "tolerances": tol or TOL})
    robot = load_robot(problem.robot)
    mapped, _ = prepare_input(problem, robot)
    t = mapped.time
    spline = UniformCubicBSpline(float(t[0]), float(t[-1]), problem.n_basis)
    terms = default_terms(robot, problem.tolerances)
    return build_nlp(
        robot, spline, t, mapped.joints, mapped.weights, terms, formulation="reduced",
        hessian="blocks", com_acceleration=com_acceleration,
    )  # fmt: skip


def _rows(nlp, w):
    """The constraint rows at w, independently of the module under test."""
    return np.array(ca.Function("g", [nlp.w], [nlp.g])(w)).ravel()


@pytest.fixture(scope="module")
def nlp():
    return _nlp()


@pytest.mark.parametrize("smoothing", [0.0, 0.5])
def test_gradient_matches_finite_differences(nlp, smoothing):
    prob = P.PenaltyProblem(nlp, smoothing=smoothing)
    prob.set_lambda({k: 3.0 for k in prob.kinds})
    z = prob.start()
    st = prob.evaluate(z)
    assert (np.abs(st.h) > 0.1).any()  # the start violates some rows: the hinges are exercised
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
    z = prob.start()
    st = prob.evaluate(z, derivatives=False)
    assert st.f == pytest.approx(float(prob.f_fun(z)))
    # independent: foot height rows, |z_sole| - tol divided by tol
    g = _rows(nlp, z)
    for b in nlp.blocks:
        if b.kind == "foot_height":
            expect = np.maximum(np.abs(g[b.start : b.stop]) - TOL["foot_height_m"], 0) / 1e-3
            assert np.allclose(st.viol[b.start : b.stop], expect)


@pytest.mark.parametrize("smoothing", [0.0, 0.5])
def test_newton_matrix_is_the_hessian_of_phi(nlp, smoothing):
    """The condensed matrix (objective, row curvature times d phi / d g, J^T S J with the
    hinge's and the smoothing's second derivatives) against differences of the gradient."""
    prob = P.PenaltyProblem(nlp, smoothing=smoothing)
    prob.set_lambda({k: 2.0 for k in prob.kinds})
    steps = P.NewtonSteps(prob, compile_blocks=False)
    z = prob.start()
    st = prob.evaluate(z)
    from casretarget.smoothing.condensed import full

    k = full(steps.matrix(z, st, np.zeros(len(z), bool)))  # assembled as its lower triangle
    inv = np.empty_like(steps.perm)
    inv[steps.perm] = np.arange(len(z))
    k = k[inv][:, inv]
    rng = np.random.default_rng(1)
    for _ in range(3):
        d = rng.standard_normal(len(z))
        d /= np.linalg.norm(d)
        eps = 1e-6
        fd = (prob.evaluate(z + eps * d).grad - prob.evaluate(z - eps * d).grad) / (2 * eps)
        assert d @ (k @ d) == pytest.approx(d @ fd, rel=1e-4)
        assert np.linalg.norm(k @ d - fd) <= 1e-3 * np.linalg.norm(fd)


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
    g = _rows(nlp, r.w)
    tie = np.zeros(len(g), bool)
    for b in nlp.blocks:
        tie[b.start : b.stop] = b.kind == "com_lift"
    lb, ub = nlp.lbg + np.where(tie, -P.TIE_BAND, 0), nlp.ubg + np.where(tie, P.TIE_BAND, 0)
    assert np.all(g <= ub + 1e-12) and np.all(g >= lb - 1e-12)
    c = r.w[: nlp.n_coef]
    assert np.all(c >= nlp.lbw[: nlp.n_coef]) and np.all(c <= nlp.ubw[: nlp.n_coef])
    assert {"iter", "objective", "inf_pr", "round"} <= set(r.history.columns)


def test_fixed_lambda_stays_outside_and_continuation_ends_inside(nlp):
    weak = {"lambda0": 1e-5}  # one tolerance unit squared weighs 1e-5 of the start's fit
    fixed = solve(nlp, "penalty-gn", {**weak, "max_rounds": 1})  # lambda0 held: one round
    info = fixed.options["penalty"]
    assert not info["within_tolerance"] and not fixed.success
    assert max(info["max_violation"].values()) > 0
    cont = solve(nlp, "penalty-gn", weak)  # same start and lambda0, raised where outside
    assert cont.success and cont.options["penalty"]["within_tolerance"]
    assert cont.options["penalty"]["rounds"] > 1
    assert max(cont.options["penalty"]["lambda_final"].values()) > weak["lambda0"]


def test_multiplier_shifts_shrink_the_violation_at_a_fixed_lambda(nlp):
    """The augmented Lagrangian's point: with lambda held (growth 1), rounds of multiplier
    shifts bring the rows closer to their bands than the plain penalty (measured: worst
    violation 0.39 -> 0.05 tolerance units), and a bad value is refused by name."""
    fixed = {"lambda0": 1e-5, "growth": 1.0}
    plain = solve(nlp, "penalty", {**fixed, "multipliers": "no"}).options["penalty"]
    shifted = solve(nlp, "penalty", {**fixed, "multipliers": "yes"}).options["penalty"]
    assert set(plain["lambda_final"].values()) == set(shifted["lambda_final"].values()) == {1e-5}
    worst = max(plain["max_violation"].values())
    assert worst > 0.1 and max(shifted["max_violation"].values()) < worst / 5
    with pytest.raises(SolverError, match="multipliers.*yes"):
        solve(nlp, "penalty", {"multipliers": "maybe"})


def test_penalty_gn_agrees_with_ipopt_when_constraints_are_inactive():
    """Loose tolerances: no row is active at the optimum, so both solve the same
    least-squares problem."""
    loose = {**TOL, "foot_height_m": 1.0, "foot_slip_m": 1.0, "foot_tilt_deg": 60.0}
    loose.update({"foot_yaw_deg": 60.0, "com_margin_m": -1.0})
    nlp = _nlp(loose)
    # Ipopt's default tol 1e-6 stops 8.5e-4 (relative) above the optimum here: 8 coefficients
    # sit on their joint limits, which its barrier approaches slowly
    ip = solve(nlp, "ipopt", {"tol": 1e-12})
    gn = solve(nlp, "penalty-gn", {"gtol": 1e-12, "ftol": 1e-14, "smoothing": 0.0})
    assert ip.status.startswith("Solve") and gn.success
    assert gn.options["penalty"]["rounds"] == 1
    c_ip, c_gn = ip.w[: nlp.n_coef], gn.w[: nlp.n_coef]
    assert np.abs(c_ip - c_gn).max() < 1e-4
    f_ip = float(P.PenaltyProblem(nlp).f_fun(ip.w))
    f_gn = float(P.PenaltyProblem(nlp).f_fun(gn.w))
    assert f_gn == pytest.approx(f_ip, rel=1e-7)


def test_unknown_option_and_kind_are_named(nlp):
    from casretarget.base.errors import ConfigError, SolverError

    # unknown keys are caught by the options registry, naming the valid ones
    with pytest.raises(ConfigError, match="lambda_zero.*valid: damping, ftol, growth"):
        solve(nlp, "penalty-gn", {"lambda_zero": 1.0})
    with pytest.raises(SolverError, match="foot_height"):
        solve(nlp, "penalty-gn", {"lambda": {"foot_heigth": 1.0}})


def test_projection_holds_the_tie_and_the_reduced_gradient_is_its_derivative():
    """With a lifted CoM (the demo's CoM-acceleration cost), ``project`` sets c_t on the
    kinematics and ``reduced_gradient`` is the derivative of ``phi(project(w))``."""
    prob = P.PenaltyProblem(_nlp(com_acceleration=0.1), smoothing=0.5)
    nlp = prob.nlp
    assert nlp.layout.lifted_com and prob.eq.any()
    prob.set_lambda({k: 2.0 for k in prob.kinds})
    rng = np.random.default_rng(3)
    z = prob.start() + 1e-3 * rng.standard_normal(prob.zlo.shape)
    w = prob.project(np.clip(z, prob.zlo, prob.zhi))
    assert np.abs(_rows(nlp, w)[prob.eq]).max() < 1e-12
    grad = prob.reduced_gradient(prob.evaluate(w))
    assert np.abs(grad[prob._com_idx]).max() == 0.0
    for _ in range(3):
        d = rng.standard_normal(len(w))
        d[prob._com_idx] = 0.0
        eps = 1e-6
        fd = (prob.evaluate(prob.project(w + eps * d), False).phi
              - prob.evaluate(prob.project(w - eps * d), False).phi) / (2 * eps)  # fmt: skip
        assert fd == pytest.approx(grad @ d, rel=1e-5)


def test_precondition_none_is_scipy_lbfgsb_and_a_bad_name_is_refused(nlp):
    """``precondition: none`` keeps the paper's plain L-BFGS-B (scalar H_0); on the tiny squat
    both forms end within tolerance, the preconditioned one converged and in far fewer
    iterations. Measured: 244 in 1 round against 7500 in 15 rounds, none of them stationary
    (4015 in 9 before the start's spline fit moved by 1e-15 relative: the plain form's
    stationarity is that fragile, so only its tolerances are asserted)."""
    plain = solve(nlp, "penalty", {"precondition": "none"})
    pre = solve(nlp, "penalty", {})
    assert plain.options["penalty"]["within_tolerance"], plain.status
    assert pre.success and pre.options["penalty"]["within_tolerance"], pre.status
    assert pre.iterations < plain.iterations
    with pytest.raises(SolverError, match="precondition.*gauss-newton, none"):
        solve(nlp, "penalty", {"precondition": "bfgs"})
