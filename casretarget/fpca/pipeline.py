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
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from casretarget.base.atomic import atomic_write_text, jsonable
from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.errors import ConfigError, DataError, unknown_name
from casretarget.base.yaml_io import read_yaml
from casretarget.config.problem import Problem, problem_from_dict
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

RESULTS = Path("results")
FPCA_KEYS = {
    "name",
    "description",
    "robot",
    "joint_map",
    "dt",
    "slowdown",
    "n_basis",
    "tolerances",
    "alignment",
    "classes",
    "synthesis",
    "max_motions_per_file",
    "split_signal",
    "solver",
    "regularisation",
    "tracking",
    "simulation",
    "centring",
    "standardise",
    "standardise_floor",
    "joint_weights",
}
CENTRINGS = ("grand", "subject")
SHARED_KEYS = ("dt", "n_basis", "tolerances", "solver", "regularisation", "tracking", "simulation")
ALIGNMENT_KEYS = {"method", "before_s", "after_s", "n_samples"}
SYNTHESIS_KEYS = {"pair", "u", "variance", "n_components"}
ENTRY_KEYS = {"file", "synthetic", "repetitions", "subject"}
PLOT_JOINTS = ("right_ankle_pitch_joint", "right_knee_joint")
DEFAULT_SOLVER = {"name": "ipopt", "options": {"linear_solver": "mumps"}}


@dataclass
class FpcaConfig:
    """A validated FPCA problem file."""

    name: str
    description: str
    robot: str
    joint_map: str
    slowdown: float
    alignment: dict
    classes: dict[str, list[dict]]
    pair: tuple[str, str]
    u: list[float]
    variance: float
    n_components: int | None
    max_motions_per_file: int | None
    split_signal: str
    shared: dict
    path: Path
    centring: str = "grand"
    standardise: bool = False
    standardise_floor: float = 0.1
    joint_weights: dict | None = None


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


def load_fpca_config(path: str | Path) -> FpcaConfig:
    """Read and validate an FPCA problem file (errors name the file and field)."""
    return fpca_config_from_dict(read_yaml(path, "FPCA problem file"), Path(path))


