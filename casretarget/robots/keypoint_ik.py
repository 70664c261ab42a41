"""From human keypoints to robot joint targets: scaling and per-frame inverse kinematics.

The robot YAML names, per keypoint of :data:`casretarget.io.keypoints.KEYPOINTS`, the robot
frame that should follow it (an optional offset in that frame [m]) and weights::

    keypoints:
      pelvis: {frame: pelvis, weight: 0.0, orientation_weight: 0.5}
      hip_l: {frame: left_hip_roll_link}
      knee_l: {frame: left_knee_link, direction_weight: 1.0}   # weights hip_l -> knee_l
      heel_l: {frame: left_sole, offset: [-0.05, 0, 0], weight: 0.5}

``weight`` [-] weights the squared position error [m^2] (default 1), ``direction_weight``
[-] the squared error of the unit direction of the segment that ends at this keypoint
(:data:`SEGMENTS`: thigh, shank, foot, upper arm, forearm, trunk; default 1), and
``orientation_weight`` (pelvis only) the squared pelvis rotation error [rad^2].

The human is scaled uniformly by ``robot leg / human leg`` (hip to knee to ankle: the
robot's at its standing posture, the human's median over frames) about the point on the
floor between the ankles at the first frame, which is put between the robot's ankles.
Segment directions do not depend on the scale, so proportions that differ between the
human and the robot (G1: shank/thigh 0.96, TALOS 0.84) cost position error, not joint
angle. The pelvis orientation target is the measured pelvis rotation relative to its
rotation in the most upright frame (least knee flexion), where the pelvis is taken as
level: marker pelvis frames lean ~10-18 deg forward at rest (PSIS above ASIS). The trunk
direction is likewise taken relative to that frame (:func:`trunk_calibration`). Upper-body
positions are not tracked (weight 0 in the shipped robots): trunk and arm proportions
differ too much (TALOS trunk 0.59 m vs the scaled human's 0.46 m; a position target there
tilted the trunk to its limits), their directions are.

Each frame is solved by damped Gauss-Newton on the free-flyer configuration (Pinocchio
frame Jacobians, joints clipped to their limits after each step, a weak pull to the
standing posture), warm-started from the previous frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from casretarget.base import fields as cf
from casretarget.base.errors import ConfigError, DataError, unknown_name
from casretarget.base.fields import Where
from casretarget.base.motion import Motion
from casretarget.io.keypoints import KEYPOINTS
from casretarget.robots.joint_map import DEFAULT_HELD_WEIGHT, MappedMotion

#: Segments whose unit direction is tracked: (proximal, distal) keypoint, per side.
SEGMENTS = tuple(
    (a.format(s=s), b.format(s=s))
    for s in ("l", "r")
    for a, b in (
        ("hip_{s}", "knee_{s}"),
        ("knee_{s}", "ankle_{s}"),
        ("heel_{s}", "toe_{s}"),
        ("shoulder_{s}", "elbow_{s}"),
        ("elbow_{s}", "wrist_{s}"),
    )
) + (("pelvis", "neck"),)
KEYPOINT_KEYS = ("frame", "offset", "weight", "direction_weight", "orientation_weight")
#: Weight of the pull of every joint to its standing value [1/rad^2]: small against the
#: keypoint terms, but it keeps redundant joints still (measured on TALOS, expert1 squat:
#: 1e-5 let the trunk yaw wander over +-1.3 rad to reach trunk directions beyond the trunk
#: pitch limit; 1e-3 keeps it within 0.25 rad, peak knee flexion changed < 0.005 rad).
POSTURE_WEIGHT = 1e-3
DAMPING = 1e-6  # Levenberg-Marquardt damping [-]
#: A frame is solved only when all of these are measured, else masked (NaN, weight 0):
#: without them the IK is under-determined (measured on squat.c3d, whose ASIS and ankle
#: markers vanish at the bottom of each squat: the legs ran to their limits).
REQUIRED_KEYPOINTS = ("hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r")


@dataclass
class KeypointTarget:
    """One robot frame following one keypoint.

    Attributes:
        keypoint: Keypoint name.
        frame: Robot frame name.
        offset: Point in that frame [m].
        weight: Position weight [-].
        direction_weight: Weight of the segment ending here [-].
        orientation_weight: Orientation weight (pelvis) [-].
    """

    keypoint: str
    frame: str
    offset: np.ndarray
    weight: float = 1.0
    direction_weight: float = 1.0
    orientation_weight: float = 0.0


def keypoint_targets(robot) -> dict[str, KeypointTarget]:
    """The ``keypoints`` section of the robot YAML, checked against the model.

    Raises:
        ConfigError: Missing section, unknown keypoint or frame, bad number (one line,
            naming ``keypoints.<name>.<field>``).
    """
    where = Where(f"robot {robot.name}", "keypoints")
    section = robot.config.get("keypoints")
    if not isinstance(section, dict) or not section:
        raise where.error(
            "the robot config has no 'keypoints' section (keypoint -> {frame: <link>}), "
            "needed for input.keypoints"
        )
    frames = [f.name for f in robot.model.frames]
    out = {}
    for kp, spec in section.items():
        if kp not in KEYPOINTS:
            raise ConfigError(unknown_name("keypoint", str(kp), KEYPOINTS, str(where)))
        w = where.at(kp)
        spec = cf.mapping(spec, w, optional=False)
        cf.check_keys(spec, KEYPOINT_KEYS, w)
        frame = cf.string(spec, "frame", w)
        if frame not in frames:
            raise ConfigError(unknown_name("frame", frame, frames, str(w.at("frame"))))
        off = spec.get("offset", [0.0, 0.0, 0.0])
        if not isinstance(off, list) or len(off) != 3:
            raise w.at("offset").error(f"must be [x, y, z] in metres, got {off!r}")
        out[kp] = KeypointTarget(
            kp,
            frame,
            np.array([cf.to_number(v, w.at("offset")) for v in off]),
            cf.number(spec, "weight", w, default=1.0, ge=0),
            cf.number(spec, "direction_weight", w, default=1.0, ge=0),
            cf.number(spec, "orientation_weight", w, default=0.0, ge=0),
        )
    for need in ("hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r"):
        if need not in out:
            raise where.error(f"needs keypoint {need!r} (hips, knees, ankles are required)")
    return out


@dataclass
class KeypointFit:
    """Result of :func:`fit_keypoints`.

    Attributes:
        q: Configurations (N, nq) (NaN rows: masked frames).
        targets: Scaled keypoint targets (N, K, 3) [m] in the robot's world frame.
        achieved: Robot keypoint positions (N, K, 3) [m].
        scale: Human-to-robot scale [-].
        fit_rmse_m: RMS position error per position-weighted keypoint over the valid
            frames [m] (NaN: never measured).
        valid: Frames solved (N,) [bool].
        driven: Joints moved by some keypoint term (N_J,) [bool].
    """

    q: np.ndarray
    targets: np.ndarray
    achieved: np.ndarray
    scale: float
    fit_rmse_m: dict[str, float]
    valid: np.ndarray
    driven: np.ndarray
    names: list[str] = field(default_factory=list)


def _leg_length(p: dict[str, np.ndarray], side: str) -> np.ndarray:
    return np.linalg.norm(p[f"hip_{side}"] - p[f"knee_{side}"], axis=-1) + np.linalg.norm(
        p[f"knee_{side}"] - p[f"ankle_{side}"], axis=-1
    )


def human_scale(motion: Motion, robot_points: dict[str, np.ndarray]) -> float:
    """Robot leg length over the human's (median over frames, both sides) [-].

    Raises:
        DataError: The legs are never measured.
    """
    p = dict(zip(motion.marker_names, np.asarray(motion.markers).transpose(1, 0, 2), strict=True))
    human = np.nanmedian(np.concatenate([_leg_length(p, s) for s in ("l", "r")]))
    robot = np.mean([_leg_length(robot_points, s) for s in ("l", "r")])
    if not np.isfinite(human) or human <= 0:
        raise DataError(f"{motion.source or 'motion'}: hips, knees or ankles never measured")
    return float(robot / human)


class _IkModel:
    """A copy of the robot model with one frame per keypoint target (offset included)."""

    def __init__(self, robot, targets: dict[str, KeypointTarget]):
        self.robot = robot
        self.model = pin.Model(robot.model)
        self.ids: dict[str, int] = {}
        for kp, t in targets.items():
            fid = self.model.getFrameId(t.frame)
            fr = self.model.frames[fid]
            placement = fr.placement * pin.SE3(np.eye(3), t.offset)
            self.ids[kp] = self.model.addFrame(
                pin.Frame(f"kp_{kp}", fr.parentJoint, fid, placement, pin.FrameType.OP_FRAME)
            )
        self.data = self.model.createData()

    def points(self, q: np.ndarray) -> dict[str, np.ndarray]:
        pin.framesForwardKinematics(self.model, self.data, q)
        return {k: self.data.oMf[i].translation.copy() for k, i in self.ids.items()}


def upright_frame(ok: np.ndarray, knee: np.ndarray) -> int:
    """The frame with the least knee flexion among ``ok`` frames (the first ok one if no
    knee flexion is known): the human's reference standing posture."""
    kk = np.where(ok & np.isfinite(knee), knee, np.inf)
    return int(np.argmin(kk)) if np.isfinite(kk).any() else int(np.flatnonzero(ok)[0])


