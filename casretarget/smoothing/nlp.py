"""Builder of the retargeting NLP (no solving here; see :mod:`casretarget.smoothing.solvers`).

Decision variables ``w = [vec(C), x_1 .. x_NT, feet]`` with ``x_t = [base_t, q_t, c_t]``:

* ``C`` (N_B x N_J): B-spline coefficients of the actuated joints [rad], column-major.
* ``base_t = [x, y, z, roll, pitch, yaw]`` per sample: floating-base position [m] and
  Z-Y-X Euler angles [rad] (``R = Rz(yaw) Ry(pitch) Rx(roll)``). Euler angles are smooth and
  unconstrained away from pitch = +-90 deg, which a standing/squatting pelvis never reaches;
  a quaternion would need a unit-norm equality per sample.
* ``q_t`` (N_J): joint angles of sample t, *lifted*: tied to the spline by the linear
  equality ``q_t - B_t C = 0``. Lifting makes the constraint Jacobian and the Lagrangian
  Hessian block-diagonal per sample (measured on G1, 391 samples: Hessian 0.1 s per
  evaluation instead of 2.4 s with ``q_t = B_t C`` substituted).
* ``c_t`` (3): the CoM of sample t [m], lifted with ``c_t - com(base_t, q_t) = 0`` so that
  the ZMP term (central differences of the CoM over three samples) couples only 3 variables
  per neighbouring sample.
* ``feet = [x_l, y_l, yaw_l, x_r, y_r, yaw_r]``: the one ground pose each sole keeps.

``formulation="reduced"`` drops q_t (``q_t = B_t C`` substituted; c_t kept only when the
CoM-acceleration cost or a window term needs it); its exact derivatives come from the same
per-sample blocks, carried to w by the chain rule through the sparse basis
(:mod:`casretarget.smoothing.layout`). Its KKT is smaller but denser (G1, 485 samples:
5,241 variables / 16,364 rows against 19,306 / 30,429, Jacobian nnz 0.91 M against 0.34 M)
and measured slower (G1 cropped to 200 samples: 120 Ipopt iterations, 40.6 CPU s against 48
iterations, 11.7 CPU s), so ``lifted`` stays the default. All index arithmetic is in
:class:`~casretarget.smoothing.layout.Layout`.

Objective: ``sum_tj w_tj (q_tj - qhat_tj)^2 / sum w`` (mean weighted squared tracking error,
missing samples have weight 0) ``+ rho_c * mean_j (1/T) int qdd_j^2 dt`` (roughness: rho_c
[s^4] times the time-averaged squared joint acceleration, so its weight does not grow with
the motion's length; keeps coefficients with little data determined) ``+ rho_b * mean_t
||base_{t+1} - 2 base_t + base_{t-1}||^2 / dt^0`` (keeps the free base from jittering inside
the contact tolerances) ``+ rho_a * mean_t ||a_com,t||^2`` (optional: CoM acceleration from
central differences of the lifted CoM; quadratic, so it keeps the Hessian's objective part
constant). The first two are small: they pick one solution among near-equivalent ones
without moving the fit.

Constraints: the :mod:`casretarget.smoothing.constraints` terms. Frame terms are one SX function of
(base_t, q_t, feet) mapped over samples, so derivatives stay sparse (each sample touches its
own 6 + N_J variables and the 6 foot variables) and the graph is built in well under a
second; the sparse basis matrix enters only linearly.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import Any, cast

import casadi as ca
import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import ConfigError, unknown_name
from casretarget.base.geometry import base_to_pose, pose_to_base  # noqa: F401 (re-exported)
from casretarget.robots.model import SIDES, Robot
from casretarget.robots.symbolic import SymbolicKinematics, rpy_to_rot
from casretarget.smoothing.constraints import (
    ConstraintTerm,
    FrameContext,
    SplineContext,
    WindowContext,
    weight_split,
)
from casretarget.smoothing.derivatives import sparse_dm
from casretarget.smoothing.layout import FORMULATIONS, Layout

# Default roughness weight [s^4]. It multiplies the *time-averaged* squared joint acceleration.
# (It used to multiply int qdd^2 dt * T^3, which grows with the fourth power of the number of
# repetitions: on the 26 s, 5-squat trial the penalty equalled the tracking error and
# flattened every squat, knee 1.45 rad vs 1.83 measured.) 5.5e-4 reproduces the former
# weight 1e-6 on a 4.84 s motion (the single-squat problems).
ROUGHNESS = 5.5e-4
# "blocks": only the per-sample Hessian blocks are prepared, no hess_lag (a solver that
# assembles its own Newton matrix: the interior point; G1 squat build 1.2 -> 0.6 s)
HESSIANS = ("exact", "convexified", "shifted", "blocks")
FORMULATION_DEFAULT = "lifted"
HESSIAN_DEFAULT = "exact"
FOOT_ANCHOR = 1e-2  # left sole's pull to its standing (x, y, yaw) [1/m^2, 1/rad^2]


# Robot- and term-dependent symbolic functions (kinematics trace, per-sample derivative
# blocks) reused by every build in this process with the same robot model and terms: FPCA
# motions, sweeps and benchmark repeats. Values keep the robot model alive, so id() keys
# stay unique while cached.
_SYMBOLIC_CACHE: dict = {}


def _terms_key(robot: Robot, terms: list[ConstraintTerm]) -> tuple:
    import hashlib
    import pickle

    return (id(robot.model), hashlib.sha1(pickle.dumps(terms)).hexdigest())


def _cached(key: tuple, make):
    """``make()`` once per key (see :data:`_SYMBOLIC_CACHE`)."""
    if key not in _SYMBOLIC_CACHE:
        if len(_SYMBOLIC_CACHE) > 256:
            _SYMBOLIC_CACHE.clear()
        _SYMBOLIC_CACHE[key] = make()
    return _SYMBOLIC_CACHE[key]


@dataclass
class Block:
    """Rows of ``g`` that belong to one constraint term."""

    kind: str
    start: int
    stop: int
    labels: list[str]
    per_frame: bool
    n_samples: int = 0  # samples in the block's layout (per-frame and window blocks)
    first_sample: int = 0  # sample index of the block's first column


@dataclass
class RetargetingNLP:
    """The built problem: CasADi expressions, bounds and layout.

    Attributes:
        w: Decision variables (MX).
        f: Objective (MX scalar).
        g: Constraint residuals (MX).
        lbw, ubw, lbg, ubg: Bounds.
        w0: Initial guess (unconstrained least squares + base placed on the left foot).
        blocks: Which rows of g belong to which term.
        build_time_s: Seconds spent building.
    """

    robot: Robot
    spline: UniformCubicBSpline
    time: np.ndarray
    q_meas: np.ndarray
    weights: np.ndarray
    terms: list[ConstraintTerm]
    w: Any = None  # ca.MX
    f: Any = None  # ca.MX
    tracking: Any = None  # ca.MX
    g: Any = None  # ca.MX
    lbw: Any = None  # np.ndarray
    ubw: Any = None  # np.ndarray
    lbg: Any = None  # np.ndarray
    ubg: Any = None  # np.ndarray
    w0: Any = None  # np.ndarray
    blocks: list[Block] = field(default_factory=list)
    # Times of the measured frames (N_F,) [s] the tracking cost is summed over (``q_meas`` and
    # ``weights`` are given at them); ``time`` holds the constraint samples, the same times
    # unless :func:`build_nlp` was given ``samples``.
    frame_time: Any = None  # np.ndarray
    frame_function: Any = None  # ca.Function
    reduced: Any = None  # ca.Function
    hess_lag: Any = None  # ca.Function
    objective_hessian: Any = None  # object
    # () -> the ``jac_g`` ca.Function for Ipopt, built on first use of :attr:`jac_g`: its MX
    # graph (the scatter of 0.9 M nonzeros) took 1.4 s of the G1 squat's 2.1 s build, which
    # the solvers on :mod:`casretarget.smoothing.numeric` never use.
    jac_g_builder: Any = None
    _jac_g: Any = None
    reduced_lbg: Any = None  # np.ndarray
    reduced_ubg: Any = None  # np.ndarray
    build_time_s: float = 0.0
    layout: Any = None  # Layout
    formulation: str = "lifted"
    # () -> derivatives.NumericAssembly of jac_g / of the exact hess_lag (numeric, scipy),
    # built on demand (the interior-point solver) so that Ipopt's builds pay nothing for it.
    jacobian_assembly: Any = None
    hessian_assembly: Any = None
    # () -> (scatter, indices, indptr, numeric sources) of jac_g in CSR order
    # (:meth:`derivatives.SparseAssembler.csr_scatter`), for :mod:`smoothing.numeric`.
    jacobian_scatter: Any = None
    # (first row, MX) of the rows after the frame and window rows and before the ties: the
    # spline rows (linear in C) and the foot-pose rows.
    linear_rows: Any = None

    @property
    def jac_g(self):
        """``jac_g(x, p) -> (g, jac_g_x)`` for ``nlpsol`` (built on first use), or None."""
        if self._jac_g is None and self.jac_g_builder is not None:
            self._jac_g = self.jac_g_builder()
        return self._jac_g

    @property
    def n_frames(self) -> int:
        """Number of samples N_T."""
        return len(self.time)

    @property
    def n_coef(self) -> int:
        """Number of spline coefficients N_B * N_J."""
        return self.spline.n_basis * self.robot.n_joints

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Split a solution into coefficients (N_B, N_J), base (N_T, 6) and feet (2, 3)."""
        w = np.asarray(w, float).ravel()
        lay = self.layout
        c = w[: lay.n_coef].reshape(lay.n_joints, lay.n_basis).T
        x = w[lay.samples].reshape(lay.n_frames, lay.nx)
        return c, x[:, :6], w[lay.feet0 :].reshape(2, 3)

    def frame_inputs(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arguments of :attr:`frame_function` mapped over the samples at ``w``: base
        (6, N_T), joint angles ``q_t = B_t C`` (N_J, N_T) and the feet tiled (6, N_T)."""
        c, base, feet = self.unpack(w)
        q = self.spline.evaluate(c, self.time)
        return base.T, q.T, np.tile(feet.ravel()[:, None], (1, self.n_frames))

    def reduce(self, w: np.ndarray) -> np.ndarray:
        """Variables of this NLP -> ``[vec(C), base, feet]`` (q_t and c_t dropped)."""
        c, base, feet = self.unpack(w)
        return np.concatenate([c.T.ravel(), base.ravel(), feet.ravel()])

    def unreduce(self, wr: np.ndarray) -> np.ndarray:
        """``[vec(C), base, feet]`` -> variables of this NLP."""
        nb, nj, nt = self.spline.n_basis, self.robot.n_joints, self.n_frames
        wr = np.asarray(wr, float).ravel()
        c = wr[: nb * nj].reshape(nj, nb).T
        return self.pack(c, wr[nb * nj : nb * nj + 6 * nt].reshape(nt, 6), wr[-6:].reshape(2, 3))

    def pack(self, c: np.ndarray, base: np.ndarray, feet: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`unpack` (lifted joints and CoM, if any, set consistently)."""
        lay = self.layout
        q = self.spline.evaluate(c, self.time)
        feet = np.asarray(feet, float).ravel()
        parts = [np.asarray(base)]
        if lay.lifted_q:
            parts.append(q)
        if lay.lifted_com:
            fmap = self.frame_function.map(self.n_frames)
            com = fmap(np.asarray(base).T, q.T, np.tile(feet[:, None], (1, self.n_frames)))[1]
            parts.append(np.array(com).T)
        return np.concatenate([np.asarray(c).T.ravel(), np.hstack(parts).ravel(), feet])


def frame_function(
    robot: Robot, terms: list[ConstraintTerm], kin: SymbolicKinematics | None = None
) -> tuple[ca.Function, list[Block]]:
    """SX function ``(base (6), q (N_J), feet (6)) -> g_frame`` of all frame terms."""
    kin = kin or SymbolicKinematics(robot.model)
    xb = ca.SX.sym("base", 6)
    q = ca.SX.sym("q", robot.n_joints)
    feet = ca.SX.sym("feet", 6)
    frames = [robot.soles[s].frame for s in SIDES]
    wanted = sorted({j for t in terms for j in (getattr(t, "joints", None) or [])})
    ids = tuple(robot.model.getJointId(j) for j in wanted)
    pl, com, tq = (
        kin.trace(rpy_to_rot(xb[3:6]), xb[0:3], q, frames, ids)
        if ids
        else (*kin.trace(rpy_to_rot(xb[3:6]), xb[0:3], q, frames), {})
    )
    support = None
    if any(t.needs_support_torques and t.active for t in terms):
        support = kin.static_torques(rpy_to_rot(xb[3:6]), xb[0:3], q, frames)[0]
    feet_poses = {"left": (feet[0], feet[1], feet[2]), "right": (feet[3], feet[4], feet[5])}
    split = None
    if any(t.needs_weight_split and t.active for t in terms):
        weight = kin.total_mass * float(np.linalg.norm(robot.model.gravity.linear))
        split = weight_split(com, feet_poses, weight)
    ctx = FrameContext(
        soles={s: pl[robot.soles[s].frame] for s in SIDES},
        com=com,
        feet=feet_poses,
        corners={s: robot.soles[s].corners() for s in SIDES},
        torques={j: tq[i] for j, i in zip(wanted, ids, strict=True)},
        support_torques=support,
        weight_wrenches=split,
    )
    rows, blocks, start = [], [], 0
    for term in terms:
        out = term.frame(ctx)
        if out is None:
            continue
        g, lb, ub = out
        rows.append((g, lb, ub))
        blocks.append(Block(term.kind, start, start + g.numel(), term.labels(), True))
        start += g.numel()
    g = ca.vertcat(*[cast(ca.SX, r[0]) for r in rows])  # frame hooks return SX
    fn = ca.Function(
        "frame_residuals", [xb, q, feet], [g, com], ["base", "q", "feet"], ["g", "com"]
    )
    fn.lb = np.concatenate([r[1] for r in rows])  # type: ignore[attr-defined]
    fn.ub = np.concatenate([r[2] for r in rows])  # type: ignore[attr-defined]
    return fn, blocks


def window_function(robot: Robot, terms: list[ConstraintTerm], dt: float):
    """SX function ``(com_prev, com, com_next, feet) -> g_window`` of the window terms.

    Returns ``(function, blocks)`` or ``(None, [])`` if no term uses a window.
    """
    cp, c, cn = (ca.SX.sym(n, 3) for n in ("com_prev", "com", "com_next"))
    feet = ca.SX.sym("feet", 6)
    ctx = WindowContext(
        cp,
        c,
        cn,
        {"left": (feet[0], feet[1], feet[2]), "right": (feet[3], feet[4], feet[5])},
        {s: robot.soles[s].corners() for s in SIDES},
        dt,
    )
    rows, blocks, start = [], [], 0
    for term in terms:
        out = term.window(ctx)
        if out is None:
            continue
        rows.append(out)
        blocks.append(Block(term.kind, start, start + out[0].numel(), term.labels(), True))
        start += out[0].numel()
    if not rows:
        return None, []
    g_win = ca.vertcat(*[cast(ca.SX, r[0]) for r in rows])  # window hooks return SX
    fn = ca.Function("window_residuals", [cp, c, cn, feet], [g_win])
    fn.lb = np.concatenate([r[1] for r in rows])  # type: ignore[attr-defined]
    fn.ub = np.concatenate([r[2] for r in rows])  # type: ignore[attr-defined]
    return fn, blocks


def initial_guess(
    robot: Robot,
    spline: UniformCubicBSpline,
    t: np.ndarray,
    q_meas: np.ndarray,
    weights: np.ndarray,
    roughness: float = ROUGHNESS,
    samples: np.ndarray | None = None,
) -> tuple[np.ndarray, ...]:
    """Unconstrained least-squares coefficients and a base that keeps the left sole still.

    The coefficients are fitted to the frames ``t``; the base at each sample (``samples``,
    default ``t``) is placed so that the left sole sits flat at its standing pose; the right
    sole's pose is then averaged to give its fixed pose.

    Returns:
        ``(C (N_B, N_J), base (N_T, 6), feet (2, 3))``.
    """
    c = spline.fit(t, q_meas, weights, roughness=roughness / (t[-1] - t[0]))
    c = np.clip(c, robot.q_min, robot.q_max)
    t = t if samples is None else np.asarray(samples, float)
    q = spline.evaluate(c, t)
    model, data = robot.model, robot.model.createData()
    fl, fr = (robot.frame_id(robot.soles[s].frame) for s in SIDES)
    pin.framesForwardKinematics(model, data, robot.standing)
    target_l = data.oMf[fl].copy()
    base = np.zeros((len(t), 6))
    rot = np.zeros((len(t), 3, 3))
    right = []
    for k in range(len(t)):
        qk = robot.standing.copy()
        qk[:7] = [0, 0, 0, 0, 0, 0, 1]
        qk[7:] = q[k]
        pin.framesForwardKinematics(model, data, qk)
        m_base = target_l * data.oMf[fl].inverse()
        base[k, :3], rot[k] = m_base.translation, m_base.rotation
        right.append(m_base * data.oMf[fr])
    # one conversion for all samples: per sample it was 0.2 s of the G1 squat's build
    base[:, 3:] = Rotation.from_matrix(rot).as_euler("xyz")
    yaw = lambda m: np.arctan2(m.rotation[1, 0], m.rotation[0, 0])  # noqa: E731
    feet = np.array(
        [
            [target_l.translation[0], target_l.translation[1], yaw(target_l)],
            [
                np.mean([m.translation[0] for m in right]),
                np.mean([m.translation[1] for m in right]),
                np.mean([yaw(m) for m in right]),
            ],
        ]
    )
    return c, base, feet


@dataclass
class _Data:
    """Numeric data the objective and rows are built from (shared by both formulations):
    ``basis``/``dbasis`` at the constraint samples, ``track_basis`` at the measured frames
    (``q_hat``, ``w_track``)."""

    track_basis: ca.DM
    basis: ca.DM
    dbasis: ca.DM
    gram2: ca.DM
    q_hat: np.ndarray
    w_track: np.ndarray
    spacing: float
    dt: float
    roughness: float
    base_smoothing: float
    com_acceleration: float
    fmap: ca.Function
    wmap: ca.Function | None
    terms: list
    end_ddbasis: ca.DM | None = None
    time: np.ndarray | None = None


def _assemble(d: _Data, c, base, q_frames, feet, com_frames=None):
    """Objective, tracking term, [frame; window; spline/feet residuals], spline samples, the
    CoM lifting residual (lifted CoM only) and the linear rows ``(kind, g, lb, ub, spline)``."""
    nt, nj = int(base.shape[1]), d.w_track.shape[1]
    q = ca.mtimes(d.basis, c)  # N_T x N_J, the spline at the samples
    err = ca.mtimes(d.track_basis, c) - ca.DM(d.q_hat)  # at the measured frames
    tracking = ca.sum1(ca.sum2(ca.DM(d.w_track) * err**2)) / max(float(d.w_track.sum()), 1e-12)
    rough = ca.sum1(ca.sum2(c * ca.mtimes(d.gram2, c))) / nj
    d2 = base[:, 2:] - 2 * base[:, 1:-1] + base[:, :-2] if nt > 2 else ca.MX(0)
    f = tracking + d.roughness * rough + d.base_smoothing * ca.sumsqr(d2) / max(nt, 1)
    g_frames, com_all = d.fmap(base, q_frames, ca.repmat(feet, 1, nt))  # (n_g, N_T), (3, N_T)
    rows = [ca.vec(g_frames.T)]  # all samples of residual 0, then residual 1, ...
    cw = com_all if com_frames is None else com_frames
    if d.com_acceleration > 0 and nt > 2:
        acc = (cw[:, 2:] - 2 * cw[:, 1:-1] + cw[:, :-2]) / d.dt**2
        f = f + d.com_acceleration * ca.sumsqr(acc) / (nt - 2)
    if d.wmap is not None:
        g_win = d.wmap(cw[:, :-2], cw[:, 1:-1], cw[:, 2:], ca.repmat(feet, 1, nt - 2))
        rows.append(ca.vec(g_win.T))
    sctx = SplineContext(c, d.basis, d.dbasis, d.spacing, d.end_ddbasis, base, d.time)
    linear = []  # (kind, residuals, lb, ub, is_spline) of the spline and foot-pose terms
    for term in d.terms:
        for is_spline, out in ((True, term.spline(sctx)), (False, term.feet(feet))):
            if out is not None:
                rows.append(out[0])
                linear.append((term.kind, *out, is_spline))
    com_res = None if com_frames is None else ca.vec(com_all - com_frames)
    return f, tracking, rows, q, com_res, linear


def _split(w: ca.MX, lay: Layout):
    """``w`` -> (C, base, q_lift or None, com_lift or None, feet) as MX."""
    c = ca.reshape(w[: lay.n_coef], lay.n_basis, lay.n_joints)
    x = ca.reshape(w[lay.samples], lay.nx, lay.n_frames)
    q = x[6 : 6 + lay.n_joints, :] if lay.lifted_q else None
    com = x[lay.com_offset :, :] if lay.lifted_com else None
    return c, x[:6, :], q, com, w[lay.feet0 :]


def _symbolic_parts(robot: Robot, terms: list[ConstraintTerm], t: np.ndarray):
    """Cached frame and window functions, their blocks, and the sample time [s]."""
    tkey = _terms_key(robot, terms)
    fn, blocks = _cached(("frame", tkey), lambda: frame_function(robot, terms))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    wfn, wblocks = (
        _cached(("window", tkey, dt), lambda: window_function(robot, terms, dt))
        if len(t) > 2
        else (None, [])
    )
    return fn, blocks, wfn, wblocks, dt


def _row_bounds(nlp: RetargetingNLP, fn, wfn, blocks, wblocks, linear):
    """Bounds and :class:`Block` list of frame, window and linear rows; sets ``nlp.blocks``.

    Returns ``(lbg parts, ubg parts, const_rows, next row)``; ``const_rows`` are the
    ``(first row, MX)`` of rows linear in the coefficients (constant Jacobian)."""
    nt = nlp.n_frames
    lbg, ubg = [np.repeat(fn.lb, nt)], [np.repeat(fn.ub, nt)]
    nlp.blocks = [
        Block(bl.kind, bl.start * nt, bl.stop * nt, bl.labels, True, nt, 0) for bl in blocks
    ]
    start = fn.size1_out(0) * nt
    if wfn is not None:
        nw = nt - 2
        lbg.append(np.repeat(wfn.lb, nw))
        ubg.append(np.repeat(wfn.ub, nw))
        nlp.blocks += [
            Block(bl.kind, start + bl.start * nw, start + bl.stop * nw, bl.labels, True, nw, 1)
            for bl in wblocks
        ]
        start += wfn.size1_out(0) * nw
    const_rows = []
    for kind, gs, lb, ub, is_spline in linear:
        lbg.append(lb)
        ubg.append(ub)
        nlp.blocks.append(Block(kind, start, start + gs.numel(), [], False))
        if is_spline:
            const_rows.append((start, gs))
        start += gs.numel()
    return lbg, ubg, const_rows, start


def _reduced_function(d: _Data, lay: Layout) -> ca.Function:
    """``(f, tracking, g)`` of ``[vec(C), base, feet]`` (q_t = B_t C, CoM substituted)."""
    nb, nj, nt = lay.n_basis, lay.n_joints, lay.n_frames
    wr = ca.MX.sym("w_reduced", nb * nj + 6 * nt + 6)
    cr = ca.reshape(wr[: nb * nj], nb, nj)
    br = ca.reshape(wr[nb * nj : nb * nj + 6 * nt], 6, nt)
    fr, trr, rows_r, _, _, _ = _assemble(
        d, cr, br, ca.mtimes(d.basis, cr).T, wr[nb * nj + 6 * nt :]
    )
    return ca.Function(
        "reduced", [wr], [fr, trr, ca.vertcat(*rows_r)], ["w"], ["f", "tracking", "g"]
    )


def _variable_bounds(lay: Layout, terms) -> tuple[np.ndarray, np.ndarray]:
    """Joint limits on the coefficients; everything else free."""
    lbw, ubw = -np.inf * np.ones(lay.n), np.inf * np.ones(lay.n)
    for term in terms:
        box = term.coefficient_bounds(lay.n_basis)
        if box is not None:
            lo, hi = box
            lbw[: lay.n_coef], ubw[: lay.n_coef] = lo.T.ravel(), hi.T.ravel()
    return lbw, ubw


def _tie_rows(nlp, lay: Layout, rows, lbg, ubg, const_rows, start, com_res, lift):
    """Append the CoM tie (lifted CoM) and the spline tie (lifted q) rows and blocks."""
    for kind, res in (("com_lift", com_res), ("spline_lift", lift)):
        if res is None:
            continue
        rows.append(res)
        lbg.append(np.zeros(res.numel()))
        ubg.append(np.zeros(res.numel()))
        nlp.blocks.append(Block(kind, start, start + res.numel(), [], False))
        if kind == "spline_lift":
            const_rows.append((start, res))
        start += res.numel()


SAMPLES_PER_INTERVAL = 6  # constraint samples per knot interval of the spline (``auto``)
# ... and never further apart than this [s] (``auto``). Measured on the G1 squat with
# N_B = 10 (knot intervals 0.69 s): samples 0.115 s apart left a sole tilted 7 % over its band
# between them (the run was solved again on every frame: 22 + 49 iterations, 3.6 s); 0.06 s
# and 0.04 s were within on every frame (26 iterations, 0.40 / 0.51 s). The shipped problems'
# knot intervals / 6 are 0.025-0.057 s.
MAX_SAMPLE_SPACING_S = 0.06


def constraint_samples(t: np.ndarray, spacing: float | None) -> np.ndarray:
    """Uniform constraint sample times [s] from ``t[0]`` to ``t[-1]`` no further apart than
    ``spacing`` [s]; ``t`` itself when ``spacing`` is None or not above the frames' spacing.

    Why fewer samples than frames: each sample carries a floating base and every frame row
    (feet, balance, torques), and the per-iteration cost of every solver grows with them,
    while the joint trajectory is a cubic spline whose knots are 10-20 frames apart
    (``g1_squat_opencap``: 485 frames, 27 knot intervals). Measured on that squat with the
    interior point: every frame 1.23 s, 31 iterations; every second 0.64 s, 27; every
    fourth 0.39 s, 24 (samples = frames there; the frames' own check decides, see
    :func:`casretarget.pipeline.smooth`)."""
    t = np.asarray(t, float)
    if spacing is None or len(t) < 3:
        return t
    step = float(np.median(np.diff(t)))
    if spacing <= step * (1 + 1e-9):
        return t
    n = int(np.ceil((t[-1] - t[0]) / spacing - 1e-9)) + 1
    return np.linspace(t[0], t[-1], max(n, 3))


def build_nlp(
    robot: Robot,
    spline: UniformCubicBSpline,
    t: np.ndarray,
    q_meas: np.ndarray,
    weights: np.ndarray,
    terms: list[ConstraintTerm],
    roughness: float = ROUGHNESS,
    base_smoothing: float = 1.0,
    parallel: str = "serial",
    com_acceleration: float = 0.0,
    formulation: str = FORMULATION_DEFAULT,
    hessian: str = HESSIAN_DEFAULT,
    samples: np.ndarray | None = None,
) -> RetargetingNLP:
    """Build the NLP.

    Args:
        robot: Robot model.
        spline: Basis over the motion's time interval.
        t: Times of the measured frames (N_F,) [s].
        q_meas: Measured joint angles (N_F, N_J) [rad]; NaN = missing.
        weights: Tracking weights (N_F, N_J); set to 0 where ``q_meas`` is NaN.
        terms: Constraint terms (see :func:`casretarget.smoothing.constraints.default_terms`).
        roughness: Weight rho_c [s^4] of the time-averaged squared joint acceleration.
        base_smoothing: Weight rho_b of the base second-difference penalty.
        com_acceleration: Weight rho_a [s^4/m^2] of the mean squared CoM acceleration: a soft,
            convex stand-in for the ZMP constraint (the CoP shifts by z a / g).
        parallel: CasADi map parallelisation (``serial``, ``thread``, ``openmp``).
        formulation: ``reduced`` (q_t = B_t C substituted, default) or ``lifted`` (q_t
            variables tied by equalities); see :mod:`casretarget.smoothing.layout`.
        hessian: ``exact`` or ``convexified`` (per-sample blocks projected onto the PSD
            cone, :mod:`casretarget.smoothing.convexify`).
        samples: Times (N_T,) [s] of the constraint samples, each with its own floating base
            (default ``t``: every frame); uniformly spaced from ``t[0]`` to ``t[-1]``
            (:func:`constraint_samples`). The tracking cost stays summed over every frame of
            ``t``; ``base_smoothing`` is rescaled so that it weighs the same base
            acceleration at the coarser spacing.

    Returns:
        The :class:`RetargetingNLP`.
    """
    t0 = time.perf_counter()
    if formulation not in FORMULATIONS:
        raise ConfigError(unknown_name("solver.options.formulation", formulation, FORMULATIONS))
    if hessian not in HESSIANS:
        raise ConfigError(unknown_name("solver.options.hessian", hessian, HESSIANS))
    t = np.asarray(t, float)
    ts = t if samples is None else np.asarray(samples, float)
    nb, nj, nt = spline.n_basis, robot.n_joints, len(ts)
    w_track = np.where(np.isfinite(q_meas), weights, 0.0)
    nlp = RetargetingNLP(robot, spline, ts, q_meas, w_track, terms)
    nlp.frame_time = t
    fn, blocks, wfn, wblocks, dt = _symbolic_parts(robot, terms, ts)
    if samples is not None and len(t) > 1 and nt > 1:
        # the second differences of the base grow with the spacing squared: the same weight
        # on the same base acceleration
        base_smoothing *= (float(np.median(np.diff(t))) / dt) ** 4
    lifted = formulation == "lifted"
    lay = Layout(nb, nj, nt, lifted, lifted or com_acceleration > 0 or wfn is not None)
    nlp.layout, nlp.formulation, nlp.frame_function = lay, formulation, fn
    basis, gram2 = spline.basis(ts), spline.gram(2) / (t[-1] - t[0])
    track_basis = basis if samples is None else spline.basis(t)
    fmap = fn.map(nt, parallel, 2) if parallel != "serial" else fn.map(nt)
    d = _Data(
        sparse_dm(track_basis), sparse_dm(basis), sparse_dm(spline.basis(ts, 1)), ca.DM(gram2),
        np.where(np.isfinite(q_meas), q_meas, 0.0), w_track, spline.h, dt, roughness,
        base_smoothing, com_acceleration, fmap, wfn.map(nt - 2) if wfn is not None else None,
        terms, sparse_dm(spline.basis(ts[[0, -1]], 2)) if nt > 1 else None, ts,
    )  # fmt: skip
    w = ca.MX.sym("w", lay.n)
    c, base, q_lift, com_lift, feet = _split(w, lay)
    q_frames = q_lift if lifted else ca.mtimes(d.basis, c).T
    f, tracking, rows, q, com_res, linear = _assemble(d, c, base, q_frames, feet, com_lift)
    lbg, ubg, const_rows, start = _row_bounds(nlp, fn, wfn, blocks, wblocks, linear)
    n_fw = 1 + (wfn is not None)
    first_linear = sum(int(r.numel()) for r in rows[:n_fw])
    nlp.linear_rows = (first_linear, ca.vertcat(*rows[n_fw:]) if len(rows) > n_fw else None)
    nlp.reduced = _reduced_function(d, lay)
    nlp.reduced_lbg, nlp.reduced_ubg = np.concatenate(lbg), np.concatenate(ubg)
    lift = ca.vec(q_lift - q.T) if lifted else None
    _tie_rows(nlp, lay, rows, lbg, ubg, const_rows, start, com_res, lift)
    nlp.lbw, nlp.ubw = _variable_bounds(lay, terms)
    c0, base0, feet0 = initial_guess(robot, spline, t, q_meas, w_track, roughness, ts)
    # Gauge: nothing in the problem depends on where the robot stands, so translating or
    # yawing base and feet together changes neither cost nor constraints. That flat direction
    # makes the KKT matrix singular (Ipopt then regularises every iteration). A tiny pull of
    # the left sole's (x, y, yaw) towards its standing pose removes it (demo 31 -> 34
    # iterations, G1 squat 51 -> 44). Fixing them by bounds took 74 iterations on the demo.
    f = f + FOOT_ANCHOR * ca.sumsqr(feet[:3] - ca.DM(feet0[0]))
    nlp.w, nlp.f, nlp.tracking, nlp.g = w, f, tracking, ca.vertcat(*rows)
    nlp.lbg, nlp.ubg = np.concatenate(lbg), np.concatenate(ubg)
    nlp.w0 = nlp.pack(c0, base0, feet0)
    nlp.objective_hessian = objective_hessian(
        track_basis, w_track, gram2, lay.nx, roughness, base_smoothing,
        com_acceleration if lay.lifted_com else 0.0, dt, nt,
    )  # fmt: skip
    smap = lay.sample_map(basis)
    nlp.hess_lag = _hessian(nlp, fn, wfn, terms, smap, q_frames, hessian)
    nlp.jac_g_builder = _jacobian(nlp, fn, wfn, terms, smap, q_frames, const_rows)
    nlp.build_time_s = time.perf_counter() - t0
    return nlp


def objective_hessian(
    basis,
    w_track: np.ndarray,
    gram2: np.ndarray,
    nx: int,
    roughness: float,
    base_smoothing: float,
    com_acceleration: float,
    dt: float,
    n_samples: int | None = None,
):
    """Constant Hessian of the lifted NLP's quadratic objective, term by term (sparse COO).

    Mirrors the objective of :func:`build_nlp` (tracking ``sum w (B c_j - q_hat)^2 / sum w``,
    roughness ``rho_c sum_j c_j^T G2 c_j / N_J``, base and lifted-CoM second differences);
    ``tests/test_smoothing.py`` checks it against CasADi's Hessian of that objective.

    Args:
        basis: Basis matrix B (N_T x N_B), scipy sparse.
        w_track: Tracking weights (N_T, N_J).
        gram2: Scaled Gram matrix of the second derivatives (N_B x N_B).
        nx: Lifted variables per sample (6 + N_J + 3).
        roughness: rho_c.
        base_smoothing: rho_b.
        com_acceleration: rho_a [s^4/m^2].
        dt: Sample time [s] (of the constraint samples).
        n_samples: Constraint samples N_T (default: the rows of ``w_track``).
    """
    import scipy.sparse as sps

    b = sps.csr_matrix(basis)
    nt, nj = w_track.shape
    nt = nt if n_samples is None else n_samples
    total = max(float(w_track.sum()), 1e-12)
    # All joints' B^T diag(w_j) B as one sparse product with I (x) B (joint-major blocks): a
    # loop over joints cost 0.1 s on the G1 squat, a dense einsum 5.3 s on the full trial.
    bk = sps.kron(sps.identity(nj, format="csr"), b, format="csr")
    h_c = 2.0 / total * (bk.T @ sps.diags(w_track.T.ravel()) @ bk)
    h_c = h_c + sps.kron(sps.identity(nj), 2.0 * roughness / nj * sps.csr_matrix(gram2))
    mask = np.zeros(nx)
    if nt > 2:
        mask[:6] = 2.0 * base_smoothing / nt
        if com_acceleration > 0:
            mask[nx - 3 :] = 2.0 * com_acceleration / ((nt - 2) * dt**4)
        d2 = sps.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(nt - 2, nt))
        h_x = sps.kron(d2.T @ d2, sps.diags(mask))
    else:
        h_x = sps.csr_matrix((nx * nt, nx * nt))
    h_feet = sps.diags([2.0 * FOOT_ANCHOR] * 3 + [0.0] * 3)
    return sps.block_diag([h_c, h_x, h_feet]).tocoo()


