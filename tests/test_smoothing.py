"""The retargeting NLP: residuals after a solve, term derivatives, failures, CLI errors."""

import json
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from casretarget.base.errors import ConfigError, SolverError
from casretarget.cli import main
from casretarget.config.problem import problem_from_dict
from casretarget.pipeline import smooth, within_tolerance
from casretarget.robots.model import SIDES, builtin_robots, load_robot
from casretarget.smoothing.constraints import default_terms
from casretarget.smoothing.nlp import frame_function

SMALL: dict[str, Any] = {
    "name": "small_squat",
    "robot": "g1",
    "input": {
        "synthetic": {"kind": "squat", "duration_s": 2.0, "depth_deg": 60.0},
        "joint_map": "g1_opensim",
    },
    "dt": 0.02,
    "n_basis": 10,
    "tolerances": {
        "foot_height_m": 0.001,
        "foot_tilt_deg": 0.5,
        "foot_slip_m": 0.001,
        "foot_yaw_deg": 0.5,
        "com_margin_m": 0.02,
    },
}


@pytest.fixture(scope="module")
def ipopt_result():
    return smooth(problem_from_dict(SMALL))


def test_ipopt_meets_tolerances_recomputed_independently(ipopt_result):
    r = ipopt_result
    assert r.solve.success, r.solve.status
    mv = r.max_violation  # recomputed from the trajectory with numeric Pinocchio
    tol = SMALL["tolerances"]
    # on every frame, the base between the constraint samples a spline through theirs: within
    # the sampled contacts' 5 % (measured 1.4 % over on the height; on the samples themselves
    # within the bands: tests/test_constraint_samples.py)
    assert mv["foot_height_m"] <= 1.05 * tol["foot_height_m"]
    assert mv["foot_tilt_rad"] <= 1.05 * np.radians(tol["foot_tilt_deg"])
    assert mv["foot_slip_m"] <= 1.05 * tol["foot_slip_m"]
    assert mv["com_min_margin_m"] >= tol["com_margin_m"] - 1e-4
    assert mv["joint_limit_rad"] == 0 and mv["joint_velocity_rad_s"] == 0
    assert all(within_tolerance(mv, tol).values())
    assert r.tracking_rmse_rad < 0.1
    # the trajectory really is the spline
    assert np.allclose(
        r.trajectory.joints, r.spline.evaluate(r.trajectory.coefficients, r.trajectory.time)
    )


def test_unconstrained_baseline_violates_contacts():
    r = smooth(problem_from_dict(SMALL), solver="unconstrained")
    # The least-squares fit ignores the feet: with the pelvis-driven base they leave the floor.
    assert r.max_violation["foot_height_m"] > 0.01


@pytest.fixture(scope="module")
def penalty_result():
    problem = problem_from_dict({**SMALL, "penalty": {"max_iter": 300}})
    return problem, smooth(problem, solver="penalty")


def _max_sole_height(robot, traj) -> float:
    """Largest |height| of a sole centre over the samples [m], straight from Pinocchio."""
    data = robot.model.createData()
    worst = 0.0
    for q in traj.configurations():
        q = q.copy()
        q[3:7] /= np.linalg.norm(q[3:7])
        pin.framesForwardKinematics(robot.model, data, q)
        for s in SIDES:
            z = data.oMf[robot.model.getFrameId(robot.soles[s].frame)].translation[2]
            worst = max(worst, abs(z))
    return worst