def trunk_calibration(p: dict[str, np.ndarray], k: int, robot_points: dict) -> np.ndarray:
    """Rotation (3, 3) taking the human trunk direction (pelvis -> neck) of the upright
    frame ``k`` to the robot's at its standing posture (identity if either is unknown).

    Only changes of trunk lean are copied, not the human's own standing lean (measured:
    expert1 stands with the trunk 9 deg forward and starts repetition 1 leaning 3.4 deg
    back; TALOS copying that pinned its trunk pitch at the -0.26 rad limit)."""
    h = p["neck"][k] - p["pelvis"][k]
    r = robot_points["neck"] - robot_points["pelvis"]
    if not (np.all(np.isfinite(h)) and np.linalg.norm(h) > 1e-6):
        return np.eye(3)
    return pin.Quaternion.FromTwoVectors(h / np.linalg.norm(h), r / np.linalg.norm(r)).matrix()


def _pelvis_rotations(p: dict[str, np.ndarray], knee: np.ndarray) -> np.ndarray:
    """Pelvis rotation targets (N, 3, 3) relative to the most upright frame (see module)."""
    y = p["hip_l"] - p["hip_r"]
    y = y / np.linalg.norm(y, axis=1, keepdims=True)
    fwd = p["pelvis_front"] - p["pelvis_back"]
    x = fwd - np.sum(fwd * y, axis=1, keepdims=True) * y
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    r = np.stack([x, y, np.cross(x, y)], axis=-1)
    ok = np.all(np.isfinite(r), axis=(1, 2))
    if not ok.any():
        return r
    k = upright_frame(ok, knee)
    yaw = np.arctan2(r[k, 1, 0], r[k, 0, 0])
    level = pin.utils.rpyToMatrix(0.0, 0.0, float(yaw))
    return np.einsum("ij,njk->nik", level @ r[k].T, r)


