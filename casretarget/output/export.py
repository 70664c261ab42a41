"""``casretarget export``: a result folder in the formats motion-tracking RL code reads.

The motion is resampled at ``fps`` frames per second on ``[t0, t1]`` of the result (times
``t0 + k / fps`` up to ``t1``): joints **exactly** from the spline (``coefficients.csv`` +
``report.json`` -> ``basis``) when the folder has one, else linearly interpolated from
``trajectory.csv``; the base (one pose per sample in ``trajectory.csv``) linearly / by slerp.
Joint velocities are the spline's analytic derivative (finite differences of the resampled
joints without a spline); the base velocity is the central difference of the resampled base
pose (the rotation one as ``log(R_{k+1} R_{k-1}^T) / 2 dt``, world frame), as BeyondMimic's
``csv_to_npz.py`` computes it. Link poses and velocities come from Pinocchio forward
kinematics of the robot named in ``report.json`` (every URDF link = every ``BODY`` frame of
the model, in model order).

Formats (:data:`FORMATS`):

* ``beyondmimic-csv``: no header, one row per frame: root position xyz [m], root quaternion
  xyzw, joint positions [rad] in the URDF's joint order (order of the ``<joint>`` elements,
  :func:`urdf_joint_order`), as GMR's ``batch_gmr_pkl_to_csv.py`` writes for BeyondMimic.
* ``gmr-pkl``: a pickled dict ``{fps, root_pos (N, 3), root_rot (N, 4) xyzw, dof_pos
  (N, N_J), local_body_pos (N, N_L, 3), link_body_list}`` as GMR saves; ``local_body_pos`` are
  the link origins in the root (floating-base) frame [m], ``dof_pos`` in URDF joint order.
* ``npz``: ``fps`` (shape (1,)), ``joint_pos``, ``joint_vel`` (N, N_J), ``body_pos_w``
  (N, N_L, 3) [m], ``body_quat_w`` (N, N_L, 4) **wxyz**, ``body_lin_vel_w``,
  ``body_ang_vel_w`` (N, N_L, 3) [m/s, rad/s, world frame, at the link origin],
  ``body_names``, ``joint_names``: the arrays BeyondMimic's ``csv_to_npz.py`` produces.
"""

from __future__ import annotations

import io
import json
import os
import pickle
import uuid
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from casretarget.base.errors import ConfigError, DataError, unknown_name
from casretarget.base.trajectory import Trajectory
from casretarget.robots.model import Robot, load_robot

DEFAULT_FPS = 50.0
FORMATS = {"beyondmimic-csv": "motion.csv", "gmr-pkl": "motion.pkl", "npz": "motion.npz"}


@dataclass
class ExportedMotion:
    """A result resampled at a fixed rate, with link poses and velocities.

    Attributes:
        fps: Frame rate [1/s].
        time: Frame times (N,) [s].
        root_pos: Floating-base position (N, 3) [m].
        root_quat_xyzw: Floating-base orientation (N, 4), xyzw.
        joint_names: Actuated joints, robot (Pinocchio) order.
        joint_pos: Joint angles (N, N_J) [rad].
        joint_vel: Joint velocities (N, N_J) [rad/s].
        body_names: Links (Pinocchio ``BODY`` frames, model order).
        body_pos_w: Link origins (N, N_L, 3) [m], world.
        body_quat_w_xyzw: Link orientations (N, N_L, 4), xyzw.
        body_lin_vel_w: Link origin velocities (N, N_L, 3) [m/s], world.
        body_ang_vel_w: Link angular velocities (N, N_L, 3) [rad/s], world.
        urdf_order: Indices into ``joint_names`` giving the URDF's joint order.
    """

    fps: float
    time: np.ndarray
    root_pos: np.ndarray
    root_quat_xyzw: np.ndarray
    joint_names: list[str]
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    body_names: list[str]
    body_pos_w: np.ndarray
    body_quat_w_xyzw: np.ndarray
    body_lin_vel_w: np.ndarray
    body_ang_vel_w: np.ndarray
    urdf_order: np.ndarray


def urdf_joint_order(robot: Robot) -> list[str]:
    """The robot's actuated joints in the order of the URDF's ``<joint>`` elements.

    Pinocchio orders joints depth-first with its own child order (TALOS: legs first, the URDF
    lists torso, head and arms first); BeyondMimic/GMR CSVs use the URDF's order.
    """
    root = ET.parse(robot.urdf_path).getroot()
    actuated = set(robot.joint_names)
    order: list[str] = []
    for j in root.findall("joint"):
        name = j.get("name")
        if name in actuated and name not in order:
            order.append(name)
    order += [n for n in robot.joint_names if n not in order]
    return order


