"""Lagged dynamics: rows that model a dynamic quantity cheaply in the NLP, corrected by its
exact value measured with Pinocchio at the previous solution.

A term with ``lagged`` (:class:`~casretarget.smoothing.constraints.TorqueLimits`,
:class:`~casretarget.smoothing.constraints.FootWrench`) writes its rows as a model ``g_m(x)``
(symbolic: quasi-static torques; the sole wrenches of the CoM's weight) and gives
:meth:`~casretarget.smoothing.constraints.ConstraintTerm.exact_rows` ``g_ID``: the same rows
of the whole-body inverse dynamics (RNEA with the spline's joint rates and accelerations,
angular momentum included), numeric. After a solve, if the exact measures of these terms are
not within their tolerances, the rows' bounds are shifted by ``-d``, ``d = g_ID - g_m`` at the
current solution, and the problem is solved again from it; at a fixed point ``g_m(x*) +
d(x*) = g_ID(x*)`` is within the bounds exactly. The derivative of ``d`` is left out of the
steps (why: the SX Jacobian of the full dynamics costs ~20x a whole interior-point
iteration, :class:`~casretarget.smoothing.constraints.TorqueLimits`), so the optimum is the
one of the problem with ``d`` frozen; the rounds stop as soon as the exact measures are
within. The model only has to move the way the exact rows move; what it leaves out is in
``d``.

Rounds run only when needed: a motion whose dynamics already fit costs nothing more than the
first solve.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from casretarget.base.errors import SolverError
from casretarget.base.trajectory import Trajectory
from casretarget.check.evaluation import sample_trajectory
from casretarget.smoothing.constraints import ConstraintTerm, Samples
from casretarget.smoothing.derivatives import mapped
from casretarget.smoothing.result import SolveResult

#: Solves after the first at most (``results/bench/dynamics.md``: one round on the shipped
#: problems where any was needed; the video squat at real speed two).
MAX_ROUNDS = 4


@dataclass
class LaggedRounds:
    """What the rounds did (``report.json`` ``solver.dynamics``).

    Attributes:
        rounds: Solves after the first.
        within: Whether the lagged terms' exact measures are within tolerance at the end.
        iterations: Solver iterations of every solve, the first included.
        max_lag_change: Largest change of the lag between the last two rounds, in each
            term's row units (0 without rounds).
        measures: The lagged terms' exact measures (``max_violation`` entries) after each
            solve.
        failed: The solver status of a round that did not solve (its shifted rows can be
            infeasible: the previous solution is kept and reported), else empty.
    """

    rounds: int = 0
    within: bool = True
    iterations: tuple[int, ...] = ()
    max_lag_change: float = 0.0
    measures: tuple[dict, ...] = ()
    failed: str = ""

    def as_dict(self) -> dict:
        """JSON-ready."""
        return {
            "rounds": self.rounds,
            "within": self.within,
            "iterations": list(self.iterations),
            "max_lag_change": self.max_lag_change,
            "measures": [dict(m) for m in self.measures],
            "failed": self.failed,
        }


def lagged_terms(terms: list[ConstraintTerm]) -> list[ConstraintTerm]:
    """The active terms with lagged dynamics."""
    return [t for t in terms if t.lagged and t.active]


def exact_measures(terms: list[ConstraintTerm], s: Samples) -> dict:
    """The terms' ``max_violation`` entries on ``s`` (their exact, numeric measures)."""
    out: dict = {}
    for term in terms:
        out.update(term.violation(term.measure(s)))
    return out


def terms_within(terms: list[ConstraintTerm], mv: dict) -> bool:
    """Whether every term is within its tolerance on its measures ``mv`` (None: not)."""
    return all(all(term.within(mv).values()) for term in terms)


def _frame_block(nlp, term: ConstraintTerm):
    """The :class:`~casretarget.smoothing.nlp.Block` of ``term``'s frame rows."""
    return next(b for b in nlp.blocks if b.kind == term.kind and b.per_frame)


def frame_rows(nlp, w: np.ndarray) -> np.ndarray:
    """The NLP's frame rows at ``w``: (N_T, rows of a sample) (the frame function mapped)."""
    fmap = mapped(nlp.frame_function, nlp.n_frames)
    return np.array(fmap(*nlp.frame_inputs(w))[0]).T


