"""Constraint terms of the retargeting problem: one class per term, owning everything about it.

A term class holds, in one place:

* ``kind`` (names its block of rows, its penalty weight and its report entries) and
  ``penalty_weight`` (the penalty solvers' default lambda, in the residual's own units);
* ``tolerance_fields``: the fields of :class:`~casretarget.config.settings.Tolerances` it
  reads, and :meth:`ConstraintTerm.from_tolerances` building it from them;
* the hooks giving a :class:`Residual` ``lb <= g <= ub``: *frame* terms an SX expression per
  sample from a :class:`FrameContext` (mapped over all samples), *window* terms one from three
  consecutive samples (:class:`WindowContext`), *spline* terms a linear expression of the
  spline coefficients (:class:`SplineContext`), *feet* terms one of the fixed foot poses;
  :meth:`ConstraintTerm.coefficient_bounds` for variable bounds; :meth:`labels` per frame row;
* its **numeric measure** for the independent evaluation (:mod:`casretarget.check.evaluation`):
  :meth:`ConstraintTerm.measure` (residual columns from a numeric :class:`Samples`),
  :meth:`ConstraintTerm.violation` (entries of the report's ``max_violation``),
  :meth:`ConstraintTerm.within` (entries of ``within_tolerance``) and
  :meth:`ConstraintTerm.tolerance_lines` (the tolerance drawn next to each column).

Ipopt uses the residuals as constraints, the penalty solvers as ``lambda * sum(max(g - ub,
0)^2 + max(lb - g, 0)^2)``: both consume the same list.

Tolerances are explicit because a spline with N_B << N_T cannot meet contact equalities
exactly at every sample. Where a bound is a norm (slip, tilt) it is written squared, which is
smooth; the measures recompute the plain values with numeric Pinocchio.

**Adding a term**: write its class here (``kind``, ``penalty_weight``, ``tolerance_fields``,
``from_tolerances``, its hooks, its measure), add it to :data:`TERM_TYPES` and any tolerance
field it reads to :class:`~casretarget.config.settings.Tolerances`; ``tests/test_terms.py``
then checks its hooks' Jacobians against finite differences, its shapes and labels, and that
its measure is computed, without further edits.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import casadi as ca
import numpy as np

from casretarget.base.errors import ConfigError, unknown_name
from casretarget.base.geometry import polygon_margin, pose_to_base
from casretarget.config.settings import Tolerances
from casretarget.robots.model import SIDES, Robot, contact_free_joints

INF = np.inf
EXACT = 1e-6  # slack of "within tolerance" for hard limits (joint limits, support) [units]


class Residual(NamedTuple):
    """Rows ``lb <= g <= ub`` of one hook (a NamedTuple so ``g, lb, ub = r`` still works).

    Attributes:
        g: Residuals (SX or MX column).
        lb: Lower bounds (``g.numel()``,).
        ub: Upper bounds (``g.numel()``,).
    """

    g: ca.SX | ca.MX
    lb: np.ndarray
    ub: np.ndarray


@dataclass
class FrameContext:
    """Symbolic quantities of one sample.

    Attributes:
        soles: side -> (R 3x3, p 3x1) of the sole frame in world.
        com: Centre of mass [m] (3x1).
        feet: side -> (x [m], y [m], yaw [rad]) decision pose of the fixed foot.
        corners: side -> (4, 3) rectangle corners in the sole frame [m].
        torques: joint name -> static gravity torque [N m] (joints asked for by terms).
        support_torques: Quasi-static torques of all actuated joints (N_J,) [N m] with both
            soles carrying the weight (min-norm wrench split,
            :meth:`~casretarget.robots.symbolic.SymbolicKinematics.static_torques`), when a
            term sets ``needs_support_torques``.
        weight_wrenches: The sole wrenches of that split (12,) ``[f_l, m_l, f_r, m_r]``
            [N, N m] (world axes, about each sole origin) from the CoM and the foot poses
            (:func:`weight_split`), when a term sets ``needs_weight_split``.
    """

    soles: dict
    com: ca.SX
    feet: dict
    corners: dict
    torques: dict = field(default_factory=dict)
    support_torques: ca.SX | None = None
    weight_wrenches: ca.SX | None = None


@dataclass
class SplineContext:
    """Linear maps from coefficients C (N_B x N_J) to samples.

    Attributes:
        coefficients: Symbolic coefficients (N_B x N_J).
        basis: Sparse basis matrix (N_T x N_B) as CasADi DM.
        dbasis: First-derivative basis matrix (N_T x N_B) [1/s].
        spacing: Knot spacing h [s].
        end_ddbasis: Second-derivative basis at the first and the last sample (2 x N_B)
            [1/s^2] (None: not given).
        base: Floating-base poses ``[x, y, z, roll, pitch, yaw]`` (6 x N_T) [m, rad] (None:
            not given); rows on it are linear too.
        time: Sample times (N_T,) [s] (None: not given).
    """

    coefficients: ca.MX
    basis: ca.DM
    dbasis: ca.DM
    spacing: float = 1.0
    end_ddbasis: ca.DM | None = None
    base: ca.MX | None = None
    time: np.ndarray | None = None


@dataclass
class WindowContext:
    """Symbolic quantities of three consecutive samples (for accelerations).

    Attributes:
        com_prev, com, com_next: CoM at t - dt, t, t + dt [m].
        feet: side -> (x, y, yaw) fixed foot poses.
        corners: side -> sole rectangle corners.
        dt: Sample time [s].
    """

    com_prev: ca.SX
    com: ca.SX
    com_next: ca.SX
    feet: dict
    corners: dict
    dt: float


@dataclass
class Samples:
    """Numeric quantities of a trajectory at its samples, for the terms' measures.

    Computed once by :func:`casretarget.check.evaluation.sample_trajectory` (numeric
    Pinocchio, nothing from the solver).

    Attributes:
        robot: The robot.
        time: Sample times (N,) [s].
        rotations: side -> sole frame orientations in world (N, 3, 3).
        positions: side -> sole frame positions in world (N, 3) [m].
        com: Centre of mass (N, 3) [m].
        support: Per sample the ccw convex hull of both sole rectangles on the ground (k, 2).
        gravity: Generalized gravity torques (N, nv) [N m] (empty if not needed).
        joints: Joint angles (N, N_J) [rad].
        velocities: Joint velocities (N, N_J) [rad/s].
        support_torques: Quasi-static joint torques with both soles carrying the weight
            (N, N_J) [N m] (:func:`casretarget.robots.statics.static_joint_torques`).
        accelerations: Joint accelerations (N, N_J) [rad/s^2] (None: not computed).
        base_positions: Floating-base positions (N, 3) [m] (None: not given).
        base_quaternions: Floating-base orientations (N, 4) ``[qx, qy, qz, qw]``.
        dynamic_torques: Whole-body inverse-dynamics joint torques (N, N_J) [N m]
            (Pinocchio's RNEA with the spline's joint rates and the base's central
            differences, the base rows carried by the min-norm sole wrenches:
            :func:`casretarget.check.feedforward.plan_feedforward`; None: not computed).
        wrenches: The sole wrenches of those inverse dynamics (N, 2, 6) ``[f [N], m [N m]]``,
            world axes about each sole frame origin, left then right.
        static_wrenches: The quasi-static sole wrenches (N, 2, 6) of ``support_torques``.
    """

    robot: Robot
    time: np.ndarray
    rotations: dict
    positions: dict
    com: np.ndarray
    support: list
    gravity: np.ndarray
    joints: np.ndarray
    velocities: np.ndarray
    support_torques: np.ndarray | None = None
    accelerations: np.ndarray | None = None
    base_positions: np.ndarray | None = None
    base_quaternions: np.ndarray | None = None
    dynamic_torques: np.ndarray | None = None
    wrenches: np.ndarray | None = None
    static_wrenches: np.ndarray | None = None


class ConstraintTerm:
    """Base class of the terms (see the module docstring for what a term owns)."""

    #: The frame hook reads ``FrameContext.support_torques`` (built only when a term asks).
    needs_support_torques: ClassVar[bool] = False
    #: ... ``FrameContext.weight_wrenches`` (the same: built on demand).
    needs_weight_split: ClassVar[bool] = False
    #: The frame rows model a dynamic quantity, :meth:`exact_rows` is its exact value (the
    #: lagged dynamics of :mod:`casretarget.check.lagged`).
    lagged: ClassVar[bool] = False

    kind: ClassVar[str] = ""
    penalty_weight: ClassVar[float | None] = None  # default lambda; None: not penalised
    tolerance_fields: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> ConstraintTerm:
        """The term with its tolerances (robot None: robot-dependent data left empty)."""
        return cls()

    @property
    def active(self) -> bool:
        """Whether the term is part of the problem (the ZMP term can be switched off)."""
        return True

    def frame(self, ctx: FrameContext) -> Residual | None:
        """Residuals, lower and upper bounds for one sample (or None)."""
        return None

    def spline(self, ctx: SplineContext) -> Residual | None:
        """Residuals and bounds on the coefficients (or None)."""
        return None

    def window(self, ctx: WindowContext) -> Residual | None:
        """Residuals and bounds from three consecutive samples (or None)."""
        return None

    def feet(self, feet: ca.MX) -> Residual | None:
        """Residuals and bounds on the fixed foot poses ``[x_l, y_l, yaw_l, x_r, y_r, yaw_r]``."""
        return None

    def coefficient_bounds(self, n_basis: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Variable bounds ``(lo, hi)`` (N_B, N_J) on the spline coefficients (or None)."""
        return None

    def torque_joints(self) -> list[str]:
        """Joints whose static gravity torque the frame hook reads from ``ctx.torques``."""
        return []

    def labels(self) -> list[str]:
        """One label per frame residual row (for failure reports)."""
        return []

    def exact_rows(self, s: Samples) -> np.ndarray | None:
        """What each frame row stands for, exactly (N, n_rows), numeric, for a term with
        ``lagged``: the rows are a cheaper model of it, and the lagged rounds shift their
        bounds by ``exact - model`` at the last solution (None: nothing to shift)."""
        return None

    def measure(self, s: Samples) -> dict[str, np.ndarray]:
        """Residual columns (N,) of a trajectory, in plain units (``residuals.csv``)."""
        return {}

    def violation(self, res: Mapping[str, np.ndarray]) -> dict[str, float | None]:
        """Entries of the report's ``max_violation`` from the residual columns."""
        return {}

    def within(self, mv: Mapping[str, float], slack: float = 1.05) -> dict[str, bool]:
        """Entries of the report's ``within_tolerance`` (``slack``: relative margin)."""
        return {}

    def tolerance_lines(self) -> dict[str, float]:
        """Tolerance per residual column (for plots and recordings)."""
        return {}