def fpca_config_from_dict(raw: dict, path: Path) -> FpcaConfig:
    """Validate a parsed FPCA problem file."""
    where = str(path)
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: an FPCA problem file must be a YAML mapping")
    for k in raw:
        if k not in FPCA_KEYS:
            raise ConfigError(unknown_name("field", k, FPCA_KEYS, where))
    for k in ("name", "robot", "joint_map", "classes"):
        if k not in raw:
            raise ConfigError(f"{where}: missing field {k!r}")
    slowdown = _number(raw, "slowdown", where, 1.0)
    al = raw.get("alignment") or {"method": "landmark"}
    if not isinstance(al, dict):
        raise ConfigError(f"{where}: field 'alignment' must be a mapping")
    for k in al:
        if k not in ALIGNMENT_KEYS:
            raise ConfigError(unknown_name("field", k, ALIGNMENT_KEYS, f"{where}: alignment"))
    al = {"method": "landmark", **al}
    if al["method"] not in ("landmark", "linear"):
        raise ConfigError(
            unknown_name(
                "alignment method",
                al["method"],
                ["landmark", "linear"],
                f"{where}: alignment.method",
            )
        )
    for k in ("before_s", "after_s"):
        if k in al and al[k] is not None:
            al[k] = _number(al, k, f"{where}: alignment", None, positive=False)
    classes_raw = raw["classes"]
    if not isinstance(classes_raw, dict) or len(classes_raw) < 2:
        raise ConfigError(
            f"{where}: field 'classes' must map at least 2 class names to lists of files"
        )
    classes: dict[str, list[dict]] = {}
    for cls, entries in classes_raw.items():
        fw = f"{where}: classes.{cls}"
        if not isinstance(entries, list) or not entries:
            raise ConfigError(f"{fw} must be a non-empty list of files or {{synthetic: ...}}")
        out = []
        for i, e in enumerate(entries):
            ew = f"{fw}[{i}]"
            if isinstance(e, str):
                e = {"file": e}
            if not isinstance(e, dict):
                raise ConfigError(f"{ew} must be a file name or a mapping, got {e!r}")
            for k in e:
                if k not in ENTRY_KEYS:
                    raise ConfigError(unknown_name("field", k, ENTRY_KEYS, ew))
            if ("file" in e) == ("synthetic" in e):
                raise ConfigError(f"{ew} needs exactly one of 'file' or 'synthetic'")
            if "synthetic" in e and not isinstance(e["synthetic"], dict):
                raise ConfigError(f"{ew}.synthetic must be a mapping")
            if "subject" in e and (not isinstance(e["subject"], str) or not e["subject"]):
                raise ConfigError(f"{ew}.subject must be a non-empty string, got {e['subject']!r}")
            reps = e.get("repetitions")
            if reps is not None and (
                not isinstance(reps, list)
                or not all(isinstance(r, int) and not isinstance(r, bool) and r >= 1 for r in reps)
            ):
                raise ConfigError(f"{ew}.repetitions must be a list of integers >= 1, got {reps!r}")
            out.append(dict(e))
        classes[str(cls)] = out
    syn = raw.get("synthesis") or {}
    if not isinstance(syn, dict):
        raise ConfigError(f"{where}: field 'synthesis' must be a mapping")
    for k in syn:
        if k not in SYNTHESIS_KEYS:
            raise ConfigError(unknown_name("field", k, SYNTHESIS_KEYS, f"{where}: synthesis"))
    names = list(classes)
    pair = syn.get("pair", names[:2])
    if not isinstance(pair, list) or len(pair) != 2:
        raise ConfigError(f"{where}: synthesis.pair must be a list of 2 class names, got {pair!r}")
    for c in pair:
        if c not in classes:
            raise ConfigError(unknown_name("class", c, names, f"{where}: synthesis.pair"))
    us = syn.get("u", [0.3, 0.5, 0.7])
    if not isinstance(us, list) or not us:
        raise ConfigError(f"{where}: synthesis.u must be a non-empty list of numbers in [0, 1]")
    try:
        us = [float(x) for x in us]
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: synthesis.u must be numbers, got {us!r}") from None
    if not all(0.0 <= x <= 1.0 for x in us):
        raise ConfigError(f"{where}: synthesis.u values must be in [0, 1], got {us!r}")
    variance = _number(syn, "variance", f"{where}: synthesis", 0.99)
    if not variance <= 1.0:
        raise ConfigError(f"{where}: synthesis.variance must be in (0, 1], got {variance}")
    nc = syn.get("n_components")
    if nc is not None and (not isinstance(nc, int) or isinstance(nc, bool) or nc < 1):
        raise ConfigError(f"{where}: synthesis.n_components must be an integer >= 1, got {nc!r}")
    mmf = raw.get("max_motions_per_file")
    if mmf is not None and (not isinstance(mmf, int) or isinstance(mmf, bool) or mmf < 1):
        raise ConfigError(
            f"{where}: field 'max_motions_per_file' must be an integer >= 1, got {mmf!r}"
        )
    centring = raw.get("centring", "grand")
    if centring not in CENTRINGS:
        raise ConfigError(unknown_name("centring", centring, CENTRINGS, f"{where}: centring"))
    standardise = raw.get("standardise", False)
    if not isinstance(standardise, bool):
        raise ConfigError(
            f"{where}: field 'standardise' must be true or false, got {standardise!r}"
        )
    floor = _number(raw, "standardise_floor", where, 0.1)
    jw = raw.get("joint_weights")
    if jw is not None:
        if not isinstance(jw, dict) or not jw:
            raise ConfigError(f"{where}: field 'joint_weights' must map joint names to weights")
        try:
            jw = {str(k): float(v) for k, v in jw.items()}
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: joint_weights must be numbers, got {jw!r}") from None
        bad = {k: v for k, v in jw.items() if not (math.isfinite(v) and v > 0)}
        if bad:
            raise ConfigError(f"{where}: joint_weights must be > 0, got {bad}")
    shared = {k: raw[k] for k in SHARED_KEYS if k in raw}
    shared.setdefault("solver", DEFAULT_SOLVER)
    cfg = FpcaConfig(
        name=str(raw["name"]),
        description=str(raw.get("description", "")),
        robot=str(raw["robot"]),
        joint_map=str(raw["joint_map"]),
        slowdown=slowdown,
        alignment=al,
        classes=classes,
        pair=(str(pair[0]), str(pair[1])),
        u=us,
        variance=variance,
        n_components=nc,
        max_motions_per_file=mmf,
        split_signal=str(raw.get("split_signal", "knee_angle_r")),
        shared=shared,
        path=path,
        centring=centring,
        standardise=standardise,
        standardise_floor=floor,
        joint_weights=jw,
    )
    # validate the shared settings once (dt, n_basis, tolerances, solver ...) with a dummy input
    _motion_problem(cfg, "check", {"file": "check"}, None)
    return cfg


