"""The ``casretarget fpca`` experiment: FPCA of a set of retargeted motions, and synthesis.

Steps (:func:`run_fpca`):

1. Read the FPCA problem file (schema below).
2. For every class and every entry: read the recording, split it into repetitions
   (:func:`~casretarget.motion_ops.split_repetitions`, landmark = peak knee flexion) and
   prepare each repetition exactly like ``casretarget run`` does
   (:func:`~casretarget.pipeline.prepare_input` on a per-motion :class:`Problem` with
   ``input.repetition = k``: slow-down, resampling at ``dt``, robot frame, joint map).
3. Align all motions to one common time grid (:func:`align_on_landmark`, padding with the
   boundary posture / trimming, or :func:`linear_time_normalise`).
4. Constrained-smooth every aligned motion (:func:`~casretarget.pipeline.smooth`) in the
   same B-spline basis (same grid, same ``n_basis``) -> coefficients (N_B, N_J).
5. Fit :class:`MultivariateFPCA` on the stacked coefficients; scores; class
   representatives (mean score per class); leave-one-out nearest-centroid separability.
6. Synthesize ``f = u f_a + (1 - u) f_b`` between the representatives of the pair
   ``[a, b]`` for each ``u`` (``u = 1`` is class a), with the smallest number of components
   reaching ``synthesis.variance`` of the variance; reconstruct the coefficients, evaluate
   them on the grid and re-run the constrained smoothing with that as measured input
   (weight 1 for mapped joints), then simulate in MuJoCo.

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

Optional: ``description``, ``split_signal``, ``solver``, ``regularisation``, ``tracking``,
``simulation`` (passed to every per-motion problem), ``synthesis.n_components`` (overrides
``variance``). A class entry is a file (``mocap:`` prefix = shared recordings folder, else
relative to the problem file), ``{file: ..., repetitions: [1, 2]}``, or
``{synthetic: {...}}`` (one motion, landmark at its peak).

Outputs (``results/<name>/`` by default): ``scores.csv``, ``explained_variance.csv``,
``motions/<motion_id>/`` (trajectory.csv, coefficients.csv, report.json of every aligned and
smoothed input motion), ``synth_u<u>/`` (the synthesized motions, with simulation),
``scores_fpc1_fpc2.png``, ``scores_fpc1_fpc3.png``, ``joint_<joint>.png``, ``report.json``
and ``recording.rrd``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from casretarget.alignment import align_on_landmark, linear_time_normalise
from casretarget.errors import ConfigError, DataError, unknown_name
from casretarget.fpca import (
    MultivariateFPCA,
    class_representatives,
    nearest_centroid_loo_accuracy,
    synthesize,
)
from casretarget.joint_map import MappedMotion
from casretarget.motion_ops import split_repetitions
from casretarget.pipeline import (
    _atomic_write,
    _jsonable,
    load_motion,
    prepare_input,
    smooth,
    within_tolerance,
    write_outputs,
)
from casretarget.problem import Problem, problem_from_dict
from casretarget.robot import Robot, load_robot
from casretarget.yaml_io import read_yaml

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
}
SHARED_KEYS = ("dt", "n_basis", "tolerances", "solver", "regularisation", "tracking", "simulation")
ALIGNMENT_KEYS = {"method", "before_s", "after_s", "n_samples"}
SYNTHESIS_KEYS = {"pair", "u", "variance", "n_components"}
ENTRY_KEYS = {"file", "synthetic", "repetitions"}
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


@dataclass
class InputMotion:
    """One prepared (not yet aligned) motion of the FPCA set."""

    motion_id: str
    cls: str
    source_file: str
    repetition: int | None
    problem: Problem
    mapped: MappedMotion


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
                motions.append(InputMotion(mid, cls, f"synthetic:{desc}", None, prob, mapped))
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
                motions.append(InputMotion(mid, cls, spec, k, prob, mapped))
            log(f"  read {spec} ({cls}): {n_reps} repetitions, using {len(reps)}", flush=True)
    ids = [m.motion_id for m in motions]
    if len(set(ids)) != len(ids):
        dup = sorted({x for x in ids if ids.count(x) > 1})
        raise ConfigError(f"{cfg.path}: the same motion appears twice in classes: {dup}")
    if len(motions) < 3:
        raise DataError(f"{cfg.path}: FPCA needs at least 3 motions, got {len(motions)}")
    return motions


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


def run_fpca(
    problem_path: str | Path,
    out: str | Path | None = None,
    record: bool = True,
    simulate: bool = True,
    log=print,
) -> dict:
    """Run the FPCA experiment of an FPCA problem file and write its outputs.

    Args:
        problem_path: FPCA problem YAML (module docstring).
        out: Output folder (default ``results/<name>``).
        record: Write ``recording.rrd``.
        simulate: Simulate the synthesized motions in MuJoCo.
        log: Progress printer (one line per motion).

    Returns:
        The ``report.json`` content, with ``summary`` and ``ok``.
    """
    t_start = time.perf_counter()
    cfg = load_fpca_config(problem_path)
    out = Path(out) if out else RESULTS / cfg.name
    robot = load_robot(cfg.robot)
    log(f"{cfg.name}: robot {robot.name}, classes {list(cfg.classes)}", flush=True)
    motions = collect_motions(cfg, robot, log)
    ids = [m.motion_id for m in motions]
    labels = [m.cls for m in motions]
    dt = motions[0].problem.dt
    t, aligned, info = align_motions(motions, cfg, dt)
    log(
        f"  aligned {len(motions)} motions ({info['method']}): {len(t)} samples, "
        f"{t[-1] - t[0]:.2f} s",
        flush=True,
    )

    # --- constrained smoothing of every aligned motion, same basis
    coefs, smoothed, motion_rows = [], {}, []
    basis = None
    for i, (m, mm) in enumerate(zip(motions, aligned, strict=True)):
        t0 = time.perf_counter()
        r = smooth(m.problem, mapped=mm, robot=robot)
        if basis is None:
            basis = r.spline
        elif r.spline.to_dict() != basis.to_dict():
            raise DataError(
                f"motion {m.motion_id}: basis {r.spline.to_dict()} differs from {basis.to_dict()}"
            )
        rep = write_outputs(r, out / "motions" / m.motion_id, record=False, figures=False)
        wt = within_tolerance(r.max_violation, m.problem.tolerances)
        coefs.append(r.trajectory.coefficients)
        smoothed[m.motion_id] = r
        motion_rows.append(
            {
                "motion_id": m.motion_id,
                "class": m.cls,
                "source_file": m.source_file,
                "repetition": m.repetition,
                "solver_status": r.solve.status,
                "solver_success": r.solve.success,
                "tracking_rmse_rad": r.tracking_rmse_rad,
                "within_tolerance": all(wt.values()),
            }
        )
        log(
            f"  [{i + 1}/{len(motions)}] {m.motion_id}: {r.solve.status}, "
            f"{r.solve.iterations} it, {time.perf_counter() - t0:.1f} s, rmse "
            f"{r.tracking_rmse_rad:.4f} rad, within tol {all(wt.values())}",
            flush=True,
        )
        del rep
    c = np.stack(coefs)

    # --- FPCA
    fpca = MultivariateFPCA(None).fit(c, basis)
    scores = fpca.scores_
    k_all = scores.shape[1]
    fpc_cols = [f"fpc{k + 1}" for k in range(k_all)]
    scores_df = pd.DataFrame(
        {
            "motion_id": ids,
            "class": labels,
            "source_file": [m.source_file for m in motions],
            "repetition": [m.repetition if m.repetition is not None else "" for m in motions],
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
    sep = {
        f"loo_nearest_centroid_accuracy_{k}": (
            nearest_centroid_loo_accuracy(scores, labels, k) if k <= k_all else None
        )
        for k in (1, 2, 3)
    }
    reps_scores = class_representatives(scores, labels)
    m_syn = cfg.n_components or fpca.components_for(cfg.variance)
    m_syn = min(m_syn, k_all)
    log(
        f"  FPCA: {k_all} components, ratios {np.round(ratio[:5], 4).tolist()}; synthesis "
        f"with {m_syn} components",
        flush=True,
    )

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
                    f"{m_syn} components, reconstructed in the common basis"
                ),
                "fpca_u": u,
                "fpca_n_components": m_syn,
            },
        )
        prob = _motion_problem(cfg, f"{cfg.name}_synth_{name}", {"file": src}, None)
        r = smooth(prob, mapped=mm, robot=robot)
        if simulate:
            from casretarget.simulate import simulate as simulate_fn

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
    from casretarget.figures import plot_fpca_joint, plot_fpca_scores

    plot_fpca_scores(out / "scores_fpc1_fpc2.png", scores_df, reps_scores, synth_points, (1, 2))
    if k_all >= 3:
        plot_fpca_scores(out / "scores_fpc1_fpc3.png", scores_df, reps_scores, synth_points, (1, 3))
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
        from casretarget.recording import record_fpca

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
            description=f"{cfg.description}\n\nsynthesis f = u f_{a} + (1 - u) f_{b}",
        )

    counts = {cls: labels.count(cls) for cls in cfg.classes}
    ev2 = float(cum[1]) if k_all >= 2 else None
    ev3 = float(cum[2]) if k_all >= 3 else None
    report = {
        "problem": cfg.name,
        "description": cfg.description,
        "robot": robot.name,
        "problem_file": str(cfg.path),
        "n_motions": len(motions),
        "classes": counts,
        "motions": motion_rows,
        "dt_s": dt,
        "n_basis": basis.n_basis,
        "basis": basis.to_dict(),
        "slowdown": cfg.slowdown,
        "alignment": _alignment_summary(info, ids),
        "fpca": fpca.to_dict(),
        "explained_variance_ratio_2": ev2,
        "explained_variance_ratio_3": ev3,
        "separability": {
            **sep,
            "note": "leave-one-out nearest class centroid in the first k "
            "FPC scores (FPCA fitted on all motions)",
        },
        "representatives": {cls: v.tolist() for cls, v in reps_scores.items()},
        "synthesis": {
            "pair": list(cfg.pair),
            "formula": f"f = u f_a + (1 - u) f_b, u = 1 is {a}",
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
        "n_frames": len(t),
        "explained_variance_ratio_2": ev2,
        "explained_variance_ratio_3": ev3,
        "loo_nearest_centroid_accuracy_2": sep["loo_nearest_centroid_accuracy_2"],
        "loo_nearest_centroid_accuracy_3": sep["loo_nearest_centroid_accuracy_3"],
        "n_components_synthesis": m_syn,
        "input_motions_within_tolerance": sum(r["within_tolerance"] for r in motion_rows),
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
    _atomic_write(out / "report.json", json.dumps(_jsonable(report), indent=2))
    log(f"  wrote {out} in {report['elapsed_s']:.0f} s", flush=True)
    return report