def worst_abs(res: Mapping[str, np.ndarray], columns: list[str]) -> float:
    """Largest absolute value over some residual columns."""
    return float(np.max([np.abs(res[c]).max() for c in columns]))


def yaw_of(r: np.ndarray) -> np.ndarray:
    """Yaw [rad] of rotation matrices (..., 3, 3)."""
    return np.arctan2(r[..., 1, 0], r[..., 0, 0])


@dataclass
class FootOnGround(ConstraintTerm):
    """Each sole centre at ground height: ``|e_z^T p_foot| <= tol`` [m]."""

    kind: ClassVar[str] = "foot_height"
    penalty_weight: ClassVar[float | None] = 1e5  # [1/m^2]: 1 mm costs 0.1
    tolerance_fields: ClassVar[tuple[str, ...]] = ("foot_height_m",)

    tol_m: float = 1e-3

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> FootOnGround:
        return cls(tol_m=tol.foot_height_m)

    def frame(self, ctx):
        g = ca.vertcat(*[ctx.soles[s][1][2] for s in SIDES])
        return Residual(g, -self.tol_m * np.ones(2), self.tol_m * np.ones(2))

    def labels(self):
        return [f"foot_height_{s}" for s in SIDES]

    def measure(self, s):
        """``foot_height_<side>_m``: sole centre height [m]."""
        return {f"foot_height_{side}_m": s.positions[side][:, 2].copy() for side in SIDES}

    def violation(self, res):
        return {"foot_height_m": worst_abs(res, [f"foot_height_{s}_m" for s in SIDES])}

    def within(self, mv, slack=1.05):
        return {"foot_height_m": mv["foot_height_m"] <= slack * self.tol_m}

    def tolerance_lines(self):
        return {f"foot_height_{s}_m": self.tol_m for s in SIDES}


@dataclass
class FootFlat(ConstraintTerm):
    """Each sole flat: horizontal part of the sole z axis, ``|R e_z - e_z| ~ sin(tilt) <= tol``."""

    kind: ClassVar[str] = "foot_tilt"
    penalty_weight: ClassVar[float | None] = 1e8  # residual is sin^2(tilt)
    tolerance_fields: ClassVar[tuple[str, ...]] = ("foot_tilt_deg",)

    tol_rad: float = np.deg2rad(0.5)

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> FootFlat:
        return cls(tol_rad=np.deg2rad(tol.foot_tilt_deg))

    def frame(self, ctx):
        g = ca.vertcat(*[ctx.soles[s][0][0, 2] ** 2 + ctx.soles[s][0][1, 2] ** 2 for s in SIDES])
        return Residual(g, -INF * np.ones(2), np.sin(self.tol_rad) ** 2 * np.ones(2))

    def labels(self):
        return [f"foot_tilt_{s}" for s in SIDES]

    def measure(self, s):
        """``foot_tilt_<side>_rad``: angle between the sole z axis and the vertical [rad]."""
        return {
            f"foot_tilt_{side}_rad": np.arccos(np.clip(s.rotations[side][:, 2, 2], -1, 1))
            for side in SIDES
        }

    def violation(self, res):
        return {"foot_tilt_rad": worst_abs(res, [f"foot_tilt_{s}_rad" for s in SIDES])}

    def within(self, mv, slack=1.05):
        return {"foot_tilt_rad": mv["foot_tilt_rad"] <= slack * self.tol_rad}

    def tolerance_lines(self):
        return {f"foot_tilt_{s}_rad": float(self.tol_rad) for s in SIDES}


@dataclass
class FootFixed(ConstraintTerm):
    """Feet not moving: each sole stays within ``tol/2`` of one decision pose (x, y, yaw).

    With every sample within ``tol/2`` of the same point, no two samples are more than ``tol``
    apart, which is what the report measures (slip from the first sample); 0.49 instead of
    0.5 leaves room for Ipopt's own constraint tolerance.
    """

    kind: ClassVar[str] = "foot_slip"
    penalty_weight: ClassVar[float | None] = 1e12  # residual is a squared distance [m^2]
    tolerance_fields: ClassVar[tuple[str, ...]] = ("foot_slip_m", "foot_yaw_deg")

    tol_m: float = 1e-3
    tol_yaw_rad: float = np.deg2rad(0.5)

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> FootFixed:
        return cls(tol_m=tol.foot_slip_m, tol_yaw_rad=np.deg2rad(tol.foot_yaw_deg))

    def frame(self, ctx):
        rows = []
        for s in SIDES:
            r, p = ctx.soles[s]
            x, y, yaw = ctx.feet[s]
            rows.append((p[0] - x) ** 2 + (p[1] - y) ** 2)
            rows.append(r[1, 0] * ca.cos(yaw) - r[0, 0] * ca.sin(yaw))
        lim = np.array([(0.49 * self.tol_m) ** 2, np.sin(self.tol_yaw_rad / 2)] * 2)
        lb = np.array([-INF, -lim[1]] * 2)
        return Residual(ca.vertcat(*rows), lb, lim)

    def labels(self):
        return [f"foot_{k}_{s}" for s in SIDES for k in ("slip", "yaw")]

    def measure(self, s):
        """``foot_slip_<side>_m`` (horizontal distance of the sole centre from its first
        sample [m]) and ``foot_yaw_<side>_rad`` (yaw change from the first sample [rad])."""
        out = {}
        for side in SIDES:
            p, yaw = s.positions[side], yaw_of(s.rotations[side])
            out[f"foot_slip_{side}_m"] = np.linalg.norm(p[:, :2] - p[:1, :2], axis=1)
            out[f"foot_yaw_{side}_rad"] = np.angle(np.exp(1j * (yaw - yaw[:1])))
        return out

    def violation(self, res):
        return {
            "foot_slip_m": worst_abs(res, [f"foot_slip_{s}_m" for s in SIDES]),
            "foot_yaw_rad": worst_abs(res, [f"foot_yaw_{s}_rad" for s in SIDES]),
        }

    def within(self, mv, slack=1.05):
        return {"foot_slip_m": mv["foot_slip_m"] <= slack * self.tol_m}

    def tolerance_lines(self):
        out = {}
        for s in SIDES:
            out[f"foot_slip_{s}_m"] = self.tol_m
            out[f"foot_yaw_{s}_rad"] = float(self.tol_yaw_rad)
        return out


