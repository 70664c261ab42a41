"""Physics check of a robot trajectory in MuJoCo: does the robot stay up when it tracks it?

The robot (:mod:`casretarget.robots.mujoco_model`: feet-only contacts, one position servo per joint)
starts in the first trajectory posture, tracks the joint trajectory with PD servos and then
holds the last posture for ``hold_s``. The base is **not** driven: it moves only through
contact forces, so a kinematically fine but dynamically infeasible motion falls or slides.

Timeline (trajectory clock ``t``, ``t0 = trajectory.time[0]``):

* **start**: base pose and joints of the first sample, zero velocity, the base shifted
  vertically so that the lowest point of the foot collision geoms touches z = 0 (no drop, no
  interpenetration);
* **settle** ``t in [t0 - settle_s, t0)`` (default 0.3 s): servos hold the first posture so
  that contacts and servo sag reach equilibrium. Settling is simulated and logged (negative
  relative times) and a fall during it counts (``fell_time_s < t0``), but it is excluded
  from the other metrics, whose references (sole positions, heights) are taken at ``t0``;
* **track** ``t in [t0, t_end]``: servo targets from ``trajectory.joints_at(t)`` and
  velocity feed-forward ``trajectory.joints_at(t, 1)``;
* **hold** ``t in (t_end, t_end + hold_s]``: last posture, zero velocity.

Servo law: ``tau = kp (q_ref - q) + kd (v_ref - qdot)``, clamped to the effort limits. It
is realised by MuJoCo position actuators with ``kv = kd`` and ``ctrl = q_ref + (kd / kp)
v_ref`` (exactly the same force), so that MuJoCo integrates the damping term implicitly.

Integrator and timestep: ``implicitfast`` with ``dt = 2 ms``. The servos are stiff and
strongly damped relative to light links (TALOS legs kp = 2000 N m/rad, kd = 150; G1 ankles
kp = 500, kd = 20 on a 0.6 kg foot): an explicit (Euler) treatment of ``kd`` would need
``dt < 2 I / kd``, i.e. well below 1 ms for a swinging foot, while ``implicitfast``
integrates actuator and joint damping implicitly (unconditionally stable for them) at the
cost of one extra factorisation per step; it skips the Coriolis derivatives of
``implicit``, which are small at these speeds. The remaining explicit stiffness limit
``dt < 2 sqrt(I / kp)`` is met at 2 ms thanks to the joints' rotor inertia (armature, see
:mod:`casretarget.robots.mujoco_model`). Foot contacts use soft constraints with a 5 ms time
constant (``solref = 0.005 s`` = 2.5 timesteps; MuJoCo's 20 ms default let the soles creep by 5 mm,
see :data:`casretarget.robots.mujoco_model.CONTACT_SOLREF`). Measured: G1 and TALOS run about
20-30x faster than real time on 2 cores (``tools/bench_simulate.py``); the Python loop only
copies the precomputed targets each step and logs every 10 ms.

Fell criterion (checked every log sample, 10 ms): torso z axis more than ``max_tilt_deg``
(30 deg) away from the *commanded* torso z axis at that time (Pinocchio FK of the trajectory;
for an upright reference this is tilt from vertical; a squat may lean the trunk by more than
30 deg on purpose), **or** base height below ``min_height_ratio`` (50 %) of the commanded
base height at that time (shifted like the start), **or** a MuJoCo instability warning
(bad acceleration). After a fall the simulation continues ``post_fall_s`` (0.5 s, for the
recorder) and then stops; metrics are computed up to the fall.

Metrics (``SimulationResult.metrics``; the ``"simulation"`` entry of ``report.json``), over
the logged samples of track + hold up to the fall (over the settle samples if it fell while
settling):

* ``fell`` / ``fell_reason`` (None if not) / ``fell_time_s`` (trajectory clock, None if not);
* ``duration_s``: simulated time covered by the metrics [s];
* ``base_drift_m``: max horizontal distance between the simulated base and the trajectory's
  (commanded) base position at the same time (the simulation starts at the commanded one);
* ``max_foot_slip_m``: max horizontal displacement of a sole centre while its foot stays in
  contact, measured from where that contact phase began (the position at ``t0`` for a foot
  in contact from the start), so steps are not slip;
* ``max_foot_lift_m``: max height of a sole centre above its height at ``t0``;
* ``tracking_rmse_rad``: RMS over samples and joints of simulated minus commanded joints;
* ``max_torque_ratio``: peak over **every** timestep and joint of ``|actuator force| /
  effort limit`` (1.0 means a servo saturated);
* ``min_cop_margin_m``: minimum signed distance of the centre of pressure (normal-force
  weighted mean of the contact points; exact for a flat floor) to the support polygon,
  positive inside. The polygon is the convex hull of the sole rectangles
  (:meth:`~casretarget.robots.model.Sole.corners`) of the feet in contact, at their simulated
  poses. Only samples whose total normal force exceeds ``cop_force_ratio`` (20 %) of the
  robot's weight count; None if no sample does. A foot is in contact when its normal force
  exceeds ``contact_force_ratio`` (5 %) of the weight;
* ``real_time_factor``: simulated seconds (settle included) per wall-clock second of the
  stepping loop (model building excluded);
* ``cop_prediction_rmse_m``, ``torque_prediction_rmse_nm``, ``min_foot_cop_margin_m``: the
  plan's inverse dynamics against the simulation (:func:`~.metrics.prediction_metrics`);
* ``cop_model_rmse_m``, ``cop_execution_rmse_m``, ``max_base_orientation_error_deg``: that
  CoP gap split into the dynamic model's share and the execution's
  (:mod:`casretarget.check.agreement`).
"""

