"""The ``casretarget fpca`` experiment: FPCA of a set of retargeted motions, and synthesis.

Steps (:func:`run_fpca`):

1. Read the FPCA problem file (schema below).
2. For every class and every entry: read the recording, split it into repetitions
   (:func:`~casretarget.io.motion_ops.split_repetitions`, landmark = peak knee flexion) and
   prepare each repetition exactly like ``casretarget run`` does
   (:func:`~casretarget.pipeline.prepare_input` on a per-motion :class:`Problem` with
   ``input.repetition = k``: slow-down, resampling at ``dt``, robot frame, joint map).
3. Align all motions to one common time grid (:func:`align_on_landmark`, padding with the
   boundary posture / trimming, or :func:`linear_time_normalise`).
4. Constrained-smooth every aligned motion (:func:`~casretarget.pipeline.smooth`) in the
   same B-spline basis (same grid, same ``n_basis``) -> coefficients (N_B, N_J).
   A motion folder whose ``report.json`` records the same cache key (same smoothing
   settings, package version and aligned input; :mod:`casretarget.fpca.cache`) is
   reused instead (``--no-cache`` forces smoothing; ``--adopt-motions DIR`` checks and
   adopts folders written before the cache existed).
5. Fit :class:`MultivariateFPCA` on the stacked coefficients (``centring``, ``standardise``,
   ``joint_weights`` below); scores; class representatives (mean score per class);
   separability: leave-one-out nearest-centroid accuracy (on the scores of the FPCA of all
   motions, and strictly with the FPCA, subject means and weights refitted without the
   held-out motion), silhouette and Fisher ratio in the first 2 and 3 FPCs, for the chosen
   options and, for comparison, for grand/subject centring with and without
   standardisation.
6. Synthesize ``f = u f_a + (1 - u) f_b`` between the representatives of the pair
   ``[a, b]`` for each ``u`` (``u = 1`` is class a), with the smallest number of components
   reaching ``synthesis.variance`` of the variance; reconstruct the coefficients
   ``grand mean + sum_k f_k xi_k``, evaluate them on the grid and re-run the constrained
   smoothing with that as measured input (weight 1 for mapped joints), then simulate in
   MuJoCo. With ``centring: subject`` the scores are within-subject deviations, so a
   synthesized motion is the blend of the classes' within-subject deviations added to the
   grand mean (an "average subject"); with every subject contributing equally many motions
   to each class, ``u = 1`` / ``u = 0`` with all components are exactly the class means
   (as with grand centring).

Problem file (``problems/g1_squat_fpca.yaml``)::

    name: g1_squat_fpca
    robot: g1
    joint_map: g1_opensim
    dt: 0.01
    slowdown: 2.0
    n_basis: 30
    tolerances: {...}                    # as in run problems
    alignment: {method: landmark}        # or linear; landmark: optional before_s / after_s
    classes:
      symmetric: [mocap:opencap_lab_expert1/squats1.mot, ...]
      asymmetric: [{synthetic: {kind: squat, duration_s: 2.0, depth_deg: 60, n_reps: 1}}]
    synthesis: {pair: [symmetric, asymmetric], u: [0.3, 0.5, 0.7], variance: 0.99}
    max_motions_per_file: 3              # optional cap on repetitions per recording
    centring: subject                    # default grand
    standardise: true                    # default false

Optional: ``description``, ``split_signal``, ``solver``, ``regularisation``, ``tracking``,
``simulation`` (passed to every per-motion problem), ``synthesis.n_components`` (overrides
``variance``). A class entry is a file (``mocap:`` prefix = shared recordings folder, else
relative to the problem file), ``{file: ..., repetitions: [1, 2]}``, or
``{synthetic: {...}}`` (one motion, landmark at its peak); any entry may name its
``subject`` (default: the folder the file is in, as in the OpenCap layout
``opencap_lab_<subject>/<trial>.mot``; ``synthetic`` for synthetic entries).

FPCA options (top level):

* ``centring``: ``grand`` (default; subtract the mean of all motions, the plain FPCA) or
  ``subject`` (subtract each subject's mean over all its motions, both classes: a
  within-subject FPCA, so subject-specific offsets do not take the leading components).
* ``standardise``: ``false`` (default) or ``true``: weight each joint by 1 / its standard
  deviation^2 in the centred data (floored at ``standardise_floor``, default 0.1, times the
  median joint sd), so that large-amplitude joints (elbows, shoulders) do not dominate.
* ``joint_weights``: ``{joint name: weight > 0}``, other joints 1 (multiplies the
  standardisation).

Explained variance ratios are then of the (weighted, within-subject) variance the FPCA is
fitted on; ``report.json`` also gives the between-subject share of the total.

Outputs (``results/<name>/`` by default): ``scores.csv``, ``explained_variance.csv``,
``motions/<motion_id>/`` (trajectory.csv, coefficients.csv, report.json of every aligned and
smoothed input motion), ``synth_u<u>/`` (the synthesized motions, with simulation),
``scores_fpc1_fpc2.png``, ``scores_fpc1_fpc3.png`` (classes by colour, subjects by marker,
separability in the title), ``separability.png`` (LOO accuracy of the centring /
standardisation variants), ``joint_<joint>.png``, ``report.json`` and ``recording.rrd``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
import pandas as pd

from casretarget.base import progress
from casretarget.base.atomic import atomic_write_text, jsonable, tidy_after_kill
from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import ConfigError, DataError, unknown_name
from casretarget.base.trajectory import Trajectory
from casretarget.config.problem import Problem
from casretarget.fpca import cache as smoothing_cache
from casretarget.fpca.alignment import align_on_landmark, linear_time_normalise
from casretarget.fpca.analysis import (
    MultivariateFPCA,
    class_representatives,
    fisher_ratio,
    loo_refit_nearest_centroid_accuracy,
    nearest_centroid_loo_accuracy,
    silhouette,
    synthesize,
)
from casretarget.fpca.config import (
    CENTRINGS,
    FpcaConfig,
    fpca_config_from_dict,
    load_fpca_config,
    motion_problem,
)
from casretarget.io.motion_ops import split_repetitions
from casretarget.pipeline import (
    load_motion,
    prepare_input,
    smooth,
    within_tolerance,
    write_outputs,
)
from casretarget.robots.joint_map import MappedMotion
from casretarget.robots.model import Robot, load_robot

__all__ = [
    "FpcaConfig",
    "InputMotion",
    "fpca_config_from_dict",
    "load_fpca_config",
    "run_fpca",
    "subject_of",
]

RESULTS = Path("results")
PLOT_JOINTS = ("right_ankle_pitch_joint", "right_knee_joint")


@dataclass
class InputMotion:
    """One prepared (not yet aligned) motion of the FPCA set."""

    motion_id: str
    cls: str
    source_file: str
    repetition: int | None
    problem: Problem
    mapped: MappedMotion
    subject: str = ""


def _slug(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in s).strip("_")


def collect_motions(cfg: FpcaConfig, robot: Robot, log=print) -> list[InputMotion]:
    """Read, split and prepare every motion of every class (not aligned yet)."""
    motions: list[InputMotion] = []
    for cls, entries in cfg.classes.items():
        for i, e in enumerate(entries):
            if "synthetic" in e:
                src: dict = {"synthetic": dict(e["synthetic"])}
                mid = f"{cls}_synthetic{i + 1}"
                prob = motion_problem(cfg, f"{cfg.name}_{mid}", src, None)
                mapped, _ = prepare_input(prob, robot)
                desc = json.dumps(e["synthetic"], sort_keys=True)
                subj = e.get("subject", "synthetic")
                motions.append(InputMotion(mid, cls, f"synthetic:{desc}", None, prob, mapped, subj))
                continue
            spec = str(e["file"])
            src = {"file": spec}
            probe = motion_problem(cfg, "probe", src, None)
            n_reps = len(split_repetitions(load_motion(probe), signal=cfg.split_signal))
            reps = e.get("repetitions") or list(range(1, n_reps + 1))
            bad = [r for r in reps if r > n_reps]
            if bad:
                raise ConfigError(
                    f"{cfg.path}: classes.{cls}[{i}] asks for repetitions {bad} "
                    f"but {spec} has {n_reps} (valid: 1..{n_reps})"
                )
            if cfg.max_motions_per_file is not None:
                reps = reps[: cfg.max_motions_per_file]
            stem = _slug(spec.removeprefix("mocap:").rsplit(".", 1)[0].replace("/", "_"))
            for k in reps:
                mid = f"{cls}_{stem}_r{k}"
                prob = motion_problem(cfg, f"{cfg.name}_{mid}", src, k)
                mapped, _ = prepare_input(prob, robot)
                motions.append(InputMotion(mid, cls, spec, k, prob, mapped, subject_of(e)))
            log(f"  read {spec} ({cls}): {n_reps} repetitions, using {len(reps)}", flush=True)
    ids = [m.motion_id for m in motions]
    if len(set(ids)) != len(ids):
        dup = sorted({x for x in ids if ids.count(x) > 1})
        raise ConfigError(f"{cfg.path}: the same motion appears twice in classes: {dup}")
    if len(motions) < 3:
        raise DataError(f"{cfg.path}: FPCA needs at least 3 motions, got {len(motions)}")
    return motions


def subject_of(entry: dict) -> str:
    """Subject of a class entry: its ``subject`` or the folder its file is in."""
    if entry.get("subject"):
        return str(entry["subject"])
    if "synthetic" in entry:
        return "synthetic"
    spec = str(entry["file"]).removeprefix("mocap:").replace("\\", "/")
    parent = Path(spec).parent.name
    return parent or "default"


def _fill_nan(x: np.ndarray) -> np.ndarray:
    """Linear interpolation over NaNs per column (edges hold the nearest value)."""
    return pd.DataFrame(x).interpolate(limit_direction="both").fillna(0.0).to_numpy()


def align_motions(
    motions: list[InputMotion], cfg: FpcaConfig, dt: float
) -> tuple[np.ndarray, list[MappedMotion], dict]:
    """All motions on one common time grid; joints, weights and pelvis aligned alike."""
    nj = motions[0].mapped.joints.shape[1]
    blocks, has_pel = [], all(m.mapped.pelvis is not None for m in motions)
    has_quat = has_pel and all(m.mapped.pelvis_quat is not None for m in motions)
    for m in motions:
        mm = m.mapped
        missing = ~np.isfinite(mm.joints)
        w = np.where(missing, 0.0, mm.weights)
        parts = [_fill_nan(mm.joints), w]
        if has_pel and mm.pelvis is not None:
            parts.append(_fill_nan(mm.pelvis))
        if has_quat and mm.pelvis_quat is not None:
            parts.append(_fill_nan(mm.pelvis_quat))
        blocks.append(np.hstack(parts))
    times = [m.mapped.time for m in motions]
    al = cfg.alignment
    if al["method"] == "landmark":
        lms = []
        for m in motions:
            lm = m.mapped.landmark_time
            if lm is None:
                raise DataError(f"motion {m.motion_id}: no landmark (peak knee flexion) found")
            lms.append(float(lm))
        t, aligned, info = align_on_landmark(
            times, blocks, lms, dt, al.get("before_s"), al.get("after_s")
        )
        lm_common = info["landmark_common_s"]
    else:
        n = al.get("n_samples")
        if n is None:
            n = int(round(np.median([tt[-1] - tt[0] for tt in times]) / dt)) + 1
        t, aligned, info = cast(
            tuple[np.ndarray, list[np.ndarray], dict],
            linear_time_normalise(times, blocks, int(n), return_info=True),
        )
        lm_common = None
    out = []
    for m, a in zip(motions, aligned, strict=True):
        mm = m.mapped
        joints, weights = a[:, :nj], a[:, nj : 2 * nj]
        pel = a[:, 2 * nj : 2 * nj + 3] if has_pel else None
        quat = None
        if has_quat:
            quat = a[:, 2 * nj + 3 : 2 * nj + 7]
            quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        meta = {**mm.meta, "fpca_alignment": al["method"], "fpca_motion_id": m.motion_id}
        out.append(
            MappedMotion(
                t.copy(),
                list(mm.joint_names),
                joints,
                weights,
                mm.mapped.copy(),
                pel,
                quat,
                mm.source,
                lm_common,
                meta,
            )
        )
    return t, out, info


def _alignment_summary(info: dict, ids: list[str]) -> dict:
    """What the alignment did, per motion, for report.json."""
    s = {k: info[k] for k in ("method", "window_s", "duration_s") if k in info}
    if info["method"] == "landmark":
        s["description"] = (
            "every motion shifted in time so that its landmark (peak knee flexion of the "
            "split signal, after slow-down) is at the common time "
            f"{info['landmark_common_s']:.2f} s, then cut to the common window "
            "[landmark - before, landmark + after] (medians over the motions); samples "
            "outside a motion's own range hold its first / last posture (padded), samples "
            "beyond the window are cut away (trimmed); no time stretching"
        )
        s["landmark_common_s"] = info["landmark_common_s"]
        s["per_motion"] = {
            mid: {"landmark_s": lm, "padded_s": pad, "trimmed_s": trim}
            for mid, lm, pad, trim in zip(
                ids, info["landmarks_s"], info["padded_s"], info["trimmed_s"], strict=True
            )
        }
    else:
        s["description"] = (
            "every motion rescaled linearly in time to the median duration "
            "(speeds change by the ratio of durations)"
        )
        s["per_motion"] = {
            mid: {"duration_s": d, "time_scale": ts}
            for mid, d, ts in zip(ids, info["durations_s"], info["time_scale"], strict=True)
        }
    return s


def _atomic_csv(df: pd.DataFrame, path: Path) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    df.to_csv(tmp, index=False, float_format="%.9g")
    tmp.replace(path)


def _u_name(u: float) -> str:
    return f"u{u:g}"


def _adopt_source(adopt_dir: Path, motion_id: str) -> Path:
    """``DIR/motions/<id>`` if DIR is a results folder, else ``DIR/<id>``."""
    d = Path(adopt_dir)
    return d / "motions" / motion_id if (d / "motions").is_dir() else d / motion_id


@dataclass
class _SmoothedMotion:
    """One input motion after smoothing or from the cache (what :func:`smooth_inputs` logs)."""

    basis: UniformCubicBSpline
    coefficients: np.ndarray
    status: str
    success: bool
    iterations: int
    rmse: float
    max_violation: dict
    cache_state: str
    why: str


def _reuse(
    m: InputMotion,
    mm: MappedMotion,
    robot: Robot,
    d: Path,
    use_cache: bool,
    adopt_dir: Path | None,
) -> tuple[_SmoothedMotion | None, str, dict]:
    """The cached folder ``d`` if its key matches, else an adopted one; else None; with the
    reason and the motion's cache record (:func:`~casretarget.fpca.cache.cache_record`)."""
    record = smoothing_cache.cache_record(m.problem, robot, mm)
    hit, why = None, "--no-cache"
    if use_cache:
        hit, why = smoothing_cache.lookup(d, record, robot)
    if hit is None and use_cache and adopt_dir is not None:
        src = _adopt_source(adopt_dir, m.motion_id)
        hit, why_adopt = smoothing_cache.adopt(src, d, m.problem, robot, mm, record, mm.source)
        why = why_adopt if hit is not None else f"{why}; not adopted: {why_adopt}"
    if hit is None:
        return None, why, record
    rep, sol = hit.report, hit.report["solver"]
    if hit.code_changed:
        why += " (smoothing code changed since it was computed; --no-cache recomputes)"
    return (
        _SmoothedMotion(
            hit.basis,
            hit.coefficients,
            sol["status"],
            sol["success"],
            sol["iterations"],
            rep["tracking_rmse_rad"],
            rep["max_violation"],
            hit.status,
            why,
        ),
        why,
        record,
    )


