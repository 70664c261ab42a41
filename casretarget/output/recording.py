"""Rerun recordings (``.rrd``) of a retargeting run and of the FPCA of a set of motions.

Recordings are written offline with an explicit :class:`rerun.RecordingStream` (no viewer, no
global recording, so several can be written from one process), atomically: the data goes to
``<name>.rrd.tmp`` and is renamed to ``<name>.rrd`` once complete. Each file carries a default
blueprint (3D view, joint plots per limb, residuals, solver, description). Open with
``rerun <file>.rrd``; read back with ``rerun.chunk.RrdReader(path).store()``.

Run recording (:func:`record_run`); timeline ``time`` (duration, seconds), one row per
trajectory sample; solver entities on the sequence timeline ``iteration``:

=============================================  ==================================================
Entity path                                    Content
=============================================  ==================================================
``world``                                      view coordinates (right-handed, z up), static
``world/floor``                                Boxes3D, a thin grey slab under z = 0, static
``world/robot/...``                            smoothed robot: link meshes from the URDF
                                               (``world/robot/visual_geometries/<link>/...``,
                                               static), fixed joints in
                                               ``world/robot/tf_static``, the base pose in
                                               ``world/robot/base`` and each moving joint in
                                               ``world/robot/joints/<joint>`` (Transform3D
                                               between named frames ``robot/<link>``, one row
                                               per sample)
``world/simulated/...``                        same for the MuJoCo-simulated motion (frames
                                               ``simulated/<link>``, tinted orange; its own
                                               time samples), only when ``simulated`` is given
``world/markers``                              Points3D, human markers (robot frame), labelled
``world/com``                                  Points3D, centre of mass of the smoothed robot
``world/com_ground``                           Points3D, its projection on the floor
``world/support``                              LineStrips3D: both sole rectangles, then the
                                               convex hull (on the floor) of the soles within
                                               :data:`CONTACT_HEIGHT` of the ground
``world/cop``                                  Points3D, simulated centre of pressure (z = 0)
``world/cop_plan``                             Points3D, the plan's centre of pressure by
                                               inverse dynamics (z = 0, green)
``world/forces_plan``                          Arrows3D, the plan's sole forces (inverse
                                               dynamics) from each sole origin, green,
                                               :data:`FORCE_SCALE` m per N
``world/forces_sim``                           Arrows3D, the simulated normal force of each
                                               foot from its sole centre, orange, same scale
``plots/joints/<limb>/<joint>/measured``       Scalars [rad], mapped human joint angle
``plots/joints/<limb>/<joint>/smoothed``       Scalars [rad], smoothed trajectory
``plots/joints/<limb>/<joint>/simulated``      Scalars [rad], simulated trajectory
``plots/residuals/<column>``                   Scalars, one per residual column
``plots/residuals/<column>/tolerance``         Scalars, constant tolerance line (2 rows)
``plots/solver/objective``                     Scalars on ``iteration``
``plots/solver/inf_pr``                        Scalars on ``iteration`` (constraint violation)
``description``                                TextDocument (markdown), static
=============================================  ==================================================

``<limb>`` is one of :data:`LIMBS` (see :func:`limb_of`).

FPCA recording (:func:`record_fpca`): ``fpca/scores2d/<class>`` (Points2D fpc1-fpc2, labelled
by motion id), ``fpca/scores3d/<class>`` (Points3D fpc1-fpc3), ``fpca/representatives`` and
``fpca/synthesized`` (Points2D and Points3D on the same entity, labelled), all static;
``fpca/components/<joint>/mean`` and ``fpca/components/<joint>/fpc<k>`` (Scalars over the
``time`` timeline, the curve's own abscissa); ``fpca/motions`` (TextDocument: motion id ->
recording path) and ``description``.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
import pinocchio as pin
import rerun as rr
import rerun.blueprint as rrb
from rerun.urdf import UrdfTree

from casretarget.base.errors import DataError
from casretarget.base.trajectory import Trajectory
from casretarget.robots.model import SIDES, Robot

LIMBS = ("left_leg", "right_leg", "torso", "left_arm", "right_arm", "other")
CONTACT_HEIGHT = 0.02
"""A sole whose corners are all below this height [m] counts as support."""

WORLD_FRAME = "tf#/world"
_COLORS = {
    "measured": (150, 150, 150),
    "smoothed": (31, 119, 180),
    "simulated": (255, 127, 14),
    "tolerance": (214, 39, 40),
}
_SIM_TINT = (255, 160, 60, 200)
_LEG_WORDS = ("hip", "knee", "ankle", "leg")
_ARM_WORDS = ("shoulder", "elbow", "wrist", "arm", "gripper", "hand")
_TORSO_WORDS = ("waist", "torso", "spine", "chest")


def limb_of(joint_name: str) -> str:
    """Limb a joint belongs to, one of :data:`LIMBS`.

    G1 names (``left_hip_pitch_joint``, ``waist_yaw_joint``, ``right_elbow_joint``) and
    TALOS names (``leg_left_4_joint``, ``torso_1_joint``, ``arm_right_2_joint``,
    ``head_1_joint`` -> ``other``) are both recognised by word patterns.
    """
    n = joint_name.lower()
    side = "left" if "left" in n else "right" if "right" in n else None
    if side and any(w in n for w in _LEG_WORDS):
        return f"{side}_leg"
    if side and any(w in n for w in _ARM_WORDS):
        return f"{side}_arm"
    if any(w in n for w in _TORSO_WORDS):
        return "torso"
    return "other"


# --------------------------------------------------------------------------------------------
# helpers


def _open(path: Path, application_id: str, blueprint) -> tuple[rr.RecordingStream, Path]:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".rrd.tmp")
    rec = rr.RecordingStream(application_id, recording_id=str(uuid.uuid4()))
    rec.save(tmp, default_blueprint=blueprint)
    return rec, tmp


def _finish(rec: rr.RecordingStream, tmp: Path, path: Path, ok: bool) -> Path:
    rec.flush()
    rec.disconnect()  # closes the file sink, writes the footer
    if not ok:
        tmp.unlink(missing_ok=True)
        return path
    tmp.replace(path)
    return path


def _time_col(t: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn("time", duration=np.asarray(t, dtype=np.float64))


def _scalars(rec, entity: str, t: np.ndarray, values: np.ndarray, timeline: str = "time"):
    """Send a scalar series, skipping non-finite samples."""
    t = np.asarray(t, float)
    v = np.asarray(values, float)
    ok = np.isfinite(v) & np.isfinite(t)
    if not ok.any():
        return
    if timeline == "time":
        idx = _time_col(t[ok])
    else:
        idx = rr.TimeColumn(timeline, sequence=t[ok].astype(np.int64))
    rec.send_columns(entity, indexes=[idx], columns=rr.Scalars.columns(scalars=v[ok]))


def _series_style(rec, entity: str, name: str, color, width: float = 1.5):
    rec.log(entity, rr.SeriesLines(colors=[color], names=[name], widths=[width]), static=True)


def _normalised(quat: np.ndarray) -> np.ndarray:
    q = np.asarray(quat, float)
    n = np.linalg.norm(q, axis=1, keepdims=True)
    bad = ~np.isfinite(n[:, 0]) | (n[:, 0] < 1e-9)
    q = q / np.where(bad[:, None], 1.0, n)
    q[bad] = [0, 0, 0, 1]
    return q


def _hull2d(p: np.ndarray) -> np.ndarray:
    """Convex hull (monotone chain) of 2D points, counter-clockwise, closed (K+1, 2)."""
    pts = sorted(map(tuple, np.round(p, 12)))
    if len(pts) < 3:
        return np.array(pts + pts[:1])

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    upper: list = []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    for q in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    h = lower[:-1] + upper[:-1]
    return np.array(h + h[:1])


# --------------------------------------------------------------------------------------------
# robot


def _log_robot(
    rec: rr.RecordingStream,
    robot: Robot,
    traj: Trajectory,
    key: str,
    tint=None,
) -> None:
    """Meshes (static) + base and joint transforms (one row per sample) under ``world/<key>``."""
    tree = UrdfTree.from_file_path(
        str(robot.urdf_path),
        None,
        frame_prefix=f"{key}/",
        static_transform_entity_path=f"/world/{key}/tf_static",
    )
    mesh_entities: list[str] = []

    def repath(chunk):
        parts = chunk.entity_path.split("/", 2)  # ['', robot name, rest]
        if "tf_static" in chunk.entity_path and parts[1] == "world":
            return [chunk]
        if len(parts) > 2 and parts[2].startswith("collision_geometries"):
            return []
        new = f"/world/{key}" + (f"/{parts[2]}" if len(parts) > 2 else "")
        out = chunk.with_entity_path(new)
        if tint is not None and "Asset3D:blob" in chunk.to_record_batch().schema.names:
            mesh_entities.append(new)
        return [out]

    rec.send_chunks(tree.stream().flat_map(repath))
    for e in mesh_entities:
        rec.log(e, rr.Asset3D.from_fields(albedo_factor=tint), static=True)

    n = traj.n_frames
    tcol = _time_col(traj.time)
    root = f"{key}/{tree.root_link().name}"
    rec.send_columns(
        f"world/{key}/base",
        indexes=[tcol],
        columns=rr.Transform3D.columns(
            translation=np.asarray(traj.base_pos, float),
            quaternion=_normalised(traj.base_quat),
            parent_frame=[WORLD_FRAME] * n,
            child_frame=[root] * n,
        ),
    )
    col = {name: i for i, name in enumerate(traj.joint_names)}
    for joint in tree.joints():
        if joint.joint_type == "fixed":
            continue
        entity = f"world/{key}/joints/{joint.name}"
        if joint.name in col:
            values = np.nan_to_num(traj.joints[:, col[joint.name]].astype(float))
            rec.send_columns(
                entity,
                indexes=[tcol],
                columns=joint.compute_transform_columns(values.tolist(), clamp=False),
            )
        else:  # not driven: keep the link attached at the zero position
            rec.log(entity, joint.compute_transform(0.0, clamp=True), static=True)


def _kinematics(robot: Robot, traj: Trajectory) -> tuple[np.ndarray, list[list[np.ndarray]]]:
    """CoM (N, 3) and per-sample support strips [left rect, right rect, (hull)]."""
    model = robot.model
    data = model.createData()
    q_all = traj.configurations().astype(float)
    q_all[:, 3:7] = _normalised(q_all[:, 3:7])
    q_all = np.nan_to_num(q_all)
    fids = [model.getFrameId(robot.soles[s].frame) for s in SIDES]
    corners = [robot.soles[s].corners() for s in SIDES]
    com = np.empty((traj.n_frames, 3))
    strips: list[list[np.ndarray]] = []
    for i, q in enumerate(q_all):
        com[i] = pin.centerOfMass(model, data, q)
        pin.updateFramePlacements(model, data)
        row, support = [], []
        for fid, c in zip(fids, corners, strict=True):
            m = data.oMf[fid]
            w = c @ m.rotation.T + m.translation
            row.append(np.vstack([w, w[:1]]))
            if w[:, 2].max() < CONTACT_HEIGHT:
                support.append(w[:, :2])
        if support:
            h = _hull2d(np.vstack(support))
            row.append(np.column_stack([h, np.zeros(len(h))]))
        strips.append(row)
    return com, strips


def _log_points_series(rec, entity, t, pos, labels=None, radius=0.01, color=None):
    """Points3D per sample from (N, M, 3) positions; NaN points are left out."""
    t = np.asarray(t, float)
    pos = np.asarray(pos, float)
    ok = np.isfinite(pos).all(axis=2)
    keep = ok.any(axis=1)
    if not keep.any():
        return
    lengths = ok[keep].sum(axis=1)
    flat = pos[keep][ok[keep]]
    kwargs = {"positions": flat}
    if labels is not None:
        names = np.asarray(labels, dtype=object)
        kwargs["labels"] = [str(s) for s in np.broadcast_to(names, ok.shape)[keep][ok[keep]]]
    rec.send_columns(
        entity,
        indexes=[_time_col(t[keep])],
        columns=rr.Points3D.columns(**kwargs).partition(lengths),
    )
    static: dict = {"radii": [radius]}
    if color is not None:
        static["colors"] = [color]
    if labels is not None:
        static["show_labels"] = False
    rec.log(entity, rr.Points3D.from_fields(**static), static=True)


FORCE_SCALE = 1e-3  # arrow length per newton [m/N]: G1's ~170 N per sole draws 17 cm


def _log_arrows_series(rec, entity, t, origins, vectors, color) -> None:
    """Arrows3D per sample from (N, M, 3) origins and vectors; NaN arrows are left out."""
    t, origins, vectors = (np.asarray(a, float) for a in (t, origins, vectors))
    ok = np.isfinite(origins).all(axis=2) & np.isfinite(vectors).all(axis=2)
    keep = ok.any(axis=1)
    if not keep.any():
        return
    cols = rr.Arrows3D.columns(
        origins=origins[keep][ok[keep]], vectors=vectors[keep][ok[keep]]
    ).partition(ok[keep].sum(axis=1))
    rec.send_columns(entity, indexes=[_time_col(t[keep])], columns=cols)
    rec.log(entity, rr.Arrows3D.from_fields(colors=[color], radii=[0.006]), static=True)


def _log_forces(rec, forces: tuple, entity: str, color) -> None:
    """Sole forces ``(time (N,), origins (N, 2, 3) [m], forces (N, 2, 3) [N])``."""
    ft, origins, f = forces
    _log_arrows_series(rec, entity, ft, origins, FORCE_SCALE * np.asarray(f, float), color)


def _run_blueprint(limbs: list[str], has_solver: bool) -> rrb.Blueprint:
    plots = [rrb.TimeSeriesView(origin=f"plots/joints/{limb}", name=limb) for limb in limbs]
    plots.append(rrb.TimeSeriesView(origin="plots/residuals", name="residuals"))
    if has_solver:
        plots += [
            rrb.TimeSeriesView(origin="plots/solver/objective", name="objective"),
            rrb.TimeSeriesView(origin="plots/solver/inf_pr", name="inf_pr"),
        ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="robot"),
                rrb.TextDocumentView(origin="description", name="description"),
                row_shares=[3, 1],
            ),
            rrb.Tabs(*plots),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


def record_run(
    path,
    *,
    robot: Robot,
    trajectory: Trajectory,
    measured: Trajectory | None = None,
    simulated: Trajectory | None = None,
    residuals: pd.DataFrame | None = None,
    tolerances: Mapping[str, float] | None = None,
    iterations: pd.DataFrame | None = None,
    markers: tuple | None = None,
    cop: tuple | None = None,
    planned_cop: tuple | None = None,
    planned_forces: tuple | None = None,
    simulated_forces: tuple | None = None,
    description: str = "",
    application_id: str = "casretarget",
) -> Path:
    """Write the Rerun recording of one retargeting run (entity paths: module docstring).

    Args:
        path: Output ``.rrd`` file (written atomically via ``<path>.rrd.tmp``).
        robot: The robot the trajectory is for.
        trajectory: Smoothed trajectory; its samples define the ``time`` rows.
        measured: Mapped human joint angles (same joint names; base unused, may be NaN).
        simulated: MuJoCo-simulated motion (own time samples), drawn as a second robot.
        residuals: Table with column ``time`` [s] and one column per residual.
        tolerances: Residual column -> tolerance, drawn as a constant line
            (a ``(low, high)`` pair gives two lines).
        iterations: Solver log with columns ``iter``, ``objective``, ``inf_pr``.
        markers: ``(time (N,), names (M,), positions (N, M, 3) [m])``, NaN = missing.
        cop: ``(time (N,), xy (N, 2) [m])`` simulated centre of pressure.
        planned_cop: ``(time (N,), xy (N, 2) [m])`` the plan's centre of pressure
            (:mod:`casretarget.check.feedforward`; NaN samples skipped).
        planned_forces: ``(time (N,), origins (N, 2, 3) [m], forces (N, 2, 3) [N])`` the
            plan's sole forces, drawn as arrows.
        simulated_forces: The same for the simulation (normal forces at the sole centres).
        description: Markdown text (problem, robot, solver, status).
        application_id: Rerun application id.

    Returns:
        The path of the written recording.

    Raises:
        DataError: Inconsistent array shapes.
    """
    path = Path(path)
    traj = trajectory
    n = traj.n_frames
    if traj.joints.shape != (n, len(traj.joint_names)):
        raise DataError(f"trajectory joints {traj.joints.shape} do not match {n} samples")
    present = {limb_of(j) for j in traj.joint_names}
    limbs_used = [lb for lb in LIMBS if lb in present]
    bp = _run_blueprint(limbs_used, iterations is not None and len(iterations) > 0)
    rec, tmp = _open(path, application_id, bp)
    ok = False
    try:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_floor(rec, traj)
        _log_robot(rec, robot, traj, "robot")
        if simulated is not None and simulated.n_frames:
            _log_robot(rec, robot, simulated, "simulated", tint=_SIM_TINT)
        _log_balance(rec, robot, traj)
        if markers is not None:
            _log_markers(rec, markers)
        if cop is not None:
            _log_cop(rec, cop)
        if planned_cop is not None:
            _log_cop(rec, planned_cop, "world/cop_plan", (44, 160, 44))
        if planned_forces is not None:
            _log_forces(rec, planned_forces, "world/forces_plan", (44, 160, 44))
        if simulated_forces is not None:
            _log_forces(rec, simulated_forces, "world/forces_sim", (255, 127, 14))
        _log_joint_plots(rec, traj, measured, simulated)
        if residuals is not None and len(residuals):
            _log_residuals(rec, residuals, tolerances or {})
        if iterations is not None and len(iterations):
            _log_solver(rec, iterations)
        _log_run_description(rec, robot, traj, description)
        ok = True
    finally:
        _finish(rec, tmp, path, ok)
    return path


def _log_cop(rec, cop: tuple, entity: str = "world/cop", color=(255, 127, 14)) -> None:
    """A centre of pressure ``(time (N,), xy (N, 2) [m])`` on the floor."""
    ct, cxy = cop
    cxy = np.asarray(cxy, float).reshape(len(ct), 2)
    p = np.column_stack([cxy, np.zeros(len(ct))])[:, None, :]
    _log_points_series(rec, entity, ct, p, radius=0.02, color=color)


def _log_run_description(rec, robot: Robot, traj: Trajectory, description: str) -> None:
    """The markdown description: robot, samples, then the caller's text."""
    n = traj.n_frames
    head = (
        f"# casretarget run\n\n**robot:** {robot.name} ({robot.n_joints} joints)  \n"
        f"**samples:** {n}"
        + (f", {traj.time[0]:.3f} s to {traj.time[-1]:.3f} s" if n else "")
        + "\n\n"
    )
    rec.log(
        "description",
        rr.TextDocument(head + description, media_type=rr.MediaType.MARKDOWN),
        static=True,
    )


