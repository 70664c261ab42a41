"""Constraint samples coarser than the frames: the grid, the base between samples, the NLP on
it (tracking still on every frame, derivatives against CasADi) and the frames' check."""

import casadi as ca
import numpy as np
import pytest
from test_smoothing import SMALL  # tests/ is on the path (pytest's rootdir conftest)

import casretarget.pipeline as pipeline
from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import ConfigError
from casretarget.base.geometry import base_to_pose, interpolate_base
from casretarget.base.trajectory import Trajectory
from casretarget.check.evaluation import max_violation, residual_series
from casretarget.config.problem import TOLERANCE_DEFAULTS, problem_from_dict
from casretarget.robots.model import load_robot
from casretarget.smoothing.constraints import default_terms
from casretarget.smoothing.nlp import (
    MAX_SAMPLE_SPACING_S,
    SAMPLES_PER_INTERVAL,
    build_nlp,
    constraint_samples,
)


def test_constraint_samples_are_uniform_cover_the_ends_and_respect_the_spacing():
    t = np.arange(0, 4.85, 0.01)
    s = constraint_samples(t, 0.03)
    assert s[0] == t[0] and s[-1] == t[-1]
    gaps = np.diff(s)
    np.testing.assert_allclose(gaps, gaps[0], rtol=1e-12)
    assert gaps[0] <= 0.03 + 1e-12 and gaps[0] > 0.03 * (len(s) - 2) / (len(s) - 1)
    # not coarser than asked, never denser than the frames
    assert constraint_samples(t, None) is t and constraint_samples(t, 0.01) is t
    assert constraint_samples(t, 0.005) is t


def test_interpolated_base_is_exact_on_cubics_and_unwraps_the_angles():
    ts = np.linspace(0.0, 1.0, 9)
    t = np.linspace(0.0, 1.0, 101)
    cubic = lambda x: 0.3 - 0.2 * x + 0.5 * x**2 - 0.7 * x**3  # noqa: E731
    base = np.tile(cubic(ts)[:, None], (1, 6))
    np.testing.assert_allclose(interpolate_base(ts, base, t), np.tile(cubic(t)[:, None], (1, 6)),
                               atol=1e-12)  # fmt: skip
    yaw = np.pi - 0.01 + 0.04 * ts  # crosses +pi: stored wrapped
    base = np.zeros((len(ts), 6))
    base[:, 5] = np.angle(np.exp(1j * yaw))
    got = interpolate_base(ts, base, t)[:, 5]
    np.testing.assert_allclose(np.exp(1j * got), np.exp(1j * (np.pi - 0.01 + 0.04 * t)), atol=1e-12)


def _nlp(samples, robot_name="g1"):
    robot = load_robot(robot_name)
    t = np.arange(15) * 0.02
    q = np.tile(robot.standing[7:], (len(t), 1)) + 0.05 * np.sin(3 * t)[:, None]
    nlp = build_nlp(
        robot,
        UniformCubicBSpline(t[0], t[-1], 5),
        t,
        q,
        np.random.default_rng(1).uniform(0.5, 2.0, q.shape),
        default_terms(robot, {**TOLERANCE_DEFAULTS, "zmp_margin_m": 0.0}),
        roughness=1e-3,
        base_smoothing=0.7,
        com_acceleration=0.1,
        formulation="reduced",
        samples=samples,
    )
    return nlp, t


def test_coarse_nlp_hessian_and_jacobian_equal_casadi():
    """The per-sample blocks and the constant objective Hessian on 6 samples of 15 frames
    assemble to CasADi's own derivatives of the same NLP."""
    nlp, t = _nlp(np.linspace(0.0, 0.28, 6))
    assert nlp.n_frames == 6 and len(nlp.frame_time) == len(t)
    lam, lf = ca.MX.sym("lam", nlp.g.numel()), ca.MX.sym("lf")
    ref = ca.Function("h", [nlp.w, lf, lam],
                      [ca.triu(ca.hessian(lf * nlp.f + ca.dot(lam, nlp.g), nlp.w)[0])])  # fmt: skip
    rng = np.random.default_rng(5)
    x = nlp.w0 + 0.01 * rng.normal(size=nlp.w0.size)
    mult = rng.normal(size=nlp.g.numel())
    a = np.array(ref(x, 0.7, mult).full())
    b = np.array(nlp.hess_lag(x, [], 0.7, mult).full())
    assert np.abs(a - b).max() <= 1e-9 * max(1.0, np.abs(a).max())
    jref = ca.Function("j", [nlp.w], [ca.jacobian(nlp.g, nlp.w)])
    _, jac = nlp.jac_g(x, [])
    np.testing.assert_allclose(np.array(jac.full()), np.array(jref(x).full()), atol=1e-9)