def _compute(
    m: InputMotion, mm: MappedMotion, robot: Robot, d: Path, why: str, record: dict
) -> _SmoothedMotion:
    """Smooth one motion anew and write (then stamp with ``record``) its folder ``d``."""
    r = smooth(m.problem, mapped=mm, robot=robot)
    write_outputs(r, d, record=False, figures=False)
    smoothing_cache.stamp(d, record)
    if r.trajectory.coefficients is None:
        raise DataError(f"motion {m.motion_id}: the smoothing gave no B-spline coefficients")
    return _SmoothedMotion(
        r.spline,
        r.trajectory.coefficients,
        r.solve.status,
        r.solve.success,
        r.solve.iterations,
        r.tracking_rmse_rad,
        r.max_violation,
        "computed",
        why,
    )


def _compute_task(task: tuple) -> tuple[_SmoothedMotion, float]:
    """:func:`_compute` of a task ``(index, motion, mapped, folder, why, record)`` in a pool
    worker (the robot loaded there, once per worker); with its wall time [s]."""
    _, m, mm, d, why, record = task
    t0 = time.perf_counter()
    robot = load_robot(m.problem.robot)
    return _compute(m, mm, robot, d, why, record), time.perf_counter() - t0


def _motion_row(m: InputMotion, s: _SmoothedMotion) -> dict:
    within = all(within_tolerance(s.max_violation, m.problem.tolerances).values())
    return {
        "motion_id": m.motion_id,
        "class": m.cls,
        "subject": m.subject,
        "source_file": m.source_file,
        "repetition": m.repetition,
        "solver_status": s.status,
        "solver_success": s.success,
        "tracking_rmse_rad": s.rmse,
        "within_tolerance": within,
        "cache": s.cache_state,
        "cache_reason": s.why,
    }