def _log_floor(rec, traj: Trajectory) -> None:
    """A grey floor slab under the base path (at least 3 m x 3 m, 1 m margin)."""
    n = traj.n_frames
    centre = np.nanmean(traj.base_pos[:, :2], axis=0) if n else np.zeros(2)
    centre = np.nan_to_num(centre)
    extent = np.nan_to_num(np.ptp(traj.base_pos[:, :2], axis=0)) if n else np.zeros(2)
    half = np.maximum(1.5, extent / 2 + 1.0)
    rec.log(
        "world/floor",
        rr.Boxes3D(
            centers=[[centre[0], centre[1], -0.005]],
            half_sizes=[[half[0], half[1], 0.005]],
            colors=[(200, 200, 200, 255)],
            fill_mode="solid",
        ),
        static=True,
    )


def _log_balance(rec, robot: Robot, traj: Trajectory) -> None:
    """Centre of mass, its ground projection and the sole / support outlines per sample."""
    com, strips = _kinematics(robot, traj)
    _log_points_series(
        rec, "world/com", traj.time, com[:, None, :], radius=0.025, color=(220, 30, 30)
    )
    ground = com.copy()
    ground[:, 2] = 0.0
    _log_points_series(
        rec, "world/com_ground", traj.time, ground[:, None, :], radius=0.02, color=(120, 0, 0)
    )
    flat = [s for row in strips for s in row]
    rec.send_columns(
        "world/support",
        indexes=[_time_col(traj.time)],
        columns=rr.LineStrips3D.columns(strips=flat).partition([len(r) for r in strips]),
    )
    rec.log(
        "world/support",
        rr.LineStrips3D.from_fields(
            colors=[(40, 40, 200), (40, 40, 200), (30, 160, 30)], radii=[0.004]
        ),
        static=True,
    )