def test_tracking_stays_summed_over_every_frame():
    """The same coefficients track the same: the tracking term of the coarse NLP equals the
    every-frame NLP's (the measured frames are not resampled onto the constraint samples)."""
    coarse, _ = _nlp(np.linspace(0.0, 0.28, 6))
    fine, _ = _nlp(None)
    c = np.random.default_rng(2).normal(size=(5, coarse.robot.n_joints)) * 0.1
    fc = ca.Function("t", [coarse.w], [coarse.tracking])
    ff = ca.Function("t", [fine.w], [fine.tracking])
    _, b_c, f_c = coarse.unpack(coarse.w0)
    _, b_f, f_f = fine.unpack(fine.w0)
    a = float(fc(coarse.pack(c, b_c, f_c)))
    b = float(ff(fine.pack(c, b_f, f_f)))
    assert a == pytest.approx(b, rel=1e-12)


@pytest.fixture(scope="module")
def coarse_result():
    problem = problem_from_dict({**SMALL, "dt": 0.01, "solver": {"name": "interior-point"}})
    return pipeline.smooth(problem)


def test_smoothing_on_constraint_samples_meets_the_tolerances_on_every_frame(coarse_result):
    r = coarse_result
    grid = r.constraint_samples
    n_frames = len(r.mapped.time)
    assert len(r.trajectory.time) == n_frames
    assert grid["requested"] == "auto" and not grid["every_frame_again"]
    assert grid["n_samples"] == (SMALL["n_basis"] - 3) * SAMPLES_PER_INTERVAL + 1 < n_frames
    assert r.solve.success
    within = pipeline.within_tolerance(r.max_violation, r.problem.tolerances)
    assert all(within.values()), within  # measured on the frames, base between samples
    rep = pipeline.report_dict(r)
    assert rep["solver"]["constraint_samples"]["n_samples"] == grid["n_samples"]
    assert rep["n_frames"] == n_frames
    # on the samples themselves the soles keep their bands (the solver's rows)
    t = r.trajectory.time
    ts = np.linspace(t[0], t[-1], grid["n_samples"])
    sol = r.solve.solution
    pos, quat = base_to_pose(sol.base)
    at = Trajectory(ts, pos, quat, r.spline.evaluate(sol.coefficients, ts),
                    list(r.robot.joint_names), r.spline, sol.coefficients)  # fmt: skip
    on_samples = max_violation(r.robot, at, residual_series(r.robot, at))
    tol = r.problem.tolerances
    assert on_samples["foot_height_m"] <= tol.foot_height_m * (1 + 1e-3)
    assert on_samples["foot_tilt_rad"] <= np.radians(tol.foot_tilt_deg) * (1 + 1e-3)
    assert on_samples["foot_slip_m"] <= tol.foot_slip_m * (1 + 1e-3)


def test_a_miss_on_the_frames_solves_again_on_every_frame(monkeypatch):
    calls = []
    real = pipeline.within_tolerance

    def first_misses(mv, tol, slack=1.05):
        calls.append(1)
        out = real(mv, tol, slack)
        return {k: False for k in out} if len(calls) == 1 else out

    monkeypatch.setattr(pipeline, "within_tolerance", first_misses)
    problem = problem_from_dict({**SMALL, "solver": {"name": "interior-point"}})
    r = pipeline.smooth(problem)
    grid = r.constraint_samples
    assert grid["every_frame_again"] and grid["n_samples"] == len(r.mapped.time)
    assert r.solve.iterations > grid["first_iterations"] > 0