def smooth_inputs(
    motions: list[InputMotion],
    aligned: list[MappedMotion],
    robot: Robot,
    out: Path,
    use_cache: bool = True,
    adopt_dir: Path | None = None,
    log=print,
    jobs: int = 1,
) -> tuple[np.ndarray, UniformCubicBSpline, list[dict]]:
    """Constrained-smooth every aligned motion (or reuse its cached folder).

    Args:
        jobs: Worker processes for the motions to smooth anew
            (:func:`casretarget.base.pool.run_pool`); 1: in this process. Measured on the
            shipped FPCA problem (20 motions, 2 cores): see ``results/bench/speed.md``.

    Returns:
        ``(coefficients (N, N_B, N_J), basis, rows)`` with one report row per motion
        (``cache``: ``hit`` / ``adopted`` / ``computed`` and the reason).
    """
    n = len(motions)
    done: dict[int, _SmoothedMotion] = {}
    todo: list[tuple[int, str, dict]] = []
    with progress.stage("smooth the motions", total=n):

        def finish(i: int, s: _SmoothedMotion, dt: float) -> None:
            done[i] = s
            m = motions[i]
            within = _motion_row(m, s)["within_tolerance"]
            note = "" if s.why == s.cache_state else f" ({s.why})"
            log(
                f"  [{i + 1}/{n}] {m.motion_id}: {s.cache_state}{note}, {s.status}, "
                f"{s.iterations} it, {dt:.1f} s, rmse {s.rmse:.4f} rad, within tol {within}",
                flush=True,
            )
            progress.advance(m.motion_id)

        for i, (m, mm) in enumerate(zip(motions, aligned, strict=True)):
            t0 = time.perf_counter()
            d = out / "motions" / m.motion_id
            hit, why, record = _reuse(m, mm, robot, d, use_cache, adopt_dir)
            if hit is not None:
                finish(i, hit, time.perf_counter() - t0)
            else:
                todo.append((i, why, record))
        _smooth_todo(motions, aligned, robot, out, todo, jobs, finish)
    coefs, rows, basis = [], [], done[0].basis  # collect_motions guarantees >= 3 motions
    for i, m in enumerate(motions):
        s = done[i]
        if s.basis.to_dict() != basis.to_dict():
            raise DataError(
                f"motion {m.motion_id}: basis {s.basis.to_dict()} differs from {basis.to_dict()}"
            )
        coefs.append(s.coefficients)
        rows.append(_motion_row(m, s))
    return np.stack(coefs), basis, rows


def _smooth_todo(motions, aligned, robot: Robot, out: Path, todo, jobs: int, finish) -> None:
    """Smooth the motions ``todo`` (``(index, why, record)``) here or in a process pool."""
    tasks = [(i, motions[i], aligned[i], out / "motions" / motions[i].motion_id, why, record)
             for i, why, record in todo]  # fmt: skip
    if jobs <= 1 or len(tasks) <= 1:
        for i, m, mm, d, why, record in tasks:
            t0 = time.perf_counter()
            finish(i, _compute(m, mm, robot, d, why, record), time.perf_counter() - t0)
        return
    from casretarget.base.pool import run_pool

    try:
        run_pool(_compute_task, tasks, min(jobs, len(tasks)), lambda t, res: finish(t[0], *res))
    except BaseException:  # killed workers may leave temporary folders behind
        for t in tasks:
            tidy_after_kill(t[3])
        raise