def _number(d: dict, key: str, where: str, default, positive: bool = True) -> float:
    if key not in d or d[key] is None:
        return default
    try:
        v = float(d[key])
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: field {key!r} must be a number, got {d[key]!r}") from None
    if not math.isfinite(v) or (positive and not v > 0) or (not positive and v < 0):
        raise ConfigError(
            f"{where}: field {key!r} must be {'> 0' if positive else '>= 0'}, got {d[key]!r}"
        )
    return v


def _motion_problem(cfg: FpcaConfig, name: str, source: dict, repetition: int | None) -> Problem:
    """A per-motion run problem with the FPCA file's shared settings."""
    inp = {
        **source,
        "joint_map": cfg.joint_map,
        "slowdown": cfg.slowdown,
        "split_signal": cfg.split_signal,
    }
    if repetition is not None:
        inp["repetition"] = repetition
    raw = {
        "name": name,
        "description": cfg.description,
        "robot": cfg.robot,
        "input": inp,
        **cfg.shared,
    }
    return problem_from_dict(raw, cfg.path)


def _slug(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in s).strip("_")


def collect_motions(cfg: FpcaConfig, robot: Robot, log=print) -> list[InputMotion]:
    """Read, split and prepare every motion of every class (not aligned yet)."""
    motions: list[InputMotion] = []
    for cls, entries in cfg.classes.items():
        for i, e in enumerate(entries):
            if "synthetic" in e:
                src = {"synthetic": dict(e["synthetic"])}
                mid = f"{cls}_synthetic{i + 1}"
                prob = _motion_problem(cfg, f"{cfg.name}_{mid}", src, None)
                mapped, _ = prepare_input(prob, robot)
                desc = json.dumps(e["synthetic"], sort_keys=True)
                subj = e.get("subject", "synthetic")
                motions.append(InputMotion(mid, cls, f"synthetic:{desc}", None, prob, mapped, subj))
                continue
            spec = str(e["file"])
            src = {"file": spec}
            probe = _motion_problem(cfg, "probe", src, None)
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
                prob = _motion_problem(cfg, f"{cfg.name}_{mid}", src, k)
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
        if has_pel:
            parts.append(_fill_nan(mm.pelvis))
        if has_quat:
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
        t, aligned, info = linear_time_normalise(times, blocks, int(n), return_info=True)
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


