"""Constraint terms of the retargeting problem: one small class per kind.

Each term produces residuals ``g`` with bounds ``lb <= g <= ub``. *Frame* terms give an SX
expression per sample from a :class:`FrameContext` (sole placements, CoM and the foot-pose
decision variables of one sample); they are mapped over all samples. *Spline* terms give a
linear expression of the spline coefficients. Ipopt uses them as constraints, the penalty
solver as ``lambda * sum(max(g - ub, 0)^2 + max(lb - g, 0)^2)``: both consume the same list.

Tolerances are explicit because a spline with N_B << N_T cannot meet contact equalities
exactly at every sample. Where a bound is a norm (slip, tilt) it is written squared, which is
smooth; the report recomputes the plain values afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from casretarget.base.errors import ConfigError, unknown_name
from casretarget.robots.model import SIDES, Robot

INF = np.inf


@dataclass
class FrameContext:
    """Symbolic quantities of one sample.

    Attributes:
        soles: side -> (R 3x3, p 3x1) of the sole frame in world.
        com: Centre of mass [m] (3x1).
        feet: side -> (x [m], y [m], yaw [rad]) decision pose of the fixed foot.
        corners: side -> (4, 3) rectangle corners in the sole frame [m].
        torques: joint name -> static gravity torque [N m] (joints asked for by terms).
    """

    soles: dict
    com: ca.SX
    feet: dict
    corners: dict
    torques: dict = field(default_factory=dict)


@dataclass
class SplineContext:
    """Linear maps from coefficients C (N_B x N_J) to samples.

    Attributes:
        coefficients: Symbolic coefficients (N_B x N_J).
        basis: Sparse basis matrix (N_T x N_B) as CasADi DM.
        dbasis: First-derivative basis matrix (N_T x N_B) [1/s].
        spacing: Knot spacing h [s].
    """

    coefficients: ca.MX
    basis: ca.DM
    dbasis: ca.DM
    spacing: float = 1.0


@dataclass
class ConstraintTerm:
    """Base class. ``kind`` names the penalty weight and the report entry."""

    kind: str = field(init=False, default="")

    def frame(self, ctx: FrameContext) -> tuple[ca.SX, np.ndarray, np.ndarray] | None:
        """Residuals, lower and upper bounds for one sample (or None)."""
        return None

    def spline(self, ctx: SplineContext) -> tuple[ca.MX, np.ndarray, np.ndarray] | None:
        """Residuals and bounds on the coefficients (or None)."""
        return None

    def window(self, ctx: WindowContext) -> tuple[ca.SX, np.ndarray, np.ndarray] | None:
        """Residuals and bounds from three consecutive samples (or None)."""
        return None

    def feet(self, feet: ca.MX) -> tuple[ca.MX, np.ndarray, np.ndarray] | None:
        """Residuals and bounds on the fixed foot poses ``[x_l, y_l, yaw_l, x_r, y_r, yaw_r]``."""
        return None

    def labels(self) -> list[str]:
        """One label per frame residual row (for failure reports)."""
        return []


@dataclass
class FootOnGround(ConstraintTerm):
    """Each sole centre at ground height: ``|e_z^T p_foot| <= tol`` [m]."""

    tol_m: float = 1e-3

    def __post_init__(self) -> None:
        self.kind = "foot_height"

    def frame(self, ctx):
        g = ca.vertcat(*[ctx.soles[s][1][2] for s in SIDES])
        return g, -self.tol_m * np.ones(2), self.tol_m * np.ones(2)

    def labels(self):
        return [f"foot_height_{s}" for s in SIDES]


@dataclass
class FootFlat(ConstraintTerm):
    """Each sole flat: horizontal part of the sole z axis, ``|R e_z - e_z| ~ sin(tilt) <= tol``."""

    tol_rad: float = np.deg2rad(0.5)

    def __post_init__(self) -> None:
        self.kind = "foot_tilt"

    def frame(self, ctx):
        g = ca.vertcat(*[ctx.soles[s][0][0, 2] ** 2 + ctx.soles[s][0][1, 2] ** 2 for s in SIDES])
        return g, -INF * np.ones(2), np.sin(self.tol_rad) ** 2 * np.ones(2)

    def labels(self):
        return [f"foot_tilt_{s}" for s in SIDES]


@dataclass
class FootFixed(ConstraintTerm):
    """Feet not moving: each sole stays within ``tol/2`` of one decision pose (x, y, yaw).

    With every sample within ``tol/2`` of the same point, no two samples are more than ``tol``
    apart, which is what the report measures (slip from the first sample); 0.49 instead of
    0.5 leaves room for Ipopt's own constraint tolerance.
    """

    tol_m: float = 1e-3
    tol_yaw_rad: float = np.deg2rad(0.5)

    def __post_init__(self) -> None:
        self.kind = "foot_slip"

    def frame(self, ctx):
        rows = []
        for s in SIDES:
            r, p = ctx.soles[s]
            x, y, yaw = ctx.feet[s]
            rows.append((p[0] - x) ** 2 + (p[1] - y) ** 2)
            rows.append(r[1, 0] * ca.cos(yaw) - r[0, 0] * ca.sin(yaw))
        lim = np.array([(0.49 * self.tol_m) ** 2, np.sin(self.tol_yaw_rad / 2)] * 2)
        lb = np.array([-INF, -lim[1]] * 2)
        return ca.vertcat(*rows), lb, lim

    def labels(self):
        return [f"foot_{k}_{s}" for s in SIDES for k in ("slip", "yaw")]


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
class ZmpInSupport(ConstraintTerm):
    """Zero-moment point of the CoM motion inside the support polygon (dynamic balance).

    ``p_zmp = p_com,xy - z_com * a_com,xy / (a_com,z + g)`` with the CoM acceleration from
    central differences of consecutive samples (angular momentum about the CoM neglected: a
    cart-table model). Static balance (:class:`ComInSupport`) ignores that a squat's
    descent decelerates the CoM by ~0.5 m/s^2 and shifts the CoP by several cm; the robot
    then tips over the front edge. Residual = signed distance to each edge [m].
    """

    margin_m: float = 0.01
    gravity: float = 9.81

    def __post_init__(self) -> None:
        self.kind = "zmp_support"

    def window(self, ctx: WindowContext):
        acc = (ctx.com_next - 2 * ctx.com + ctx.com_prev) / ctx.dt**2
        zmp = ctx.com[0:2] - ctx.com[2] * acc[0:2] / (acc[2] + self.gravity)
        poly = support_quad(ctx.feet, ctx.corners)
        return edge_distances(zmp, poly), self.margin_m * np.ones(4), INF * np.ones(4)

    def labels(self):
        return [f"zmp_margin_{e}" for e in ("right", "front", "left", "back")]


@dataclass
class ComInSupport(ConstraintTerm):
    """CoM ground projection inside the support polygon, at least ``margin`` from its edges.

    The polygon is the quadrilateral of the four outer corners of the two fixed soles (front
    and back, outer side of each foot), an inner approximation of the convex hull of the sole
    rectangles for feet side by side. Residual = signed distance to each edge [m], positive
    inside.
    """

    margin_m: float = 0.02

    def __post_init__(self) -> None:
        self.kind = "com_support"

    def frame(self, ctx):
        poly = support_quad(ctx.feet, ctx.corners)
        return edge_distances(ctx.com[0:2], poly), self.margin_m * np.ones(4), INF * np.ones(4)

    def labels(self):
        return [f"com_margin_{e}" for e in ("right", "front", "left", "back")]


@dataclass
class StaticTorqueLimits(ConstraintTerm):
    """Gravity torque of contact-free joints (waist, arms) within a share of the effort limit.

    These joints carry their subtree alone, so the quasi-static torque is exact kinematics:
    ``tau_j = axis_j . (h_j x g)`` (Pinocchio's generalized gravity for such joints). A
    trunk leaning far forward can need more than the waist motor gives (G1: 35 N m), which
    makes a kinematically feasible motion fall in simulation.
    """

    joints: list = None
    limits: np.ndarray = None
    ratio: float = 0.8

    def __post_init__(self) -> None:
        self.kind = "static_torque"

    def frame(self, ctx):
        if not self.joints:
            return None
        g = ca.vertcat(*[ctx.torques[j] for j in self.joints])
        lim = self.ratio * np.asarray(self.limits, float)
        return g, -lim, lim

    def labels(self):
        return [f"static_torque_{j}" for j in (self.joints or [])]


def contact_free_joints(robot: Robot) -> list[str]:
    """Actuated joints whose subtree holds neither foot (their load is gravity alone)."""
    model = robot.model
    foot_chain = set()
    for s in SIDES:
        j = model.frames[robot.frame_id(robot.soles[s].link)].parentJoint
        while j > 0:
            foot_chain.add(j)
            j = model.parents[j]
    return [n for n in robot.joint_names if model.getJointId(n) not in foot_chain]


@dataclass
class FootStance(ConstraintTerm):
    """A stable stance: feet side by side, toe-out bounded (on the fixed foot poses).

    With ``yaw_m = (yaw_l + yaw_r) / 2`` the stance heading, the fore-aft offset of the left
    sole from the right one along that heading is at most ``max_offset_m``, the lateral
    distance at least ``min_width_m``, and ``|yaw_l - yaw_r| <= 2 max_toe_out_rad``. The
    human recordings here stand with parallel feet; joint maps with approximate hip angles can
    otherwise stagger the robot's feet and leave a thin support polygon.
    """

    max_offset_m: float = 0.02
    min_width_m: float = 0.1
    max_toe_out_rad: float = np.deg2rad(20.0)

    def __post_init__(self) -> None:
        self.kind = "foot_stance"

    def feet(self, feet):
        xl, yl, pl, xr, yr, pr = (feet[i] for i in range(6))
        ym = (pl + pr) / 2
        dx, dy = xl - xr, yl - yr
        fore = ca.cos(ym) * dx + ca.sin(ym) * dy
        side = -ca.sin(ym) * dx + ca.cos(ym) * dy
        g = ca.vertcat(fore, side, pl - pr)
        lb = np.array([-self.max_offset_m, self.min_width_m, -2 * self.max_toe_out_rad])
        ub = np.array([self.max_offset_m, np.inf, 2 * self.max_toe_out_rad])
        return g, lb, ub


@dataclass
class JointLimits(ConstraintTerm):
    """Joint position limits on the spline coefficients (so they hold at all times) [rad].

    Handled as variable bounds (Ipopt) or box bounds (L-BFGS-B); :meth:`bounds` gives them.
    """

    q_min: np.ndarray = None
    q_max: np.ndarray = None

    def __post_init__(self) -> None:
        self.kind = "joint_limit"

    def bounds(self, n_basis: int) -> tuple[np.ndarray, np.ndarray]:
        """Coefficient bounds (N_B, N_J)."""
        return np.tile(self.q_min, (n_basis, 1)), np.tile(self.q_max, (n_basis, 1))


@dataclass
class JointVelocityLimits(ConstraintTerm):
    """Joint velocity limits on the spline derivative [rad/s].

    ``on="coefficients"`` (default): the derivative of a uniform cubic B-spline is a quadratic
    B-spline with coefficients ``(c_i - c_{i-1}) / h``; the quadratic basis is non-negative and
    sums to one, so bounding those (N_B - 1) x N_J differences bounds ``|q'(t)|`` at all times
    (sufficient, slightly conservative) with 1/N_T-th of the rows of the sampled form.
    ``on="samples"``: ``|B'_t C| <= v_max`` at every sample.
    """

    v_max: np.ndarray = None
    scale: float = 1.0
    on: str = "coefficients"

    def __post_init__(self) -> None:
        self.kind = "joint_velocity"
        if self.on not in ("coefficients", "samples"):
            raise ConfigError(
                unknown_name("joint velocity mode", self.on, ["coefficients", "samples"])
            )

    def spline(self, ctx):
        c = ctx.coefficients
        if self.on == "samples":
            g = ca.vec(ca.mtimes(ctx.dbasis, c))  # column-major: joint-major
            n = ctx.dbasis.shape[0]
        else:
            g = ca.vec((c[1:, :] - c[:-1, :]) / ctx.spacing)
            n = c.shape[0] - 1
        ub = np.repeat(self.v_max * self.scale, n)
        return g, -ub, ub


def default_terms(robot: Robot, tol: dict) -> list[ConstraintTerm]:
    """The standard set: limits, flat feet on the ground, not moving, CoM in support.

    Args:
        robot: The robot.
        tol: Tolerances: ``foot_height_m``, ``foot_tilt_deg``, ``foot_slip_m``,
            ``foot_yaw_deg``, ``com_margin_m``, ``velocity_scale``, ``static_torque_ratio``.
    """
    free = contact_free_joints(robot)
    return [
        JointLimits(q_min=robot.q_min, q_max=robot.q_max),
        JointVelocityLimits(v_max=robot.v_max, scale=tol.get("velocity_scale", 1.0)),
        FootOnGround(tol_m=tol["foot_height_m"]),
        FootFlat(tol_rad=np.deg2rad(tol["foot_tilt_deg"])),
        FootFixed(tol_m=tol["foot_slip_m"], tol_yaw_rad=np.deg2rad(tol["foot_yaw_deg"])),
        ComInSupport(margin_m=tol["com_margin_m"]),
        *(
            [ZmpInSupport(margin_m=tol["zmp_margin_m"])]
            if tol.get("zmp_margin_m") is not None and tol["zmp_margin_m"] >= 0
            else []
        ),
        FootStance(
            max_offset_m=tol.get("stance_offset_m", 0.02),
            max_toe_out_rad=np.deg2rad(tol.get("toe_out_deg", 20.0)),
        ),
        StaticTorqueLimits(
            joints=free,
            limits=[robot.effort_max[robot.joint_index(j)] for j in free],
            ratio=tol.get("static_torque_ratio", 0.8),
        ),
    ]