def _fpca_params(cfg: FpcaConfig, robot: Robot, centring: str, standardise: bool) -> dict:
    jw = None
    if cfg.joint_weights:
        jw = np.ones(robot.n_joints)
        for name, w in cfg.joint_weights.items():
            if name not in robot.joint_names:
                raise ConfigError(
                    unknown_name("joint", name, robot.joint_names, f"{cfg.path}: joint_weights")
                )
            jw[robot.joint_names.index(name)] = w
    return {
        "centring": "group" if centring == "subject" else "grand",
        "standardise": standardise,
        "standardise_floor": cfg.standardise_floor,
        "joint_weights": jw,
    }


def separability(
    c: np.ndarray,
    basis: UniformCubicBSpline,
    labels: list[str],
    subjects: list[str],
    params: dict,
    fpca: MultivariateFPCA | None = None,
) -> dict:
    """Separability figures of one FPCA variant (2 and 3 FPCs, and 1 for the LOO)."""
    fpca = fpca or MultivariateFPCA(None, **params).fit(c, basis, groups=subjects)
    k_all = fpca.n_components_
    cum = np.cumsum(fpca.explained_variance_ratio_)
    strict = loo_refit_nearest_centroid_accuracy(
        c, basis, labels, (1, 2, 3), groups=subjects, **params
    )
    out = {
        "explained_variance_ratio_2": float(cum[1]) if k_all >= 2 else None,
        "explained_variance_ratio_3": float(cum[2]) if k_all >= 3 else None,
    }
    for k in (1, 2, 3):
        ok = k <= k_all
        out[f"loo_nearest_centroid_accuracy_{k}"] = (
            nearest_centroid_loo_accuracy(fpca.scores_, labels, k) if ok else None
        )
        out[f"loo_strict_nearest_centroid_accuracy_{k}"] = strict[k]
    for k in (2, 3):
        ok = k <= k_all and len(set(labels)) >= 2
        out[f"silhouette_{k}"] = silhouette(fpca.scores_, labels, k) if ok else None
        out[f"fisher_ratio_{k}"] = fisher_ratio(fpca.scores_, labels, k) if ok else None
    return out


def _between_subject_share(c, basis, subjects, weights) -> float | None:
    """Fraction of the total (weighted) sum of squares that is between subject means."""
    g = basis.gram()
    d_all = c - c.mean(axis=0)
    sub = np.array(subjects)
    d_in = c.copy()
    for s in dict.fromkeys(subjects):
        d_in[sub == s] -= c[sub == s].mean(axis=0)
    ss = lambda d: float(np.einsum("naj,ab,nbj,j->", d, g, d, weights))  # noqa: E731
    tot = ss(d_all)
    return 1.0 - ss(d_in) / tot if tot > 0 else None


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.2f}"


def _variant_name(centring: str, standardise: bool) -> str:
    return f"{centring}-centred" + (", standardised" if standardise else "")


@dataclass
class InputSet:
    """Stage 1 (collect): the prepared motions and their labels.

    Attributes:
        motions: Every repetition of every class entry, prepared like ``casretarget run``.
        dt: Sample time of the prepared motions [s].
    """

    motions: list[InputMotion]
    dt: float

    @property
    def ids(self) -> list[str]:
        """Motion ids (folder names under ``motions/``)."""
        return [m.motion_id for m in self.motions]

    @property
    def labels(self) -> list[str]:
        """Class of every motion."""
        return [m.cls for m in self.motions]

    @property
    def subjects(self) -> list[str]:
        """Subject of every motion."""
        return [m.subject for m in self.motions]


@dataclass
class AlignedSet:
    """Stage 2 (align): all motions on one common time grid.

    Attributes:
        t: Common time grid [s].
        motions: The aligned motions (same order as :class:`InputSet`).
        info: What the alignment did (:func:`align_on_landmark` / ``linear_time_normalise``).
    """

    t: np.ndarray
    motions: list[MappedMotion]
    info: dict


@dataclass
class SmoothedSet:
    """Stage 3 (smooth inputs): the constrained-smoothed inputs in one basis.

    Attributes:
        coefficients: (N, N_B, N_J) B-spline coefficients [rad].
        basis: The common basis.
        rows: One ``report.json`` row per motion (solver, tolerance, cache state).
    """

    coefficients: np.ndarray
    basis: UniformCubicBSpline
    rows: list[dict]


@dataclass
class FpcaSpace:
    """Stage 4 (fit the space): the FPCA of the smoothed inputs.

    Attributes:
        fpca: The fitted :class:`MultivariateFPCA`.
        params: Its options (centring, standardisation, joint weights).
        scores: ``scores.csv`` (motion id, class, source, repetition, subject, fpc1 ...).
        explained: ``explained_variance.csv``.
    """

    fpca: MultivariateFPCA
    params: dict
    scores: pd.DataFrame
    explained: pd.DataFrame

    @property
    def n_components(self) -> int:
        """Number of components of the fit."""
        return int(self.fpca.scores_.shape[1])

    @property
    def cumulative(self) -> np.ndarray:
        """Cumulative explained-variance ratio per component count."""
        return np.cumsum(self.fpca.explained_variance_ratio_)


@dataclass
class SeparabilityResult:
    """Stage 5 (separability): how well the FPC scores separate the classes.

    Attributes:
        chosen: :func:`separability` of the chosen FPCA options.
        comparison: One row per centring x standardisation variant.
        per_subject: ``{subject: {class: motion count}}``.
        balanced: Every subject gives equally many motions to each class.
        notes: Caveats of subject centring for this set.
    """

    chosen: dict
    comparison: list[dict]
    per_subject: dict[str, dict[str, int]]
    balanced: bool
    notes: list[str]


@dataclass
class SynthesisResult:
    """Stage 6 (synthesise): blends of the class representatives, re-smoothed (and simulated).

    Attributes:
        n_components: Components used for the synthesis.
        representatives: Mean score vector per class.
        points: Score vector of every synthesized motion (``u<u>`` -> (K,)).
        reports: One ``report.json`` row per synthesized motion.
        curves: Re-smoothed trajectory of every synthesized motion.
        ok: Every synthesized motion is within tolerance and did not fall.
    """

    n_components: int
    representatives: dict[str, np.ndarray]
    points: dict[str, np.ndarray]
    reports: list[dict]
    curves: dict[str, Trajectory]
    ok: bool