def _residuals(ik: _IkModel, q, tgt, dirs, rot_t, targets, ok, pelvis_frame):
    """Stacked weighted residual and Jacobian of one frame."""
    model, data = ik.model, ik.data
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    res, jac = [], []
    jl: dict[str, np.ndarray] = {}
    for kp, fid in ik.ids.items():
        jl[kp] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
    pos = {kp: data.oMf[fid].translation for kp, fid in ik.ids.items()}
    for kp, t in targets.items():
        if t.weight > 0 and ok.get(kp, False):
            w = np.sqrt(t.weight)
            res.append(w * (pos[kp] - tgt[kp]))
            jac.append(w * jl[kp])
    for a, b in SEGMENTS:
        t = targets.get(b)
        if t is None or a not in targets or t.direction_weight <= 0 or b not in dirs:
            continue
        d = pos[b] - pos[a]
        n = np.linalg.norm(d)
        if n < 1e-6:
            continue
        u = d / n
        w = np.sqrt(t.direction_weight)
        res.append(w * (u - dirs[b]))
        jac.append(w * ((np.eye(3) - np.outer(u, u)) / n) @ (jl[b] - jl[a]))
    if rot_t is not None and pelvis_frame is not None:
        fid, wo = pelvis_frame
        r_err = rot_t.T @ data.oMf[fid].rotation
        e = pin.log3(r_err)
        jloc = pin.getFrameJacobian(model, data, fid, pin.LOCAL)[3:]
        res.append(np.sqrt(wo) * e)
        jac.append(np.sqrt(wo) * pin.Jlog3(r_err) @ jloc)
    return np.concatenate(res), np.vstack(jac)