def test_penalty_keeps_bounds_and_reports_violations_honestly(penalty_result):
    """What the penalty solver guarantees: the joint box holds exactly (L-BFGS-B bounds), at
    most ``max_iter`` iterations per continuation round, the reported violations are the
    trajectory's, the penalised constraint violation falls, and success is never claimed
    outside the tolerances."""
    problem, r = penalty_result
    rounds = r.solve.options["penalty"]["iterations"]
    assert r.solve.name == "penalty" and 0 < r.solve.iterations == sum(rounds)
    assert max(rounds) <= 300
    mv = r.max_violation
    assert mv["joint_limit_rad"] == 0 and mv["joint_velocity_rad_s"] == 0
    assert np.isfinite(list(mv.values())).all()
    assert mv["foot_height_m"] == pytest.approx(
        _max_sole_height(load_robot("g1"), r.trajectory), rel=1e-9
    )
    inf_pr = r.solve.history["inf_pr"].to_numpy()
    assert len(inf_pr) == r.solve.iterations and np.isfinite(inf_pr).all()
    assert inf_pr[-1] < 0.6 * inf_pr[0]
    ok = within_tolerance(mv, problem.tolerances)
    assert ok["foot_height_m"] == (
        mv["foot_height_m"] <= 1.05 * problem.tolerances["foot_height_m"]
    )
    if r.solve.success:
        assert all(ok.values()), ok


def test_penalty_meets_the_contact_tolerances(penalty_result):
    """The lambda continuation (issue #15) ends inside the contact tolerances; the fixed-lambda
    L-BFGS it replaced was 19x outside the foot-height tolerance here after 300 iterations."""
    problem, r = penalty_result
    ok = within_tolerance(r.max_violation, problem.tolerances)
    assert ok["foot_height_m"] and ok["foot_slip_m"] and ok["foot_tilt_rad"], r.max_violation


@pytest.mark.parametrize("robot_name", ["g1", "talos"])
def test_frame_term_jacobian_matches_finite_differences(robot_name):
    robot = load_robot(robot_name)
    terms = default_terms(
        robot,
        {
            "foot_height_m": 1e-3,
            "foot_tilt_deg": 0.5,
            "foot_slip_m": 1e-3,
            "foot_yaw_deg": 0.5,
            "com_margin_m": 0.02,
        },
    )
    fn, blocks = frame_function(robot, terms)
    x = ca.SX.sym("x", 6 + robot.n_joints + 6)
    g = fn(x[:6], x[6 : 6 + robot.n_joints], x[6 + robot.n_joints :])[0]
    jf = ca.Function("j", [x], [g, ca.jacobian(g, x)])
    rng = np.random.default_rng(3)
    x0 = np.r_[
        rng.normal(scale=0.1, size=6),
        robot.standing[7:] + rng.normal(scale=0.1, size=robot.n_joints),
        0.01,
        0.1,
        0.05,
        0.0,
        -0.1,
        -0.02,
    ]
    g0, j0 = (np.array(v) for v in jf(x0))
    e = 1e-6
    for k in range(len(x0)):
        dx = np.zeros_like(x0)
        dx[k] = e
        fd = (np.array(jf(x0 + dx)[0]) - np.array(jf(x0 - dx)[0])).ravel() / (2 * e)
        assert np.abs(fd - j0[:, k]).max() < 1e-6
    assert {b.kind for b in blocks} == {
        "foot_height",
        "foot_tilt",
        "foot_slip",
        "com_support",
        "static_torque",
    }


def test_infeasible_tolerances_give_a_failure_report_not_a_crash(tmp_path):
    raw = {
        **SMALL,
        "tolerances": {**SMALL["tolerances"], "com_margin_m": 0.5},
        "solver": {"name": "ipopt", "options": {"max_iter": 60}},
    }
    r = smooth(problem_from_dict(raw))
    assert not r.solve.success
    assert r.failure, "a failed solve must name the violated constraints"
    # Which rows are worst at the iteration limit depends on Ipopt's path (with numpy 2.4 /
    # scipy 1.17 the five worst are foot tilts, before: the CoM margin); each is a real excess.
    assert all("time_s" in f and f["excess"] > 0 and f["value"] > f["upper"] or
               f["value"] < f["lower"] for f in r.failure), r.failure  # fmt: skip