def run_fpca(
    problem_path: str | Path,
    out: str | Path | None = None,
    record: bool = True,
    simulate: bool = True,
    log=print,
    use_cache: bool = True,
    adopt_motions: str | Path | None = None,
    jobs: int = 1,
) -> dict:
    """Run the FPCA experiment of an FPCA problem file and write its outputs.

    Stages, each returning a dataclass: :func:`collect_inputs` -> :func:`align_inputs` ->
    :func:`smooth_input_set` -> :func:`fit_space` -> :func:`class_separability` ->
    :func:`synthesise` -> :func:`write_figures` / :func:`write_recording` /
    :func:`build_report`.

    Args:
        problem_path: FPCA problem YAML (module docstring).
        out: Output folder (default ``results/<name>``).
        record: Write ``recording.rrd``.
        simulate: Simulate the synthesized motions in MuJoCo.
        log: Progress printer (one line per motion).
        use_cache: Reuse ``out/motions/<id>/`` folders whose cache key matches
            (:mod:`casretarget.fpca.cache`); False smooths every motion again.
        adopt_motions: Folder of motion folders written before the cache existed (a results
            folder with ``motions/``, or the ``motions`` folder itself): each one that passes
            :func:`~casretarget.fpca.cache.adopt`'s checks is reused and stamped.
        jobs: Worker processes smoothing the input motions (1: in this process).

    Returns:
        The ``report.json`` content, with ``summary`` and ``ok``.
    """
    t_start = time.perf_counter()
    cfg = load_fpca_config(problem_path)
    out = Path(out) if out else RESULTS / cfg.name
    robot = load_robot(cfg.robot)
    params = _fpca_params(cfg, robot, cfg.centring, cfg.standardise)
    log(f"{cfg.name}: robot {robot.name}, classes {list(cfg.classes)}", flush=True)
    inputs = collect_inputs(cfg, robot, log)
    aligned = align_inputs(inputs, cfg, log)
    adopt_dir = Path(adopt_motions) if adopt_motions else None
    smoothed = smooth_input_set(inputs, aligned, robot, out, use_cache, adopt_dir, log, jobs)
    space = fit_space(inputs, smoothed, params)
    write_space(space, out)
    sep = class_separability(cfg, robot, inputs, smoothed, space)
    _log_separability(cfg, space, sep, log)
    synth = synthesise(
        cfg, robot, inputs, aligned, smoothed, space, out, record, simulate, log, jobs
    )
    write_figures(cfg, robot, aligned.t, smoothed.basis, space, sep, synth, out)
    if record:
        write_recording(cfg, robot, aligned.t, smoothed.basis, space, synth, out)
    cache = {"enabled": use_cache, "adopt_from": str(adopt_motions) if adopt_motions else None}
    report = build_report(cfg, robot, inputs, aligned, smoothed, space, sep, synth, cache)
    report["elapsed_s"] = time.perf_counter() - t_start
    report["jobs"] = jobs
    report["summary"] = build_summary(cfg, inputs, aligned, smoothed, space, sep, synth, out)
    report["summary"]["elapsed_s"] = round(report["elapsed_s"], 1)
    report["ok"] = synth.ok
    atomic_write_text(out / "report.json", json.dumps(jsonable(report), indent=2))
    log(f"  wrote {out} in {report['elapsed_s']:.0f} s", flush=True)
    return report


def collect_inputs(cfg: FpcaConfig, robot: Robot, log=print) -> InputSet:
    """Stage 1: read, split and prepare every motion (:func:`collect_motions`)."""
    motions = collect_motions(cfg, robot, log)
    return InputSet(motions, motions[0].problem.dt)


def align_inputs(inputs: InputSet, cfg: FpcaConfig, log=print) -> AlignedSet:
    """Stage 2: all motions on one common time grid (:func:`align_motions`)."""
    t, aligned, info = align_motions(inputs.motions, cfg, inputs.dt)
    log(
        f"  aligned {len(inputs.motions)} motions ({info['method']}): {len(t)} samples, "
        f"{t[-1] - t[0]:.2f} s",
        flush=True,
    )
    return AlignedSet(t, aligned, info)


def smooth_input_set(
    inputs: InputSet,
    aligned: AlignedSet,
    robot: Robot,
    out: Path,
    use_cache: bool = True,
    adopt_dir: Path | None = None,
    log=print,
    jobs: int = 1,
) -> SmoothedSet:
    """Stage 3: constrained smoothing of every aligned motion, same basis (or the cache)."""
    c, basis, rows = smooth_inputs(
        inputs.motions, aligned.motions, robot, out, use_cache, adopt_dir, log, jobs
    )
    return SmoothedSet(c, basis, rows)


def fit_space(inputs: InputSet, smoothed: SmoothedSet, params: dict) -> FpcaSpace:
    """Stage 4: fit the FPCA on the stacked coefficients; the scores and variance tables."""
    fpca = MultivariateFPCA(None, **params).fit(
        smoothed.coefficients, smoothed.basis, groups=inputs.subjects
    )
    scores = fpca.scores_
    motions = inputs.motions
    scores_df = pd.DataFrame(
        {
            "motion_id": inputs.ids,
            "class": inputs.labels,
            "source_file": [m.source_file for m in motions],
            "repetition": [m.repetition if m.repetition is not None else "" for m in motions],
            "subject": inputs.subjects,
        }
    )
    for k in range(scores.shape[1]):
        scores_df[f"fpc{k + 1}"] = scores[:, k]
    ratio = fpca.explained_variance_ratio_
    ev_df = pd.DataFrame(
        {
            "component": np.arange(1, scores.shape[1] + 1),
            "explained_variance": fpca.explained_variance_,
            "ratio": ratio,
            "cumulative": np.cumsum(ratio),
        }
    )
    return FpcaSpace(fpca, params, scores_df, ev_df)


def write_space(space: FpcaSpace, out: Path) -> None:
    """``scores.csv`` and ``explained_variance.csv`` (written as soon as the fit is done)."""
    out.mkdir(parents=True, exist_ok=True)
    _atomic_csv(space.scores, out / "scores.csv")
    _atomic_csv(space.explained, out / "explained_variance.csv")


def class_separability(
    cfg: FpcaConfig, robot: Robot, inputs: InputSet, smoothed: SmoothedSet, space: FpcaSpace
) -> SeparabilityResult:
    """Stage 5: separability of the chosen variant and of the alternatives; subject balance."""
    c, basis = smoothed.coefficients, smoothed.basis
    labels, subjects = inputs.labels, inputs.subjects
    sep = separability(c, basis, labels, subjects, space.params, space.fpca)
    comparison = []
    for cen in CENTRINGS:
        for std in (False, True):
            row = {"variant": _variant_name(cen, std), "centring": cen, "standardise": std}
            try:
                p = _fpca_params(cfg, robot, cen, std)
                same = (cen, std) == (cfg.centring, cfg.standardise)
                row.update(sep if same else separability(c, basis, labels, subjects, p))
            except ConfigError as exc:
                row["error"] = str(exc)
            comparison.append(row)
    per_subject = {
        s: {
            cls: sum(1 for x, y in zip(subjects, labels, strict=True) if x == s and y == cls)
            for cls in cfg.classes
        }
        for s in dict.fromkeys(subjects)
    }
    balanced = len({tuple(v.values()) for v in per_subject.values()}) == 1
    return SeparabilityResult(
        sep, comparison, per_subject, balanced, _centring_notes(cfg, per_subject)
    )


def _centring_notes(cfg: FpcaConfig, per_subject: dict[str, dict[str, int]]) -> list[str]:
    """Caveats of subject centring: one-class subjects, a single subject."""
    notes: list[str] = []
    if cfg.centring != "subject":
        return notes
    for s, v in per_subject.items():
        if sum(1 for n in v.values() if n > 0) < 2:
            notes.append(
                f"subject {s} has motions of only one class: its mean carries that class, "
                "so subject centring removes part of the class difference"
            )
    if len(per_subject) == 1:
        notes.append("only one subject: subject centring equals grand centring")
    return notes