def _log_markers(rec, markers: tuple) -> None:
    """Mocap markers ``(time (N,), names (M,), positions (N, M, 3) [m])`` with labels."""
    mt, names, mpos = markers
    mpos = np.asarray(mpos, float)
    if mpos.ndim != 3 or mpos.shape[0] != len(mt) or mpos.shape[1] != len(names):
        raise DataError(
            f"markers: positions {mpos.shape} do not match {len(mt)} times and {len(names)} names"
        )
    _log_points_series(
        rec,
        "world/markers",
        mt,
        mpos,
        labels=list(names),
        radius=0.012,
        color=(40, 170, 40),
    )


def _log_solver(rec, iterations: pd.DataFrame) -> None:
    """Objective and primal infeasibility per solver iteration (``iteration`` timeline)."""
    it = iterations["iter"].to_numpy()
    for c in ("objective", "inf_pr"):
        if c in iterations.columns:
            _scalars(rec, f"plots/solver/{c}", it, iterations[c].to_numpy(), timeline="iteration")
            _series_style(rec, f"plots/solver/{c}", c, _COLORS["smoothed"])


def _log_joint_plots(rec, traj, measured, simulated) -> None:
    sources = [("measured", measured), ("smoothed", traj), ("simulated", simulated)]
    for kind, tr in sources:
        if tr is None or tr.n_frames == 0:
            continue
        col = {name: i for i, name in enumerate(tr.joint_names)}
        for j in traj.joint_names:
            if j not in col:
                continue
            entity = f"plots/joints/{limb_of(j)}/{j}/{kind}"
            _scalars(rec, entity, tr.time, tr.joints[:, col[j]])
            _series_style(
                rec, entity, f"{j} {kind}", _COLORS[kind], width=1.0 if kind == "measured" else 2.0
            )