def test_cli_writes_contract_files(tmp_path):
    prob = tmp_path / "p.yaml"
    import yaml

    prob.write_text(yaml.safe_dump(SMALL))
    out = tmp_path / "out"
    code = main(["run", str(prob), "--out", str(out), "--no-sim", "--no-record"])
    assert code == 0
    rep = json.loads((out / "report.json").read_text())
    for key in (
        "problem",
        "robot",
        "input",
        "n_frames",
        "dt_s",
        "n_basis",
        "n_joints",
        "solver",
        "tracking_rmse_rad",
        "max_violation",
        "basis",
    ):
        assert key in rep
    for key in ("name", "status", "success", "iterations", "build_time_s", "solve_time_s"):
        assert key in rep["solver"]
    for key in ("setup_time_s", "n_vars", "n_constraints"):  # added for the benchmarks
        assert key in rep["solver"]
    assert rep["solver"]["n_vars"] > rep["n_basis"] * rep["n_joints"]
    for key in (
        "joint_limit_rad",
        "joint_velocity_rad_s",
        "foot_tilt_rad",
        "foot_height_m",
        "foot_slip_m",
        "com_outside_support_m",
    ):
        assert key in rep["max_violation"]
    import pandas as pd

    from casretarget.base.trajectory import BASE_COLUMNS, Trajectory

    df = pd.read_csv(out / "trajectory.csv")
    robot = load_robot("g1")
    assert list(df.columns) == ["time", *BASE_COLUMNS, *robot.joint_names]
    assert len(df) == rep["n_frames"]
    coef = pd.read_csv(out / "coefficients.csv", index_col=0)
    assert coef.shape == (SMALL["n_basis"], robot.n_joints)
    traj = Trajectory.load(out)  # spline re-evaluated from coefficients + basis
    assert np.abs(traj.joints_at(traj.time) - df[robot.joint_names].to_numpy()).max() < 1e-8


@pytest.mark.parametrize(
    "change, message",
    [
        (
            {"solver": {"name": "snopt"}},
            "valid: interior-point, ipopt, penalty, penalty-gn, unconstrained",
        ),
        ({"robot": "atlas"}, f"valid: {', '.join(sorted(builtin_robots()))}"),
        ({"n_basis": 2}, "n_basis"),
        ({"tolerances": {"foot_heigth_m": 1}}, "foot_height_m"),
        ({"tracking": {"weights": {"left_knee": 2.0}}}, "left_knee_joint"),
        ({"input": {"synthetic": {"kind": "squat"}, "joint_map": "g2_opensim"}}, "g1_opensim"),
    ],
)
def test_bad_input_gives_clear_error_and_writes_nothing(tmp_path, capsys, change, message):
    import yaml

    prob = tmp_path / "bad.yaml"
    prob.write_text(yaml.safe_dump({**SMALL, **change}))
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text("previous")
    code = main(["run", str(prob), "--out", str(out), "--no-sim", "--no-record"])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and "Traceback" not in err
    assert (out / "report.json").read_text() == "previous"


def test_problem_errors_name_the_field():
    with pytest.raises(ConfigError, match="unknown field 'inptu'"):
        problem_from_dict({**SMALL, "inptu": {}})
    with pytest.raises(ConfigError, match="repetition"):
        problem_from_dict({**SMALL, "input": {**SMALL["input"], "repetition": 0}})


def test_stance_and_static_torque_hold_after_solve(ipopt_result):
    """Feet side by side within the stance tolerance; contact-free joint torques bounded."""
    import pinocchio as pin

    r = ipopt_result
    robot = r.robot
    data = robot.model.createData()
    q = r.trajectory.configurations()[0]
    pin.framesForwardKinematics(robot.model, data, q)
    ml, mr = (data.oMf[robot.frame_id(robot.soles[s].frame)] for s in ("left", "right"))
    yaw = [np.arctan2(m.rotation[1, 0], m.rotation[0, 0]) for m in (ml, mr)]
    ym = np.mean(yaw)
    d = ml.translation[:2] - mr.translation[:2]
    fore = np.cos(ym) * d[0] + np.sin(ym) * d[1]
    assert abs(fore) <= 0.02 + 2e-3  # stance offset + slip tolerance
    assert r.max_violation["static_torque_ratio"] <= 0.8 + 1e-6


