"""The preconditioned projected L-BFGS (casretarget.smoothing.lbfgs) on problems with known
answers."""

import numpy as np
import pytest
from scipy.optimize import minimize as scipy_minimize

from casretarget.smoothing import lbfgs

OPTS = {"max_iter": 500, "memory": 10, "ftol": 1e-15, "gtol": 1e-10, "refresh": 10}


class Quadratic:
    """``phi = z A z / 2 - b z`` on a box (an ill-conditioned, coupled A)."""

    def __init__(self, n: int = 30, cond: float = 1e6, seed: int = 0, box: float = np.inf):
        rng = np.random.default_rng(seed)
        q, _ = np.linalg.qr(rng.standard_normal((n, n)))
        self.a = q @ np.diag(np.geomspace(1.0, cond, n)) @ q.T
        self.b = rng.standard_normal(n) * 10.0
        self.zlo, self.zhi = np.full(n, -box), np.full(n, box)
        self.calls = 0

    def value_gradient(self, z):
        self.calls += 1
        return self.value(z), self.a @ z - self.b

    def value(self, z):
        return float(0.5 * z @ self.a @ z - self.b @ z)

    def project(self, z):
        return z


def test_two_loop_satisfies_the_secant_equation():
    """BFGS's inverse update maps the newest y onto its s, whatever H_0."""
    rng = np.random.default_rng(1)
    mem = lbfgs.Memory(5)
    a = np.diag(rng.uniform(1, 10, 8))
    for _ in range(3):
        s = rng.standard_normal(8)
        assert mem.push(s, a @ s)
    s, y, _ = mem.pairs[-1]
    assert np.allclose(mem.apply(y, lambda v: 3.0 * v), s, rtol=1e-12, atol=1e-12)
    assert not mem.push(np.ones(8), -np.ones(8))  # negative curvature is skipped
    assert len(mem.pairs) == 3


def test_exact_preconditioner_solves_a_quadratic_in_one_step():
    p = Quadratic()
    ainv = np.linalg.inv(p.a)
    r = lbfgs.minimise(p, np.zeros(len(p.b)), lambda z, held, mu: lambda v: ainv @ v, OPTS)
    assert r.iterations <= 3 and r.stationary  # the step, then rounding-level ones
    assert np.allclose(r.z, np.linalg.solve(p.a, p.b), rtol=1e-8, atol=1e-8)


def test_preconditioning_cuts_iterations_and_bounds_hold():
    """On a boxed, ill-conditioned quadratic the answer is scipy L-BFGS-B's (the KKT point),
    the box holds at every step, and an inexact model as H_0 beats the identity."""
    p = Quadratic(box=0.5)
    z0 = np.zeros(len(p.b))
    ref = scipy_minimize(
        lambda z: p.value_gradient(z), z0, jac=True, method="L-BFGS-B",
        bounds=list(zip(p.zlo, p.zhi, strict=True)), options={"ftol": 1e-15, "gtol": 1e-10,
        "maxiter": 20000},
    )  # fmt: skip
    seen = []

    def log(it):
        seen.append(it)

    model = p.a + 0.1 * np.diag(np.diag(p.a))  # an inexact model

    def refresh(z, held, mu):  # its inverse on the free variables (as penalty's HELD rows)
        free = ~held
        inv = np.linalg.inv(model[np.ix_(free, free)])

        def h0(v):
            out = np.zeros_like(v)
            out[free] = inv @ v[free]
            return out

        return h0

    pre = lbfgs.minimise(p, z0, refresh, {**OPTS, "max_iter": 5000}, log)
    ident = lambda v: v  # noqa: E731
    plain = lbfgs.minimise(p, z0, lambda z, held, mu: ident, {**OPTS, "max_iter": 5000})
    for r in (pre, plain):
        assert np.all(r.z >= p.zlo) and np.all(r.z <= p.zhi)
        assert p.value(r.z) == pytest.approx(ref.fun, rel=1e-7, abs=1e-9)
    assert np.abs(pre.z - ref.x).max() < 1e-4
    assert pre.iterations * 2 < plain.iterations  # measured 486 against 1723
    assert seen == list(range(1, pre.iterations + 1))
    active = (ref.x <= p.zlo + 1e-9) | (ref.x >= p.zhi - 1e-9)
    assert active.any()  # the box matters here


def test_preconditioner_is_refreshed_on_schedule():
    p = Quadratic(cond=1e3)
    calls = []

    def refresh(z, held, mu):
        calls.append(z.copy())
        return lambda v: v / np.diag(p.a)

    r = lbfgs.minimise(p, np.zeros(len(p.b)), refresh, {**OPTS, "refresh": 4})
    assert r.iterations > 4
    assert r.refreshes == len(calls) == -(-r.iterations // 4)  # at 0, 4, 8, ...
