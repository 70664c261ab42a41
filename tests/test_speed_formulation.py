"""The reduced formulation (q_t = B_t C substituted) against the lifted one and finite
differences: same optimum, exact derivatives (issue #14)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.config.problem import TOLERANCE_DEFAULTS
from casretarget.robots.model import load_robot
from casretarget.smoothing.constraints import default_terms
from casretarget.smoothing.layout import Layout
from casretarget.smoothing.nlp import build_nlp
from casretarget.smoothing.solvers import solve


def _problem(robot, n=24, zmp=False, com_acceleration=0.0, formulation="reduced", hessian="exact"):
    t = np.arange(n) * 0.02
    q = np.tile(robot.standing[7:], (n, 1)) + 0.15 * np.sin(4 * t)[:, None]
    tol = {**TOLERANCE_DEFAULTS, "zmp_margin_m": 0.0 if zmp else -1.0}
    return build_nlp(
        robot,
        UniformCubicBSpline(t[0], t[-1], 6),
        t,
        q,
        np.random.default_rng(2).uniform(0.5, 2.0, q.shape),
        default_terms(robot, tol),
        com_acceleration=com_acceleration,
        formulation=formulation,
        hessian=hessian,
    )


def test_sample_map_reproduces_the_spline():
    """``sum_m weight * w[index]`` over the q-entries of a sample is the spline ``B_t C``."""
    robot = load_robot("g1")
    nlp = _problem(robot)
    lay: Layout = nlp.layout
    assert not lay.lifted_q and not lay.lifted_com  # no CoM term needs the lifted CoM
    idx, wt = lay.sample_map(nlp.spline.basis(nlp.time))
    w = np.random.default_rng(0).normal(size=lay.n)
    c, base, feet = nlp.unpack(w)
    z = (wt * w[idx]).sum(axis=2)  # (N_T, 12 + N_J)
    nj = robot.n_joints
    assert np.allclose(z[:, 6 : 6 + nj], nlp.spline.evaluate(c, nlp.time), atol=1e-12)
    assert np.allclose(z[:, :6], base) and np.allclose(z[:, 6 + nj :], feet.ravel()[None, :])


@pytest.mark.parametrize("com_acceleration", [0.0, 0.1])
def test_reduced_derivatives_match_finite_differences(com_acceleration):
    """jac_g and hess_lag of the reduced NLP against central differences along a direction."""
    robot = load_robot("g1")
    nlp = _problem(robot, n=14, com_acceleration=com_acceleration)
    rng = np.random.default_rng(4)
    x = nlp.w0 + 0.01 * rng.normal(size=nlp.w0.size)
    d = rng.normal(size=x.size)
    lam = rng.normal(size=nlp.g.numel())
    eps = 1e-6
    g_fn = ca.Function("g", [nlp.w], [nlp.g])
    grad_f = ca.Function("gf", [nlp.w], [ca.gradient(nlp.f, nlp.w)])

    def jac(v):
        return nlp.jac_g(v, [])[1].sparse()

    fd_j = (np.array(g_fn(x + eps * d)) - np.array(g_fn(x - eps * d))).ravel() / (2 * eps)
    jd = jac(x) @ d
    assert np.abs(jd - fd_j).max() <= 1e-5 * max(1.0, np.abs(fd_j).max())

    def grad_lag(v):
        return np.array(grad_f(v)).ravel() * 0.7 + jac(v).T @ lam

    fd_h = (grad_lag(x + eps * d) - grad_lag(x - eps * d)) / (2 * eps)
    h = nlp.hess_lag(x, [], 0.7, lam).sparse()
    h = h + h.T - np.diag(h.diagonal())  # upper triangle -> symmetric
    hd = np.asarray(h @ d).ravel()
    assert np.abs(hd - fd_h).max() <= 1e-4 * max(1.0, np.abs(fd_h).max())


@pytest.mark.parametrize(
    "zmp, configs",
    [
        (False, ["lifted:exact", "reduced:exact", "lifted:shifted", "reduced:convexified"]),
        (True, ["lifted:exact", "reduced:exact"]),
    ],
)
def test_formulations_and_hessians_reach_the_same_optimum(zmp, configs):
    """Both formulations are the same NLP, and the convexified Hessian changes only the steps:
    Ipopt reaches the same objective (1e-6 relative) and coefficients."""
    robot = load_robot("g1")
    opts = {"tol": 1e-10, "acceptable_tol": 1e-10, "max_iter": 300}
    out = {}
    for config in configs:
        form, hess = config.split(":")
        nlp = _problem(robot, zmp=zmp, com_acceleration=0.1, formulation=form, hessian=hess)
        r = solve(nlp, "ipopt", opts)
        assert r.success, (config, r.status)
        f_red = float(nlp.reduced(nlp.reduce(r.w))[0])
        g_red = np.array(nlp.reduced(nlp.reduce(r.w))[2]).ravel()
        lb, ub = nlp.reduced_lbg, nlp.reduced_ubg
        assert np.all(g_red >= lb - 1e-6) and np.all(g_red <= ub + 1e-6), config
        out[config] = (f_red, nlp.unpack(r.w)[0])
    f_ref, c_ref = out["lifted:exact"]
    for config, (f, c) in out.items():
        assert abs(f - f_ref) <= 1e-6 * abs(f_ref), config
        assert np.abs(c - c_ref).max() <= 1e-3, config  # same coefficients [rad]


def test_convexified_hessian_is_the_psd_part_of_each_block():
    """H_conv - H_exact is PSD, and equals 0 where every sample block is already PSD."""
    from casretarget.smoothing.convexify import psd_projection

    robot = load_robot("g1")
    ex = _problem(robot, n=10, formulation="lifted")
    cv = _problem(robot, n=10, formulation="lifted", hessian="convexified")
    rng = np.random.default_rng(8)
    x = ex.w0 + 0.01 * rng.normal(size=ex.w0.size)
    lam = rng.normal(size=ex.g.numel())

    def full(nlp, lam_g):
        h = nlp.hess_lag(x, [], 1.0, lam_g).sparse().toarray()
        return h + h.T - np.diag(np.diag(h))

    diff = full(cv, lam) - full(ex, lam)
    assert np.linalg.eigvalsh(diff).min() >= -1e-8 * max(1.0, np.abs(diff).max())
    assert np.abs(diff).max() > 1e-6  # random multipliers make some block indefinite
    z = np.zeros_like(lam)  # constraint curvature off: the blocks are 0, nothing to project
    assert np.abs(full(cv, z) - full(ex, z)).max() <= 1e-12
    sh = _problem(robot, n=10, formulation="lifted", hessian="shifted")
    shift = full(sh, lam) - full(ex, lam)  # a non-negative diagonal, nonzero somewhere
    assert np.abs(shift - np.diag(np.diag(shift))).max() <= 1e-12
    assert np.diag(shift).min() >= 0.0 and np.diag(shift).max() > 1e-6
    a = rng.normal(size=(3, 5, 5))
    p = psd_projection(a + a.transpose(0, 2, 1))
    assert np.linalg.eigvalsh(p).min() >= -1e-12
