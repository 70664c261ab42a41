"""Peer baselines: per-frame differential IK (mink) and the conventional two-step pipeline.

Users today retarget with per-frame differential inverse kinematics (GMR runs ``mink`` on
MuJoCo), and the reference paper's "conventional" pipeline smooths first and restores the
contacts afterwards. This module implements both on the robot's own MuJoCo model so that
``tools/bench_peers.py`` can compare them with casretarget's constrained smoothing under the
same checker.

**Per-frame IK** (:func:`per_frame_ik`, needs the optional dependency ``mink``, extras
``test`` / ``bench``): for each sample ``t`` a fixed number of mink iterations (one QP each,
solver ``daqp``), warm-started from the previous frame's result, with the tasks

* both feet fixed at their standing pose (``robot.standing``: soles flat at z = 0), high
  weight (:attr:`IKOptions.foot_cost`). The tasks act on the foot *bodies*
  (``robot.soles[side].link``): each sole frame is rigidly attached to its foot link, so a
  fixed foot-body pose is a fixed sole pose. No site is added, so the IK runs on exactly the
  (cached, read-only) model of the simulation check
  (:func:`~casretarget.robots.mujoco_model.build_mujoco_model`), joints matched **by name**
  (``qpos_adr``), free-flyer base ``root_joint`` left free (driven by the feet);
* posture task to the target joint angles ``q̂_t`` (cost ``posture_cost * sqrt(w_t)`` per
  joint, ``w_t`` the tracking weights, so the squared cost matches the smoother's weighted
  tracking term; joints with a missing target (NaN) get cost 0 that frame);
* CoM task: horizontal CoM to the centre of the two standing sole rectangles (height free).
  mink 1.3 has no CoM-in-support-polygon limit, so this is a soft task
  (:attr:`IKOptions.com_cost`, default 10: of 0, 1, 3, 10, 30 the smallest with which the
  real G1 OpenCap squat stays up in MuJoCo; smaller costs track better but let the CoM leave
  the support);
* configuration limits (``mink.ConfigurationLimit``: joint position limits as QP
  inequalities); velocity limits only when :attr:`IKOptions.velocity_limits` is set.

The first frame is solved from ``robot.standing`` (base) and ``q̂_0`` (joints) with
:attr:`IKOptions.init_iterations` iterations so that every variant starts from a converged
posture; that time is included in the solve time.

**Output**: a per-sample :class:`~casretarget.base.trajectory.Trajectory` with **no spline**
(``spline=None``). Nothing is fitted: :meth:`Trajectory.joints_at` interpolates it linearly
and differentiates it by finite differences, which is the same path ``casretarget simulate
RESULT_DIR`` takes for a ``trajectory.csv`` without ``coefficients.csv``; the MuJoCo check
therefore tracks the linearly interpolated samples with finite-difference velocity
feed-forward, and the checker's joint-velocity margin uses ``np.gradient`` of the samples.

**Two-step** (:func:`two_step`): unconstrained B-spline smoothing
(``casretarget.pipeline.smooth(problem, solver="unconstrained")``), then :func:`per_frame_ik`
with the smoothed joints as posture targets.

**Metrics** (:func:`evaluate`): the same for every method, from the output trajectory only:
:func:`~casretarget.check.evaluation.residual_series` /
:func:`~casretarget.check.evaluation.max_violation`
(the independent checker behind ``report.json``), tracking RMSE against ``q̂`` with the
formula of :func:`casretarget.pipeline.smooth`, joint velocity / acceleration RMS from finite
differences of the samples (the same for splines and samples), and optionally
:func:`casretarget.check.simulate.simulate`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from casretarget.base.errors import ConfigError
from casretarget.base.trajectory import Trajectory
from casretarget.robots.model import SIDES, Robot

MINK_MISSING = "the per-frame IK baseline needs mink: pip install 'casretarget[bench]'"


def mink_available() -> bool:
    """Whether ``mink`` (and its QP backend) can be imported."""
    try:
        import mink  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class IKOptions:
    """Knobs of :func:`per_frame_ik`.

    Attributes:
        iterations: mink iterations (QP solves) per frame after the first.
        init_iterations: Iterations on the first frame (from the standing base).
        foot_cost: Position [1/m] and orientation [1/rad] cost of the foot tasks.
        posture_cost: Posture task cost [1/rad] (times ``sqrt`` of the tracking weights).
        com_cost: Horizontal CoM task cost [1/m] (0 disables the task).
        damping: Levenberg-Marquardt damping of every QP (all DoFs, base included).
        solver: qpsolvers backend.
        velocity_limits: Add ``mink.VelocityLimit`` (robot ``v_max``) over each frame.
    """

    iterations: int = 5
    init_iterations: int = 50
    foot_cost: float = 1000.0
    posture_cost: float = 1.0
    com_cost: float = 10.0
    damping: float = 1e-3
    solver: str = "daqp"
    velocity_limits: bool = False


@dataclass
class IKResult:
    """Output of :func:`per_frame_ik`.

    Attributes:
        trajectory: Per-sample trajectory (no spline).
        setup_time_s: Building the mink configuration, tasks and limits [s] (the MuJoCo
            model itself is compiled once per process and shared with the simulation
            check; not counted).
        solve_time_s: The per-frame loop, first frame included [s].
        options: The options used.
    """

    trajectory: Trajectory
    setup_time_s: float
    solve_time_s: float
    options: IKOptions = field(default_factory=IKOptions)

    @property
    def wall_time_s(self) -> float:
        """Setup plus solve time [s]."""
        return self.setup_time_s + self.solve_time_s

    @property
    def frames_per_s(self) -> float:
        """Frames per second of wall time (setup included)."""
        return self.trajectory.n_frames / max(self.wall_time_s, 1e-12)


def support_centre(robot: Robot) -> np.ndarray:
    """Mean of the two sole centres at the standing posture, world frame (3,) [m]."""
    import pinocchio as pin

    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.standing)
    return np.mean(
        [data.oMf[robot.frame_id(robot.soles[s].frame)].translation for s in SIDES], axis=0
    )


def per_frame_ik(
    robot: Robot,
    time_s: np.ndarray,
    targets: np.ndarray,
    weights: np.ndarray | None = None,
    options: IKOptions | None = None,
) -> IKResult:
    """Per-frame differential IK with mink (see the module docstring).

    Args:
        robot: The robot (its MuJoCo model is the simulation check's).
        time_s: Sample times (N,) [s].
        targets: Target joint angles (N, N_J) [rad], ``robot.joint_names`` order; NaN =
            no target for that joint and frame.
        weights: Tracking weights (N, N_J) [-] (default 1).
        options: :class:`IKOptions`.

    Returns:
        The :class:`IKResult`.

    Raises:
        ImportError: mink is not installed (message says how to install it).
        ConfigError: Shapes do not match the robot.
    """
    try:
        import mink
    except ImportError as e:
        raise ImportError(MINK_MISSING) from e
    opt = options or IKOptions()
    time_s, targets, weights = _ik_inputs(robot, time_s, targets, weights, opt)
    mr = robot.mujoco()  # compiled once per process, shared with the simulation check
    t0 = time.perf_counter()
    q_start = robot.standing.copy()
    q_start[7:] = np.where(np.isfinite(targets[0]), targets[0], q_start[7:])
    cfg = mink.Configuration(mr.model, mr.pin_to_mj_qpos(robot.standing))
    tasks, posture = _ik_tasks(mink, robot, mr.model, cfg, opt)
    limits, limits_v = _ik_limits(mink, robot, mr.model, opt)
    cfg.update(mr.pin_to_mj_qpos(q_start))
    t1 = time.perf_counter()
    out = _track_frames(
        mink, mr, cfg, tasks, posture, (limits, limits_v), time_s, targets, weights, opt
    )
    t2 = time.perf_counter()
    q_pin = np.array([mr.mj_to_pin_q(q) for q in out])
    quat = q_pin[:, 3:7] / np.linalg.norm(q_pin[:, 3:7], axis=1, keepdims=True)
    traj = Trajectory(time_s.copy(), q_pin[:, :3], quat, q_pin[:, 7:], list(robot.joint_names))
    return IKResult(traj, t1 - t0, t2 - t1, opt)


def _ik_inputs(robot: Robot, time_s, targets, weights, opt: IKOptions):
    """Inputs as float arrays with checked shapes: ``(time_s, targets, weights)``."""
    time_s = np.asarray(time_s, float)
    targets = np.asarray(targets, float)
    n, nj = len(time_s), robot.n_joints
    if targets.shape != (n, nj):
        raise ConfigError(f"per_frame_ik: targets must be ({n}, {nj}), got {targets.shape}")
    weights = np.ones_like(targets) if weights is None else np.asarray(weights, float)
    if weights.shape != targets.shape:
        raise ConfigError(f"per_frame_ik: weights must be {targets.shape}, got {weights.shape}")
    if opt.iterations < 1 or opt.init_iterations < 1:
        raise ConfigError("per_frame_ik: iterations and init_iterations must be >= 1")
    return time_s, targets, weights


def _ik_tasks(mink, robot: Robot, model, cfg, opt: IKOptions) -> tuple[list, object]:
    """Feet held where they stand, a joint posture task, optionally the CoM over the feet.

    Returns:
        ``(tasks, the posture task)`` (its target and cost change every frame).
    """
    tasks = []
    for s in SIDES:
        link = robot.soles[s].link
        task = mink.FrameTask(
            link, "body", position_cost=opt.foot_cost, orientation_cost=opt.foot_cost
        )
        task.set_target(cfg.get_transform_frame_to_world(link, "body"))
        tasks.append(task)
    posture = mink.PostureTask(model, cost=0.0)
    tasks.append(posture)
    if opt.com_cost > 0:
        com = mink.ComTask(cost=np.array([opt.com_cost, opt.com_cost, 0.0]))
        com.set_target(support_centre(robot))
        tasks.append(com)
    return tasks, posture


def _ik_limits(mink, robot: Robot, model, opt: IKOptions) -> tuple[list, list]:
    """``(limits of the first frame, limits of the others)``: joint limits, plus the joint
    velocity limits after the first frame if ``opt.velocity_limits``."""
    limits = [mink.ConfigurationLimit(model)]
    if not opt.velocity_limits:
        return limits, limits
    pairs = zip(robot.joint_names, robot.v_max, strict=True)
    vmax = {jn: float(v) for jn, v in pairs if np.isfinite(v)}
    return limits, limits + [mink.VelocityLimit(model, vmax)]


def _track_frames(mink, mr, cfg, tasks, posture, limits, time_s, targets, weights, opt):
    """Solve every frame from the previous one; MuJoCo ``qpos`` per frame (N, nq)."""
    model = mr.model
    n = len(time_s)
    dof, qadr = mr.dof_adr, mr.qpos_adr
    cost = np.zeros(model.nv)
    base_w = np.sqrt(np.clip(weights, 0.0, None)) * opt.posture_cost
    have = np.isfinite(targets)
    out = np.zeros((n, model.nq))
    dt_frames = np.diff(time_s, prepend=time_s[0] - (time_s[1] - time_s[0] if n > 1 else 0.01))
    for k in range(n):
        target = cfg.q.copy()
        target[qadr] = np.where(have[k], targets[k], target[qadr])
        posture.set_target(target)
        cost[dof] = np.where(have[k], base_w[k], 0.0)
        posture.set_cost(cost)
        iters = opt.init_iterations if k == 0 else opt.iterations
        lim = limits[0] if k == 0 else limits[1]
        h = float(dt_frames[k]) / iters
        for _ in range(iters):
            v = mink.solve_ik(cfg, tasks, h, opt.solver, damping=opt.damping, limits=lim)
            cfg.integrate_inplace(v, h)
        out[k] = cfg.q
    return out


def nominal_weights(mapped) -> np.ndarray:
    """Per-joint tracking weights with missing-data zeros replaced by the joint's weight.

    For IK on a smoothed trajectory (no gaps): (N, N_J), each column its maximum weight.
    """
    w = np.asarray(mapped.weights, float)
    return np.tile(w.max(axis=0), (len(w), 1))


def mapped_ik(robot: Robot, mapped, options: IKOptions | None = None) -> IKResult:
    """:func:`per_frame_ik` to the measured joint angles ``q̂`` of a mapped motion."""
    return per_frame_ik(robot, mapped.time, mapped.joints, mapped.weights, options)


def two_step(problem, robot: Robot, mapped, motion=None, options: IKOptions | None = None):
    """Conventional two-step: unconstrained B-spline smoothing, then per-frame IK.

    Args:
        problem: The :class:`~casretarget.config.problem.Problem`.
        robot: The robot.
        mapped: Measured joint angles (:func:`casretarget.pipeline.prepare_input`).
        motion: Matching human motion (markers), if any.
        options: IK options.

    Returns:
        ``(smoothing, ik)``: the unconstrained :class:`~casretarget.pipeline.SmoothingResult`
        and the :class:`IKResult` whose posture targets are the smoothed joints. The
        two-step wall time is ``smoothing.build_time_s + smoothing.solve.solve_time_s +
        ik.wall_time_s``.
    """
    from casretarget.pipeline import smooth

    sm = smooth(problem, "unconstrained", mapped=mapped, robot=robot, motion=motion)
    ik = per_frame_ik(robot, mapped.time, sm.trajectory.joints, nominal_weights(mapped), options)
    return sm, ik


def tracking_rmse(traj: Trajectory, mapped) -> float:
    """RMS of joint minus measured angle over mapped samples with weight > 0 [rad].

    Same formula as :func:`casretarget.pipeline.smooth` (unweighted over the entries with a
    positive weight and a finite target).
    """
    w = mapped.weights * np.isfinite(mapped.joints)
    err = np.where(w > 0, traj.joints - np.nan_to_num(mapped.joints), 0.0)
    return float(np.sqrt((err**2 * (w > 0)).sum() / max((w > 0).sum(), 1)))


def smoothness(traj: Trajectory) -> tuple[float, float]:
    """Joint velocity and acceleration RMS over samples and joints [rad/s], [rad/s^2].

    Finite differences (``np.gradient``) of the sampled joints for every trajectory, spline
    or not, so the figure is comparable across methods.
    """
    if traj.n_frames < 3:
        return 0.0, 0.0
    v = np.gradient(traj.joints, traj.time, axis=0)
    a = np.gradient(v, traj.time, axis=0)
    return float(np.sqrt(np.mean(v**2))), float(np.sqrt(np.mean(a**2)))


def evaluate(robot: Robot, problem, mapped, traj: Trajectory, simulate: bool = True) -> dict:
    """Metrics of one method's output (flat dict, units in the key names).

    Keys: ``n_frames``, ``tracking_rmse_rad``, ``joint_velocity_rms_rad_s``,
    ``joint_acceleration_rms_rad_s2``, every :func:`~casretarget.check.evaluation.max_violation`
    entry prefixed ``max_`` (``max_foot_tilt_rad``, ``max_com_min_margin_m``, ...) and the
    signed minima / counts named as such (``min_com_margin_m``, ``zmp_undefined_samples``;
    :func:`~casretarget.check.evaluation.violation_columns`),
    ``within_tolerance`` (all of :func:`casretarget.pipeline.within_tolerance`),
    ``outside_tolerance`` (names of the failing entries, ``;``-separated), and with
    ``simulate`` the MuJoCo metrics prefixed ``sim_`` (``sim_fell``, ``sim_max_foot_slip_m``,
    ``sim_min_cop_margin_m``, ...).
    """
    from casretarget.check.evaluation import max_violation, residual_series, violation_columns
    from casretarget.pipeline import within_tolerance

    res = residual_series(robot, traj)
    mv = max_violation(robot, traj, res)
    vel, acc = smoothness(traj)
    wt = within_tolerance(mv, problem.tolerances)
    row = {
        "n_frames": traj.n_frames,
        "tracking_rmse_rad": tracking_rmse(traj, mapped),
        "joint_velocity_rms_rad_s": vel,
        "joint_acceleration_rms_rad_s2": acc,
        **violation_columns(mv),
        "within_tolerance": all(wt.values()),
        "outside_tolerance": ";".join(k for k, ok in wt.items() if not ok),
    }
    if simulate:
        from casretarget.check.simulate import simulate as simulate_fn

        sim = simulate_fn(robot, traj, hold_s=problem.simulation.hold_s)
        row.update({f"sim_{k}": v for k, v in sim.metrics.items()})
    return row