@pytest.mark.parametrize("formulation", ["reduced", "lifted"])
@pytest.mark.parametrize("robot_name", ["g1", "talos"])
def test_block_hessian_equals_casadi_hessian(robot_name, formulation):
    """The per-sample SX Hessian blocks assemble to CasADi's own Lagrangian Hessian."""
    from casretarget.base.bspline import UniformCubicBSpline
    from casretarget.config.problem import TOLERANCE_DEFAULTS
    from casretarget.smoothing.nlp import build_nlp

    robot = load_robot(robot_name)
    t = np.arange(12) * 0.02
    q = np.tile(robot.standing[7:], (len(t), 1)) + 0.05 * np.sin(t)[:, None]
    nlp = build_nlp(
        robot,
        UniformCubicBSpline(t[0], t[-1], 5),
        t,
        q,
        np.random.default_rng(1).uniform(0.5, 2.0, q.shape),  # uneven tracking weights
        default_terms(robot, {**TOLERANCE_DEFAULTS, "zmp_margin_m": 0.0}),
        roughness=1e-3,
        base_smoothing=0.7,
        com_acceleration=0.1,
        formulation=formulation,
    )
    lam = ca.MX.sym("lam", nlp.g.numel())
    lf = ca.MX.sym("lf")
    ref = ca.Function(
        "h", [nlp.w, lf, lam], [ca.triu(ca.hessian(lf * nlp.f + ca.dot(lam, nlp.g), nlp.w)[0])]
    )
    rng = np.random.default_rng(5)
    x = nlp.w0 + 0.01 * rng.normal(size=nlp.w0.size)
    mult = rng.normal(size=nlp.g.numel())
    a = np.array(ref(x, 0.7, mult).full())
    b = np.array(nlp.hess_lag(x, [], 0.7, mult).full())
    assert np.abs(a - b).max() <= 1e-9 * max(1.0, np.abs(a).max())


@pytest.mark.parametrize("formulation", ["reduced", "lifted"])
@pytest.mark.parametrize("robot_name", ["g1", "talos"])
def test_assembled_jacobian_equals_casadi(robot_name, formulation):
    """The per-sample block ``jac_g`` equals CasADi's own Jacobian of g (values and g)."""
    from casretarget.base.bspline import UniformCubicBSpline
    from casretarget.config.problem import TOLERANCE_DEFAULTS
    from casretarget.smoothing.nlp import build_nlp

    robot = load_robot(robot_name)
    t = np.arange(12) * 0.02
    q = np.tile(robot.standing[7:], (len(t), 1)) + 0.05 * np.sin(t)[:, None]
    tol = {**TOLERANCE_DEFAULTS, "zmp_margin_m": 0.0}  # include the window term
    nlp = build_nlp(
        robot,
        UniformCubicBSpline(t[0], t[-1], 5),
        t,
        q,
        np.ones_like(q),
        default_terms(robot, tol),
        formulation=formulation,
    )
    ref = ca.Function("j", [nlp.w], [nlp.g, ca.jacobian(nlp.g, nlp.w)])
    rng = np.random.default_rng(6)
    x = nlp.w0 + 0.01 * rng.normal(size=nlp.w0.size)
    g_ref, j_ref = (np.array(v.full()) for v in ref(x))
    g, j = (np.array(v.full()) for v in nlp.jac_g(x, []))
    assert np.abs(g - g_ref).max() <= 1e-12
    assert np.abs(j - j_ref).max() <= 1e-9 * max(1.0, np.abs(j_ref).max())


