"""Solvers for a built :class:`~casretarget.smoothing.nlp.RetargetingNLP`: a registry by name.

Each solver is a class with a ``name``, its ``Options`` dataclass
(:mod:`casretarget.config.solver_options`, which also lists the valid names for problem files
and the CLI) and ``solve(nlp) -> SolveResult`` holding the decoded
:class:`~casretarget.smoothing.result.Solution` (and the lifted ``w``):

* ``ipopt`` (:class:`Ipopt`): CasADi ``nlpsol`` with exact Hessian, linear solver selectable
  (``linear_solver: mumps`` default; ``spral`` also ships in the casadi wheel), warm-started
  from the unconstrained least-squares fit.
* ``penalty`` (:class:`Penalty`): the reference paper's method. ``cost + sum_k lambda_k
  sum(max(g - ub', 0)^2 + max(lb' - g, 0)^2)`` over the same constraint rows, in tolerance
  units, minimised by L-BFGS preconditioned by the penalty's Gauss-Newton matrix
  (:mod:`casretarget.smoothing.lbfgs`; ``precondition: none``: scipy's L-BFGS-B) on the
  reduced formulation (q_t = B_t C substituted;
  a lifted CoM projected onto its tie) with a lambda continuation; joint limits are box
  bounds (:mod:`casretarget.smoothing.penalty`).
* ``penalty-gn`` (:class:`PenaltyGN`): the same penalty problem (hinge smoothed) by
  Levenberg-Marquardt with its exact Hessian, assembled and factorised like the interior
  point's Newton matrix (:func:`casretarget.smoothing.penalty.solve_penalty_gn`).
* ``interior-point`` (:class:`InteriorPoint`): casretarget's own primal-dual interior point
  (:mod:`casretarget.smoothing.interior`) on the reduced formulation, its condensed Newton
  matrix factorised in time order (issue #14: fewer, cheaper iterations than Ipopt + MUMPS on
  the same rows).
* ``unconstrained`` (:class:`Unconstrained`): the least-squares spline fit alone; the base
  follows :attr:`Solver.reference_base` (the measured pelvis scaled to the robot) or is held
  at the standing pose.

Adding a solver = an options class registered in ``SOLVER_OPTIONS`` and a :class:`Solver`
subclass in :data:`SOLVERS` (the two registries are checked to hold the same names).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import ClassVar

import casadi as ca
import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from casretarget.base import progress
from casretarget.base.errors import SolverError, unknown_name
from casretarget.config.solver_options import (
    SOLVER_OPTIONS,
    InteriorPointOptions,
    IpoptOptions,
    PenaltyGNOptions,
    PenaltyOptions,
    SolverOptions,
    UnconstrainedOptions,
)
from casretarget.smoothing.constraints import default_penalty_weights
from casretarget.smoothing.nlp import RetargetingNLP
from casretarget.smoothing.result import Solution, SolveResult

__all__ = [
    "DEFAULT_LAMBDA",
    "SOLVERS",
    "InteriorPoint",
    "Ipopt",
    "Penalty",
    "PenaltyGN",
    "Solution",
    "SolveResult",
    "Solver",
    "Unconstrained",
    "make_solver",
    "solve",
    "solve_ipopt",
    "solve_unconstrained",
]

# Per constraint kind, in the residual's own units: each term's ``penalty_weight``
# (casretarget.smoothing.constraints).
DEFAULT_LAMBDA = default_penalty_weights()


class IterationCallback(ca.Callback):
    """Ipopt's per-iteration hook (``iteration_callback``): one :func:`progress.advance` with
    the iteration's objective. It copies the iterate once per iteration (~50k doubles on the
    G1 squat: microseconds against ~0.5 s per iteration) and only runs while a progress display
    is shown."""

    def __init__(self, n_x: int, n_g: int) -> None:
        ca.Callback.__init__(self)
        self.n_x, self.n_g, self.k = n_x, n_g, 0
        self.construct("progress", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.n_x)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.n_g)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.k += 1
        progress.advance(f"iteration {self.k - 1}, objective {float(arg[1]):.5g}")
        return [0]


class Solver:
    """Base of the solver classes: ``Solver(options).solve(nlp) -> SolveResult``.

    Attributes:
        options: This solver's options (an ``Options`` instance; a mapping is validated).
        reference_base: (N_T, 6) base trajectory [x y z roll pitch yaw] for solvers that do
            not optimise the base (``unconstrained``); None: the standing pose.
    """

    name: ClassVar[str] = ""
    Options: ClassVar[type[SolverOptions]] = SolverOptions
    constrained: ClassVar[bool] = True  # meets the constraint rows (failure report, exit code)
    uses_reference_base: ClassVar[bool] = False  # follows reference_base instead of optimising
    # NLP formulation the solver needs, when it needs one (``solver.options.formulation``
    # otherwise; see casretarget.smoothing.nlp)
    formulation: ClassVar[str | None] = None
    hessian: ClassVar[str | None] = None  # likewise ``solver.options.hessian``

    def __init__(self, options: SolverOptions | Mapping | None = None) -> None:
        if isinstance(options, self.Options):
            self.options: SolverOptions = options
        elif isinstance(options, SolverOptions):
            raise SolverError(f"solver {self.name!r} given options of solver {options.name!r}")
        else:
            self.options = self.Options.from_dict(dict(options or {}))
        self.reference_base: np.ndarray | None = None

    def solve(self, nlp: RetargetingNLP) -> SolveResult:
        """Solve a built problem."""
        raise NotImplementedError

    @property
    def fallback(self) -> str:
        """What the pipeline does when this solver ends without success: ``ipopt`` (solve
        again with Ipopt on the reference formulation) or ``none``."""
        return str(getattr(self.options, "fallback", "none"))


class Ipopt(Solver):
    """Ipopt with the exact Hessian (:class:`~casretarget.config.solver_options.IpoptOptions`)."""

    name = IpoptOptions.name
    Options = IpoptOptions

    def solve(self, nlp: RetargetingNLP) -> SolveResult:
        """Solve with Ipopt (exact Hessian).

        Options (``self.options``): ``linear_solver`` (mumps|spral|ma27..), ``max_iter``,
        ``tol``, ``print_level``, ``mu_strategy``, ``exact_hessian``, and any ``ipopt.*`` key
        passed through.
        """
        opts = self.options.to_dict()
        for key in ("formulation", "hessian"):  # chosen when the NLP is built (build_nlp)
            opts.pop(key, None)
        hessian = opts.pop("exact_hessian", "blocks")
        if hessian not in ("blocks", "casadi"):
            raise SolverError(unknown_name("exact_hessian", hessian, ["blocks", "casadi"]))
        valid_ls = ("mumps", "spral", "ma27", "ma57", "ma77", "ma86", "ma97")
        if opts["linear_solver"] not in valid_ls:
            raise SolverError(unknown_name("linear solver", opts["linear_solver"], valid_ls))
        ipopt = {f"ipopt.{k}": v for k, v in opts.items()}
        ipopt.update({"print_time": False, "ipopt.sb": "yes"})
        if nlp.jac_g is not None and hessian == "blocks":
            ipopt["jac_g"] = nlp.jac_g
        exact = opts.get("hessian_approximation", "exact") == "exact"
        if nlp.hess_lag is not None and hessian == "blocks" and exact:
            ipopt["hess_lag"] = nlp.hess_lag
        if opts["linear_solver"] == "spral":
            ipopt.setdefault("ipopt.spral_use_gpu", "no")
        callback = None
        if progress.active():  # one progress.advance() per Ipopt iteration
            callback = IterationCallback(int(nlp.w.numel()), int(nlp.g.numel()))
            ipopt["iteration_callback"] = callback
        t_setup = time.perf_counter()
        try:
            solver = ca.nlpsol("retarget", "ipopt", {"x": nlp.w, "f": nlp.f, "g": nlp.g}, ipopt)
        except RuntimeError as e:
            raise SolverError(
                f"Ipopt could not be set up with options {opts}: {str(e).splitlines()[-1]}"
            ) from None
        t0 = time.perf_counter()
        setup = t0 - t_setup
        sol = solver(x0=nlp.w0, lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg, ubg=nlp.ubg)
        dt = time.perf_counter() - t0
        st = solver.stats()
        it = st.get("iterations", {})
        hist = pd.DataFrame(
            {
                "iter": np.arange(len(it.get("obj", []))),
                "objective": it.get("obj", []),
                "inf_pr": it.get("inf_pr", []),
            }
        )
        return SolveResult(
            "ipopt",
            np.array(sol["x"]).ravel(),
            st["return_status"],
            bool(st["success"]),
            int(st.get("iter_count", len(hist) - 1)),
            dt,
            hist,
            opts,
            setup,
        ).decoded(nlp)


class Penalty(Solver):
    """The paper's penalty method: squared hinges in tolerance units, L-BFGS, a lambda
    continuation (:func:`casretarget.smoothing.penalty.solve_penalty`)."""

    name = PenaltyOptions.name
    Options = PenaltyOptions
    formulation = "reduced"  # rows and Jacobian of the reduced NLP (no lifting ties)
    hessian = "blocks"  # penalty-gn assembles its Newton matrix from the per-sample blocks

    def solve(self, nlp: RetargetingNLP) -> SolveResult:
        from casretarget.smoothing.penalty import solve_penalty as solve_continuation

        return solve_continuation(nlp, self.options.to_dict()).decoded(nlp)


class PenaltyGN(Penalty):
    """The same penalty problem by Levenberg-Marquardt on its exact, condensed Hessian
    (:func:`casretarget.smoothing.penalty.solve_penalty_gn`)."""

    name = PenaltyGNOptions.name
    Options = PenaltyGNOptions

    def solve(self, nlp: RetargetingNLP) -> SolveResult:
        from casretarget.smoothing.penalty import solve_penalty_gn

        return solve_penalty_gn(nlp, self.options.to_dict()).decoded(nlp)


class InteriorPoint(Solver):
    """casretarget's primal-dual interior point on the time-ordered condensed Newton matrix of
    the reduced formulation (:mod:`casretarget.smoothing.interior`)."""

    name = InteriorPointOptions.name
    Options = InteriorPointOptions
    formulation = "reduced"
    hessian = "blocks"  # it assembles its own Newton matrix from the per-sample blocks

    def solve(self, nlp: RetargetingNLP) -> SolveResult:
        from casretarget.smoothing.interior import InteriorPointSettings, solve_interior_point

        opts = self.options.to_dict()
        for key, valid in (
            ("mu_strategy", ["adaptive", "monotone"]),
            ("factorisation", ["fronts", "superlu"]),
            ("compile", ["yes", "no"]),
            ("fallback", ["ipopt", "none"]),
        ):
            if opts[key] not in valid:
                raise SolverError(unknown_name(f"solver.options.{key}", opts[key], valid))
        opts.pop("fallback")  # the pipeline's (casretarget.pipeline.smooth), not the solver's
        known = set(InteriorPointSettings.__dataclass_fields__)
        unknown = sorted(set(opts) - known)
        if unknown:
            raise SolverError(unknown_name("interior-point option", unknown[0], sorted(known)))
        return solve_interior_point(nlp, InteriorPointSettings(**opts)).decoded(nlp)


class Unconstrained(Solver):
    """The least-squares spline fit alone (:func:`solve_unconstrained`)."""

    name = UnconstrainedOptions.name
    Options = UnconstrainedOptions
    constrained = False
    uses_reference_base = True

    def solve(self, nlp: RetargetingNLP) -> SolveResult:
        opts = {**self.options.to_dict(), "base": self.reference_base}
        return solve_unconstrained(nlp, opts).decoded(nlp)


def solve_ipopt(nlp: RetargetingNLP, options: Mapping | None = None) -> SolveResult:
    """Solve with Ipopt (:meth:`Ipopt.solve`; ``options`` as in ``IpoptOptions``)."""
    return Ipopt(options).solve(nlp)


def solve_unconstrained(nlp: RetargetingNLP, options: dict | None = None) -> SolveResult:
    """The baseline: least-squares spline fit; base from ``options['base']`` or held.

    Args:
        nlp: The built problem (only its initial guess is used).
        options: ``base``: (N_T, 6) base trajectory [x y z roll pitch yaw] to use (e.g. from
            the measured pelvis); default: the robot's standing base pose at every sample.
    """
    opts = dict(options or {})
    c, _, feet = nlp.unpack(nlp.w0)
    base = opts.pop("base", None)
    if base is None:
        st = nlp.robot.standing
        base = np.tile(
            np.r_[st[:3], Rotation.from_quat(st[3:7]).as_euler("xyz")], (nlp.n_frames, 1)
        )
    hist = pd.DataFrame(
        {
            "iter": [0],
            "objective": [float(nlp.reduced(nlp.reduce(nlp.pack(c, base, feet)))[0])],
            "inf_pr": [np.nan],
        }
    )
    return SolveResult(
        "unconstrained",
        nlp.pack(c, np.asarray(base), feet),
        "least_squares",
        True,
        1,
        0.0,
        hist,
        opts,
    )


SOLVERS: dict[str, type[Solver]] = {
    c.name: c for c in (Ipopt, Penalty, PenaltyGN, InteriorPoint, Unconstrained)
}
if set(SOLVERS) != set(SOLVER_OPTIONS):  # a solver registered in one registry only
    raise ImportError(f"solver registries differ: {sorted(SOLVERS)} vs {sorted(SOLVER_OPTIONS)}")


def make_solver(name: str, options: SolverOptions | Mapping | None = None) -> Solver:
    """The solver of that name with its options (a mapping is validated).

    Raises:
        SolverError: Unknown name (lists the valid ones).
        ConfigError: Unknown or malformed option.
    """
    if name not in SOLVERS:
        raise SolverError(unknown_name("solver", name, SOLVERS))
    return SOLVERS[name](options)


def solve(nlp: RetargetingNLP, name: str = "ipopt", options: Mapping | None = None) -> SolveResult:
    """Solve a built problem with the solver of that name (see :data:`SOLVERS`).

    ``options["base"]`` (``unconstrained``): its reference base trajectory, as before the
    solver classes.
    """
    opts = dict(options or {})
    base = opts.pop("base", None)
    solver = make_solver(name, opts)
    solver.reference_base = base
    return solver.solve(nlp)