def _log_separability(cfg: FpcaConfig, space: FpcaSpace, sep: SeparabilityResult, log) -> None:
    ratio, s = space.fpca.explained_variance_ratio_, sep.chosen
    log(
        f"  FPCA ({_variant_name(cfg.centring, cfg.standardise)}): {space.n_components} "
        f"components, ratios {np.round(ratio[:5], 4).tolist()}; LOO nearest-centroid accuracy "
        f"2/3 FPCs {s['loo_nearest_centroid_accuracy_2']}/{s['loo_nearest_centroid_accuracy_3']}"
        f" (strict {s['loo_strict_nearest_centroid_accuracy_2']}/"
        f"{s['loo_strict_nearest_centroid_accuracy_3']})",
        flush=True,
    )
    for row in sep.comparison:
        log(
            f"    {row['variant']:30s} ev2 {row.get('explained_variance_ratio_2')} "
            f"LOO2 {row.get('loo_nearest_centroid_accuracy_2')} "
            f"LOO3 {row.get('loo_nearest_centroid_accuracy_3')} "
            f"strict2 {row.get('loo_strict_nearest_centroid_accuracy_2')} "
            f"strict3 {row.get('loo_strict_nearest_centroid_accuracy_3')}",
            flush=True,
        )


def synthesise(
    cfg: FpcaConfig,
    robot: Robot,
    inputs: InputSet,
    aligned: AlignedSet,
    smoothed: SmoothedSet,
    space: FpcaSpace,
    out: Path,
    record: bool,
    simulate: bool,
    log=print,
    jobs: int = 1,
) -> SynthesisResult:
    """Stage 6: blend the class representatives for each ``u``, re-smooth, simulate (in
    ``jobs`` worker processes when there are several)."""
    fpca, k_all = space.fpca, space.n_components
    reps_scores = {str(c): v for c, v in class_representatives(fpca.scores_, inputs.labels).items()}
    m_syn = min(cfg.n_components or fpca.components_for(cfg.variance), k_all)
    log(f"  synthesis with {m_syn} components", flush=True)
    weights = _synthesis_weights(robot, inputs, aligned)
    a, b = cfg.pair
    res = SynthesisResult(m_syn, reps_scores, {}, [], {}, True)
    tasks = []
    for u in cfg.u:
        name = _u_name(u)
        coef_hat = synthesize(fpca, reps_scores[a], reps_scores[b], u, m_syn)
        f_hat = np.zeros(k_all)
        f_hat[:m_syn] = (u * reps_scores[a] + (1 - u) * reps_scores[b])[:m_syn]
        res.points[name] = f_hat
        q_hat = smoothed.basis.evaluate(coef_hat, aligned.t)
        mm = _synthesized_motion(cfg, robot, aligned, q_hat, weights, u, m_syn)
        prob = motion_problem(cfg, f"{cfg.name}_synth_{name}", {"file": mm.source}, None)
        tasks.append(_SynthesisTask(cfg, prob, mm, name, u, m_syn, f_hat, out, record, simulate))
    done: dict[str, tuple[dict, Trajectory, float]] = {}

    def finish(task: _SynthesisTask, result: tuple[dict, Trajectory, float]) -> None:
        done[task.name] = result
        row, dt = result[0], result[2]
        sim = row["simulation"]
        log(
            f"  synth {task.name}: {row['solver']['status']}, {dt:.1f} s, within tol "
            f"{row['all_within_tolerance']}"
            + (
                f", fell {bool(sim['fell'])}, slip {sim['max_foot_slip_m']:.4f} m, "
                f"min CoP margin {sim['min_cop_margin_m']}"
                if sim
                else ""
            ),
            flush=True,
        )

    if jobs <= 1 or len(tasks) <= 1:
        for t in tasks:
            finish(t, _synthesis_task(t, robot))
    else:
        from casretarget.base.pool import run_pool

        try:
            run_pool(_synthesis_task, tasks, min(jobs, len(tasks)), finish)
        except BaseException:  # killed workers may leave temporary folders behind
            for t in tasks:
                tidy_after_kill(out / f"synth_{t.name}")
            raise
    for t in tasks:  # in the order of cfg.u
        row, traj, _ = done[t.name]
        res.ok = res.ok and row["ok"]
        res.curves[t.name] = traj
        res.reports.append(row)
    return res


@dataclass
class _SynthesisTask:
    """One synthesized motion to re-smooth, simulate and write (picklable: a pool task)."""

    cfg: FpcaConfig
    prob: Problem
    mapped: MappedMotion
    name: str
    u: float
    m_syn: int
    f_hat: np.ndarray
    out: Path
    record: bool
    simulate: bool


def _synthesis_task(
    t: _SynthesisTask, robot: Robot | None = None
) -> tuple[dict, Trajectory, float]:
    """Re-smooth (and simulate) one synthesized motion and write its folder; returns its
    report row, trajectory and wall time [s] (the robot loaded here in a pool worker)."""
    t0 = time.perf_counter()
    robot = robot or load_robot(t.prob.robot)
    r = smooth(t.prob, mapped=t.mapped, robot=robot)
    if t.simulate:
        from casretarget.check.simulate import simulate as simulate_fn

        r.simulation = simulate_fn(robot, r.trajectory, hold_s=t.prob.simulation["hold_s"])
    write_outputs(r, t.out / f"synth_{t.name}", record=t.record, figures=t.record)
    row = _synthesis_row(t.cfg, r, t.prob, t.name, t.u, t.m_syn, t.f_hat)
    return row, r.trajectory, time.perf_counter() - t0


def _synthesis_weights(robot: Robot, inputs: InputSet, aligned: AlignedSet) -> np.ndarray:
    """Tracking weights of a synthesized motion: 1 for mapped joints, else the median held
    weight of the inputs, times the problem's tracking weights (n_samples, N_J)."""
    mapped_mask = aligned.motions[0].mapped
    w_all = np.stack([mm.weights for mm in aligned.motions])
    held_w = np.median(w_all.reshape(-1, w_all.shape[-1]), axis=0)
    syn_weights = np.where(mapped_mask, 1.0, held_w)[None, :].repeat(len(aligned.t), axis=0)
    for jn, w in inputs.motions[0].problem.tracking_weights.items():
        syn_weights[:, robot.joint_index(jn)] *= float(w)
    return syn_weights


def _synthesized_motion(
    cfg: FpcaConfig,
    robot: Robot,
    aligned: AlignedSet,
    q_hat: np.ndarray,
    weights: np.ndarray,
    u: float,
    m_syn: int,
) -> MappedMotion:
    """The synthesized joint curves as a measured input in robot frame."""
    a, b = cfg.pair
    first = aligned.motions[0]
    return MappedMotion(
        aligned.t.copy(),
        list(robot.joint_names),
        q_hat,
        weights.copy(),
        first.mapped.copy(),
        None,
        None,
        f"fpca:{cfg.name}:u={u:g}*{a}+(1-u)*{b}",
        first.landmark_time,
        {
            "synthetic": True,
            "frame": "robot",
            "description": (
                f"FPCA synthesis f = {u:g} f_{a} + {1 - u:g} f_{b} with "
                f"{m_syn} components, reconstructed in the common basis as the grand "
                f"mean + sum f_k xi_k ({_variant_name(cfg.centring, cfg.standardise)})"
            ),
            "fpca_u": u,
            "fpca_n_components": m_syn,
        },
    )


