"""Projected L-BFGS with a preconditioner as its initial inverse Hessian.

The limited-memory quasi-Newton method of the paper's penalty problem, in the form that
converges on it: the two-loop recursion (Nocedal & Wright, Algorithm 7.4) with ``H_0 = M^{-1}``,
``M`` a positive definite model of the Hessian supplied by the caller (``penalty``: the
penalty's Gauss-Newton matrix, refreshed every few iterations), instead of L-BFGS-B's scalar
``H_0 = (s.y / y.y) I``. Box bounds are kept by the active set of :meth:`Problem.held`
variables (at a bound, gradient pointing out: zero direction) and a projected backtracking
(Armijo) search.

Why a preconditioner: the penalty's curvature spans lambda / s^2 on the contact rows against
~1 on the fit, coupled through every joint of a leg. Measured on demo_squat (one run each,
``penalty`` continuation, 500 iterations per round at most):

* scipy's L-BFGS-B: every round at its cap, 15 rounds, 7500 iterations, still outside
  tolerance (``results/bench/solvers.md`` before this module);
* L-BFGS-B on variables scaled by the square root of the Gauss-Newton diagonal: worse
  (phi 1e2 ... 1e4 after 7 rounds against 1.0 unscaled): the diagonal misses the coupling;
* this method, ``H_0`` the factorised Gauss-Newton matrix refreshed every 10 iterations,
  smoothed hinge 0.5, lambda0 1e-4: 4 rounds, 472 iterations, 38 s, within tolerance,
  objective 0.8 % above Ipopt's; with the exact hinge (``smoothing: 0``) 12 rounds, 2625
  iterations, 222 s, within tolerance.

Tried and dropped (same problem, first round, 200 iterations): refreshing every iteration
(phi 32.6 against 2.85 with every 10: the memory's pairs and a stale ``H_0`` do better than
``H_0`` alone); Marquardt damping adapted by the gain ratio, with rejected steps re-solved
(13.8; over the whole continuation 4034-4908 iterations against 472); the lifted CoM's tie as
a penalty inside a round, projected at its end (TALOS: max_rounds). Newton itself
(``penalty-gn``'s Levenberg-Marquardt) is stationary at phi 0.42 in 44 iterations of that
round: L-BFGS stays the slower of the two, as in the paper's comparison it is the cheap one
per iteration.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

#: ``refresh``'s answer: ``v -> M^{-1} v``.
Preconditioner = Callable[[np.ndarray], np.ndarray]
ARMIJO = 1e-4  # sufficient decrease along the projected path
MAX_BACKTRACK = 30  # halvings of the step before a round gives up


class Problem(Protocol):
    """What the method needs of the problem it minimises."""

    zlo: np.ndarray
    zhi: np.ndarray

    def value_gradient(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """phi and its gradient at ``z`` (a point returned by :meth:`project`)."""
        ...

    def value(self, z: np.ndarray) -> float:
        """phi at ``z``."""
        ...

    def project(self, z: np.ndarray) -> np.ndarray:
        """``z`` onto the problem's manifold of accepted points (identity when none)."""
        ...


@dataclass
class Memory:
    """The last ``size`` curvature pairs ``(s, y)`` and the two-loop recursion.

    Attributes:
        size: Pairs kept.
        pairs: ``(s, y, 1 / s.y)``, oldest first.
    """

    size: int
    pairs: deque = field(default_factory=deque)

    def push(self, s: np.ndarray, y: np.ndarray) -> bool:
        """Keep the pair if its curvature ``s.y`` is positive enough (else skip it)."""
        sy = float(s @ y)
        if sy <= 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):  # also sy <= 0
            return False
        self.pairs.append((s, y, 1.0 / sy))
        while len(self.pairs) > self.size:
            self.pairs.popleft()
        return True

    def apply(
        self,
        g: np.ndarray,
        h0: Callable[[np.ndarray], np.ndarray],
        free: np.ndarray | None = None,
    ) -> np.ndarray:
        """``H g`` with ``H`` the L-BFGS inverse Hessian built on ``H_0 = h0``; with ``free``,
        on the subspace of the free variables (the pairs' held components dropped, as in
        the reduced quasi-Newton matrix of an active-set method)."""
        q = g.copy()
        pairs = [(s, y, r) if free is None else _restricted(s, y, free) for s, y, r in self.pairs]
        pairs = [pr for pr in pairs if pr is not None]
        alpha = []
        for s, y, rho in reversed(pairs):
            a = rho * float(s @ q)
            alpha.append(a)
            q -= a * y
        r = h0(q)
        if free is not None:
            r = np.where(free, r, 0.0)
        for (s, y, rho), a in zip(pairs, reversed(alpha), strict=True):
            b = rho * float(y @ r)
            r += (a - b) * s
        return r