def _log_residuals(rec, residuals: pd.DataFrame, tolerances: Mapping) -> None:
    if "time" not in residuals.columns:
        raise DataError(f"residuals: no 'time' column (columns: {list(residuals.columns)})")
    t = residuals["time"].to_numpy(float)
    span = np.array([np.nanmin(t), np.nanmax(t)])
    for c in residuals.columns:
        if c == "time":
            continue
        v = pd.to_numeric(residuals[c], errors="coerce").to_numpy(float)
        _scalars(rec, f"plots/residuals/{c}", t, v)
        _series_style(rec, f"plots/residuals/{c}", c, _COLORS["smoothed"])
        if c in tolerances and tolerances[c] is not None:
            tol = np.atleast_1d(np.asarray(tolerances[c], float))
            entity = f"plots/residuals/{c}/tolerance"
            rec.send_columns(
                entity,
                indexes=[_time_col(span)],
                columns=rr.Scalars.columns(scalars=np.tile(tol, (2, 1))).partition([len(tol)] * 2),
            )
            rec.log(
                entity,
                rr.SeriesLines(
                    colors=[_COLORS["tolerance"]] * len(tol),
                    names=[f"{c} tolerance"] * len(tol),
                    widths=[1.0] * len(tol),
                ),
                static=True,
            )