def test_constraint_dt_field_and_its_rules():
    assert problem_from_dict(SMALL).constraint_dt == "auto"
    assert problem_from_dict({**SMALL, "constraint_dt": "frames"}).constraint_dt == "frames"
    assert problem_from_dict({**SMALL, "constraint_dt": 0.03}).constraint_dt == 0.03
    with pytest.raises(ConfigError, match=r"constraint_dt.*auto, frames or a spacing"):
        problem_from_dict({**SMALL, "constraint_dt": "every"})
    with pytest.raises(ConfigError, match="constraint_dt"):
        problem_from_dict({**SMALL, "constraint_dt": -1})
    spline = UniformCubicBSpline(0.0, 2.0, 10)
    auto = problem_from_dict(SMALL)
    assert pipeline.constraint_spacing(auto, spline) == pytest.approx(spline.h / 6)
    coarse_knots = UniformCubicBSpline(0.0, 4.0, 8)  # h / 6 = 0.13 s: capped
    assert pipeline.constraint_spacing(auto, coarse_knots) == MAX_SAMPLE_SPACING_S
    # the base-at-rest rows are differences of the frames' bases: every frame
    tol = {**SMALL["tolerances"], "end_base_speed_m_s": 0.005}
    assert pipeline.constraint_spacing(problem_from_dict({**SMALL, "tolerances": tol}),
                                       spline) is None  # fmt: skip
    assert pipeline.constraint_spacing(problem_from_dict({**SMALL, "constraint_dt": "frames"}),
                                       spline) is None  # fmt: skip


def test_the_same_answer_as_on_every_frame(coarse_result):
    """The issue's "same answer" on a small problem: the every-frame NLP's objective at the
    result on constraint samples (its base on the frames) is within 1e-3 of, or below, that
    NLP's own optimum, and the tracking within 0.5 %."""
    from casretarget.base.geometry import pose_to_base

    r = coarse_result
    fine = pipeline.smooth(replace_dt(r.problem, "frames"))
    assert fine.constraint_samples["n_samples"] == len(fine.trajectory.time)
    nlp = pipeline.problem_nlp(r.problem, r.robot, r.mapped, r.spline, "reduced")
    base = pose_to_base(r.trajectory.base_pos, r.trajectory.base_quat)
    sol = r.solve.solution
    at_coarse = float(nlp.reduced(nlp.reduce(nlp.pack(sol.coefficients, base, sol.feet)))[0])
    assert at_coarse <= fine.objective * (1 + 1e-3)
    assert r.tracking_rmse_rad <= fine.tracking_rmse_rad * 1.005


def replace_dt(problem, value):
    import dataclasses

    return dataclasses.replace(problem, constraint_dt=value)


def test_the_run_summary_names_the_constraint_samples(coarse_result, capsys, tmp_path):
    from casretarget.cli import _summary

    rep = pipeline.report_dict(coarse_result)
    _summary(rep, tmp_path)
    n = rep["solver"]["constraint_samples"]["n_samples"]
    assert f"iterations on {n} constraint samples" in capsys.readouterr().out
    rep["solver"]["constraint_samples"]["every_frame_again"] = True
    _summary(rep, tmp_path)
    assert "every frame again" in capsys.readouterr().out


def test_lagged_rows_measured_on_the_frames_are_interpolated_onto_the_samples():
    """``lag_of`` with exact rows on the frames (the check's trajectory) and model rows on the
    NLP's coarser samples: exact interpolated linearly onto the sample times, minus the model."""
    from types import SimpleNamespace

    from casretarget.check.lagged import lag_of
    from casretarget.smoothing.nlp import Block

    frames = np.linspace(0.0, 1.0, 11)
    ts = np.linspace(0.0, 1.0, 4)
    exact = np.column_stack([2.0 * frames, frames**2])  # 2 rows per sample
    term = SimpleNamespace(kind="torque", exact_rows=lambda s: exact)
    block = Block("torque", 0, 2 * len(ts), ["a", "b"], True, len(ts))
    nlp = SimpleNamespace(n_frames=len(ts), time=ts, blocks=[block])
    model = np.zeros((len(ts), 2))
    lag = lag_of(nlp, term, SimpleNamespace(time=frames), model)
    np.testing.assert_allclose(lag[:, 0], 2.0 * ts, atol=1e-12)  # linear: exact
    np.testing.assert_allclose(lag[:, 1], np.interp(ts, frames, frames**2), atol=1e-12)
    assert lag.shape == (len(ts), 2)