def _solve_frame(ik, q, q_stand, lo, hi, args, iterations: int) -> np.ndarray:
    model = ik.model
    nv = model.nv
    wp = np.sqrt(POSTURE_WEIGHT)
    for _ in range(iterations):
        r, j = _residuals(ik, q, *args)
        r = np.concatenate([r, wp * (q[7:] - q_stand[7:])])
        j = np.vstack([j, np.hstack([np.zeros((nv - 6, 6)), wp * np.eye(nv - 6)])])
        h = j.T @ j + DAMPING * np.eye(nv)
        dq = -np.linalg.solve(h, j.T @ r)
        q = pin.integrate(model, q, dq)
        q[7:] = np.clip(q[7:], lo, hi)
        if np.linalg.norm(dq) < 1e-6:
            break
    return q


def fit_keypoints(motion: Motion, robot, iterations: int = 8) -> KeypointFit:
    """Per-frame IK of the robot's keypoint frames to the scaled keypoints.

    Args:
        motion: Keypoint motion (:mod:`casretarget.io.keypoints`, robot-aligned frame).
        robot: The :class:`~casretarget.robots.model.Robot` (with a ``keypoints`` section).
        iterations: Gauss-Newton steps per frame (the first frame gets 5x as many).

    Returns:
        The :class:`KeypointFit`.
    """
    targets = keypoint_targets(robot)
    ik = _IkModel(robot, targets)
    q_stand = robot.standing.copy()
    rp = ik.points(q_stand)
    pts = np.asarray(motion.markers)
    p = dict(zip(motion.marker_names, pts.transpose(1, 0, 2), strict=True))
    s = human_scale(motion, rp)
    floor = np.nanpercentile(
        np.concatenate([p[f"{k}_{a}"][:, 2] for k in ("heel", "toe", "ankle") for a in "lr"]), 1
    )
    mid = (p["ankle_l"] + p["ankle_r"]) / 2
    first = np.flatnonzero(np.all(np.isfinite(mid), axis=1))
    if first.size == 0:
        raise DataError(f"{motion.source or 'motion'}: ankles never measured")
    o_h = np.array([*mid[first[0], :2], floor])
    o_r = np.array([*((rp["ankle_l"] + rp["ankle_r"]) / 2)[:2], 0.0])
    names = list(targets)
    scaled = {k: s * (p[k] - o_h) + o_r for k in names}
    knee = (
        np.mean(np.stack([motion.coordinate(c) for c in ("knee_angle_r", "knee_angle_l")]), axis=0)
        if motion.has_coordinate("knee_angle_r")
        else np.zeros(motion.n_frames)
    )
    k_up = upright_frame(np.all(np.isfinite(p["pelvis"]), axis=1), knee)
    cal = {"neck": trunk_calibration(p, k_up, rp)} if "neck" in p and "neck" in rp else {}
    rot = (
        _pelvis_rotations(p, knee) if all(k in p for k in ("pelvis_front", "pelvis_back")) else None
    )
    pel = targets.get("pelvis")
    pelvis_frame = (
        (ik.ids["pelvis"], pel.orientation_weight) if pel and pel.orientation_weight > 0 else None
    )
    n = motion.n_frames
    q_all = np.full((n, ik.model.nq), np.nan)
    achieved = np.full((n, len(names), 3), np.nan)
    valid = np.zeros(n, dtype=bool)
    lo, hi = robot.q_min, robot.q_max
    q = q_stand.copy()
    started = False
    for i in range(n):
        tgt = {k: scaled[k][i] for k in names}
        ok = {k: bool(np.all(np.isfinite(v))) for k, v in tgt.items()}
        if not all(ok.get(k, False) for k in REQUIRED_KEYPOINTS):
            continue
        dirs = {}
        for a, b in SEGMENTS:
            if a in p and b in p:
                d = p[b][i] - p[a][i]
                nd = np.linalg.norm(d)
                if np.isfinite(nd) and nd > 1e-6:
                    dirs[b] = cal[b] @ (d / nd) if b in cal else d / nd
        rt = rot[i] if rot is not None and np.all(np.isfinite(rot[i])) else None
        args = (tgt, dirs, rt, targets, ok, pelvis_frame if rt is not None else None)
        q = _solve_frame(ik, q, q_stand, lo, hi, args, iterations if started else 5 * iterations)
        started = True
        q_all[i], valid[i] = q, True
        pts_i = ik.points(q)
        achieved[i] = [pts_i[k] for k in names]
    tg = np.stack([scaled[k] for k in names], axis=1)
    err = np.linalg.norm(achieved - tg, axis=2)
    rmse = {
        k: float(np.sqrt(np.nanmean(err[:, j] ** 2)))
        if np.isfinite(err[:, j]).any()
        else float("nan")
        for j, k in enumerate(names)
        if targets[k].weight > 0  # unweighted positions (G1 pelvis link) are not fitted
    }
    return KeypointFit(q_all, tg, achieved, s, rmse, valid, _driven(ik, q_stand, targets), names)