def support_quad(feet: dict, corners: dict) -> list:
    """Outer corners of the two fixed soles, counter-clockwise (right-back, right-front,
    left-front, left-back): an inner approximation of the support polygon."""
    pts = {}
    for s, sign in (("left", 1.0), ("right", -1.0)):
        x, y, yaw = feet[s]
        c = corners[s]
        a, b = float(np.abs(c[:, 0]).max()), float(np.abs(c[:, 1]).max())
        cy, sy = ca.cos(yaw), ca.sin(yaw)
        for key, (u, v) in {"front": (a, sign * b), "back": (-a, sign * b)}.items():
            pts[(s, key)] = ca.vertcat(x + cy * u - sy * v, y + sy * u + cy * v)
    return [
        pts[("right", "back")],
        pts[("right", "front")],
        pts[("left", "front")],
        pts[("left", "back")],
    ]


def edge_distances(p, poly: list):
    """Signed distance of a 2-D point to each edge of a ccw polygon (positive inside)."""
    rows = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        e = b - a
        rows.append((e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0])) / ca.norm_2(e))
    return ca.vertcat(*rows)


def support_margins(points: np.ndarray, support: list) -> np.ndarray:
    """Signed distance [m] of each 2-D point (N, 2) to its sample's support hull (ccw)."""
    return np.array([polygon_margin(p, h) for p, h in zip(points, support, strict=True)])


@dataclass
class ZmpInSupport(ConstraintTerm):
    """Zero-moment point of the CoM motion inside the support polygon (dynamic balance).

    ``p_zmp = p_com,xy - z_com * a_com,xy / (a_com,z + g)`` with the CoM acceleration from
    central differences of consecutive samples (angular momentum about the CoM neglected: a
    cart-table model). Static balance (:class:`ComInSupport`) ignores that a squat's
    descent decelerates the CoM by ~0.5 m/s^2 and shifts the CoP by several cm; the robot
    then tips over the front edge. Residual = signed distance to each edge [m]. A negative
    ``margin_m`` switches the term off (:attr:`active`); it is measured all the same.
    """

    kind: ClassVar[str] = "zmp_support"
    penalty_weight: ClassVar[float | None] = 1e5  # [1/m^2]
    tolerance_fields: ClassVar[tuple[str, ...]] = ("zmp_margin_m",)

    margin_m: float = 0.01
    gravity: float = 9.81
    # The measured ZMP is undefined where the vertical support force m (g + c_z'') is below
    # this share of the weight: it divides by g + c_z'', and at ~0 (jittery results) gave
    # 268 m. Smooth squats stay at >= 0.98 (demo 0.983, G1 OpenCap 0.984, measured).
    min_support_ratio: float = 0.1

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> ZmpInSupport:
        return cls(margin_m=tol.zmp_margin_m)

    @property
    def active(self) -> bool:
        return self.margin_m >= 0

    def window(self, ctx: WindowContext):
        acc = (ctx.com_next - 2 * ctx.com + ctx.com_prev) / ctx.dt**2
        zmp = ctx.com[0:2] - ctx.com[2] * acc[0:2] / (acc[2] + self.gravity)
        poly = support_quad(ctx.feet, ctx.corners)
        return Residual(edge_distances(zmp, poly), self.margin_m * np.ones(4), INF * np.ones(4))

    def labels(self):
        return [f"zmp_margin_{e}" for e in ("right", "front", "left", "back")]

    def measure(self, s):
        """``zmp_margin_m``: cart-table ZMP from central differences of the CoM, signed
        distance to the support hull [m]; NaN at the end samples and where the ZMP is
        undefined (vertical support force below ``min_support_ratio`` of the weight)."""
        n = len(s.time)
        margin = np.full(n, np.nan)
        if n >= 3:
            com, dt = s.com, np.diff(s.time)
            acc = (com[2:] - 2 * com[1:-1] + com[:-2]) / (dt[1:, None] * dt[:-1, None])
            support = acc[:, 2] + self.gravity
            ok = support > self.min_support_ratio * self.gravity
            zmp = com[1:-1, :2] - com[1:-1, 2:3] * acc[:, :2] / np.where(ok, support, 1.0)[:, None]
            inner = support_margins(zmp, s.support[1:-1])
            margin[1:-1] = np.where(ok, inner, np.nan)
        return {"zmp_margin_m": margin}

    def violation(self, res):
        """``zmp_outside_support_m``, ``zmp_min_margin_m`` over the samples where the ZMP is
        defined, and ``zmp_undefined_samples`` (inner samples without enough support force)."""
        m = np.asarray(res["zmp_margin_m"], float)
        ok = np.isfinite(m).any()
        return {
            "zmp_outside_support_m": float(max(0.0, -np.nanmin(m))) if ok else 0.0,
            "zmp_min_margin_m": float(np.nanmin(m)) if ok else None,
            "zmp_undefined_samples": int(np.isnan(m[1:-1]).sum()),
        }

    def within(self, mv, slack=1.05):
        undefined = mv.get("zmp_undefined_samples", 0)
        inside = mv["zmp_outside_support_m"] <= EXACT and not undefined
        return {"zmp_outside_support_m": not self.active or inside}

    def tolerance_lines(self):
        return {"zmp_margin_m": max(self.margin_m, 0.0)}


@dataclass
class ComInSupport(ConstraintTerm):
    """CoM ground projection inside the support polygon, at least ``margin`` from its edges.

    The polygon is the quadrilateral of the four outer corners of the two fixed soles (front
    and back, outer side of each foot), an inner approximation of the convex hull of the sole
    rectangles for feet side by side. Residual = signed distance to each edge [m], positive
    inside.
    """

    kind: ClassVar[str] = "com_support"
    penalty_weight: ClassVar[float | None] = 1e5  # [1/m^2]
    tolerance_fields: ClassVar[tuple[str, ...]] = ("com_margin_m",)

    margin_m: float = 0.02

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> ComInSupport:
        return cls(margin_m=tol.com_margin_m)

    def frame(self, ctx):
        poly = support_quad(ctx.feet, ctx.corners)
        return Residual(
            edge_distances(ctx.com[0:2], poly), self.margin_m * np.ones(4), INF * np.ones(4)
        )

    def labels(self):
        return [f"com_margin_{e}" for e in ("right", "front", "left", "back")]

    def measure(self, s):
        """``com_margin_m``: signed distance of the CoM ground projection to the convex hull
        of both sole rectangles [m], positive inside."""
        return {"com_margin_m": support_margins(s.com[:, :2], s.support)}

    def violation(self, res):
        m = float(np.min(res["com_margin_m"]))
        return {"com_outside_support_m": float(max(0.0, -m)), "com_min_margin_m": m}

    def within(self, mv, slack=1.05):
        return {"com_outside_support_m": mv["com_outside_support_m"] <= EXACT}

    def tolerance_lines(self):
        return {"com_margin_m": self.margin_m}


@dataclass
class StaticTorqueLimits(ConstraintTerm):
    """Gravity torque of contact-free joints (waist, arms) within a share of the effort limit.

    These joints carry their subtree alone, so the quasi-static torque is exact kinematics:
    ``tau_j = axis_j . (h_j x g)`` (Pinocchio's generalized gravity for such joints). A
    trunk leaning far forward can need more than the waist motor gives (G1: 35 N m), which
    makes a kinematically feasible motion fall in simulation.
    """

    kind: ClassVar[str] = "static_torque"
    penalty_weight: ClassVar[float | None] = 1e-1  # [1/(N m)^2]
    tolerance_fields: ClassVar[tuple[str, ...]] = ("static_torque_ratio",)

    joints: list[str] = field(default_factory=list)
    limits: np.ndarray | list[float] = field(default_factory=list)
    ratio: float = 0.8

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> StaticTorqueLimits:
        free = contact_free_joints(robot) if robot is not None else []
        lim = [robot.effort_max[robot.joint_index(j)] for j in free] if robot is not None else []
        return cls(joints=free, limits=lim, ratio=tol.static_torque_ratio)

    def torque_joints(self):
        return list(self.joints or [])

    def frame(self, ctx):
        if not self.joints:
            return None
        g = ca.vertcat(*[ctx.torques[j] for j in self.joints])
        lim = self.ratio * np.asarray(self.limits, float)
        return Residual(g, -lim, lim)

    def labels(self):
        return [f"static_torque_{j}" for j in (self.joints or [])]

    def measure(self, s):
        """``static_torque_ratio``: largest gravity torque / effort limit of the
        contact-free joints [-] (0 without such joints)."""
        robot, model = s.robot, s.robot.model
        free = [model.joints[model.getJointId(j)].idx_v for j in contact_free_joints(robot)]
        if not free:
            return {"static_torque_ratio": np.zeros(len(s.time))}
        lim = robot.effort_max[[v - 6 for v in free]]
        return {"static_torque_ratio": np.max(np.abs(s.gravity[:, free]) / lim, axis=1)}

    def violation(self, res):
        return {"static_torque_ratio": float(np.max(res["static_torque_ratio"]))}

    def within(self, mv, slack=1.05):
        # 1 % rather than ``slack``: the ratio is exact kinematics, not a sampled contact.
        return {"static_torque_ratio": mv["static_torque_ratio"] <= 1.01 * self.ratio}

    def tolerance_lines(self):
        return {"static_torque_ratio": self.ratio}