from __future__ import annotations

import copy
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from casretarget.base.errors import ConfigError, DataError, unknown_name
from casretarget.base.geometry import convex_hull, polygon_margin
from casretarget.base.trajectory import Trajectory
from casretarget.check.agreement import AGREEMENT_KEYS, cop_gap
from casretarget.check.feedforward import check_mode, joint_columns, plan_feedforward
from casretarget.check.metrics import outcome_metrics, prediction_metrics
from casretarget.config.settings import Simulation
from casretarget.robots.model import SIDES, Robot

METRIC_KEYS = (
    "fell",
    "fell_reason",
    "fell_time_s",
    "duration_s",
    "base_drift_m",
    "max_foot_slip_m",
    "max_foot_lift_m",
    "tracking_rmse_rad",
    "max_torque_ratio",
    "min_cop_margin_m",
    "real_time_factor",
    "cop_prediction_rmse_m",
    "torque_prediction_rmse_nm",
    "min_foot_cop_margin_m",
    "feedforward",
    *AGREEMENT_KEYS,
)

_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


@dataclass
class SimulationOptions:
    """Knobs of :func:`simulate` (defaults are the documented ones).

    Attributes:
        timestep: Physics timestep [s].
        integrator: ``"implicitfast"`` (default), ``"implicit"``, ``"euler"`` or ``"rk4"``.
        settle_s: Settling time holding the first posture before the trajectory [s].
        log_dt: Logging / metric sampling period [s] (a multiple of ``timestep``).
        max_tilt_deg: Torso tilt from vertical beyond which the robot fell [deg].
        min_height_ratio: Base height fraction of the initial height below which it fell.
        contact_force_ratio: Foot normal force (fraction of weight) to count it in contact.
        cop_force_ratio: Total normal force (fraction of weight) to evaluate the CoP.
        post_fall_s: Simulated time kept after a fall before stopping [s].
        gravity_feedforward: Legacy switch: False means ``feedforward="none"``.
        feedforward: Joint torques added to the servos
            (:mod:`casretarget.check.feedforward`): ``inverse_dynamics`` (default: whole-body
            RNEA with the motion's velocities and accelerations, the quasi-static torques
            while settling and holding), ``gravity`` (the quasi-static torques holding each
            commanded posture on both feet, the same sole wrench split) or ``none``.
    """

    timestep: float = 0.002
    integrator: str = "implicitfast"
    settle_s: float = 0.3
    log_dt: float = 0.01
    max_tilt_deg: float = 30.0
    min_height_ratio: float = 0.5
    contact_force_ratio: float = 0.05
    cop_force_ratio: float = 0.2
    post_fall_s: float = 0.5
    gravity_feedforward: bool = True
    noslip_iterations: int = 0
    feedforward: str = Simulation().feedforward  # the problems' default, declared once

    def feedforward_mode(self) -> str:
        """The effective feed-forward (``gravity_feedforward=False`` means ``none``)."""
        return check_mode(self.feedforward) if self.gravity_feedforward else "none"


