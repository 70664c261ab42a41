"""Per-solver options: one frozen dataclass per solver name, each default written once.

:data:`SOLVER_OPTIONS` maps every solver name to its options class; it is the list of valid
solver names of a problem file and of the CLI (``solver.name``, ``--solver``), and the valid
keys of the ``penalty:`` section come from the classes that read it (``section``). The solver
classes themselves (:mod:`casretarget.smoothing.solvers`) sit a stage above the configuration;
each names its options class here, and that module checks at import that both registries hold
the same names.

Option values are validated with :mod:`casretarget.base.fields` (``solver.options.max_iter:
must be an integer >= 0, got 'many'``). Ipopt takes any further ``key: value`` and passes it
on as ``ipopt.<key>`` (``passthrough``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from casretarget.base import fields as cf
from casretarget.base.fields import Where


def option(default: Any, kind: str) -> Any:
    """A dataclass field of an options class: ``kind`` in integer | number (> 0) |
    nonnegative | string | weights."""
    if isinstance(default, dict):
        return field(default_factory=lambda: dict(default), metadata={"kind": kind})
    return field(default=default, metadata={"kind": kind})


def _value(d: dict, key: str, kind: str, where: Where) -> Any:
    if kind == "integer":
        return cf.integer(d, key, where, ge=0)
    if kind == "number":
        return cf.number(d, key, where, gt=0)
    if kind == "nonnegative":
        return cf.number(d, key, where, ge=0)
    if kind == "string":
        return cf.string(d, key, where)
    w = where.at(key)  # weights: a mapping of positive numbers
    m = cf.mapping(d[key], w)
    return {str(k): cf.number(m, k, w, gt=0) for k in m}


@dataclass(frozen=True)
class SolverOptions:
    """Base of the options classes.

    Attributes:
        extra: Further options handed to the backend unchanged (``passthrough`` classes only).
    """

    name: ClassVar[str] = ""
    passthrough: ClassVar[bool] = False  # unknown keys go to ``extra`` instead of an error
    section: ClassVar[str | None] = None  # top-level problem section it also reads
    # The numeric keys every solver's options convert when present (as before the classes).
    common: ClassVar[dict[str, str]] = {
        "max_iter": "integer",
        "memory": "integer",
        "print_level": "integer",
        "tol": "number",
        "ftol": "number",
        "gtol": "number",
        "acceptable_tol": "number",
        "constr_viol_tol": "number",
    }

    aliases: ClassVar[dict[str, str]] = {}  # file key -> attribute (``lambda`` -> ``lambda_``)

    extra: dict = field(default_factory=dict)

    @classmethod
    def _attributes(cls) -> dict[str, dataclasses.Field]:
        """File key -> field of the named options."""
        back = {v: k for k, v in cls.aliases.items()}
        return {back.get(f.name, f.name): f for f in dataclasses.fields(cls) if f.name != "extra"}

    @classmethod
    def keys(cls) -> list[str]:
        """The named option keys as written in files (``extra`` excluded)."""
        return list(cls._attributes())

    @classmethod
    def validate(cls, raw: Mapping | None, where: Where) -> dict[str, Any]:
        """The options given in ``raw``, checked and converted (only the keys given).

        Raises:
            ConfigError: Not a mapping, unknown key (non-passthrough; lists the valid keys),
                a value of the wrong type or range.
        """
        d = cf.mapping(raw, where)
        if not cls.passthrough:
            cf.check_keys(d, cls.keys(), where)
        kinds = {**cls.common, **{k: f.metadata["kind"] for k, f in cls._attributes().items()}}
        return {k: _value(d, k, kinds[k], where) if k in kinds else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, raw: Mapping | None, where: Where | None = None) -> SolverOptions:
        """Options from a mapping (validated; absent keys take the defaults)."""
        d = cls.validate(raw, where or Where(f"<{cls.name} options>"))
        attrs = {k: f.name for k, f in cls._attributes().items()}
        return cls(
            **{attrs[k]: v for k, v in d.items() if k in attrs},
            extra={k: v for k, v in d.items() if k not in attrs},
        )

    def to_dict(self) -> dict[str, Any]:
        """The options as one flat dict: named fields (defaults filled in), then ``extra``."""
        named = {k: getattr(self, f.name) for k, f in self._attributes().items()}
        return {**named, **self.extra}


@dataclass(frozen=True)
class IpoptOptions(SolverOptions):
    """Ipopt (exact Hessian). Further keys are passed as ``ipopt.<key>``.

    Attributes:
        linear_solver: mumps | spral | ma27 | ma57 | ma77 | ma86 | ma97 (spral ships in the
            casadi wheel).
        max_iter: Iteration limit.
        tol: Ipopt's convergence tolerance.
        print_level: Ipopt's output level (0: quiet).
        mu_strategy: Barrier update (adaptive: fewer iterations here than monotone).
        exact_hessian: blocks (the per-sample sparse Hessian/Jacobian of
            :mod:`casretarget.smoothing.derivatives`) | casadi (CasADi's own).
    """

    name: ClassVar[str] = "ipopt"
    passthrough: ClassVar[bool] = True

    linear_solver: str = option("mumps", "string")
    max_iter: int = option(500, "integer")
    tol: float = option(1e-6, "number")
    print_level: int = option(0, "integer")
    mu_strategy: str = option("adaptive", "string")
    exact_hessian: str = option("blocks", "string")


@dataclass(frozen=True)
class PenaltyOptions(SolverOptions):
    """The penalty method (also read from the problem's ``penalty:`` section): squared hinges
    in tolerance units with a lambda continuation (:mod:`casretarget.smoothing.penalty`,
    whose ``DEFAULTS`` give the measured reasons for these values).

    Attributes:
        max_iter: Inner iterations per round (L-BFGS-B 500; ``penalty-gn``: 80).
        memory: L-BFGS pairs kept.
        ftol: Relative decrease below which an inner solve is stationary.
        gtol: Projected-gradient norm below which an inner solve is stationary.
        lambda_: ``lambda`` in files: initial weight per constraint kind (> 0) of one
            tolerance unit squared; kinds not given start at ``lambda0``.
        lambda0: Initial weight of every other kind.
        growth: Factor on lambda per round for the kinds still outside tolerance.
        max_rounds: Continuation rounds at most.
        shrink: Band tightening [tolerance units].
        smoothing: Width of the smoothed hinge ``(x + sqrt(x^2 + eps^2)) / 2`` [tolerance
            units]; 0: the paper's ``max(x, 0)``.
        precondition: gauss-newton (L-BFGS with the factorised Gauss-Newton matrix of the
            penalty as its initial inverse Hessian, :mod:`casretarget.smoothing.lbfgs`) |
            none (scipy's L-BFGS-B, scalar initial Hessian). ``penalty`` only.
        refresh: Iterations between refreshes of the preconditioner.
        damping: Marquardt damping ``mu`` of the preconditioner (``K + mu diag(K)``, raised
            x10 until positive definite).
        multipliers: yes (each round shifts the hinges by the multiplier estimates of the
            last: the Powell-Hestenes-Rockafellar augmented Lagrangian, lambda raised only
            where a violation fell by less than 4x) | no (the plain penalty; ``penalty-gn``).
    """

    name: ClassVar[str] = "penalty"
    section: ClassVar[str | None] = "penalty"
    aliases: ClassVar[dict[str, str]] = {"lambda": "lambda_"}

    max_iter: int = option(500, "integer")  # L-BFGS-B iterations per round
    memory: int = option(20, "integer")
    ftol: float = option(1e-7, "number")
    gtol: float = option(1e-8, "number")
    lambda_: dict = option({}, "weights")
    # measured with the preconditioned L-BFGS (casretarget.smoothing.lbfgs): demo_squat with
    # lambda0 1e-2 and the exact hinge 15 rounds, outside tolerance; 1e-4 and smoothing 0.5:
    # 4 rounds, 472 iterations, within tolerance (exact hinge: 2625 iterations)
    lambda0: float = option(1e-4, "number")
    growth: float = option(10.0, "number")
    max_rounds: int = option(15, "integer")
    shrink: float = option(0.02, "number")
    smoothing: float = option(0.5, "nonnegative")
    # measured (L-BFGS-B, 500 per round, 15 rounds): G1 squat without: max_rounds, foot tilt
    # 0.52 deg of 0.5 (20 rounds: inside, objective 10.6 against Ipopt's 0.0090); with: inside,
    # objective 0.0227; demo with 2000 per round: stationary and inside, objective 0.0034
    multipliers: str = option("yes", "string")
    # L-BFGS's initial inverse Hessian: gauss-newton | none (casretarget.smoothing.lbfgs)
    precondition: str = option("gauss-newton", "string")
    refresh: int = option(10, "integer")  # iterations between preconditioner refreshes
    damping: float = option(1e-8, "number")  # Marquardt damping of the preconditioner


@dataclass(frozen=True)
class PenaltyGNOptions(PenaltyOptions):
    """The penalty problem with Levenberg-Marquardt steps on its exact Hessian (same keys as
    ``penalty``; at most 80 steps per round)."""

    name: ClassVar[str] = "penalty-gn"

    smoothing: float = option(0.5, "nonnegative")
    # measured: TALOS squat with lambda0 1e-2 ended 8x above Ipopt's objective, not stationary
    # after 15 rounds (its start is 85 tolerance units outside: the first rounds trade the
    # fit for feasibility); 1e-4: 4 rounds, 122 iterations, within tolerance
    lambda0: float = option(1e-4, "number")

    # measured (lambda0 1e-4, one run each): 40 -> 80 per round, full G1 trial 247 -> 137
    # iterations (6 rounds at the cap -> 1), TALOS 122 -> 101, G1 112 -> 118, demo 65 -> 78
    max_iter: int = option(80, "integer")
    multipliers: str = option("no", "string")  # converges without (results/bench/solvers.md)


@dataclass(frozen=True)
class InteriorPointOptions(SolverOptions):
    """casretarget's own primal-dual interior point on the time-ordered condensed Newton
    matrix (:mod:`casretarget.smoothing.interior`; Ipopt's names where they exist).

    Attributes:
        max_iter: Iteration limit.
        tol: Convergence tolerance of the scaled optimality error (as Ipopt's ``tol``).
        mu_strategy: adaptive (Mehrotra's predictor) | monotone (Ipopt's Fiacco-McCormick).
        mu_init: Initial barrier parameter.
        factorisation: fronts (dense fronts per knot interval) | superlu (same order).
        compile: yes (per-sample blocks compiled to C once, kept in ``~/.cache/casretarget``
            or ``$CASRETARGET_CACHE``; interpreted when no C compiler is found) | no.
        acceptable_iter: Stop as ``Solved_To_Acceptable_Level`` after this many consecutive
            iterations with the rows feasible to ``acceptable_constr_viol_tol``, the barrier
            at ``tol`` and the objective changing by at most ``acceptable_obj_change_tol``
            (relative); 0: off (see ``casretarget.smoothing.interior``).
        acceptable_obj_change_tol: Relative objective change of an acceptable iteration.
        acceptable_constr_viol_tol: Row violation of an acceptable iteration [half bands].
        correctors: Gondzio's centrality correctors per iteration (on the same
            factorisation); 0: off.
        fallback: ipopt (when the interior point ends without success, the pipeline solves
            the problem again with Ipopt on the reference formulation and reports both:
            ``report.json`` -> ``solver.fallback_from``) | none.
    """

    name: ClassVar[str] = "interior-point"

    max_iter: int = option(300, "integer")
    tol: float = option(1e-6, "number")
    mu_strategy: str = option("adaptive", "string")
    mu_init: float = option(0.1, "number")
    factorisation: str = option("fronts", "string")
    compile: str = option("yes", "string")
    acceptable_iter: int = option(3, "integer")
    acceptable_obj_change_tol: float = option(3e-5, "number")  # measured: InteriorPointSettings
    acceptable_constr_viol_tol: float = option(1e-4, "number")
    correctors: int = option(3, "integer")
    fallback: str = option("ipopt", "string")


@dataclass(frozen=True)
class UnconstrainedOptions(SolverOptions):
    """The least-squares spline fit alone: no options (the base follows ``unconstrained.base``)."""

    name: ClassVar[str] = "unconstrained"


SOLVER_OPTIONS: dict[str, type[SolverOptions]] = {
    c.name: c
    for c in (
        IpoptOptions, PenaltyOptions, PenaltyGNOptions, InteriorPointOptions,
        UnconstrainedOptions,
    )
}  # fmt: skip


def section_keys(section: str) -> tuple[str, ...]:
    """Valid keys of a top-level options section (``penalty``), from the classes reading it."""
    keys: dict[str, None] = {}
    for c in SOLVER_OPTIONS.values():
        if c.section == section:
            keys.update(dict.fromkeys(c.keys()))
    return tuple(keys)
