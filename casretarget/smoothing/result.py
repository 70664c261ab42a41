"""What a solver returns: :class:`SolveResult` holding the decoded :class:`Solution`.

Kept apart from :mod:`casretarget.smoothing.solvers` so that solver modules (e.g. the penalty
solvers) can import it without importing the registry that imports them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pandas as pd


class Unpacks(Protocol):
    """What :meth:`Solution.from_w` needs of the NLP (a ``RetargetingNLP``)."""

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


@dataclass
class Solution:
    """A solution in the problem's own terms.

    Attributes:
        coefficients: Spline coefficients (N_B, N_J) [rad].
        base: Floating base per sample (N_T, 6): x y z [m], roll pitch yaw [rad].
        feet: Fixed foot poses (2, 3): left, right x y [m], yaw [rad].
    """

    coefficients: np.ndarray
    base: np.ndarray
    feet: np.ndarray

    @classmethod
    def from_w(cls, nlp: Unpacks, w: np.ndarray) -> Solution:
        """Decode the NLP's lifted vector ``w``."""
        return cls(*nlp.unpack(w))


@dataclass
class SolveResult:
    """Outcome of one solve.

    Attributes:
        name: Solver name.
        w: Solution in the lifted layout of the NLP (kept while code still reads it; prefer
            :attr:`solution`).
        status: Solver's own status string.
        success: Whether the solver reports success.
        iterations: Iteration count.
        solve_time_s: Wall time of the solve [s].
        history: Per-iteration ``iter``, ``objective``, ``inf_pr``.
        options: Options used (``report.json`` ``solver.options``).
        setup_time_s: Solver set-up before iterating (Ipopt: ``nlpsol`` construction;
            penalty: the penalty function and its gradient) [s].
        solution: ``w`` decoded (set by the solver classes; None only for a result built
            without its NLP).
    """

    name: str
    w: np.ndarray
    status: str
    success: bool
    iterations: int
    solve_time_s: float
    history: pd.DataFrame = field(default_factory=pd.DataFrame)
    options: dict[str, Any] = field(default_factory=dict)
    setup_time_s: float = 0.0
    solution: Solution | None = None

    def decoded(self, nlp: Unpacks) -> SolveResult:
        """This result with :attr:`solution` filled in from ``w`` (if not yet)."""
        if self.solution is None:
            self.solution = Solution.from_w(nlp, self.w)
        return self