def _frame_times(traj: Trajectory, fps: float) -> np.ndarray:
    t0, t1 = float(traj.time[0]), float(traj.time[-1])
    n = int(np.floor((t1 - t0) * fps + 1e-9)) + 1
    return t0 + np.arange(n) / fps


def _angular_velocity_w(quat_xyzw: np.ndarray, dt: float) -> np.ndarray:
    """World-frame angular velocity of a rotation sequence by central differences [rad/s]."""
    r = Rotation.from_quat(quat_xyzw)
    n = len(quat_xyzw)
    if n < 2:
        return np.zeros((n, 3))
    w = np.empty((n, 3))
    if n > 2:
        w[1:-1] = (r[2:] * r[:-2].inv()).as_rotvec() / (2 * dt)
    w[0] = (r[1] * r[0].inv()).as_rotvec() / dt
    w[-1] = (r[n - 1] * r[n - 2].inv()).as_rotvec() / dt
    return w


def _bodies(robot: Robot) -> tuple[list[str], list[int]]:
    ids = [i for i, f in enumerate(robot.model.frames) if f.type == pin.FrameType.BODY]
    return [robot.model.frames[i].name for i in ids], ids


def link_kinematics(
    robot: Robot, q: np.ndarray, v: np.ndarray, frame_ids: list[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Link poses and velocities by Pinocchio forward kinematics.

    Args:
        robot: The robot.
        q: Configurations (N, 7 + N_J): base xyz [m], quaternion xyzw, joints [rad].
        v: Velocities (N, 6 + N_J): base linear and angular velocity **in the base frame**
            [m/s, rad/s] (Pinocchio's free-flyer convention), joint velocities [rad/s].
        frame_ids: Frames to evaluate.

    Returns:
        ``(pos, quat_xyzw, lin_vel, ang_vel)``, each (N, len(frame_ids), 3 or 4), world frame.
    """
    model = robot.model
    data = model.createData()
    n, m = len(q), len(frame_ids)
    pos, quat = np.empty((n, m, 3)), np.empty((n, m, 4))
    lin, ang = np.empty((n, m, 3)), np.empty((n, m, 3))
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for k in range(n):
        pin.forwardKinematics(model, data, q[k], v[k])
        pin.updateFramePlacements(model, data)
        for j, fid in enumerate(frame_ids):
            o = data.oMf[fid]
            pos[k, j] = o.translation
            quat[k, j] = pin.Quaternion(o.rotation).coeffs()  # xyzw
            vel = pin.getFrameVelocity(model, data, fid, world)
            lin[k, j] = vel.linear
            ang[k, j] = vel.angular
    return pos, quat, lin, ang


def resample_result(traj: Trajectory, robot: Robot, fps: float = DEFAULT_FPS) -> ExportedMotion:
    """Resample a result at ``fps`` and add every link's pose and velocity.

    Args:
        traj: The result (:meth:`Trajectory.load` of a result folder).
        robot: Its robot (joint names must match ``traj.joint_names``).
        fps: Frame rate [1/s].

    Raises:
        ConfigError: ``fps`` is not positive.
        DataError: The trajectory's joints are not the robot's.
    """
    if not fps > 0:
        raise ConfigError(f"--fps must be > 0, got {fps}")
    if list(traj.joint_names) != list(robot.joint_names):
        missing = sorted(set(robot.joint_names) - set(traj.joint_names))
        raise DataError(
            f"trajectory.csv joints do not match robot {robot.name} (missing: {missing[:5]}...)"
        )
    t = _frame_times(traj, fps)
    root_pos, root_quat = traj.base_at(t)
    root_quat /= np.linalg.norm(root_quat, axis=1, keepdims=True)
    joints = traj.joints_at(t)
    if traj.spline is not None and traj.coefficients is not None:
        joint_vel = traj.joints_at(t, deriv=1)
    else:
        joint_vel = np.gradient(joints, t, axis=0) if len(t) > 1 else np.zeros_like(joints)
    dt = 1.0 / fps
    lin_w = np.gradient(root_pos, t, axis=0) if len(t) > 1 else np.zeros_like(root_pos)
    ang_w = _angular_velocity_w(root_quat, dt)
    rot = Rotation.from_quat(root_quat)
    v = np.hstack([rot.inv().apply(lin_w), rot.inv().apply(ang_w), joint_vel])
    q = np.hstack([root_pos, root_quat, joints])
    names, ids = _bodies(robot)
    pos, quat, lin, ang = link_kinematics(robot, q, v, ids)
    order = urdf_joint_order(robot)
    return ExportedMotion(
        float(fps),
        t,
        root_pos,
        root_quat,
        list(robot.joint_names),
        joints,
        joint_vel,
        names,
        pos,
        quat,
        lin,
        ang,
        np.array([robot.joint_names.index(n) for n in order]),
    )


def load_result(result_dir: str | Path, robot: str | None = None) -> tuple[Trajectory, Robot]:
    """Read a result folder and its robot (from ``report.json`` unless given).

    Raises:
        DataError: No ``trajectory.csv``, or no robot known.
    """
    d = Path(result_dir)
    if not (d / "trajectory.csv").is_file():
        raise DataError(f"{d}: not a result folder (no trajectory.csv)")
    name = robot
    if name is None and (d / "report.json").is_file():
        try:
            name = json.loads((d / "report.json").read_text()).get("robot")
        except (ValueError, UnicodeDecodeError) as e:
            raise DataError(f"{d / 'report.json'}: not valid JSON: {e}") from None
    if not name:
        raise DataError(f"{d}: no report.json with 'robot'")
    return Trajectory.load(d), load_robot(name)


def beyondmimic_rows(m: ExportedMotion) -> np.ndarray:
    """The ``beyondmimic-csv`` table (N, 7 + N_J): root xyz, quaternion xyzw, URDF-order joints."""
    return np.hstack([m.root_pos, m.root_quat_xyzw, m.joint_pos[:, m.urdf_order]])


def gmr_dict(m: ExportedMotion) -> dict:
    """The ``gmr-pkl`` dict (GMR's keys; ``local_body_pos`` in the root frame [m])."""
    rot = Rotation.from_quat(m.root_quat_xyzw)
    rel = m.body_pos_w - m.root_pos[:, None, :]
    local = np.einsum("nji,nlj->nli", rot.as_matrix(), rel)  # R^T (p - p_root)
    return {
        "fps": int(round(m.fps)) if float(m.fps).is_integer() else m.fps,
        "root_pos": m.root_pos.copy(),
        "root_rot": m.root_quat_xyzw.copy(),
        "dof_pos": m.joint_pos[:, m.urdf_order].copy(),
        "local_body_pos": local,
        "link_body_list": list(m.body_names),
    }


def npz_arrays(m: ExportedMotion) -> dict[str, np.ndarray]:
    """The ``npz`` arrays (BeyondMimic's names; quaternions wxyz, joints URDF order)."""
    order = m.urdf_order
    return {
        "fps": np.array([m.fps]),
        "joint_pos": m.joint_pos[:, order],
        "joint_vel": m.joint_vel[:, order],
        "body_pos_w": m.body_pos_w,
        "body_quat_w": m.body_quat_w_xyzw[..., [3, 0, 1, 2]],
        "body_lin_vel_w": m.body_lin_vel_w,
        "body_ang_vel_w": m.body_ang_vel_w,
        "body_names": np.array(m.body_names),
        "joint_names": np.array([m.joint_names[i] for i in order]),
    }


def _csv_bytes(m: ExportedMotion) -> bytes:
    buf = io.StringIO()
    np.savetxt(buf, beyondmimic_rows(m), delimiter=",", fmt="%.10g")
    return buf.getvalue().encode()


def _pkl_bytes(m: ExportedMotion) -> bytes:
    return pickle.dumps(gmr_dict(m), protocol=pickle.HIGHEST_PROTOCOL)


def _npz_bytes(m: ExportedMotion) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **npz_arrays(m))  # type: ignore[arg-type]  # numpy's stub types allow_pickle
    return buf.getvalue()


WRITERS: dict[str, Callable[[ExportedMotion], bytes]] = {
    "beyondmimic-csv": _csv_bytes,
    "gmr-pkl": _pkl_bytes,
    "npz": _npz_bytes,
}


def check_format(fmt: str, where: str = "--format") -> str:
    """``fmt`` if it is an export format, else a :class:`ConfigError` listing the valid ones."""
    if fmt not in FORMATS:
        raise ConfigError(unknown_name("export format", fmt, FORMATS, where))
    return fmt


def _write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def export_result(
    result_dir: str | Path,
    fmt: str,
    fps: float = DEFAULT_FPS,
    out: str | Path | None = None,
) -> Path:
    """Export one result folder (written atomically: a temporary file renamed into place).

    Args:
        result_dir: Folder written by ``casretarget run`` (or ``batch``).
        fmt: One of :data:`FORMATS`.
        fps: Frame rate [1/s].
        out: Output file (default ``result_dir/motion.{csv,pkl,npz}``).

    Returns:
        The written file.
    """
    check_format(fmt)
    traj, robot = load_result(result_dir)
    motion = resample_result(traj, robot, fps)
    path = Path(out) if out else Path(result_dir) / FORMATS[fmt]
    if path.is_dir():
        raise ConfigError(f"--out {path} is a folder; give a file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_bytes(path, WRITERS[fmt](motion))
    return path