def smooth_inputs(
    motions: list[InputMotion],
    aligned: list[MappedMotion],
    robot: Robot,
    out: Path,
    use_cache: bool = True,
    adopt_dir: Path | None = None,
    log=print,
) -> tuple[np.ndarray, UniformCubicBSpline, list[dict]]:
    """Constrained-smooth every aligned motion (or reuse its cached folder).

    Returns:
        ``(coefficients (N, N_B, N_J), basis, rows)`` with one report row per motion
        (``cache``: ``hit`` / ``adopted`` / ``computed`` and the reason).
    """
    coefs, rows, basis = [], [], None
    for i, (m, mm) in enumerate(zip(motions, aligned, strict=True)):
        t0 = time.perf_counter()
        d = out / "motions" / m.motion_id
        record = smoothing_cache.cache_record(m.problem, robot, mm)
        hit, why = None, "--no-cache"
        if use_cache:
            hit, why = smoothing_cache.lookup(d, record, robot)
        if hit is None and use_cache and adopt_dir is not None:
            hit, why_adopt = smoothing_cache.adopt(
                _adopt_source(adopt_dir, m.motion_id), d, m.problem, robot, mm, record, mm.source
            )
            why = why_adopt if hit is not None else f"{why}; not adopted: {why_adopt}"
        if hit is not None:
            rep = hit.report
            b, c = hit.basis, hit.coefficients
            status, success = rep["solver"]["status"], rep["solver"]["success"]
            iters, rmse = rep["solver"]["iterations"], rep["tracking_rmse_rad"]
            mv = rep["max_violation"]
            cache_state = hit.status
            if hit.code_changed:
                why += " (smoothing code changed since it was computed; --no-cache recomputes)"
        else:
            r = smooth(m.problem, mapped=mm, robot=robot)
            write_outputs(r, d, record=False, figures=False)
            smoothing_cache.stamp(d, record)
            b, c = r.spline, r.trajectory.coefficients
            status, success, iters = r.solve.status, r.solve.success, r.solve.iterations
            rmse, mv = r.tracking_rmse_rad, r.max_violation
            cache_state = "computed"
        if basis is None:
            basis = b
        elif b.to_dict() != basis.to_dict():
            raise DataError(
                f"motion {m.motion_id}: basis {b.to_dict()} differs from {basis.to_dict()}"
            )
        wt = within_tolerance(mv, m.problem.tolerances)
        coefs.append(c)
        rows.append(
            {
                "motion_id": m.motion_id,
                "class": m.cls,
                "subject": m.subject,
                "source_file": m.source_file,
                "repetition": m.repetition,
                "solver_status": status,
                "solver_success": success,
                "tracking_rmse_rad": rmse,
                "within_tolerance": all(wt.values()),
                "cache": cache_state,
                "cache_reason": why,
            }
        )
        note = "" if why == cache_state else f" ({why})"
        log(
            f"  [{i + 1}/{len(motions)}] {m.motion_id}: {cache_state}{note}, {status}, "
            f"{iters} it, {time.perf_counter() - t0:.1f} s, rmse {rmse:.4f} rad, "
            f"within tol {all(wt.values())}",
            flush=True,
        )
    return np.stack(coefs), basis, rows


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