def _restricted(s: np.ndarray, y: np.ndarray, free: np.ndarray):
    """The pair on the free variables, or None if its curvature there is not positive."""
    sf, yf = np.where(free, s, 0.0), np.where(free, y, 0.0)
    sy = float(sf @ yf)
    if sy <= 1e-12 * float(np.linalg.norm(sf) * np.linalg.norm(yf)):
        return None
    return sf, yf, 1.0 / sy


@dataclass
class RoundResult:
    """The end of one minimisation.

    Attributes:
        z: Last accepted point.
        iterations: Accepted steps.
        stationary: Ended on the stopping rule (not the cap nor a failed search).
        refreshes: Preconditioner refreshes.
    """

    z: np.ndarray
    iterations: int
    stationary: bool
    refreshes: int


def _held(p: Problem, z: np.ndarray, grad: np.ndarray) -> np.ndarray:
    return ((z <= p.zlo) & (grad > 0)) | ((z >= p.zhi) & (grad < 0))


def _search(p: Problem, z, phi, pg, d) -> tuple[np.ndarray, float, np.ndarray, float] | None:
    """Projected backtracking from ``z`` along ``d``: ``(z, phi, grad, step)`` of the first
    point with sufficient decrease (the full step first, with its gradient), or None if none
    decreases phi."""
    a = 1.0
    for k in range(MAX_BACKTRACK):
        z_new = p.project(np.clip(z + a * d, p.zlo, p.zhi))
        if k == 0:
            phi_new, grad = p.value_gradient(z_new)
        else:
            phi_new, grad = p.value(z_new), None
        if phi_new <= phi + ARMIJO * float(pg @ (z_new - z)):
            return z_new, phi_new, (p.value_gradient(z_new)[1] if grad is None else grad), a
        a *= 0.5
    return None


def minimise(
    p: Problem,
    z: np.ndarray,
    refresh: Callable[[np.ndarray, np.ndarray, float], Preconditioner],
    options: dict,
    log: Callable[[int], None] | None = None,
) -> RoundResult:
    """Minimise phi from ``z`` (projected L-BFGS, preconditioned).

    Args:
        p: The problem.
        z: Start (inside the box, projected).
        refresh: ``refresh(z, held, mu) -> h0``: the preconditioner ``v -> M^{-1} v`` at
            ``z`` with the ``held`` variables frozen, ``M = K + mu diag(K)`` with the damping
            ``mu = options['damping']``; called at the start and every ``options['refresh']``
            iterations.
        options: ``max_iter``, ``memory``, ``ftol`` (relative decrease of phi, L-BFGS-B's
            rule ``(phi_k - phi_k+1) / max(|phi_k|, |phi_k+1|, 1)``), ``gtol`` (projected
            gradient, inf-norm), ``refresh`` (iterations between refreshes), ``damping``.
        log: Called with the iteration number after each accepted step.
    """
    mem = Memory(int(options["memory"]))
    phi, grad = p.value_gradient(z)
    every, n_ref = max(int(options["refresh"]), 1), 0
    h0: Preconditioner | None = None
    mu = float(options.get("damping", 1e-8))
    for it in range(int(options["max_iter"])):
        held = _held(p, z, grad)
        pg = np.where(held, 0.0, grad)
        if np.abs(pg).max(initial=0.0) <= options["gtol"]:
            return RoundResult(z, it, True, n_ref)
        if h0 is None or it % every == 0:
            h0, n_ref = refresh(z, held, mu), n_ref + 1
        d = -mem.apply(pg, h0, None if not held.any() else ~held)
        if float(pg @ d) >= 0:  # not a descent direction: drop the memory
            mem.pairs.clear()
            d = np.where(held, 0.0, -h0(pg))
        found = _search(p, z, phi, pg, d)
        if found is None:
            return RoundResult(z, it, False, n_ref)
        z_new, phi_new, grad_new, _ = found
        mem.push(z_new - z, grad_new - grad)
        decrease = (phi - phi_new) / max(abs(phi), abs(phi_new), 1.0)
        z, phi, grad = z_new, phi_new, grad_new
        if log is not None:
            log(it + 1)
        if decrease <= options["ftol"]:
            return RoundResult(z, it + 1, True, n_ref)
    return RoundResult(z, int(options["max_iter"]), False, n_ref)


__all__ = ["Memory", "Problem", "RoundResult", "minimise"]