@dataclass
class SimulationResult:
    """Outcome of :func:`simulate`: metrics plus time series sampled every ``log_dt``.

    Attributes:
        metrics: The metrics dict (keys :data:`METRIC_KEYS`, JSON-serialisable).
        joint_names: Joint order of ``joints`` / ``joints_ref`` / ``torques``.
        time: Sample times, trajectory clock (N,) [s]; ``t < trajectory.time[0]`` is settle.
        counted: (N,) samples the metrics were computed over.
        base_pos: Simulated base position (N, 3) [m].
        base_quat: Simulated base orientation (N, 4), ``xyzw``.
        base_ref: Commanded base position (N, 3) [m].
        joints: Simulated joints (N, N_J) [rad].
        joints_ref: Commanded joints (N, N_J) [rad].
        torques: Actuator forces (N, N_J) [N m].
        com_xy: Centre-of-mass ground projection (N, 2) [m].
        cop_xy: Centre of pressure (N, 2) [m], NaN when the normal force is not significant.
        cop_margin: Signed CoP distance to the support polygon (N,) [m], NaN when not
            evaluated.
        foot_force: Normal force per foot, ``SIDES`` order (N, 2) [N].
        in_contact: Foot-in-contact flags (N, 2).
        sole_pos: Sole-centre positions (N, 2, 3) [m].
        sole_corners: Sole rectangle corners, ground projection (N, 2, 4, 2) [m].
        support_polygon: Per sample, the support polygon's vertices (K, 2), counter-clockwise
            (K = 0 when no foot is in contact).
        torso_tilt_deg: Torso tilt away from the commanded torso orientation (N,) [deg].
        foot_cop_xy: Each loaded sole's own centre of pressure (N, 2, 2) [m] (NaN: unloaded).
        foot_cop_margin: Its signed distance inside that sole's rectangle (N, 2) [m].
        cop_plan: The plan's centre of pressure (inverse dynamics) at the log times (N, 2) [m].
        torques_plan: The plan's joint torques (inverse dynamics) at the log times (N, N_J)
            [N m].
    """

    metrics: dict
    joint_names: list[str]
    time: np.ndarray
    counted: np.ndarray
    base_pos: np.ndarray
    base_quat: np.ndarray
    base_ref: np.ndarray
    joints: np.ndarray
    joints_ref: np.ndarray
    torques: np.ndarray
    com_xy: np.ndarray
    cop_xy: np.ndarray
    cop_margin: np.ndarray
    foot_force: np.ndarray
    in_contact: np.ndarray
    sole_pos: np.ndarray
    sole_corners: np.ndarray
    support_polygon: list[np.ndarray] = field(repr=False)
    torso_tilt_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    foot_cop_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    foot_cop_margin: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    cop_plan: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    torques_plan: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    _t0: float = field(default=0.0, repr=False)

    def to_trajectory(self, include_settle: bool = False) -> Trajectory:
        """The simulated motion as a :class:`Trajectory` (10 ms samples, no spline).

        Args:
            include_settle: Keep the settling samples (negative relative times) too.
        """
        keep = np.ones(len(self.time), bool) if include_settle else self.time >= self._t0
        return Trajectory(
            self.time[keep].copy(),
            self.base_pos[keep].copy(),
            self.base_quat[keep].copy(),
            self.joints[keep].copy(),
            list(self.joint_names),
        )


def static_torques(robot: Robot, trajectory: Trajectory, moment_weight: float = 10.0):
    """Quasi-static joint torques holding each trajectory sample on both soles [N m].

    Per sample: generalized gravity ``g(q)`` (Pinocchio), sole wrenches ``w_l, w_r`` (world
    axes at the sole frames) of minimum weighted norm (moments weighted ``moment_weight``
    times forces) that balance the floating-base rows ``g_b = J_lb^T w_l + J_rb^T w_r``, and
    the joint torques ``tau = g_j - J_lj^T w_l - J_rj^T w_r``. A position-controlled humanoid
    uses such a feed-forward so its servos need no position error to carry the body: without
    it the CoP sits under the ankles at the first instant and the body starts to tip.

    Returns:
        (N_T, N_J) torques in robot joint order.
    """
    return plan_feedforward(robot, trajectory, "gravity", moment_weight).torques