def _feet_term_rows(nlp: RetargetingNLP, terms):
    """``(block, residuals SX, feet SX)`` of every term on the foot poses alone."""
    for b in nlp.blocks:
        if b.per_frame or b.kind in ("com_lift", "spline_lift"):
            continue
        fsx = ca.SX.sym("f", 6)
        for t in terms:
            out = t.feet(fsx) if t.kind == b.kind else None
            if out is not None:
                yield b, out[0], fsx
                break


def _block_start(nlp: RetargetingNLP, pred) -> int:
    return min(b.start for b in nlp.blocks if pred(b))


def _window_inputs(lay: Layout, x: ca.MX, feet: ca.MX):
    com = x[lay.com_offset :, :]
    nw = lay.n_frames - 2
    return com[:, :-2], com[:, 1:-1], com[:, 2:], ca.repmat(feet, 1, nw)


def _window_cols(lay: Layout, local: np.ndarray) -> np.ndarray:
    """Global columns (N_T - 2, n) of window-block locals ``[c_{t-1}, c_t, c_{t+1}, feet]``."""
    k = np.arange(lay.n_frames - 2)[:, None]
    return np.where(
        local[None, :] < 9, lay.com_index(k + local[None, :] // 3, local % 3), lay.feet0 + local - 9
    )


#: The lagged rows' own curvature is left out of the Hessian blocks (see :func:`curved_rows`).
LAGGED_CURVATURE = False


def curved_rows(nlp: RetargetingNLP, terms, n_gf: int) -> np.ndarray:
    """1 for each frame row whose second derivatives enter the Hessian blocks, 0 for the rows
    of lagged terms (:mod:`casretarget.check.lagged`: whole-body statics), unless
    :data:`LAGGED_CURVATURE`.

    Why: the Hessian of the whole-body statics is the largest block there is (the README's
    leg-torque rows: their Hessian blocks ~14x the others), and those rows already lag their
    dynamic part by a solve. Leaving a row's curvature out changes the Newton steps only, not
    the point they converge to (the Lagrangian's gradient keeps the exact Jacobian)."""
    out = np.ones(n_gf)
    if LAGGED_CURVATURE:
        return out
    lagged = {t.kind for t in terms if t.lagged and t.active}
    nt = nlp.n_frames
    for b in nlp.blocks:
        if b.per_frame and b.first_sample == 0 and b.kind in lagged:
            out[b.start // nt : b.stop // nt] = 0.0
    return out


def _hessian(
    nlp: RetargetingNLP, fn: ca.Function, wfn, terms, smap, q_frames, hessian: str = "exact"
):
    """``hess_lag`` from per-sample SX blocks, mapped to w by :meth:`Layout.sample_map`.

    ``hessian="convexified"``: the frame blocks PSD-projected per sample
    (:class:`casretarget.smoothing.convexify.ConvexifiedHessian`), the rest exact.
    """
    from casretarget.smoothing.derivatives import HessianAssembler, block_function

    lay: Layout = nlp.layout
    nt, nj = lay.n_frames, lay.n_joints
    w = nlp.w
    x = ca.reshape(w[lay.samples], lay.nx, nt)
    feet = w[lay.feet0 :]
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", nlp.g.numel())
    asm = HessianAssembler(lay.n)
    hf = nlp.objective_hessian
    asm.add(lam_f * ca.DM(hf.data), hf.row, hf.col)
    xb, qs, fs = ca.SX.sym("b", 6), ca.SX.sym("q", nj), ca.SX.sym("f", 6)
    n_gf = fn.size1_out(0)
    lam_fr, lam_c = ca.SX.sym("lg", n_gf), ca.SX.sym("lc", 3)

    curved = curved_rows(nlp, terms, n_gf)

    def frame_hess():
        g_fr, com_fr = fn(xb, qs, fs)  # only on a cache miss
        lam = lam_fr if curved.all() else lam_fr * ca.DM(curved)  # the same SX when all curve
        lagr = ca.dot(lam, g_fr) + ca.dot(lam_c, com_fr)
        return block_function([xb, qs, fs], [lam_fr, lam_c], lagr, "frame_hess")

    hfn, lr, lc = _cached(("frame_hess", id(fn)), frame_hess)
    if hessian == "blocks":  # the solver assembles its own (interior point): blocks only
        if wfn is not None:
            parts = (("cp", 3), ("c", 3), ("cn", 3), ("f", 6))
            cp, cm, cn, fw = (ca.SX.sym(n, k) for n, k in parts)
            lam_w = ca.SX.sym("lw", wfn.size1_out(0))
            _cached(
                ("window_hess", id(wfn)),
                lambda: block_function(
                    [cp, cm, cn, fw], [lam_w], ca.dot(lam_w, wfn(cp, cm, cn, fw)), "window_hess"
                ),
            )
        return None
    lam_frames = ca.reshape(lam_g[: n_gf * nt], nt, n_gf).T
    if lay.lifted_com:
        c0 = _block_start(nlp, lambda b: b.kind == "com_lift")
        lam_com = ca.reshape(lam_g[c0 : c0 + 3 * nt], 3, nt)
    else:
        lam_com = ca.MX(3, nt)
    vals = hfn.map(nt)(x[:6, :], q_frames, ca.repmat(feet, 1, nt), lam_frames, lam_com)
    from casretarget.smoothing.layout import block_hessian_entries

    if hessian != "convexified":  # exact blocks (shifted: plus a diagonal, in the callback)
        r, cc, wt, src = block_hessian_entries(smap[0], smap[1], lr, lc)
        asm.add(ca.vec(vals), r, cc, wt, src)
    frame_vals = vals
    if wfn is not None:  # window blocks over [c_{t-1}, c_t, c_{t+1}, feet], t = 1 .. N_T - 2
        nw = nt - 2
        cp, cm, cn, fw = (ca.SX.sym(n, k) for n, k in (("cp", 3), ("c", 3), ("cn", 3), ("f", 6)))
        lam_w = ca.SX.sym("lw", wfn.size1_out(0))
        hw, wr_, wc_ = _cached(
            ("window_hess", id(wfn)),
            lambda: block_function(
                [cp, cm, cn, fw], [lam_w], ca.dot(lam_w, wfn(cp, cm, cn, fw)), "window_hess"
            ),
        )
        w0_ = _block_start(nlp, lambda b: b.per_frame and b.first_sample == 1)
        lam_win = ca.reshape(lam_g[w0_ : w0_ + wfn.size1_out(0) * nw], nw, wfn.size1_out(0)).T
        vals = hw.map(nw)(*_window_inputs(lay, x, feet), lam_win)
        asm.add(ca.vec(vals), _window_cols(lay, wr_), _window_cols(lay, wc_))
    for b, gfe, fsx in _feet_term_rows(nlp, terms):
        lam_s = ca.SX.sym("ls", gfe.numel())
        hs, sr, sc = block_function([fsx], [lam_s], ca.dot(lam_s, gfe), "feet_hess")
        asm.add(hs(feet, lam_g[b.start : b.stop]), lay.feet0 + sr, lay.feet0 + sc)
    exact = asm.build(w, lam_f, lam_g)
    nlp.hessian_assembly = functools.partial(asm.numeric, [w, lam_f, lam_g])
    if hessian == "exact":
        return exact
    from casretarget.smoothing.convexify import ConvexifiedHessian

    values = ca.Function("frame_hess_values", [w, lam_g], [frame_vals])
    mode = "project" if hessian == "convexified" else "shift"
    return ConvexifiedHessian(lay.n, nlp.g.numel(), values, lr, lc, smap, exact, mode)


def _jacobian(nlp: RetargetingNLP, fn, wfn, terms, smap, q_frames, const_rows):
    """A builder of ``jac_g`` from per-sample SX Jacobian blocks plus the constant Jacobian of
    linear rows (its numeric forms: ``nlp.jacobian_assembly``, ``nlp.jacobian_scatter``).

    Row layout as built by :func:`build_nlp`: frame residual k of sample t at ``k N_T + t``,
    window residual k of window t at ``w0 + k (N_T - 2) + t``, foot-pose terms, the CoM tie
    ``com(x_t) - com_t`` at ``c0 + 3 t + i`` (lifted CoM), then the linear spline rows and the
    spline tie (lifted q).
    """
    from casretarget.smoothing.derivatives import (
        SparseAssembler,
        jacobian_block,
        jacobian_function,
    )
    from casretarget.smoothing.layout import block_jacobian_entries

    lay: Layout = nlp.layout
    nt, nj = lay.n_frames, lay.n_joints
    w = nlp.w
    x = ca.reshape(w[lay.samples], lay.nx, nt)
    feet = w[lay.feet0 :]
    asm = SparseAssembler(nlp.g.numel(), lay.n)
    xb, qs, fs = ca.SX.sym("b", 6), ca.SX.sym("q", nj), ca.SX.sym("f", 6)
    n_gf = fn.size1_out(0)
    jfn, jr, jc = _cached(
        ("frame_jac", id(fn)),
        lambda: jacobian_block([xb, qs, fs], ca.vertcat(*fn(xb, qs, fs)), "frame_jac"),
    )
    vals = jfn.map(nt)(x[:6, :], q_frames, ca.repmat(feet, 1, nt))
    t_idx = np.arange(nt)[:, None]
    cols, wt, src = block_jacobian_entries(smap[0], smap[1], jc)
    if lay.lifted_com:
        c0 = _block_start(nlp, lambda b: b.kind == "com_lift")
        rows = np.where(jr[None, :] < n_gf, jr[None, :] * nt + t_idx, c0 + 3 * t_idx + jr - n_gf)
        i3 = np.arange(3)[None, :]
        asm.add(-np.ones(3 * nt), c0 + 3 * t_idx + i3, lay.com_index(t_idx, i3))  # -com_t
    else:  # CoM rows of the block unused: weight 0
        rows = np.where(jr[None, :] < n_gf, jr[None, :] * nt + t_idx, 0)
        wt = wt * (jr < n_gf)[None, :, None]
    rows = np.broadcast_to(rows[:, :, None], cols.shape)
    asm.add(ca.vec(vals), rows, cols, wt, src, numeric="frame_jac")
    if wfn is not None:
        nw = nt - 2
        w0 = _block_start(nlp, lambda b: b.per_frame and b.first_sample == 1)
        cp, cm, cn, fw = (ca.SX.sym(n, k) for n, k in (("cp", 3), ("c", 3), ("cn", 3), ("f", 6)))
        jw, wr_, wc_ = _cached(
            ("window_jac", id(wfn)),
            lambda: jacobian_block([cp, cm, cn, fw], wfn(cp, cm, cn, fw), "window_jac"),
        )
        vals = jw.map(nw)(*_window_inputs(lay, x, feet))
        k_idx = np.arange(nw)[:, None]
        asm.add(ca.vec(vals), w0 + wr_[None, :] * nw + k_idx, _window_cols(lay, wc_),
                numeric="window_jac")  # fmt: skip
    for b, gfe, fsx in _feet_term_rows(nlp, terms):
        jf, fr_, fc_ = jacobian_block([fsx], gfe, "feet_jac")
        asm.add(jf(feet), b.start + fr_, lay.feet0 + fc_, numeric=("feet", jf))
    for start, expr in const_rows:  # linear rows: constant Jacobian, evaluated once
        jl = ca.Function("jl", [w], [ca.jacobian(expr, w)])(nlp.w0).sparse().tocoo()
        asm.add(jl.data, start + jl.row, jl.col)
    nlp.jacobian_assembly = functools.partial(asm.numeric, [w])
    nlp.jacobian_scatter = asm.csr_scatter
    return functools.partial(jacobian_function, w, nlp.g, asm)


def sample_blocks(nlp: RetargetingNLP) -> dict:
    """The per-sample symbolic pieces a structure-exploiting solver evaluates itself
    (:mod:`casretarget.smoothing.condensed`), from this process' cache of the build.

    Returns:
        ``frame_jac``/``frame_hess`` (and ``window_jac``/``window_hess`` when the NLP has
        window rows): ``(function, rows, cols)`` of the block nonzeros; ``window`` the window
        function or None; ``feet_rows``: ``(block, residuals SX, feet SX)`` of the foot-pose
        rows; ``window_cols``: local window column -> global column map.

    Raises:
        SolverError: The blocks are no longer cached (more than 256 builds since): rebuild.
    """
    from casretarget.base.errors import SolverError

    fn, _, wfn, _, _ = _symbolic_parts(nlp.robot, nlp.terms, nlp.time)
    keys = {"frame_jac": id(fn), "frame_hess": id(fn)}
    if wfn is not None:
        keys.update({"window_jac": id(wfn), "window_hess": id(wfn)})
    out: dict = {"window": wfn, "feet_rows": list(_feet_term_rows(nlp, nlp.terms))}
    for name, ident in keys.items():
        if (name, ident) not in _SYMBOLIC_CACHE:
            raise SolverError("the NLP's per-sample blocks are no longer cached; rebuild it")
        out[name] = _SYMBOLIC_CACHE[(name, ident)]
    out["window_cols"] = functools.partial(_window_cols, nlp.layout)
    return out


def _frame_of(nlp: RetargetingNLP, sample: int) -> int:
    """The frame (row of ``trajectory.csv``) nearest to constraint sample ``sample``."""
    frames = nlp.frame_time
    if frames is None or len(frames) == nlp.n_frames:
        return int(sample)
    return int(np.argmin(np.abs(np.asarray(frames) - nlp.time[sample])))


def violations(nlp: RetargetingNLP, g: np.ndarray, top: int = 5) -> list[dict]:
    """The worst bound violations of ``g``: term, label, sample time, amount (``sample``: the
    nearest frame, a row of ``trajectory.csv``)."""
    g = np.asarray(g, float).ravel()
    excess = np.maximum(g - nlp.ubg, 0) + np.maximum(nlp.lbg - g, 0)
    out = []
    for k in np.argsort(-excess)[:top]:
        if excess[k] <= 0:
            break
        bl = next(b for b in nlp.blocks if b.start <= k < b.stop)
        idx = k - bl.start
        if bl.per_frame:
            row, frame = divmod(idx, bl.n_samples)
            frame += bl.first_sample
            label = bl.labels[row] if row < len(bl.labels) else bl.kind
        elif bl.kind == "foot_stance":
            frame, label = 0, f"foot_stance:{('fore_aft_offset', 'width', 'toe_out')[idx]}"
        else:
            if bl.kind == "spline_lift":  # vec of (N_J x N_T)
                frame, row = divmod(idx, nlp.robot.n_joints)
            elif bl.kind == "com_lift":  # vec of (3 x N_T)
                frame, row = divmod(idx, 3)
            else:  # vec of (N_T x N_J)
                row, frame = divmod(idx, nlp.n_frames)
            label = (
                f"{bl.kind}:{'xyz'[row]}"
                if bl.kind == "com_lift"
                else f"{bl.kind}:{nlp.robot.joint_names[row]}"
            )
        out.append(
            {
                "constraint": label,
                "kind": bl.kind,
                "time_s": float(nlp.time[frame]),
                "sample": _frame_of(nlp, frame),
                "value": float(g[k]),
                "lower": float(nlp.lbg[k]),
                "upper": float(nlp.ubg[k]),
                "excess": float(excess[k]),
            }
        )
    return out


__all__ = [
    "MAX_SAMPLE_SPACING_S",
    "SAMPLES_PER_INTERVAL",
    "RetargetingNLP",
    "build_nlp",
    "constraint_samples",
    "sample_blocks",
    "violations",
]