def lag_of(nlp, term: ConstraintTerm, s: Samples, model: np.ndarray) -> np.ndarray:
    """``exact - model`` (N_T, n_rows) of ``term``'s rows, NaN (undefined) as 0.

    Args:
        nlp: The problem (its blocks say where the term's rows are).
        term: A lagged term.
        s: Numeric samples of the solution: on the NLP's samples, or on the frames (then the
            exact rows are interpolated linearly onto the NLP's constraint samples).
        model: :func:`frame_rows` at the solution.
    """
    exact = term.exact_rows(s)
    if exact is None:
        raise SolverError(f"term {term.kind!r} has lagged rows but no exact rows on these samples")
    block, nt = _frame_block(nlp, term), nlp.n_frames
    exact = np.asarray(exact, float)
    if len(exact) != nt:  # measured on the frames, the NLP's rows on its constraint samples
        exact = np.column_stack([np.interp(nlp.time, s.time, col) for col in exact.T])
    rows = model[:, block.start // nt : block.stop // nt]
    return np.nan_to_num(np.asarray(exact, float) - rows)


def shift_bounds(
    nlp, term: ConstraintTerm, lag: np.ndarray, base: tuple, previous: np.ndarray | None = None
) -> None:
    """Set the bounds of ``term``'s frame rows to ``base - lag`` (``lag`` (N_T, n_rows)), or,
    with the ``previous`` round's lag, to the bounds that hold for either: ``lb - min(lag,
    previous) <= g_m <= ub - max(lag, previous)``.

    Why both: with the last lag alone the rounds can swing (``g1_squat_asym``, sole CoP rows:
    the exact margin -4.8, then 8.2 mm after 4 rounds, never within its 10 mm).

    The frame block of a term holds residual r of sample t at ``start + r N_T + t``
    (:func:`casretarget.smoothing.nlp.build_nlp`); the reduced bounds share those rows."""
    block = _frame_block(nlp, term)
    rows = slice(block.start, block.stop)
    now = np.asarray(lag, float)
    low, high = (now, now) if previous is None else (np.minimum(now, previous),
                                                     np.maximum(now, previous))  # fmt: skip
    lb0, ub0 = base
    for lb, ub in ((nlp.lbg, nlp.ubg), (nlp.reduced_lbg, nlp.reduced_ubg)):
        lb[rows] = lb0[rows] - low.T.ravel()
        ub[rows] = ub0[rows] - high.T.ravel()


def run_rounds(
    nlp, solve: Callable[[], SolveResult], result: SolveResult,
    trajectory: Callable[[SolveResult], Trajectory], max_rounds: int = MAX_ROUNDS,
) -> tuple[SolveResult, LaggedRounds]:  # fmt: skip
    """Re-solve with the rows shifted by ``exact - model`` until the exact measures are within.

    Args:
        nlp: The built problem (its bounds and start point are changed in place).
        solve: Solves ``nlp`` from ``nlp.w0``.
        result: The first solve's result.
        trajectory: The trajectory of a result.
        max_rounds: Solves after the first at most.

    Returns:
        The last result that solved (iterations and solve time summed over every solve) and
        the summary.
    """
    terms = lagged_terms(nlp.terms)
    out = LaggedRounds(iterations=(result.iterations,))
    if not terms:
        return result, out
    base = (np.array(nlp.lbg, float), np.array(nlp.ubg, float))
    nlp.lbg, nlp.ubg = base[0].copy(), base[1].copy()
    nlp.reduced_lbg, nlp.reduced_ubg = np.array(nlp.reduced_lbg), np.array(nlp.reduced_ubg)
    total_time, previous = result.solve_time_s, None
    for k in range(max_rounds + 1):
        s = sample_trajectory(nlp.robot, trajectory(result))
        mv = exact_measures(terms, s)
        out.measures, out.within = (*out.measures, mv), terms_within(terms, mv)
        if out.within or k == max_rounds or not result.success:
            break
        model = frame_rows(nlp, np.asarray(result.w, float))
        lags = [lag_of(nlp, t, s, model) for t in terms]
        if previous is not None:
            out.max_lag_change = max(float(np.nanmax(np.abs(a - b))) for a, b in
                                     zip(lags, previous, strict=True))  # fmt: skip
        for i, (term, lag) in enumerate(zip(terms, lags, strict=True)):
            shift_bounds(nlp, term, lag, base, None if previous is None else previous[i])
        previous, nlp.w0 = lags, np.asarray(result.w, float)
        attempt = solve()
        out.rounds, out.iterations = k + 1, (*out.iterations, attempt.iterations)
        total_time += attempt.solve_time_s
        if not attempt.success:  # keep the last solution that solved (it is measured)
            out.failed = attempt.status
            break
        result = attempt
    result.iterations, result.solve_time_s = int(sum(out.iterations)), total_time
    return result, out


__all__ = [
    "MAX_ROUNDS",
    "LaggedRounds",
    "exact_measures",
    "frame_rows",
    "lag_of",
    "lagged_terms",
    "run_rounds",
    "shift_bounds",
    "terms_within",
]