def _synthesis_row(cfg: FpcaConfig, r, prob: Problem, name, u, m_syn, f_hat) -> dict:
    """The ``report.json`` entry of one synthesized motion."""
    a, b = cfg.pair
    wt = within_tolerance(r.max_violation, prob.tolerances)
    sim = r.simulation.metrics if r.simulation is not None else None
    fell = bool(sim["fell"]) if sim is not None else None
    return {
        "name": name,
        "u": u,
        "formula": f"f = {u:g} * f_{a} + {1 - u:g} * f_{b}",
        "n_components": m_syn,
        "scores": f_hat[:m_syn].tolist(),
        "solver": {
            "status": r.solve.status,
            "success": r.solve.success,
            "iterations": r.solve.iterations,
        },
        "tracking_rmse_rad": r.tracking_rmse_rad,
        "max_violation": r.max_violation,
        "within_tolerance": wt,
        "all_within_tolerance": all(wt.values()),
        "simulation": sim,
        "ok": all(wt.values()) and not fell,
        "dir": f"synth_{name}",
    }


def write_figures(
    cfg: FpcaConfig,
    robot: Robot,
    t: np.ndarray,
    basis: UniformCubicBSpline,
    space: FpcaSpace,
    sep: SeparabilityResult,
    synth: SynthesisResult,
    out: Path,
) -> None:
    """Score planes (FPC 1-2, 1-3), the separability bars, representative joint curves."""
    from casretarget.output.figures import plot_fpca_joint, plot_fpca_scores, plot_fpca_separability

    variant = _variant_name(cfg.centring, cfg.standardise)
    cum, s = space.cumulative, sep.chosen
    for dims, k in (((1, 2), 2), ((1, 3), 3)):
        if space.n_components < k:
            continue
        title = (
            f"{variant} FPCA; {k} FPCs explain {cum[k - 1]:.1%}\n"
            f"LOO nearest-centroid accuracy ({k} FPCs) "
            f"{_fmt(s[f'loo_nearest_centroid_accuracy_{k}'])}, strict "
            f"{_fmt(s[f'loo_strict_nearest_centroid_accuracy_{k}'])}; silhouette "
            f"{_fmt(s[f'silhouette_{k}'])}"
        )
        plot_fpca_scores(
            out / f"scores_fpc{dims[0]}_fpc{dims[1]}.png",
            space.scores,
            synth.representatives,
            synth.points,
            dims,
            title=title,
        )
    plot_fpca_separability(out / "separability.png", sep.comparison, chosen=variant)
    rep_coefs = {
        cls: space.fpca.inverse_transform(v, synth.n_components)
        for cls, v in synth.representatives.items()
    }
    for jn in PLOT_JOINTS:
        if jn not in robot.joint_names:
            continue
        j = robot.joint_names.index(jn)
        curves = {
            f"{cls} (representative)": basis.evaluate(cc, t)[:, j]
            for cls, cc in rep_coefs.items()
            if cls in cfg.pair
        }
        for name, tr in synth.curves.items():
            curves[f"{name} re-smoothed"] = tr.joints[:, j]
        plot_fpca_joint(out / f"joint_{jn.removesuffix('_joint')}.png", t, curves, jn)


def write_recording(
    cfg: FpcaConfig,
    robot: Robot,
    t: np.ndarray,
    basis: UniformCubicBSpline,
    space: FpcaSpace,
    synth: SynthesisResult,
    out: Path,
) -> None:
    """``recording.rrd``: scores, representatives, synthesized points, mean and FPC curves."""
    from casretarget.output.recording import record_fpca

    fpca = space.fpca
    tt = np.linspace(t[0], t[-1], len(t))
    comp_curves, mean_curves = {}, {}
    jsel = [
        jn
        for jn in (*PLOT_JOINTS, "right_hip_pitch_joint", "left_knee_joint")
        if jn in robot.joint_names
    ]
    for jn in jsel:
        j = robot.joint_names.index(jn)
        comp_curves[jn] = (
            tt,
            np.stack(
                [
                    basis.evaluate(fpca.components_[k], tt)[:, j]
                    for k in range(min(space.n_components, 5))
                ]
            ),
        )
        mean_curves[jn] = (tt, basis.evaluate(fpca.mean_, tt)[:, j])
    a, b = cfg.pair
    record_fpca(
        out / "recording.rrd",
        scores=space.scores,
        representatives=synth.representatives,
        synthesized=synth.points,
        components_curves=comp_curves,
        mean_curves=mean_curves,
        motion_recordings={},
        description=f"{cfg.description}\n\n{_variant_name(cfg.centring, cfg.standardise)} "
        f"FPCA; synthesis f = u f_{a} + (1 - u) f_{b}",
    )


def _cache_counts(rows: list[dict]) -> dict[str, int]:
    return {s: sum(1 for r in rows if r["cache"] == s) for s in ("hit", "adopted", "computed")}


def _ev(space: FpcaSpace, k: int) -> float | None:
    """Cumulative explained-variance ratio of the first ``k`` components (None if fewer)."""
    return float(space.cumulative[k - 1]) if space.n_components >= k else None


def _fpca_setup(
    cfg: FpcaConfig, robot: Robot, inputs: InputSet, smoothed: SmoothedSet, space, sep
) -> dict:
    """The ``fpca_setup`` entry of ``report.json``: options, their meaning, subject balance."""
    fpca = space.fpca
    c, basis, subjects = smoothed.coefficients, smoothed.basis, inputs.subjects
    return {
        "variant": _variant_name(cfg.centring, cfg.standardise),
        "centring": cfg.centring,
        "standardise": cfg.standardise,
        "standardise_floor": cfg.standardise_floor if cfg.standardise else None,
        "joint_weights": cfg.joint_weights,
        "description": _fpca_description(cfg, len(sep.per_subject)),
        "explained_variance_of": (
            "the "
            + ("weighted " if cfg.standardise or cfg.joint_weights else "")
            + ("within-subject " if cfg.centring == "subject" else "")
            + "variance the FPCA is fitted on"
        ),
        "between_subject_share_of_variance": {
            "unweighted": _between_subject_share(c, basis, subjects, np.ones(robot.n_joints)),
            "fpca_weights": _between_subject_share(c, basis, subjects, fpca.joint_weights_),
        },
        "subjects": sep.per_subject,
        "balanced": sep.balanced,
        "notes": sep.notes,
        "joint_sd_rad": dict(zip(robot.joint_names, fpca.joint_sd_.tolist(), strict=True)),
        "joint_weights_used": dict(
            zip(robot.joint_names, fpca.joint_weights_.tolist(), strict=True)
        ),
    }