# --------------------------------------------------------------------------------------------
# FPCA


def _score_columns(df: pd.DataFrame) -> list[str]:
    cols = sorted(
        (c for c in df.columns if str(c).startswith("fpc") and str(c)[3:].isdigit()),
        key=lambda c: int(str(c)[3:]),
    )
    if not cols:
        raise DataError(f"FPCA scores: no fpc<k> columns (columns: {list(df.columns)})")
    return cols


def _pad(v, k: int) -> np.ndarray:
    v = np.asarray(v, float).ravel()
    out = np.zeros(k)
    out[: min(k, len(v))] = v[:k]
    return out


def _class_colors(classes) -> dict:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return {c: tuple(int(255 * x) for x in cmap(i % 10)[:3]) for i, c in enumerate(classes)}


def record_fpca(
    path,
    *,
    scores: pd.DataFrame,
    representatives: Mapping[str, np.ndarray],
    synthesized: Mapping[str, np.ndarray],
    components_curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    mean_curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    motion_recordings: Mapping[str, str | Path],
    description: str = "",
    application_id: str = "casretarget",
) -> Path:
    """Write the Rerun recording of an FPCA (entity paths: module docstring).

    Args:
        path: Output ``.rrd`` file (written atomically).
        scores: One row per motion: ``motion_id``, ``class``, ``fpc1`` .. ``fpcK``.
        representatives: Class -> score vector (K,) of its representative motion.
        synthesized: Name -> score vector (K,) of a synthesized motion.
        components_curves: Joint -> ``(t (N_T,), curves (K, N_T))`` principal functions.
        mean_curves: Joint -> ``(t (N_T,), mean (N_T,))``.
        motion_recordings: Motion id -> path (relative) of its per-motion ``.rrd``.
        description: Markdown text.
        application_id: Rerun application id.

    Returns:
        The path of the written recording.
    """
    path = Path(path)
    for c in ("motion_id", "class"):
        if c not in scores.columns:
            raise DataError(f"FPCA scores: missing column {c!r}")
    fpcs = _score_columns(scores)
    classes = list(dict.fromkeys(scores["class"].astype(str)))
    joints = list(components_curves)
    rec, tmp = _open(path, application_id, _fpca_blueprint(joints))
    ok = False
    try:
        _log_fpca_scores(rec, scores, classes, fpcs)
        for entity, pts, color in (
            ("fpca/representatives", representatives, (0, 0, 0)),
            ("fpca/synthesized", synthesized, (214, 39, 40)),
        ):
            if pts:
                _log_score_points(rec, entity, pts, color)
        for j in joints:
            _log_fpca_components(rec, j, components_curves[j], mean_curves.get(j))
        table = "| motion | recording |\n|---|---|\n" + "".join(
            f"| {m} | [{p}]({p}) |\n" for m, p in motion_recordings.items()
        )
        rec.log(
            "fpca/motions", rr.TextDocument(table, media_type=rr.MediaType.MARKDOWN), static=True
        )
        head = (
            f"# FPCA\n\n**motions:** {len(scores)} in {len(classes)} classes  \n"
            f"**components:** {len(fpcs)}  \n**joints:** {', '.join(joints)}\n\n"
        )
        rec.log(
            "description",
            rr.TextDocument(head + description, media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        ok = True
    finally:
        _finish(rec, tmp, path, ok)
    return path


def _fpca_blueprint(joints: list[str]) -> rrb.Blueprint:
    """Score planes on the left, component curves and the texts on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(
                    origin="fpca",
                    contents=["fpca/scores2d/**", "fpca/representatives", "fpca/synthesized"],
                    name="scores fpc1-fpc2",
                ),
                rrb.Spatial3DView(
                    origin="fpca",
                    contents=["fpca/scores3d/**", "fpca/representatives", "fpca/synthesized"],
                    name="scores fpc1-fpc3",
                ),
            ),
            rrb.Vertical(
                rrb.Tabs(
                    *[rrb.TimeSeriesView(origin=f"fpca/components/{j}", name=j) for j in joints]
                ),
                rrb.Tabs(
                    rrb.TextDocumentView(origin="fpca/motions", name="motions"),
                    rrb.TextDocumentView(origin="description", name="description"),
                ),
            ),
        ),
        collapse_panels=False,
    )


def _log_fpca_scores(rec, scores: pd.DataFrame, classes: list[str], fpcs: list[str]) -> None:
    """Every motion's first 2 / 3 scores as labelled points, one entity per class."""
    colors = _class_colors(classes)
    for cls in classes:
        sub = scores[scores["class"].astype(str) == cls]
        s = np.column_stack([sub[c].to_numpy(float) for c in fpcs])
        s3 = np.column_stack([s, np.zeros((len(s), max(0, 3 - s.shape[1])))])[:, :3]
        labels = [str(m) for m in sub["motion_id"]]
        rec.log(
            f"fpca/scores2d/{cls}",
            rr.Points2D(
                s3[:, :2], labels=labels, colors=[colors[cls]], radii=[0.05], show_labels=False
            ),
            static=True,
        )
        rec.log(
            f"fpca/scores3d/{cls}",
            rr.Points3D(s3, labels=labels, colors=[colors[cls]], radii=[0.05], show_labels=False),
            static=True,
        )


def _log_score_points(rec, entity: str, pts: Mapping[str, np.ndarray], color) -> None:
    """Named score vectors (representatives, synthesized) as large 2-D and 3-D points."""
    names = [str(k) for k in pts]
    p = np.array([_pad(v, 3) for v in pts.values()])
    rec.log(
        entity,
        rr.Points2D(p[:, :2], labels=names, colors=[color], radii=[0.1]),
        static=True,
    )
    rec.log(entity, rr.Points3D(p, labels=names, colors=[color], radii=[0.1]), static=True)


def _log_fpca_components(rec, joint: str, components: tuple, mean: tuple | None) -> None:
    """The principal functions ``(t, curves (K, N_T))`` of one joint, and its mean curve."""
    t, curves = components
    curves = np.atleast_2d(np.asarray(curves, float))
    for k, curve in enumerate(curves, start=1):
        e = f"fpca/components/{joint}/fpc{k}"
        _scalars(rec, e, t, curve)
        _series_style(rec, e, f"fpc{k}", _class_colors(range(10))[(k - 1) % 10])
    if mean is not None:
        tm, m = mean
        _scalars(rec, f"fpca/components/{joint}/mean", tm, m)
        _series_style(rec, f"fpca/components/{joint}/mean", "mean", (0, 0, 0), 2.5)