def _torso_axes(robot: Robot, pos: np.ndarray, quat: np.ndarray, joints: np.ndarray):
    """World z axis of the torso frame for each commanded sample (Pinocchio FK)."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    fid = robot.frame_id(robot.torso_frame)
    out = np.zeros((len(pos), 3))
    for k in range(len(pos)):
        q = np.concatenate([pos[k], quat[k] / np.linalg.norm(quat[k]), joints[k]])
        pin.framesForwardKinematics(model, data, q)
        out[k] = data.oMf[fid].rotation[:, 2]
    return out


def _lowest_foot_z(m: mujoco.MjModel, d: mujoco.MjData, geom_ids: list[int]) -> float:
    """Lowest world z of the foot geoms (exact for spheres and boxes, AABB otherwise)."""
    zs = []
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    for g in geom_ids:
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            zs.append(d.geom_xpos[g, 2] - m.geom_size[g, 0])
            continue
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            centre, half = np.zeros(3), m.geom_size[g]
        else:
            centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        local = centre + signs * half
        world = d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T
        zs.append(world[:, 2].min())
    return float(min(zs))


def _references(
    robot: Robot, trajectory: Trajectory, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Commanded joints and velocities at times ``t`` (clipped to the trajectory), robot order."""
    idx, have = joint_columns(robot, trajectory)
    q = np.tile(robot.standing[7:], (len(t), 1))
    v = np.zeros_like(q)
    q[:, have] = trajectory.joints_at(t)[:, idx[have]]
    if trajectory.n_frames >= 2:
        v[:, have] = trajectory.joints_at(t, 1)[:, idx[have]]
    return q, v


def simulate(
    robot: Robot,
    trajectory: Trajectory,
    hold_s: float = 1.0,
    options: SimulationOptions | None = None,
) -> SimulationResult:
    """Simulate ``robot`` tracking ``trajectory`` in MuJoCo (see the module docstring).

    Stages: :func:`_mujoco_model` (set-up), :func:`_timeline` (all servo targets and log
    references upfront), :func:`_place_on_ground` (initial state), :func:`_step` (the
    stepping loop, logging through :class:`_Logger`, whose :meth:`_Logger.check_fall` is the
    fall detection) and :func:`_result` (metrics).

    Args:
        robot: The robot.
        trajectory: Base pose + joints per sample; joints matched by name (robot joints the
            trajectory lacks are held at ``robot.standing``).
        hold_s: Time the last posture is held after the trajectory [s].
        options: Timestep, integrator, thresholds (defaults: :class:`SimulationOptions`).

    Returns:
        The :class:`SimulationResult` (metrics + 10 ms time series).

    Raises:
        DataError: The trajectory names joints the robot does not have, or is empty.
        ConfigError: Unknown integrator or non-positive timestep.
    """
    opt = options or SimulationOptions()
    _check_inputs(trajectory, opt)
    mr, m, d = _mujoco_model(robot, opt)
    tl = _timeline(robot, trajectory, hold_s, opt, mr)
    z_shift = _place_on_ground(robot, trajectory, mr, m, d, tl)
    logger = _Logger(robot, mr, m, d, tl, opt, z_shift)
    stepping = _step(m, d, tl, logger, opt)
    result = _result(robot, mr, tl, logger, stepping)
    result.metrics.update(cop_gap(robot, result, trajectory))
    return result


def _check_inputs(trajectory: Trajectory, opt: SimulationOptions) -> None:
    """Reject an empty trajectory, an unknown integrator and non-positive time steps."""
    if trajectory.n_frames == 0:
        raise DataError("simulate: the trajectory has no samples")
    if opt.integrator not in _INTEGRATORS:
        raise ConfigError(unknown_name("integrator", opt.integrator, _INTEGRATORS, "simulate"))
    if opt.timestep <= 0 or opt.log_dt <= 0:
        raise ConfigError("simulate: timestep and log_dt must be > 0")


def _mujoco_model(robot: Robot, opt: SimulationOptions):
    """The robot's MuJoCo model (a copy with ``opt``'s timestep/integrator) and fresh data."""
    mr = robot.mujoco()
    m = copy.copy(mr.model)
    m.opt.timestep = opt.timestep
    m.opt.integrator = _INTEGRATORS[opt.integrator]
    m.opt.noslip_iterations = int(opt.noslip_iterations)
    return mr, m, mujoco.MjData(m)