def _effort_ratio(tau: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Largest ``|tau_j| / limit_j`` per sample (N,) [-] (joints without a limit ignored)."""
    lim = np.asarray(limits, float)
    return np.max(np.abs(tau) / np.where(lim > 0, lim, np.inf), axis=1)


def _ratio_violation(res: Mapping[str, np.ndarray], key: str) -> dict[str, float | None]:
    """``{key: largest ratio}`` over the samples where it was computed (None: nowhere)."""
    r = np.asarray(res[key], float)
    return {key: float(np.nanmax(r)) if np.isfinite(r).any() else None}


def _ratio_within(mv: Mapping, key: str, ratio: float) -> dict[str, bool]:
    """``{key: within}`` of a torque-ratio limit (< 0: off). 1 % rather than a contact's
    slack: exact statics or dynamics, not a sampled contact. On the ratio, not on the term's
    ``active``: the report's check is built without a robot (no joints)."""
    v = mv.get(key)
    return {key: ratio < 0 or (v is not None and v <= 1.01 * ratio)}


class _TorqueRatioTerm(ConstraintTerm):
    """A torque limit measured as one ratio column ``ratio_key`` (its report entry too)."""

    ratio_key: ClassVar[str] = ""
    ratio: float  # the dataclass field of each subclass

    def violation(self, res):
        return _ratio_violation(res, self.ratio_key)

    def within(self, mv, slack=1.05):
        return _ratio_within(mv, self.ratio_key, self.ratio)

    def tolerance_lines(self):
        return {self.ratio_key: self.ratio} if self.active else {}


@dataclass
class LegTorqueLimits(_TorqueRatioTerm):
    """Quasi-static torques of the joints that carry the robot (legs) within a share of the
    effort limit, the weight shared by the two soles as the MuJoCo check's feed-forward shares
    it (min-norm wrench split, :mod:`casretarget.robots.statics`).

    A deep squat can need more knee or ankle torque than the motors give (JVRC-1's URDF
    limits are 100 N m): kinematically feasible, it sinks or tips in simulation. Off by
    default (``leg_torque_ratio < 0``); measured all the same (``leg_torque_ratio`` column).
    """

    kind: ClassVar[str] = "leg_torque"
    ratio_key: ClassVar[str] = "leg_torque_ratio"
    penalty_weight: ClassVar[float | None] = 1e-1  # [1/(N m)^2]
    tolerance_fields: ClassVar[tuple[str, ...]] = ("leg_torque_ratio",)
    needs_support_torques: ClassVar[bool] = True

    joints: list[str] = field(default_factory=list)
    indices: list[int] = field(default_factory=list)
    limits: np.ndarray | list[float] = field(default_factory=list)
    ratio: float = -1.0

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> LegTorqueLimits:
        if robot is None:
            return cls(ratio=tol.leg_torque_ratio)
        free = set(contact_free_joints(robot))
        legs = [j for j in robot.joint_names if j not in free]
        idx = [robot.joint_index(j) for j in legs]
        return cls(legs, idx, [robot.effort_max[i] for i in idx], tol.leg_torque_ratio)

    @property
    def active(self) -> bool:
        return self.ratio >= 0 and bool(self.joints)

    def frame(self, ctx):
        if not self.active or ctx.support_torques is None:
            return None
        g = ca.vertcat(*[ctx.support_torques[i] for i in self.indices])
        lim = self.ratio * np.asarray(self.limits, float)
        return Residual(g, -lim, lim)

    def labels(self):
        return [f"leg_torque_{j}" for j in self.joints]

    def measure(self, s):
        """``leg_torque_ratio``: largest quasi-static torque / effort limit over the joints
        carrying the robot [-] (NaN where not computed)."""
        if s.support_torques is None or not self.indices:
            return {"leg_torque_ratio": np.full(len(s.time), np.nan)}
        tau = s.support_torques[:, self.indices]
        return {"leg_torque_ratio": _effort_ratio(tau, np.asarray(self.limits, float))}


@dataclass
class TorqueLimits(_TorqueRatioTerm):
    """Whole-body joint torques within ``torque_ratio`` x the effort limits, every actuated
    joint, legs included: the inverse dynamics ``tau = RNEA(q, v, a) - J_c^T w`` with the
    sole wrenches ``w`` of minimum weighted norm (the MuJoCo check's feed-forward).

    The rows are the quasi-static torques (symbolic, exact) plus a per-sample offset: the
    dynamic remainder ``tau_ID - tau_static`` measured with Pinocchio at the previous solution
    (:meth:`exact_rows` minus the rows, the rounds of :mod:`casretarget.check.lagged`). Why
    lagged: the SX Jacobian of the full ``RNEA(q, v, a)`` with its stance-foot base motion has 386k
    instructions per sample on G1 (the frame rows' whole Newton block: ~45k), and evaluated
    compiled over the 485 samples of the G1 squat it took 0.90 s, against 41 ms for a whole
    interior-point iteration today. The measure is the full inverse dynamics all the same.
    Off by default (``torque_ratio < 0``): its quasi-static rows alone took the G1 squat's
    interior-point solve 1.22 -> 2.0 s (inactive, same process; first compile 50 s; their
    own curvature is left out of the Hessian blocks since: :func:`~casretarget.smoothing.nlp.
    curved_rows`). A cheaper model was measured and dropped: the torques holding the CoM's
    weight split (:func:`weight_split`) by subtree moments, no Jacobians (equal to the statics
    to 1e-14 given the same wrenches; frame Jacobian 52.6k -> 9.4k instructions on G1). Alone
    it solved the G1 squat in 1.88 s against 2.0 s, but with :class:`FootWrench` on in 63
    iterations / 3.5 s against 38 / 2.7 s (its rows then depend on the foot poses too).
    """

    kind: ClassVar[str] = "torque"
    ratio_key: ClassVar[str] = "torque_ratio"
    penalty_weight: ClassVar[float | None] = 1e-1  # [1/(N m)^2]
    tolerance_fields: ClassVar[tuple[str, ...]] = ("torque_ratio",)
    needs_support_torques: ClassVar[bool] = True
    lagged: ClassVar[bool] = True

    joints: list[str] = field(default_factory=list)
    limits: np.ndarray | list[float] = field(default_factory=list)
    ratio: float = -1.0

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> TorqueLimits:
        if robot is None:
            return cls(ratio=tol.torque_ratio)
        return cls(list(robot.joint_names), list(robot.effort_max), tol.torque_ratio)

    @property
    def active(self) -> bool:
        return self.ratio >= 0 and bool(self.joints)

    def frame(self, ctx):
        if not self.active or ctx.support_torques is None:
            return None
        lim = self.ratio * np.asarray(self.limits, float)
        lim = np.where(lim > 0, lim, INF)
        return Residual(ctx.support_torques, -lim, lim)

    def labels(self):
        return [f"torque_{j}" for j in self.joints]

    def exact_rows(self, s):
        return s.dynamic_torques

    def measure(self, s):
        """``torque_ratio``: largest inverse-dynamics torque / effort limit over every
        actuated joint [-] (NaN where not computed)."""
        if s.dynamic_torques is None:
            return {"torque_ratio": np.full(len(s.time), np.nan)}
        return {"torque_ratio": _effort_ratio(s.dynamic_torques, s.robot.effort_max)}


def weight_split(com, feet: dict, weight_n: float, moment_weight: float = 10.0) -> ca.SX:
    """Sole wrenches (12,) ``[f_l, m_l, f_r, m_r]`` [N, N m] (world axes, about each sole
    origin on the ground at its foot pose) of minimum weighted norm that carry the robot's
    weight at its CoM: the quasi-static split of
    :func:`casretarget.robots.statics.split_wrenches` (moments weighted ``moment_weight``
    times forces), written with the CoM and the foot poses instead of the whole-body statics.

    Why: the same wrenches (to the soles' own height and slip: the foot tolerances) from 3 + 6
    inputs instead of the RNEA, two sole Jacobians and a 6 x 6 solve in every joint; its
    Jacobian is a small fraction of theirs (see :class:`FootWrench`)."""
    pl = ca.vertcat(feet["left"][0], feet["left"][1], 0)
    d = ca.vertcat(feet["right"][0], feet["right"][1], 0) - pl
    f = ca.DM([0.0, 0.0, weight_n])
    total = ca.vertcat(f, ca.cross(com - pl, f))  # about the left sole origin
    shift = ca.vertcat(ca.horzcat(ca.SX.eye(3), ca.SX(3, 3)), ca.horzcat(ca.skew(d), ca.SX.eye(3)))
    x = ca.horzcat(ca.SX.eye(6), shift)  # (6, 12): both wrenches about the left sole origin
    dw = ca.DM(np.tile(np.r_[1.0, 1.0, 1.0, [moment_weight**-2.0] * 3], 2))
    xd = x * ca.repmat(dw.T, 6, 1)
    return dw * ca.mtimes(x.T, ca.solve(ca.mtimes(xd, x.T), total))


@dataclass
class FootWrench(ConstraintTerm):
    """Each sole's contact wrench feasible on its own: normal force at least
    ``min_load_ratio`` of the robot's weight, friction inside the pyramid inscribed in the
    cone of ``friction`` (``|f_x|, |f_y| <= mu / sqrt(2) f_z``, sole axes) and the sole's
    centre of pressure at least ``margin_m`` inside its own rectangle.

    Rows, each sole in its own frame (``f``, ``m`` about the sole origin): ``f_z``;
    ``f_x -/+ mu' f_z``, ``f_y -/+ mu' f_z``; ``-m_y - (a - margin) f_z <= 0 <= -m_y +
    (a - margin) f_z`` and ``m_x -/+ (b - margin) f_z`` (CoP ``(-m_y / f_z, m_x / f_z)``
    inside ``[-a, a] x [-b, b]`` shrunk by the margin): linear in the wrench, so the rows
    never divide by ``f_z``. The wrenches are the min-norm split of the whole-body inverse
    dynamics (angular momentum included, :meth:`exact_rows`); the rows model them by the
    CoM's weight split between the foot poses (:func:`weight_split`: the quasi-static split,
    exact where the soles are at their foot poses), the rest lagged by one solve
    (:mod:`casretarget.check.lagged`; why: :class:`TorqueLimits`). This replaces the
    cart-table ZMP (:class:`ZmpInSupport`) per foot; the CoM term stays.

    Why that model: with the whole-body statics (RNEA, sole Jacobians, a 6 x 6 solve in every
    joint) the G1 frame Jacobian had 60.6k instructions (8.2k without the term); with the
    CoM's weight 12.8k. The G1 squat's interior-point solve with the term: 1.30 -> 1.70 s
    (34 iterations against 32; with :class:`TorqueLimits` too: 2.70 s), same process.

    Off by default (``cop_margin_m < 0``; the issue suggests 0.01): on, those 1.31x would
    take the speed benchmark's G1 ratio to mink from 0.103 to ~0.08, below issue #14's 0.1,
    and the problems where the rows bind need lagged rounds (``results/bench/dynamics.md``).
    """

    kind: ClassVar[str] = "foot_wrench"
    penalty_weight: ClassVar[float | None] = 1e-2  # [1/N^2]
    tolerance_fields: ClassVar[tuple[str, ...]] = (
        "cop_margin_m", "friction_coefficient", "min_foot_load_ratio",
    )  # fmt: skip
    needs_weight_split: ClassVar[bool] = True
    lagged: ClassVar[bool] = True

    margin_m: float = -1.0
    friction: float = 0.7
    min_load_ratio: float = 0.05
    weight_n: float = 0.0  # m g [N]
    half_sizes: dict = field(default_factory=dict)  # side -> (a, b) [m]

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> FootWrench:
        out = cls(tol.cop_margin_m, tol.friction_coefficient, tol.min_foot_load_ratio)
        if robot is not None:
            import pinocchio as pin

            g = float(np.linalg.norm(robot.model.gravity.linear))
            out.weight_n = float(pin.computeTotalMass(robot.model)) * g
            out.half_sizes = {s: (robot.soles[s].length / 2, robot.soles[s].width / 2)
                              for s in SIDES}  # fmt: skip
        return out

    @property
    def active(self) -> bool:
        return self.margin_m >= 0

    def _matrix(self, side: str) -> np.ndarray:
        """Rows (9, 6) on the sole-frame wrench ``[f, m]``, and their bounds."""
        a, b = (h - self.margin_m for h in self.half_sizes[side])
        mu = self.friction / np.sqrt(2.0)
        return np.array([
            [0, 0, 1, 0, 0, 0],
            [1, 0, -mu, 0, 0, 0], [1, 0, mu, 0, 0, 0],
            [0, 1, -mu, 0, 0, 0], [0, 1, mu, 0, 0, 0],
            [0, 0, -a, 0, -1, 0], [0, 0, a, 0, -1, 0],
            [0, 0, -b, 1, 0, 0], [0, 0, b, 1, 0, 0],
        ], float)  # fmt: skip

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array([self.min_load_ratio * self.weight_n, -INF, 0, -INF, 0, -INF, 0, -INF, 0])
        hi = np.array([INF, 0, INF, 0, INF, 0, INF, 0, INF])
        return np.tile(lo, 2), np.tile(hi, 2)

    def frame(self, ctx):
        if not self.active or not self.half_sizes:
            return None
        split = ctx.weight_wrenches
        if split is None:
            split = weight_split(ctx.com, ctx.feet, self.weight_n)
        rows = []
        for i, side in enumerate(SIDES):
            rot = ctx.soles[side][0]
            w = split[6 * i : 6 * i + 6]
            local = ca.vertcat(ca.mtimes(rot.T, w[0:3]), ca.mtimes(rot.T, w[3:6]))
            rows.append(ca.mtimes(ca.DM(self._matrix(side)), local))
        return Residual(ca.vertcat(*rows), *self._bounds())

    def labels(self):
        names = ("load", "friction_x_pos", "friction_x_neg", "friction_y_pos", "friction_y_neg",
                 "cop_front", "cop_back", "cop_left", "cop_right")  # fmt: skip
        return [f"foot_wrench_{s}_{n}" for s in SIDES for n in names]

    @staticmethod
    def _local(s: Samples, wrenches: np.ndarray, i: int) -> np.ndarray:
        """Sole ``i``'s wrench (N, 6) ``[f, m]`` in its own frame, from world axes."""
        rt = s.rotations[SIDES[i]].transpose(0, 2, 1)
        return np.concatenate([np.einsum("nij,nj->ni", rt, wrenches[:, i, k : k + 3])
                               for k in (0, 3)], axis=1)  # fmt: skip

    def _rows(self, s: Samples, wrenches: np.ndarray) -> np.ndarray:
        """The rows' values (N, 18) of sole wrenches (N, 2, 6) in world axes."""
        return np.hstack([self._local(s, wrenches, i) @ self._matrix(side).T
                          for i, side in enumerate(SIDES)])  # fmt: skip

    def exact_rows(self, s):
        if s.wrenches is None or not self.half_sizes:
            return None
        return self._rows(s, s.wrenches)

    def measure(self, s):
        """Per sole, of the inverse-dynamics wrench: ``foot_cop_margin_<side>_m`` (signed
        distance of its CoP to its own sole rectangle, NaN where ``f_z <= 0``),
        ``foot_load_<side>_ratio`` (``f_z`` / weight) and ``foot_friction_<side>_ratio``
        (``|f_t| / (mu f_z)``, NaN where ``f_z <= 0``)."""
        out = dict[str, np.ndarray]()
        if s.wrenches is None:
            return out
        weight = self.weight_n or float(np.abs(s.wrenches[0, :, 2].sum())) or 1.0
        for i, side in enumerate(SIDES):
            local = self._local(s, s.wrenches, i)
            f, m = local[:, :3], local[:, 3:]
            a, b = (s.robot.soles[side].length / 2, s.robot.soles[side].width / 2)
            ok = f[:, 2] > 0
            fz = np.where(ok, f[:, 2], 1.0)
            cop = np.stack([-m[:, 1] / fz, m[:, 0] / fz], 1)
            margin = np.minimum(a - np.abs(cop[:, 0]), b - np.abs(cop[:, 1]))
            out[f"foot_cop_margin_{side}_m"] = np.where(ok, margin, np.nan)
            out[f"foot_load_{side}_ratio"] = f[:, 2] / weight
            fric = np.linalg.norm(f[:, :2], axis=1) / (self.friction * fz)
            out[f"foot_friction_{side}_ratio"] = np.where(ok, fric, np.nan)
        return out

    def violation(self, res):
        """``foot_cop_min_margin_m`` (over both soles; None if never loaded),
        ``foot_min_load_ratio`` and ``foot_friction_ratio`` (largest)."""
        if "foot_cop_margin_left_m" not in res:
            return {}
        cop = np.hstack([np.asarray(res[f"foot_cop_margin_{s}_m"], float) for s in SIDES])
        load = np.hstack([np.asarray(res[f"foot_load_{s}_ratio"], float) for s in SIDES])
        fric = np.hstack([np.asarray(res[f"foot_friction_{s}_ratio"], float) for s in SIDES])
        fin = np.isfinite(cop).any()
        return {
            "foot_cop_min_margin_m": float(np.nanmin(cop)) if fin else None,
            "foot_min_load_ratio": float(np.min(load)),
            "foot_friction_ratio": float(np.nanmax(fric)) if fin else None,
        }

    def within(self, mv, slack=1.05):
        if not self.active:
            return {}
        cop, load, fric = (mv.get(k) for k in ("foot_cop_min_margin_m", "foot_min_load_ratio",
                                               "foot_friction_ratio"))  # fmt: skip
        # the pyramid is inscribed in the cone: its rows allow a ratio up to 1
        return {
            "foot_cop_min_margin_m": cop is not None and cop >= self.margin_m - 5e-4,
            "foot_min_load_ratio": load is not None and load >= self.min_load_ratio / slack,
            "foot_friction_ratio": fric is not None and fric <= slack,
        }

    def tolerance_lines(self):
        if not self.active:
            return {}
        return {**{f"foot_cop_margin_{s}_m": self.margin_m for s in SIDES},
                **{f"foot_load_{s}_ratio": self.min_load_ratio for s in SIDES}}  # fmt: skip


@dataclass
class FootStance(ConstraintTerm):
    """A stable stance: feet side by side, toe-out bounded (on the fixed foot poses).

    With ``yaw_m = (yaw_l + yaw_r) / 2`` the stance heading, the fore-aft offset of the left
    sole from the right one along that heading is at most ``max_offset_m``, the lateral
    distance at least ``min_width_m``, and ``|yaw_l - yaw_r| <= 2 max_toe_out_rad``. The
    human recordings here stand with parallel feet; joint maps with approximate hip angles can
    otherwise stagger the robot's feet and leave a thin support polygon. Not measured: the
    foot poses are decision variables, the measures see slip and yaw per foot instead.
    """

    kind: ClassVar[str] = "foot_stance"
    penalty_weight: ClassVar[float | None] = 1e4  # [1/m^2]
    tolerance_fields: ClassVar[tuple[str, ...]] = ("stance_offset_m", "toe_out_deg")

    max_offset_m: float = 0.02
    min_width_m: float = 0.1
    max_toe_out_rad: float = np.deg2rad(20.0)

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> FootStance:
        return cls(max_offset_m=tol.stance_offset_m, max_toe_out_rad=np.deg2rad(tol.toe_out_deg))

    def feet(self, feet):
        xl, yl, pl, xr, yr, pr = (feet[i] for i in range(6))
        ym = (pl + pr) / 2
        dx, dy = xl - xr, yl - yr
        fore = ca.cos(ym) * dx + ca.sin(ym) * dy
        side = -ca.sin(ym) * dx + ca.cos(ym) * dy
        g = ca.vertcat(fore, side, pl - pr)
        lb = np.array([-self.max_offset_m, self.min_width_m, -2 * self.max_toe_out_rad])
        ub = np.array([self.max_offset_m, np.inf, 2 * self.max_toe_out_rad])
        return Residual(g, lb, ub)


@dataclass
class JointLimits(ConstraintTerm):
    """Joint position limits on the spline coefficients (so they hold at all times) [rad].

    Handled as variable bounds (Ipopt) or box bounds (L-BFGS-B):
    :meth:`coefficient_bounds` gives them (the convex-hull property of the B-spline basis
    makes coefficient bounds bound every sample).
    """

    kind: ClassVar[str] = "joint_limit"

    q_min: np.ndarray | None = None
    q_max: np.ndarray | None = None

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> JointLimits:
        return cls(q_min=robot.q_min, q_max=robot.q_max) if robot is not None else cls()

    def bounds(self, n_basis: int) -> tuple[np.ndarray, np.ndarray]:
        """Coefficient bounds (N_B, N_J)."""
        if self.q_min is None or self.q_max is None:
            raise ConfigError("joint limits: built without a robot, no q_min/q_max")
        return np.tile(self.q_min, (n_basis, 1)), np.tile(self.q_max, (n_basis, 1))

    def coefficient_bounds(self, n_basis: int) -> tuple[np.ndarray, np.ndarray] | None:
        return self.bounds(n_basis)

    def measure(self, s):
        """``joint_limit_margin_rad``: smallest distance to a position limit [rad],
        negative outside."""
        q, r = s.joints, s.robot
        return {"joint_limit_margin_rad": np.min(np.minimum(q - r.q_min, r.q_max - q), axis=1)}

    def violation(self, res):
        return {"joint_limit_rad": float(max(0.0, -np.min(res["joint_limit_margin_rad"])))}

    def within(self, mv, slack=1.05):
        return {"joint_limit_rad": mv["joint_limit_rad"] <= EXACT}

    def tolerance_lines(self):
        return {"joint_limit_margin_rad": 0.0}


@dataclass
class JointVelocityLimits(ConstraintTerm):
    """Joint velocity limits on the spline derivative [rad/s].

    ``on="coefficients"`` (default): the derivative of a uniform cubic B-spline is a quadratic
    B-spline with coefficients ``(c_i - c_{i-1}) / h``; the quadratic basis is non-negative and
    sums to one, so bounding those (N_B - 1) x N_J differences bounds ``|q'(t)|`` at all times
    (sufficient, slightly conservative) with 1/N_T-th of the rows of the sampled form.
    ``on="samples"``: ``|B'_t C| <= v_max`` at every sample.
    """

    kind: ClassVar[str] = "joint_velocity"
    penalty_weight: ClassVar[float | None] = 1e2  # [s^2/rad^2]
    tolerance_fields: ClassVar[tuple[str, ...]] = ("velocity_scale",)

    v_max: np.ndarray | None = None
    scale: float = 1.0
    on: str = "coefficients"

    def __post_init__(self) -> None:
        if self.on not in ("coefficients", "samples"):
            raise ConfigError(
                unknown_name("joint velocity mode", self.on, ["coefficients", "samples"])
            )

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> JointVelocityLimits:
        v_max = robot.v_max if robot is not None else None
        return cls(v_max=v_max, scale=tol.velocity_scale)

    def spline(self, ctx):
        c = ctx.coefficients
        if self.on == "samples":
            g = ca.vec(ca.mtimes(ctx.dbasis, c))  # column-major: joint-major
            n = ctx.dbasis.shape[0]
        else:
            g = ca.vec((c[1:, :] - c[:-1, :]) / ctx.spacing)
            n = c.shape[0] - 1
        ub = np.repeat(np.asarray(self.v_max) * self.scale, n)
        return Residual(g, -ub, ub)

    def measure(self, s):
        """``joint_velocity_margin_rad_s``: smallest distance to a velocity limit [rad/s]
        (the robot's limit, not the scaled one)."""
        return {"joint_velocity_margin_rad_s": np.min(s.robot.v_max - np.abs(s.velocities), axis=1)}

    def violation(self, res):
        m = np.min(res["joint_velocity_margin_rad_s"])
        return {"joint_velocity_rad_s": float(max(0.0, -m))}

    def within(self, mv, slack=1.05):
        return {"joint_velocity_rad_s": mv["joint_velocity_rad_s"] <= EXACT}

    def tolerance_lines(self):
        return {"joint_velocity_margin_rad_s": 0.0}


def end_differences(time: np.ndarray, window: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Finite-difference operators on the samples at both ends of ``time``.

    Args:
        time: Sample times (N,) [s], N >= 2.
        window: Second differences per end (samples ``0 .. window + 1`` and
            ``N - window - 2 .. N - 1``; fewer if the samples do not suffice).

    Returns:
        ``(d1, d2)``: ``d1`` (2, N) [1/s], the first difference between the first two and
        the last two samples; ``d2`` (2 * k, N) [1/s^2], the second differences centred on
        samples ``1 .. k`` then on ``N - 2, N - 3, ..., N - 1 - k`` (k = min(window, N - 2),
        central differences on non-uniform times).
    """
    t = np.asarray(time, float)
    n = len(t)
    d1 = np.zeros((2, n))
    d1[0, :2] = np.array([-1.0, 1.0]) / (t[1] - t[0])
    d1[1, -2:] = np.array([-1.0, 1.0]) / (t[-1] - t[-2])
    k = max(min(window, n - 2), 0)
    centres = list(range(1, k + 1)) + [n - 1 - j for j in range(1, k + 1)]
    d2 = np.zeros((len(centres), n))
    for r, i in enumerate(centres):
        a, b = t[i] - t[i - 1], t[i + 1] - t[i]
        d2[r, i - 1 : i + 2] = np.array([1 / a, -1 / a - 1 / b, 1 / b]) * 2 / (a + b)
    return d1, d2


@dataclass
class RestAtEnds(ConstraintTerm):
    """The whole robot starts and ends at rest and without a jerk.

    Joints: every joint's speed at the first and the last sample within
    ``end_velocity_rad_s`` [rad/s], its acceleration there within ``end_acceleration_rad_s2``
    [rad/s^2] (linear rows on the coefficients, ``B'(t_0) C``, ``B'(t_end) C``,
    ``B''(t_0) C``, ``B''(t_end) C``). Floating base (linear rows on the base poses
    ``[x, y, z, roll, pitch, yaw]``, each axis, :func:`end_differences`): its first difference
    between the first two and the last two samples within ``end_base_speed_m_s`` [m/s] and
    ``end_base_rate_rad_s`` [rad/s]; its second differences on the samples within
    ``base_window_s`` (0.1 s) of either end (at least samples 0..2 and N-3..N-1) within
    ``end_base_acceleration_m_s2`` [m/s^2] and ``end_base_angular_acceleration_rad_s2``
    [rad/s^2].

    A repetition cut from a recording starts and ends moving, and the robot starts from
    standing still: in the MuJoCo check the servos then jump from rest to the plan's speed at
    ``t_0`` and from its last speed to the hold, a torque spike. Measured with the interior
    point: the 200 Hz deep squat on TALOS starts at 1.45 rad/s (hip pitch) and ends at 1.92,
    and its legs and torso saturate (ratio 1.00) at ``t_0``; the shipped TALOS squat's torso
    pitch reaches 0.99 at its last sample (0.67 rad/s).

    The acceleration rows: with the speed bounded alone, g1_squat_asym still started at
    1.46 rad/s^2 (0.61 N m more waist-roll torque than at rest, in one step); the simulated
    robot rocked sideways (foot loads 165 / 160 N -> 195 / 130 N within 50 ms) and its CoP
    prediction error was 10.1 mm. With 0.15 rad/s^2 (``results/bench/cop_gap.md``, inverse-
    dynamics feed-forward): 8.6 mm; talos_deep_squat 6.9 -> 6.7, talos_squat_opencap
    7.3 -> 7.1, g1_squat_opencap 5.0 -> 5.1 mm. Iterations are sensitive to the bound, not
    to its presence: with 0.1 / 0.15 / 0.2 / 0.5 rad/s^2, TALOS squat 45 / 29 / 28 / 29
    (31 without), deep squat 33 / 37 / 42 / 37 (36), G1 squat 33 / 32 / 35 / 39 (32).

    The base rows: the joints at rest do not hold the base still, because the soles may move
    within their height, tilt and slip tolerances from one sample to the next (0.3 mm in
    10 ms is 30 mm/s). Measured with the joint rows alone: the base moved at 39.5 / 31.3 mm/s
    and turned at 0.10 / 0.04 rad/s at the first / last sample of g1_squat_opencap, 20 mm/s
    on the demo, and JVRC-1's CoM at 41 mm/s, where the check starts from rest (its CoP
    error was 17 mm in the first 0.5 s against 3-8 mm mid-motion). Tighter joint rows do not
    help: with 0.01 rad/s the G1 base still moved at 34 mm/s.

    The speed rows alone are the wrong design: they hold the first difference and the base
    then accelerates hard right after it, which the plan's inverse dynamics turns into a CoP
    swing (G1 squat: planned CoP x 24, 25, -5, -40, -43 mm at samples 0-4, 65 mm in 20 ms;
    min CoP margin in MuJoCo 19.6 -> 9.9 mm, demo 54.4 -> 28.7 mm). Second differences on
    samples 0..2 alone move the jerk to samples 2-4 (G1: -35, -11, 13, -14, -43 mm, margin
    15.9 mm). Over a window of 0.1 s they hold the CoP flat (G1: -34, -34, -33, -34, -35 mm)
    and leave one step where the rows end (G1 7.6 mm, TALOS squat 16.7 mm, JVRC-1 26.3 mm,
    against 3.8 / 8.8 / 11.1 mm mid-motion without the rows). Windows of 0.05 / 0.2 s: G1
    margin 25.3 / 32.2 mm with 0.02 m/s^2, but 103 iterations with 0.2 s; bounds growing
    3x or 10x over the window, or the speed bounded over the whole window, were no better
    (``results/findings/base_at_rest_scan.md``). The window is fixed
    (``base_window_s``, not a tolerance): the measure reads no tolerances and then is the
    rows. Measured (``python tools/bench_cop_gap.py``, interior
    point, inverse-dynamics feed-forward; rows off -> 0.005 m/s, 0.01 rad/s, 0.1 m/s^2,
    0.2 rad/s^2 over 0.1 s: iterations, CoP prediction [mm], min CoP margin [mm]): G1 squat
    32 -> 33, 5.0 -> 4.0, 19.6 -> 30.9; TALOS squat 29 -> 31, 7.1 -> 5.9, 25.6 -> 26.9;
    JVRC-1 30 -> 37, 9.0 -> 6.8, 6.3 -> 9.0; demo 25 -> 19, 6.9 -> 7.0, 54.4 -> 55.2;
    TALOS deep squat 34 -> 42, 6.3 -> 5.2, 31.3 -> 31.2; g1_sit_to_stand 27 -> 31,
    4.8 -> 5.6, 14.2 -> 13.3 (every setting measured made its CoP prediction worse,
    5.2 .. 6.1 mm): off by default, on in jvrc1_squat_markers
    (``results/bench/cop_gap_base_at_rest.md``; the speed rows alone and samples 0..2 alone:
    ``cop_gap_base_at_rest_alternatives.md``). Ipopt finds the rows much harder than the
    interior point: G1 squat 45 -> 177 iterations, TALOS squat 76 -> 241, for the same gains
    (``cop_gap_base_at_rest_ipopt.md``), so those two problems, solved by Ipopt, leave them
    off.

    The joint rows are on by default, the base rows off
    (:class:`~casretarget.config.settings.Tolerances`); a negative value switches rows off;
    measured all the same (``end_speed_rad_s``,
    ``end_acceleration_rad_s2``, ``end_base_speed_m_s``, ``end_base_rate_rad_s``,
    ``end_base_acceleration_m_s2``, ``end_base_angular_acceleration_rad_s2``).
    """

    kind: ClassVar[str] = "end_velocity"
    penalty_weight: ClassVar[float | None] = 1e2  # [s^2/rad^2], as joint_velocity
    tolerance_fields: ClassVar[tuple[str, ...]] = (
        "end_velocity_rad_s", "end_acceleration_rad_s2", "end_base_speed_m_s",
        "end_base_rate_rad_s", "end_base_acceleration_m_s2",
        "end_base_angular_acceleration_rad_s2",
    )  # fmt: skip

    limit: float = -1.0
    acceleration: float = -1.0
    base_speed: float = -1.0
    base_rate: float = -1.0
    base_acceleration: float = -1.0
    base_angular_acceleration: float = -1.0
    base_window_s: float = 0.1

    @classmethod
    def from_tolerances(cls, robot: Robot | None, tol: Tolerances) -> RestAtEnds:
        return cls(
            limit=tol.end_velocity_rad_s, acceleration=tol.end_acceleration_rad_s2,
            base_speed=tol.end_base_speed_m_s, base_rate=tol.end_base_rate_rad_s,
            base_acceleration=tol.end_base_acceleration_m_s2,
            base_angular_acceleration=tol.end_base_angular_acceleration_rad_s2,
        )  # fmt: skip

    def _window(self, time: np.ndarray) -> int:
        """Second-difference rows per end: the samples within ``base_window_s`` of the end
        (at least one, centred on the second and the last but one sample)."""
        dt = float(np.median(np.diff(time))) if len(time) > 1 else 1.0
        return max(1, int(np.floor(self.base_window_s / dt + 1e-9)))

    def _limits(self) -> tuple[tuple[str, float], ...]:
        return (
            ("end_speed_rad_s", self.limit), ("end_acceleration_rad_s2", self.acceleration),
            ("end_base_speed_m_s", self.base_speed), ("end_base_rate_rad_s", self.base_rate),
            ("end_base_acceleration_m_s2", self.base_acceleration),
            ("end_base_angular_acceleration_rad_s2", self.base_angular_acceleration),
        )  # fmt: skip

    @property
    def measure_keys(self) -> tuple[str, ...]:
        """The keys this term measures (one per limit of :meth:`_limits`)."""
        return tuple(k for k, _ in self._limits())

    @property
    def active(self) -> bool:
        return max(v for _, v in self._limits()) >= 0

    def spline(self, ctx):
        n = ctx.dbasis.shape[0]
        rows, bounds = [], []
        if self.limit >= 0 and n > 0:
            ends = ctx.dbasis[[0, n - 1], :]  # B'(t_0), B'(t_end)
            rows.append(ca.vec(ca.mtimes(ends, ctx.coefficients)))  # joint-major, 2 per joint
            bounds.append(self.limit * np.ones(int(rows[-1].numel())))
        if self.acceleration >= 0 and ctx.end_ddbasis is not None and n > 1:
            rows.append(ca.vec(ca.mtimes(ctx.end_ddbasis, ctx.coefficients)))
            bounds.append(self.acceleration * np.ones(int(rows[-1].numel())))
        if ctx.base is not None and ctx.time is not None and n > 1:
            d1, d2 = end_differences(ctx.time, self._window(ctx.time))
            pairs = ((d1, self.base_speed, self.base_rate),
                     (d2, self.base_acceleration, self.base_angular_acceleration))  # fmt: skip
            for d, lin, ang in pairs:
                if not len(d):
                    continue
                rate = ca.mtimes(ctx.base, ca.sparsify(ca.DM(d.T)))  # (6, rows): axis-major
                for lim, part in ((lin, slice(0, 3)), (ang, slice(3, 6))):
                    if lim >= 0:
                        rows.append(ca.vec(rate[part, :].T))  # axis-major: each axis's rows
                        bounds.append(lim * np.ones(int(rows[-1].numel())))
        if not rows:
            return None
        ub = np.concatenate(bounds)
        return Residual(ca.vertcat(*rows), -ub, ub)

    @staticmethod
    def base_poses(s: Samples) -> np.ndarray | None:
        """Base poses ``[x, y, z, roll, pitch, yaw]`` (N, 6) [m, rad] of the samples, the
        NLP's convention (``Rz(yaw) Ry(pitch) Rx(roll)``, unwrapped); None without the base."""
        if s.base_positions is None or s.base_quaternions is None:
            return None
        pose = pose_to_base(s.base_positions, s.base_quaternions)
        pose[:, 3:] = np.unwrap(pose[:, 3:], axis=0)
        return pose

    def base_rates(self, s: Samples) -> dict[str, np.ndarray] | None:
        """The base's end rows evaluated on the samples: per measure key, ``(start, end)``
        largest |component| (linear [m/s], [m/s^2]; angular [rad/s], [rad/s^2]) over the
        rows at that end (None without the base or with fewer than 2 samples)."""
        pose = self.base_poses(s)
        if pose is None or len(s.time) < 2:
            return None
        d1, d2 = end_differences(s.time, self._window(s.time))
        out = {}
        for d, keys in ((d1, ("end_base_speed_m_s", "end_base_rate_rad_s")),
                        (d2, ("end_base_acceleration_m_s2",
                              "end_base_angular_acceleration_rad_s2"))):  # fmt: skip
            if not len(d):
                continue
            v = np.abs(d @ pose).reshape(2, -1, 6)  # (end, row, axis)
            out[keys[0]] = v[:, :, :3].max(axis=(1, 2))
            out[keys[1]] = v[:, :, 3:].max(axis=(1, 2))
        return out

    def measure(self, s):
        """``end_speed_rad_s`` and ``end_acceleration_rad_s2``: largest joint speed and
        acceleration at the first and the last sample [rad/s], [rad/s^2];
        ``end_base_speed_m_s``, ``end_base_rate_rad_s``, ``end_base_acceleration_m_s2``,
        ``end_base_angular_acceleration_rad_s2``: the base's (:meth:`base_rates`), at
        those samples (NaN at the samples in between, and where not computed)."""
        out = {k: np.full(len(s.time), np.nan) for k in self.measure_keys}
        if len(s.time):
            out["end_speed_rad_s"][[0, -1]] = np.max(np.abs(s.velocities), axis=1)[[0, -1]]
            if s.accelerations is not None:
                acc = np.max(np.abs(s.accelerations), axis=1)
                out["end_acceleration_rad_s2"][[0, -1]] = acc[[0, -1]]
        for k, v in (self.base_rates(s) or {}).items():
            out[k][[0, -1]] = v
        return out

    def violation(self, res):
        out = {}
        for k in self.measure_keys:
            v = np.asarray(res.get(k, []), float)
            out[k] = float(np.nanmax(v)) if np.isfinite(v).any() else None
        return out

    def within(self, mv, slack=1.05):
        def ok(key: str, lim: float) -> bool:
            v = mv.get(key)
            return lim < 0 or (v is not None and v <= lim + EXACT)

        return {k: ok(k, lim) for k, lim in self._limits()}

    def tolerance_lines(self):
        return {k: v for k, v in self._limits() if v >= 0}


# The registered terms, in the order of the NLP's rows. Changing the order changes the row
# layout (and Ipopt's path in the last digits), not the problem.
TERM_TYPES: tuple[type[ConstraintTerm], ...] = (
    JointLimits,
    JointVelocityLimits,
    FootOnGround,
    FootFlat,
    FootFixed,
    ComInSupport,
    ZmpInSupport,
    FootStance,
    StaticTorqueLimits,
    LegTorqueLimits,
    RestAtEnds,
    TorqueLimits,
    FootWrench,
)


def term_types() -> dict[str, type[ConstraintTerm]]:
    """The registered term classes by ``kind``."""
    return {t.kind: t for t in TERM_TYPES}


def default_penalty_weights() -> dict[str, float]:
    """Default penalty weight (lambda) per kind of the penalised terms."""
    return {t.kind: t.penalty_weight for t in TERM_TYPES if t.penalty_weight is not None}


def build_terms(robot: Robot | None, tol: Tolerances | Mapping | None = None) -> list:
    """Every registered term from the tolerances, active or not (for the measures).

    Args:
        robot: The robot (None: robot-dependent data empty; enough for
            :meth:`~ConstraintTerm.within` and :meth:`~ConstraintTerm.tolerance_lines`).
        tol: Tolerances (a plain mapping is validated; None: the defaults).
    """
    tol = Tolerances.coerce(tol)
    return [t.from_tolerances(robot, tol) for t in TERM_TYPES]


def default_terms(robot: Robot, tol: Tolerances | Mapping | None = None) -> list:
    """The terms of the problem: limits, flat feet on the ground, not moving, CoM in support,
    stance, static torques, and the ZMP term when ``zmp_margin_m >= 0``.

    Args:
        robot: The robot.
        tol: Tolerances (:class:`~casretarget.config.settings.Tolerances`; a plain mapping is
            validated, missing keys take the defaults).
    """
    return [t for t in build_terms(robot, tol) if t.active]