def test_velocity_limits_on_coefficients_bound_the_derivative():
    """Bounding (c_i - c_{i-1}) / h bounds |q'(t)| everywhere (quadratic B-spline hull)."""
    from casretarget.base.bspline import UniformCubicBSpline
    from casretarget.smoothing.constraints import JointVelocityLimits, SplineContext

    spline = UniformCubicBSpline(0.0, 4.0, 30)
    rng = np.random.default_rng(3)
    c = rng.normal(size=(30, 2))
    t = np.linspace(0.0, 4.0, 40001)
    term = JointVelocityLimits(v_max=np.ones(2))
    g, _, _ = term.spline(SplineContext(ca.DM(c), None, None, spline.h))
    bound = np.abs(np.array(g.full()).reshape(2, 29)).max(axis=1)
    v = np.abs(spline.basis(t, 1) @ c).max(axis=0)
    assert np.all(v <= bound + 1e-12)
    assert np.all(v >= 0.5 * bound)  # not wildly conservative for a random spline


def test_symbolic_cache_reuses_per_robot_functions():
    """A second build with the same robot and terms reuses the traced SX functions; other
    terms (a different tolerance) get their own."""
    from casretarget.base.bspline import UniformCubicBSpline
    from casretarget.config.problem import TOLERANCE_DEFAULTS
    from casretarget.smoothing.nlp import build_nlp

    robot = load_robot("g1")
    t = np.arange(10) * 0.02
    q = np.tile(robot.standing[7:], (len(t), 1))
    spline = UniformCubicBSpline(t[0], t[-1], 5)

    def build(tol):
        terms = default_terms(robot, {**TOLERANCE_DEFAULTS, **tol})
        return build_nlp(robot, spline, t, q, np.ones_like(q), terms)

    a, b, c = build({}), build({}), build({"foot_height_m": 0.002})
    assert a.frame_function is b.frame_function
    assert a.frame_function is not c.frame_function
    x = a.w0 + 0.01
    assert np.array_equal(np.array(a.jac_g(x, [])[1].full()), np.array(b.jac_g(x, [])[1].full()))


def test_roughness_is_a_time_average_independent_of_duration():
    """rho * (1/T) int qdd^2 dt in the built NLP: a sine of the same frequency over 2 s and
    over 6 s costs the same, rho * w^4 A^2 / 2 (the former T^3 normalisation grew 27x)."""
    from casretarget.base.bspline import UniformCubicBSpline
    from casretarget.smoothing.constraints import FootOnGround
    from casretarget.smoothing.nlp import ROUGHNESS, build_nlp

    robot = load_robot("g1")
    omega, amp, nj = 2 * np.pi, 0.3, robot.n_joints
    values = []
    for duration in (2.0, 6.0):
        spline = UniformCubicBSpline(0.0, duration, int(40 * duration) + 3)
        t = np.linspace(0.0, duration, int(50 * duration) + 1)
        q = np.tile(amp * np.sin(omega * t)[:, None], (1, nj))
        nlp = build_nlp(
            robot, spline, t, q, np.zeros_like(q), [FootOnGround(tol_m=0.001)]
        )  # zero tracking weights: the coefficient block of the Hessian is the roughness alone
        c = spline.fit(t, q, np.ones_like(q)).T.ravel()  # column-major, as in w
        h = nlp.objective_hessian.tocsr()[: c.size, : c.size]
        values.append(0.5 * c @ (h @ c))
    np.testing.assert_allclose(values, ROUGHNESS * omega**4 * amp**2 / 2, rtol=0.02)


def test_left_sole_anchor_removes_the_gauge():
    """The objective pulls the left sole's (x, y, yaw) to its standing pose (curvature
    2 * FOOT_ANCHOR) and leaves the right sole free."""
    from casretarget.base.bspline import UniformCubicBSpline
    from casretarget.config.problem import TOLERANCE_DEFAULTS
    from casretarget.smoothing.nlp import FOOT_ANCHOR, build_nlp

    robot = load_robot("g1")
    t = np.arange(10) * 0.02
    q = np.tile(robot.standing[7:], (len(t), 1))
    nlp = build_nlp(
        robot,
        UniformCubicBSpline(t[0], t[-1], 5),
        t,
        q,
        np.ones_like(q),
        default_terms(robot, TOLERANCE_DEFAULTS),
    )
    h = nlp.objective_hessian.tocsr()
    n = nlp.w.numel()
    np.testing.assert_allclose(h.diagonal()[n - 6 : n], [2 * FOOT_ANCHOR] * 3 + [0.0] * 3)
    assert np.all(np.isinf(nlp.lbw[n - 6 :])) and np.all(np.isinf(nlp.ubw[n - 6 :]))