@dataclass
class _Timeline:
    """Every servo target and every logged reference, computed before stepping.

    Attributes:
        t0: First trajectory time [s].
        t_end: Last trajectory time [s].
        dt: Physics timestep [s].
        n_steps: Settle + track + hold steps.
        ctrl_all: Actuator targets per step (n_steps, N_J) [rad].
        q_first: Commanded joints of the first step (the initial posture) [rad].
        log_steps: Steps after which the state is logged.
        t_log: Trajectory time of each log sample (state after the step) [s].
        q_ref_log: Commanded joints per log sample [rad].
        base_ref_log: Commanded base position per log sample [m].
        torso_z_ref: Commanded torso z axis per log sample (world).
        cop_plan_log: The plan's centre of pressure per log sample (inverse dynamics,
            :mod:`casretarget.check.feedforward`; while settling and holding, the held
            posture's static one) [m].
        tau_plan_log: The plan's joint torques per log sample (the same) [N m].
        feedforward: The servo feed-forward used (``SimulationOptions.feedforward_mode``).
    """

    t0: float
    t_end: float
    dt: float
    n_steps: int
    ctrl_all: np.ndarray
    q_first: np.ndarray
    log_steps: np.ndarray
    t_log: np.ndarray
    q_ref_log: np.ndarray
    base_ref_log: np.ndarray
    torso_z_ref: np.ndarray
    cop_plan_log: np.ndarray
    tau_plan_log: np.ndarray
    feedforward: str


def _timeline(
    robot: Robot, trajectory: Trajectory, hold_s: float, opt: SimulationOptions, mr
) -> _Timeline:
    """Servo targets for settle + track + hold and the references of every log sample."""
    dt = opt.timestep
    every = max(1, int(round(opt.log_dt / dt)))
    t0, t_end = float(trajectory.time[0]), float(trajectory.time[-1])
    n_settle = int(round(opt.settle_s / dt))
    n_track = int(round((t_end - t0) / dt))
    n_hold = int(round(max(hold_s, 0.0) / dt))
    n_steps = n_settle + n_track + n_hold
    t_step = t0 + (np.arange(n_steps) - n_settle) * dt  # trajectory time at each step start
    q_ref, v_ref = _references(robot, trajectory, np.clip(t_step, t0, t_end))
    v_ref[(t_step < t0) | (t_step > t_end)] = 0.0
    ratio = np.divide(mr.kd, mr.kp, out=np.zeros_like(mr.kd), where=mr.kp > 0)
    ctrl_all = q_ref + ratio * v_ref
    plan = plan_feedforward(robot, trajectory, "inverse_dynamics")
    static = plan_feedforward(robot, trajectory, "gravity")
    mode = opt.feedforward_mode()
    if mode != "none":
        tau_t = _planned(trajectory, plan if mode == "inverse_dynamics" else static, static,
                         t_step, "torques")  # fmt: skip
        ctrl_all += np.divide(tau_t, mr.kp, out=np.zeros_like(tau_t), where=mr.kp > 0)
    # Log after steps k = every-1, 2*every-1, ...: state at time t_step[k] + dt.
    log_steps = np.arange(every - 1, n_steps, every)
    t_log = t_step[log_steps] + dt
    q_ref_log, _ = _references(robot, trajectory, np.clip(t_log, t0, t_end))
    base_ref_log, base_quat_ref_log = trajectory.base_at(np.clip(t_log, t0, t_end))
    return _Timeline(
        t0=t0,
        t_end=t_end,
        dt=dt,
        n_steps=n_steps,
        ctrl_all=np.ascontiguousarray(ctrl_all),
        q_first=q_ref[0] if n_steps else robot.standing[7:],
        log_steps=log_steps,
        t_log=t_log,
        q_ref_log=q_ref_log,
        base_ref_log=base_ref_log,
        # Commanded torso z axis per log sample: a fall is a departure from the motion,
        # not a posture (a squat may lean the trunk forward by more than 30 deg).
        torso_z_ref=_torso_axes(robot, base_ref_log, base_quat_ref_log, q_ref_log),
        cop_plan_log=_planned(trajectory, plan, static, t_log, "cop"),
        tau_plan_log=_planned(trajectory, plan, static, t_log, "torques"),
        feedforward=mode,
    )