def run_fpca(
    problem_path: str | Path,
    out: str | Path | None = None,
    record: bool = True,
    simulate: bool = True,
    log=print,
    use_cache: bool = True,
    adopt_motions: str | Path | None = None,
) -> dict:
    """Run the FPCA experiment of an FPCA problem file and write its outputs.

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

    Returns:
        The ``report.json`` content, with ``summary`` and ``ok``.
    """
    t_start = time.perf_counter()
    cfg = load_fpca_config(problem_path)
    out = Path(out) if out else RESULTS / cfg.name
    robot = load_robot(cfg.robot)
    params = _fpca_params(cfg, robot, cfg.centring, cfg.standardise)
    log(f"{cfg.name}: robot {robot.name}, classes {list(cfg.classes)}", flush=True)
    motions = collect_motions(cfg, robot, log)
    ids = [m.motion_id for m in motions]
    labels = [m.cls for m in motions]
    subjects = [m.subject for m in motions]
    dt = motions[0].problem.dt
    t, aligned, info = align_motions(motions, cfg, dt)
    log(
        f"  aligned {len(motions)} motions ({info['method']}): {len(t)} samples, "
        f"{t[-1] - t[0]:.2f} s",
        flush=True,
    )

    # --- constrained smoothing of every aligned motion, same basis (or the cache)
    c, basis, motion_rows = smooth_inputs(
        motions,
        aligned,
        robot,
        out,
        use_cache=use_cache,
        adopt_dir=Path(adopt_motions) if adopt_motions else None,
        log=log,
    )

    # --- FPCA
    fpca = MultivariateFPCA(None, **params).fit(c, basis, groups=subjects)
    scores = fpca.scores_
    k_all = scores.shape[1]
    fpc_cols = [f"fpc{k + 1}" for k in range(k_all)]
    scores_df = pd.DataFrame(
        {
            "motion_id": ids,
            "class": labels,
            "source_file": [m.source_file for m in motions],
            "repetition": [m.repetition if m.repetition is not None else "" for m in motions],
            "subject": subjects,
        }
    )
    for k, col in enumerate(fpc_cols):
        scores_df[col] = scores[:, k]
    ratio = fpca.explained_variance_ratio_
    cum = np.cumsum(ratio)
    ev_df = pd.DataFrame(
        {
            "component": np.arange(1, k_all + 1),
            "explained_variance": fpca.explained_variance_,
            "ratio": ratio,
            "cumulative": cum,
        }
    )
    out.mkdir(parents=True, exist_ok=True)
    _atomic_csv(scores_df, out / "scores.csv")
    _atomic_csv(ev_df, out / "explained_variance.csv")

    # --- separability of the chosen variant and of the alternatives
    sep = separability(c, basis, labels, subjects, params, fpca)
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
    centring_notes = []
    if cfg.centring == "subject":
        for s, v in per_subject.items():
            if sum(1 for n in v.values() if n > 0) < 2:
                centring_notes.append(
                    f"subject {s} has motions of only one class: its mean carries that class, "
                    "so subject centring removes part of the class difference"
                )
        if len(per_subject) == 1:
            centring_notes.append("only one subject: subject centring equals grand centring")
    log(
        f"  FPCA ({_variant_name(cfg.centring, cfg.standardise)}): {k_all} components, "
        f"ratios {np.round(ratio[:5], 4).tolist()}; LOO nearest-centroid accuracy 2/3 FPCs "
        f"{sep['loo_nearest_centroid_accuracy_2']}/{sep['loo_nearest_centroid_accuracy_3']} "
        f"(strict {sep['loo_strict_nearest_centroid_accuracy_2']}/"
        f"{sep['loo_strict_nearest_centroid_accuracy_3']})",
        flush=True,
    )
    for row in comparison:
        log(
            f"    {row['variant']:30s} ev2 {row.get('explained_variance_ratio_2')} "
            f"LOO2 {row.get('loo_nearest_centroid_accuracy_2')} "
            f"LOO3 {row.get('loo_nearest_centroid_accuracy_3')} "
            f"strict2 {row.get('loo_strict_nearest_centroid_accuracy_2')} "
            f"strict3 {row.get('loo_strict_nearest_centroid_accuracy_3')}",
            flush=True,
        )
    reps_scores = class_representatives(scores, labels)
    m_syn = cfg.n_components or fpca.components_for(cfg.variance)
    m_syn = min(m_syn, k_all)
    log(f"  synthesis with {m_syn} components", flush=True)

    # --- synthesis + re-smoothing + simulation
    a, b = cfg.pair
    mapped_mask = aligned[0].mapped.copy()
    w_all = np.stack([mm.weights for mm in aligned])
    held_w = np.median(w_all.reshape(-1, w_all.shape[-1]), axis=0)
    syn_weights = np.where(mapped_mask, 1.0, held_w)[None, :].repeat(len(t), axis=0)
    base_problem = motions[0].problem
    for jn, w in base_problem.tracking_weights.items():
        syn_weights[:, robot.joint_index(jn)] *= float(w)
    synth_points, synth_reports, synth_curves = {}, [], {}
    ok = True
    for u in cfg.u:
        name = _u_name(u)
        t0 = time.perf_counter()
        coef_hat = synthesize(fpca, reps_scores[a], reps_scores[b], u, m_syn)
        f_hat = np.zeros(k_all)
        f_hat[:m_syn] = (u * reps_scores[a] + (1 - u) * reps_scores[b])[:m_syn]
        synth_points[name] = f_hat
        q_hat = basis.evaluate(coef_hat, t)
        src = f"fpca:{cfg.name}:u={u:g}*{a}+(1-u)*{b}"
        mm = MappedMotion(
            t.copy(),
            list(robot.joint_names),
            q_hat,
            syn_weights.copy(),
            mapped_mask.copy(),
            None,
            None,
            src,
            aligned[0].landmark_time,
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
        prob = _motion_problem(cfg, f"{cfg.name}_synth_{name}", {"file": src}, None)
        r = smooth(prob, mapped=mm, robot=robot)
        if simulate:
            from casretarget.check.simulate import simulate as simulate_fn

            r.simulation = simulate_fn(robot, r.trajectory, hold_s=prob.simulation["hold_s"])
        write_outputs(r, out / f"synth_{name}", record=record, figures=record)
        wt = within_tolerance(r.max_violation, prob.tolerances)
        sim = r.simulation.metrics if r.simulation is not None else None
        fell = bool(sim["fell"]) if sim is not None else None
        this_ok = all(wt.values()) and not fell
        ok = ok and this_ok
        synth_curves[name] = r.trajectory
        synth_reports.append(
            {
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
                "ok": this_ok,
                "dir": f"synth_{name}",
            }
        )
        log(
            f"  synth {name}: {r.solve.status}, {time.perf_counter() - t0:.1f} s, within tol "
            f"{all(wt.values())}"
            + (
                f", fell {fell}, slip {sim['max_foot_slip_m']:.4f} m, "
                f"min CoP margin {sim['min_cop_margin_m']}"
                if sim
                else ""
            ),
            flush=True,
        )

    # --- figures
    from casretarget.output.figures import plot_fpca_joint, plot_fpca_scores, plot_fpca_separability

    variant = _variant_name(cfg.centring, cfg.standardise)
    for dims, k in (((1, 2), 2), ((1, 3), 3)):
        if k_all < k:
            continue
        title = (
            f"{variant} FPCA; {k} FPCs explain {cum[k - 1]:.1%}\n"
            f"LOO nearest-centroid accuracy ({k} FPCs) "
            f"{_fmt(sep[f'loo_nearest_centroid_accuracy_{k}'])}, strict "
            f"{_fmt(sep[f'loo_strict_nearest_centroid_accuracy_{k}'])}; silhouette "
            f"{_fmt(sep[f'silhouette_{k}'])}"
        )
        plot_fpca_scores(
            out / f"scores_fpc{dims[0]}_fpc{dims[1]}.png",
            scores_df,
            reps_scores,
            synth_points,
            dims,
            title=title,
        )
    plot_fpca_separability(out / "separability.png", comparison, chosen=variant)
    rep_coefs = {cls: fpca.inverse_transform(v, m_syn) for cls, v in reps_scores.items()}
    for jn in PLOT_JOINTS:
        if jn not in robot.joint_names:
            continue
        j = robot.joint_names.index(jn)
        curves = {
            f"{cls} (representative)": basis.evaluate(cc, t)[:, j]
            for cls, cc in rep_coefs.items()
            if cls in cfg.pair
        }
        for name, tr in synth_curves.items():
            curves[f"{name} re-smoothed"] = tr.joints[:, j]
        plot_fpca_joint(out / f"joint_{jn.removesuffix('_joint')}.png", t, curves, jn)

    # --- recording
    if record:
        from casretarget.output.recording import record_fpca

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
                    [basis.evaluate(fpca.components_[k], tt)[:, j] for k in range(min(k_all, 5))]
                ),
            )
            mean_curves[jn] = (tt, basis.evaluate(fpca.mean_, tt)[:, j])
        record_fpca(
            out / "recording.rrd",
            scores=scores_df,
            representatives=reps_scores,
            synthesized=synth_points,
            components_curves=comp_curves,
            mean_curves=mean_curves,
            motion_recordings={},
            description=f"{cfg.description}\n\n{variant} FPCA; synthesis f = u f_{a} + "
            f"(1 - u) f_{b}",
        )

    counts = {cls: labels.count(cls) for cls in cfg.classes}
    ev2 = float(cum[1]) if k_all >= 2 else None
    ev3 = float(cum[2]) if k_all >= 3 else None
    cache_counts = {
        s: sum(1 for r in motion_rows if r["cache"] == s) for s in ("hit", "adopted", "computed")
    }
    fpca_setup = {
        "variant": variant,
        "centring": cfg.centring,
        "standardise": cfg.standardise,
        "standardise_floor": cfg.standardise_floor if cfg.standardise else None,
        "joint_weights": cfg.joint_weights,
        "description": (
            (
                "each motion minus the mean function of its subject (over all that subject's "
                "motions, both classes); FPCA of these within-subject deviations (pooled "
                f"covariance, N - {len(per_subject)} degrees of freedom)"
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
        ),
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
        "subjects": per_subject,
        "balanced": balanced,
        "notes": centring_notes,
        "joint_sd_rad": dict(zip(robot.joint_names, fpca.joint_sd_.tolist(), strict=True)),
        "joint_weights_used": dict(
            zip(robot.joint_names, fpca.joint_weights_.tolist(), strict=True)
        ),
    }
    report = {
        "problem": cfg.name,
        "description": cfg.description,
        "robot": robot.name,
        "problem_file": str(cfg.path),
        "n_motions": len(motions),
        "classes": counts,
        "motions": motion_rows,
        "cache": {
            "enabled": use_cache,
            "adopt_from": str(adopt_motions) if adopt_motions else None,
            **cache_counts,
            "code_changed": [
                r["motion_id"] for r in motion_rows if "smoothing code changed" in r["cache_reason"]
            ],
        },
        "dt_s": dt,
        "n_basis": basis.n_basis,
        "basis": basis.to_dict(),
        "slowdown": cfg.slowdown,
        "alignment": _alignment_summary(info, ids),
        "fpca_setup": fpca_setup,
        "fpca": fpca.to_dict(),
        "explained_variance_ratio_2": ev2,
        "explained_variance_ratio_3": ev3,
        "separability": {
            **sep,
            "loo_nearest_centroid_accuracy": {
                str(k): sep[f"loo_nearest_centroid_accuracy_{k}"] for k in (1, 2, 3)
            },
            "loo_strict_nearest_centroid_accuracy": {
                str(k): sep[f"loo_strict_nearest_centroid_accuracy_{k}"] for k in (1, 2, 3)
            },
            "note": "loo_nearest_centroid_accuracy_k: leave-one-out nearest class centroid in "
            "the first k FPC scores of the FPCA fitted on all motions (the held-out motion "
            "is part of the FPCA and of its subject's mean); loo_strict_*: the FPCA, the "
            "subject means and the standardisation are refitted without the held-out "
            "motion, which is then projected (centred on its subject's mean over that "
            "subject's other motions); silhouette_k (1 = tight separate classes, 0 = "
            "overlap) and fisher_ratio_k = trace(S_between) / trace(S_within) in the first "
            "k scores",
            "comparison": comparison,
        },
        "representatives": {cls: v.tolist() for cls, v in reps_scores.items()},
        "synthesis": {
            "pair": list(cfg.pair),
            "formula": f"f = u f_a + (1 - u) f_b, u = 1 is {a}",
            "reconstruction": (
                "coefficients = grand mean (all motions) + sum_{k <= m} f_k xi_k"
                + (
                    "; the scores are within-subject deviations, so a synthesized motion is "
                    "the blended within-subject class deviation added to the grand mean (an "
                    "average subject)"
                    + (
                        "; with every subject giving equally many motions to each class, "
                        "u = 1 / 0 with all components are exactly the class means"
                        if balanced
                        else "; the subjects are unbalanced across classes, so u = 1 / 0 "
                        "differ from the class means by the class-weighted subject offsets"
                    )
                    if cfg.centring == "subject"
                    else ""
                )
            ),
            "variance": cfg.variance,
            "n_components": m_syn,
            "motions": synth_reports,
        },
        "elapsed_s": time.perf_counter() - t_start,
    }
    summary = {
        "problem": cfg.name,
        "n_motions": len(motions),
        "classes": counts,
        "alignment": info["method"],
        "fpca": variant,
        "n_frames": len(t),
        "explained_variance_ratio_2": ev2,
        "explained_variance_ratio_3": ev3,
        "loo_nearest_centroid_accuracy_2": sep["loo_nearest_centroid_accuracy_2"],
        "loo_nearest_centroid_accuracy_3": sep["loo_nearest_centroid_accuracy_3"],
        "loo_strict_nearest_centroid_accuracy_2": sep["loo_strict_nearest_centroid_accuracy_2"],
        "loo_strict_nearest_centroid_accuracy_3": sep["loo_strict_nearest_centroid_accuracy_3"],
        "n_components_synthesis": m_syn,
        "input_motions_within_tolerance": sum(r["within_tolerance"] for r in motion_rows),
        "input_motions_cache": cache_counts,
        "synthesized": {
            s["name"]: {
                "within_tolerance": s["all_within_tolerance"],
                "foot_slip_m": s["max_violation"]["foot_slip_m"],
                "foot_height_m": s["max_violation"]["foot_height_m"],
                "foot_tilt_rad": s["max_violation"]["foot_tilt_rad"],
                "com_outside_support_m": s["max_violation"]["com_outside_support_m"],
                **(
                    {
                        "sim_fell": s["simulation"]["fell"],
                        "sim_max_foot_slip_m": s["simulation"]["max_foot_slip_m"],
                        "sim_min_cop_margin_m": s["simulation"]["min_cop_margin_m"],
                    }
                    if s["simulation"]
                    else {}
                ),
            }
            for s in synth_reports
        },
        "ok": ok,
        "out": str(out),
        "elapsed_s": round(report["elapsed_s"], 1),
    }
    report["summary"] = summary
    report["ok"] = ok
    atomic_write_text(out / "report.json", json.dumps(jsonable(report), indent=2))
    log(f"  wrote {out} in {report['elapsed_s']:.0f} s", flush=True)
    return report