def _fpca_description(cfg: FpcaConfig, n_subjects: int) -> str:
    """What the FPCA is fitted on, in words."""
    return (
        (
            "each motion minus the mean function of its subject (over all that subject's "
            "motions, both classes); FPCA of these within-subject deviations (pooled "
            f"covariance, N - {n_subjects} degrees of freedom)"
            if cfg.centring == "subject"
            else "each motion minus the grand mean function (all motions)"
        )
        + (
            "; every joint weighted by 1 / sd_j^2 in the inner product, sd_j = RMS over "
            "time of its standard deviation in the centred data, floored at "
            f"{cfg.standardise_floor:g} x the median sd"
            if cfg.standardise
            else ""
        )
        + (f"; joint weights {cfg.joint_weights}" if cfg.joint_weights else "")
    )


SEPARABILITY_NOTE = (
    "loo_nearest_centroid_accuracy_k: leave-one-out nearest class centroid in "
    "the first k FPC scores of the FPCA fitted on all motions (the held-out motion "
    "is part of the FPCA and of its subject's mean); loo_strict_*: the FPCA, the "
    "subject means and the standardisation are refitted without the held-out "
    "motion, which is then projected (centred on its subject's mean over that "
    "subject's other motions); silhouette_k (1 = tight separate classes, 0 = "
    "overlap) and fisher_ratio_k = trace(S_between) / trace(S_within) in the first "
    "k scores"
)


def _separability_entry(sep: SeparabilityResult) -> dict:
    """The ``separability`` entry of ``report.json``."""
    s = sep.chosen
    return {
        **s,
        "loo_nearest_centroid_accuracy": {
            str(k): s[f"loo_nearest_centroid_accuracy_{k}"] for k in (1, 2, 3)
        },
        "loo_strict_nearest_centroid_accuracy": {
            str(k): s[f"loo_strict_nearest_centroid_accuracy_{k}"] for k in (1, 2, 3)
        },
        "note": SEPARABILITY_NOTE,
        "comparison": sep.comparison,
    }


def _synthesis_entry(cfg: FpcaConfig, sep: SeparabilityResult, synth: SynthesisResult) -> dict:
    """The ``synthesis`` entry of ``report.json``."""
    reconstruction = "coefficients = grand mean (all motions) + sum_{k <= m} f_k xi_k"
    if cfg.centring == "subject":
        reconstruction += (
            "; the scores are within-subject deviations, so a synthesized motion is "
            "the blended within-subject class deviation added to the grand mean (an "
            "average subject)"
            + (
                "; with every subject giving equally many motions to each class, "
                "u = 1 / 0 with all components are exactly the class means"
                if sep.balanced
                else "; the subjects are unbalanced across classes, so u = 1 / 0 "
                "differ from the class means by the class-weighted subject offsets"
            )
        )
    return {
        "pair": list(cfg.pair),
        "formula": f"f = u f_a + (1 - u) f_b, u = 1 is {cfg.pair[0]}",
        "reconstruction": reconstruction,
        "variance": cfg.variance,
        "n_components": synth.n_components,
        "motions": synth.reports,
    }


def build_report(
    cfg: FpcaConfig,
    robot: Robot,
    inputs: InputSet,
    aligned: AlignedSet,
    smoothed: SmoothedSet,
    space: FpcaSpace,
    sep: SeparabilityResult,
    synth: SynthesisResult,
    cache: dict,
) -> dict:
    """Stage 7: the ``report.json`` content (without ``elapsed_s``, ``summary``, ``ok``).

    Args:
        cache: ``{"enabled": ..., "adopt_from": ...}`` of the cache options.
    """
    rows, basis = smoothed.rows, smoothed.basis
    return {
        "problem": cfg.name,
        "description": cfg.description,
        "robot": robot.name,
        "problem_file": str(cfg.path),
        "n_motions": len(inputs.motions),
        "classes": {cls: inputs.labels.count(cls) for cls in cfg.classes},
        "motions": rows,
        "cache": {
            **cache,
            **_cache_counts(rows),
            "code_changed": [
                r["motion_id"] for r in rows if "smoothing code changed" in r["cache_reason"]
            ],
        },
        "dt_s": inputs.dt,
        "n_basis": basis.n_basis,
        "basis": basis.to_dict(),
        "slowdown": cfg.slowdown,
        "alignment": _alignment_summary(aligned.info, inputs.ids),
        "fpca_setup": _fpca_setup(cfg, robot, inputs, smoothed, space, sep),
        "fpca": space.fpca.to_dict(),
        "explained_variance_ratio_2": _ev(space, 2),
        "explained_variance_ratio_3": _ev(space, 3),
        "separability": _separability_entry(sep),
        "representatives": {cls: v.tolist() for cls, v in synth.representatives.items()},
        "synthesis": _synthesis_entry(cfg, sep, synth),
    }


def _synthesized_summary(s: dict) -> dict:
    """One synthesized motion in the summary: tolerance, worst violations, simulation."""
    mv, sim = s["max_violation"], s["simulation"]
    return {
        "within_tolerance": s["all_within_tolerance"],
        "foot_slip_m": mv["foot_slip_m"],
        "foot_height_m": mv["foot_height_m"],
        "foot_tilt_rad": mv["foot_tilt_rad"],
        "com_outside_support_m": mv["com_outside_support_m"],
        **(
            {
                "sim_fell": sim["fell"],
                "sim_max_foot_slip_m": sim["max_foot_slip_m"],
                "sim_min_cop_margin_m": sim["min_cop_margin_m"],
            }
            if sim
            else {}
        ),
    }


def build_summary(
    cfg: FpcaConfig,
    inputs: InputSet,
    aligned: AlignedSet,
    smoothed: SmoothedSet,
    space: FpcaSpace,
    sep: SeparabilityResult,
    synth: SynthesisResult,
    out: Path,
) -> dict:
    """The ``summary`` entry of ``report.json`` (``elapsed_s`` is added by :func:`run_fpca`)."""
    s = sep.chosen
    return {
        "problem": cfg.name,
        "n_motions": len(inputs.motions),
        "classes": {cls: inputs.labels.count(cls) for cls in cfg.classes},
        "alignment": aligned.info["method"],
        "fpca": _variant_name(cfg.centring, cfg.standardise),
        "n_frames": len(aligned.t),
        "explained_variance_ratio_2": _ev(space, 2),
        "explained_variance_ratio_3": _ev(space, 3),
        "loo_nearest_centroid_accuracy_2": s["loo_nearest_centroid_accuracy_2"],
        "loo_nearest_centroid_accuracy_3": s["loo_nearest_centroid_accuracy_3"],
        "loo_strict_nearest_centroid_accuracy_2": s["loo_strict_nearest_centroid_accuracy_2"],
        "loo_strict_nearest_centroid_accuracy_3": s["loo_strict_nearest_centroid_accuracy_3"],
        "n_components_synthesis": synth.n_components,
        "input_motions_within_tolerance": sum(r["within_tolerance"] for r in smoothed.rows),
        "input_motions_cache": _cache_counts(smoothed.rows),
        "synthesized": {row["name"]: _synthesized_summary(row) for row in synth.reports},
        "ok": synth.ok,
        "out": str(out),
    }