def _planned(trajectory: Trajectory, plan, static, t: np.ndarray, field: str) -> np.ndarray:
    """A planned quantity (``torques`` or ``cop`` of a
    :class:`~casretarget.check.feedforward.Feedforward`) at times ``t``: ``plan``'s along the
    trajectory, the held first / last posture's static one (``static``) while settling and
    holding.

    Why static outside the trajectory: the robot is at rest there (the velocity feed-forward is
    zero too), but the first / last sample's inverse dynamics carries the motion's initial /
    final acceleration.
    - Torques: measured on g1_sit_to_stand (ends at rest, so it starts accelerating): with
      that torque held through the 0.3 s settle the trunk was already 3.4 deg off at t0 and
      the robot fell at 1.3 s.
    - CoP: on talos_deep_squat the last sample's inverse-dynamics CoP (7.5 cm behind the
      static one, the motion still decelerating) was the planned CoP of the whole 1 s hold,
      while the simulated robot stood still on its static CoP: most of its 46.6 mm
      ``cop_prediction_rmse_m``.
    See ``results/bench/cop_gap.md`` for the shipped problems."""
    t0, t_end = float(trajectory.time[0]), float(trajectory.time[-1])
    tc = np.clip(t, t0, t_end)
    inside = (t >= t0) & (t <= t_end)
    moving = _interp_rows(tc, trajectory.time, getattr(plan, field))
    held = _interp_rows(tc, trajectory.time, getattr(static, field))
    return np.where(inside[:, None], moving, held)