def test_solver_registry_is_the_one_list_of_names_and_options():
    from casretarget.cli import build_parser
    from casretarget.config.problem import PENALTY_KEYS, SOLVER_NAMES
    from casretarget.config.solver_options import SOLVER_OPTIONS
    from casretarget.smoothing.solvers import SOLVERS

    assert tuple(SOLVERS) == SOLVER_NAMES == tuple(SOLVER_OPTIONS)
    for name, cls in SOLVERS.items():
        assert cls.name == name and cls.Options is SOLVER_OPTIONS[name]
        assert isinstance(cls().options, SOLVER_OPTIONS[name])  # defaults build
    assert set(PENALTY_KEYS) == set(SOLVERS["penalty"].Options.keys())
    run = next(
        a
        for a in build_parser()._subparsers._group_actions[0].choices["run"]._actions
        if "--solver" in a.option_strings
    )
    assert list(run.choices) == list(SOLVERS)


def test_solution_is_the_decoded_lifted_vector(ipopt_result):
    from casretarget.base.geometry import interpolate_base
    from casretarget.smoothing.nlp import base_to_pose

    r = ipopt_result
    sol = r.solve.solution
    assert sol.coefficients.shape == (SMALL["n_basis"], r.robot.n_joints)
    assert np.array_equal(sol.coefficients, r.trajectory.coefficients)
    t = r.trajectory.time
    samples = np.linspace(t[0], t[-1], len(sol.base))  # the constraint samples (uniform)
    assert len(sol.base) == r.constraint_samples["n_samples"] < len(t)
    pos, _ = base_to_pose(interpolate_base(samples, sol.base, t))
    np.testing.assert_allclose(pos, r.trajectory.base_pos, atol=1e-12)
    assert sol.feet.shape == (2, 3)


def test_unavailable_solver_and_bad_options_are_one_line_errors():
    from casretarget.base.errors import SolverError
    from casretarget.smoothing.solvers import make_solver

    assert make_solver("penalty-gn").name == "penalty-gn"  # registered (smoothing/penalty.py)
    with pytest.raises(SolverError, match="unknown solver 'snopt'"):
        make_solver("snopt")
    with pytest.raises(ConfigError, match="unknown field 'maxiter'"):
        make_solver("penalty", {"maxiter": 3})


def test_interior_point_failure_falls_back_to_ipopt(ipopt_result, capsys):
    """An interior point that ends without success (here: 2 iterations allowed) is followed
    by Ipopt on the reference formulation: Ipopt's answer, both recorded in the report;
    ``fallback: none`` keeps the failed result."""
    from casretarget.pipeline import report_dict

    raw = {**SMALL, "solver": {"name": "interior-point", "options": {"max_iter": 2}}}
    r = smooth(problem_from_dict(raw))
    assert "solving again with Ipopt" in capsys.readouterr().err
    assert r.solve.name == "ipopt" and r.solve.success and r.formulation == "lifted"
    assert r.objective == pytest.approx(ipopt_result.objective, rel=1e-9)
    rep = report_dict(r)["solver"]
    assert rep["fallback_from"]["solver"] == "interior-point"
    assert rep["fallback_from"]["status"] == "Maximum_Iterations_Exceeded"
    assert rep["fallback_from"]["iterations"] == 2
    raw["solver"]["options"]["fallback"] = "none"
    r2 = smooth(problem_from_dict(raw))
    assert r2.solve.name == "interior-point" and not r2.solve.success
    assert "fallback_from" not in report_dict(r2)["solver"]
    raw["solver"]["options"]["fallback"] = "ma27"
    with pytest.raises(SolverError, match="fallback"):
        smooth(problem_from_dict(raw))