def _driven(ik: _IkModel, q: np.ndarray, targets: dict[str, KeypointTarget]) -> np.ndarray:
    """Joints whose motion moves some weighted keypoint frame (nonzero Jacobian column)."""
    pin.computeJointJacobians(ik.model, ik.data, q)
    pin.updateFramePlacements(ik.model, ik.data)
    moved = np.zeros(ik.model.nv - 6, dtype=bool)
    for kp, fid in ik.ids.items():
        t = targets[kp]
        if t.weight + t.direction_weight + t.orientation_weight <= 0:
            continue
        j = pin.getFrameJacobian(ik.model, ik.data, fid, pin.LOCAL_WORLD_ALIGNED)
        rows = j if t.orientation_weight > 0 else j[:3]  # a frame's own joint moves no point
        moved |= np.abs(rows[:, 6:]).max(axis=0) > 1e-9
    return moved


def keypoints_to_joints(motion: Motion, robot, held_weight: float = DEFAULT_HELD_WEIGHT):
    """Robot joint targets from a keypoint motion (the ``q̂`` of the smoothing).

    Returns:
        ``(mapped, fit)``: a :class:`~casretarget.robots.joint_map.MappedMotion` (joints
        moved by keypoints weight 1, others ``held_weight``, masked frames 0 and NaN; the
        base pose as pelvis) and the :class:`KeypointFit`.
    """
    fit = fit_keypoints(motion, robot)
    n, nj = motion.n_frames, robot.n_joints
    joints = fit.q[:, 7:].copy()
    weights = np.where(fit.driven[None, :], 1.0, held_weight) * fit.valid[:, None]
    kmeta = dict(motion.meta.get("keypoints", {}))
    kmeta.update(
        scale=fit.scale, fit_rmse_m=fit.fit_rmse_m, n_masked_frames=int((~fit.valid).sum())
    )
    mapped = MappedMotion(
        time=motion.time.copy(),
        joint_names=list(robot.joint_names),
        joints=joints,
        weights=np.broadcast_to(weights, (n, nj)).copy(),
        mapped=fit.driven.copy(),
        pelvis=fit.q[:, :3].copy(),
        pelvis_quat=fit.q[:, 3:7].copy(),
        source=motion.source,
        landmark_time=motion.landmark_time,
        meta=dict(motion.meta, keypoints=kmeta, robot=robot.name),
    )
    return mapped, fit