def _interp_rows(t: np.ndarray, tp: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Column-wise linear interpolation of ``values`` (len(tp), k) at ``t``."""
    if len(tp) == 1:
        return np.repeat(values, len(t), 0)
    return np.column_stack([np.interp(t, tp, c) for c in values.T])


def _place_on_ground(robot: Robot, trajectory: Trajectory, mr, m, d, tl: _Timeline) -> float:
    """Initial state: first sample, zero velocity, lowest foot point at z = 0.

    Returns:
        The shift from the commanded base height to the simulated one [m].
    """
    base0, quat0 = trajectory.base_at(np.array([tl.t0]))
    q0 = np.concatenate([base0[0], quat0[0], tl.q_first])
    mr.pin_to_mj_qpos(q0, d.qpos)
    d.qvel[:] = 0.0
    mujoco.mj_kinematics(m, d)
    foot_geoms = [g for s in SIDES for g in mr.foot_geom_ids[s]]
    d.qpos[mr.root_qpos_adr + 2] -= _lowest_foot_z(m, d, foot_geoms)
    d.ctrl[:] = tl.ctrl_all[0] if tl.n_steps else q0[7:]
    mujoco.mj_forward(m, d)
    z_base0 = float(d.qpos[mr.root_qpos_adr + 2])
    return z_base0 - float(tl.base_ref_log[0, 2])


LOG_SERIES = (
    "base_pos",
    "base_quat",
    "joints",
    "torques",
    "com_xy",
    "cop_xy",
    "cop_margin",
    "foot_force",
    "in_contact",
    "sole_pos",
    "sole_corners",
    "torso_tilt_deg",
)


class _Logger:
    """Samples the MuJoCo state every ``log_dt`` into preallocated series; detects a fall.

    Attributes:
        series: Name (:data:`LOG_SERIES`) -> array with one row per log sample.
        polygons: Support polygon of every logged sample.
        fell_reason: Why the robot fell (None while it has not).
        fell_time: Trajectory time of the fall [s] (None while it has not).
    """

    def __init__(self, robot: Robot, mr, m, d, tl: _Timeline, opt: SimulationOptions, z_shift):
        self.mr, self.m, self.d, self.tl, self.opt = mr, m, d, tl, opt
        self.z_shift = z_shift
        self.weight = float(m.body_subtreemass[0]) * float(np.linalg.norm(m.opt.gravity))
        self.geom_side = np.full(m.ngeom, -1, dtype=int)
        for i, s in enumerate(SIDES):
            self.geom_side[mr.foot_geom_ids[s]] = i
        self.sole_pl = [
            (robot.soles[s].placement.translation.copy(), robot.soles[s].placement.rotation.copy())
            for s in SIDES
        ]
        self.corners_local = [robot.soles[s].corners() for s in SIDES]
        self.foot_bodies = [mr.foot_body_ids[s] for s in SIDES]
        self.cos_tilt = np.cos(np.radians(opt.max_tilt_deg))
        n, nj = len(tl.log_steps), robot.n_joints
        self.series: dict[str, np.ndarray] = {
            "base_pos": np.zeros((n, 3)),
            "base_quat": np.zeros((n, 4)),
            "joints": np.zeros((n, nj)),
            "torques": np.zeros((n, nj)),
            "com_xy": np.zeros((n, 2)),
            "cop_xy": np.full((n, 2), np.nan),
            "cop_margin": np.full(n, np.nan),
            "foot_cop_xy": np.full((n, 2, 2), np.nan),
            "foot_cop_margin": np.full((n, 2), np.nan),
            "foot_force": np.zeros((n, 2)),
            "in_contact": np.zeros((n, 2), bool),
            "sole_pos": np.zeros((n, 2, 3)),
            "sole_corners": np.zeros((n, 2, 4, 2)),
            "torso_tilt_deg": np.zeros(n),
        }
        self.polygons: list[np.ndarray] = []
        self.fell_reason: str | None = None
        self.fell_time: float | None = None
        self._f6 = np.zeros(6)

    def record(self, i: int, t: float) -> None:
        """Log sample ``i`` (trajectory time ``t`` [s]) and check for a fall."""
        self._log_bodies(i)
        self._log_contacts(i)
        z_axis = self.d.xmat[self.mr.torso_body_id].reshape(3, 3)[:, 2]
        cos_tilt = float(z_axis @ self.tl.torso_z_ref[i])
        self.series["torso_tilt_deg"][i] = np.degrees(np.arccos(np.clip(cos_tilt, -1.0, 1.0)))
        if self.fell_reason is None:
            self.fell_reason = self.check_fall(i, t, cos_tilt)
            if self.fell_reason is not None:
                self.fell_time = t

    def _log_bodies(self, i: int) -> None:
        """Base pose, joints, actuator forces, CoM and sole poses of sample ``i``."""
        L, d, rq = self.series, self.d, self.mr.root_qpos_adr
        qpos = d.qpos
        L["base_pos"][i] = qpos[rq : rq + 3]
        L["base_quat"][i] = qpos[[rq + 4, rq + 5, rq + 6, rq + 3]]
        L["joints"][i] = qpos[self.mr.qpos_adr]
        L["torques"][i] = d.actuator_force[self.mr.actuator_ids]
        L["com_xy"][i] = d.subtree_com[self.mr.root_body_id, :2]
        for k, b in enumerate(self.foot_bodies):
            R = d.xmat[b].reshape(3, 3)
            p, Rs = self.sole_pl[k]
            L["sole_pos"][i, k] = d.xpos[b] + R @ p
            L["sole_corners"][i, k] = (L["sole_pos"][i, k] + self.corners_local[k] @ (R @ Rs).T)[
                :, :2
            ]

    def _log_contacts(self, i: int) -> None:
        """Normal force per foot, contact flags, support polygon and CoP of sample ``i``."""
        L, m, d, weight = self.series, self.m, self.d, self.weight
        fz = np.zeros(2)
        wp = np.zeros((2, 2))
        for c in range(d.ncon):
            con = d.contact[c]
            g1 = self.geom_side[con.geom1]
            side = g1 if g1 >= 0 else self.geom_side[con.geom2]
            if side < 0:
                continue
            mujoco.mj_contactForce(m, d, c, self._f6)
            fw = con.frame.reshape(3, 3).T @ self._f6[:3]
            fz[side] += fw[2]
            wp[side] += fw[2] * con.pos[:2]
        L["foot_force"][i] = fz
        contact = fz > self.opt.contact_force_ratio * weight
        L["in_contact"][i] = contact
        for k in np.flatnonzero(contact):  # each sole's own CoP, against its own rectangle
            L["foot_cop_xy"][i, k] = wp[k] / fz[k]
            sole = convex_hull(L["sole_corners"][i, k])
            L["foot_cop_margin"][i, k] = polygon_margin(L["foot_cop_xy"][i, k], sole)
        pts = L["sole_corners"][i][contact].reshape(-1, 2)
        poly = convex_hull(pts) if len(pts) else np.zeros((0, 2))
        self.polygons.append(poly)
        if fz.sum() > self.opt.cop_force_ratio * weight:
            cop = wp.sum(0) / fz.sum()
            L["cop_xy"][i] = cop
            L["cop_margin"][i] = polygon_margin(cop, poly)

    def check_fall(self, i: int, t: float, cos_tilt: float) -> str | None:
        """Why sample ``i`` is a fall (instability, torso tilt, base height), or None."""
        opt = self.opt
        z = float(self.d.qpos[self.mr.root_qpos_adr + 2])
        z_ref = float(self.tl.base_ref_log[i, 2]) + self.z_shift
        if self.d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0 or not np.isfinite(z):
            return f"simulation unstable (bad accelerations) at t={t:.2f} s"
        if cos_tilt < self.cos_tilt:
            return (
                f"torso tilted {self.series['torso_tilt_deg'][i]:.1f} deg away from the "
                f"commanded torso orientation (> {opt.max_tilt_deg:g} deg) at t={t:.2f} s"
            )
        if z < opt.min_height_ratio * z_ref:
            return (
                f"base height {z:.3f} m < {opt.min_height_ratio:.0%} of the commanded "
                f"{z_ref:.3f} m at t={t:.2f} s"
            )
        return None


@dataclass
class _Stepping:
    """What the stepping loop measured.

    Attributes:
        n_logged: Log samples taken.
        sim_time: Simulated time, settle included [s].
        wall: Wall-clock time of the loop [s].
        peak: Peak ``|actuator force|`` per joint, up to the fall if it fell [N m].
    """

    n_logged: int
    sim_time: float
    wall: float
    peak: np.ndarray


def _step(m, d, tl: _Timeline, logger: _Logger, opt: SimulationOptions) -> _Stepping:
    """Step through the timeline; stop ``post_fall_s`` after a fall.

    The loop only copies the precomputed targets and tracks the peak force every step
    (measured: 20-30x real time on 2 cores, ``tools/bench_simulate.py``).
    """
    n_steps, dt = tl.n_steps, tl.dt
    nj = tl.ctrl_all.shape[1]
    ctrl, act_force = d.ctrl, d.actuator_force
    absf, peak, peak_ok = np.zeros(nj), np.zeros(nj), np.zeros(nj)
    n_log = len(tl.log_steps)
    i_log = 0
    next_log = tl.log_steps[0] if n_log else n_steps
    stop_at = n_steps
    wall = _time.perf_counter()
    k = 0
    for k in range(n_steps):
        ctrl[:] = tl.ctrl_all[k]
        mujoco.mj_step(m, d)
        np.abs(act_force, out=absf)
        np.maximum(peak, absf, out=peak)
        if k == next_log:
            logger.record(i_log, float(tl.t_log[i_log]))
            i_log += 1
            next_log = tl.log_steps[i_log] if i_log < n_log else n_steps
            if logger.fell_time is not None and stop_at == n_steps:
                stop_at = min(n_steps, k + 1 + int(round(opt.post_fall_s / dt)))
            if logger.fell_time is None:
                peak_ok[:] = peak
        if k + 1 >= stop_at:
            break
    wall = _time.perf_counter() - wall
    return _Stepping(
        n_logged=i_log,
        sim_time=(k + 1) * dt if n_steps else 0.0,
        wall=wall,
        peak=peak_ok if logger.fell_time is not None else peak,
    )


def _result(robot: Robot, mr, tl: _Timeline, logger: _Logger, st: _Stepping) -> SimulationResult:
    """Trim the series to the logged samples, choose the counted ones, compute the metrics."""
    n = st.n_logged
    L = {key: v[:n] for key, v in logger.series.items()}
    t_log = tl.t_log[:n]
    fell_time = logger.fell_time
    t_stop = fell_time if fell_time is not None else (t_log[-1] if n else tl.t0)
    counted = (t_log >= tl.t0 - 1e-9) & (t_log <= t_stop + 1e-9)
    if not counted.any():  # fell while settling
        counted = t_log <= t_stop + 1e-9
    metrics = outcome_metrics(
        L, counted, t_log, tl.q_ref_log[:n], tl.base_ref_log[:n], st.peak, mr.effort_max,
        logger.fell_reason, fell_time, st.sim_time / st.wall if st.wall > 0 else float("inf"),
    )  # fmt: skip
    metrics.update(prediction_metrics(L, counted, tl.cop_plan_log[:n], tl.tau_plan_log[:n]))
    metrics["feedforward"] = tl.feedforward
    return SimulationResult(
        metrics=metrics,
        joint_names=list(robot.joint_names),
        time=t_log,
        counted=counted,
        base_ref=tl.base_ref_log[:n],
        joints_ref=tl.q_ref_log[:n],
        support_polygon=logger.polygons[:n],
        cop_plan=tl.cop_plan_log[:n],
        torques_plan=tl.tau_plan_log[:n],
        _t0=tl.t0 - 1e-9,
        **L,
    )


def simulate_result_dir(
    robot: Robot, result_dir: Path, hold_s: float = 1.0, options: SimulationOptions | None = None
) -> SimulationResult:
    """:func:`simulate` the trajectory stored in ``result_dir`` (see :meth:`Trajectory.load`)."""
    return simulate(robot, Trajectory.load(Path(result_dir)), hold_s=hold_s, options=options)
