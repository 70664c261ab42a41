"""Reuse of constrained-smoothed motions between runs of ``casretarget fpca``.

Smoothing every input motion is by far the slowest part of the FPCA experiment (20 real
squats: ~30 min), while the FPCA, separability and figures take seconds. Each smoothed motion
folder ``motions/<motion id>/`` therefore records under ``cache`` in its ``report.json``
what it was computed from; a later run reuses the folder when that record matches.

Cache key = SHA-256 of

* the cache format and the package version (``casretarget.__version__``);
* the robot (name and actuated joint names);
* every smoothing setting of the per-motion problem (``dataclasses.asdict`` of the
  :class:`~casretarget.config.problem.Problem` except ``name``, ``description``, ``path``, ``raw``
  and ``simulation``): input file spec, repetition, slow-down, joint map, split signal,
  ``dt``, ``n_basis``, all tolerances, solver name and options, regularisation, tracking
  weights;
* a digest of the exact aligned input arrays the smoother gets (times, joint targets,
  weights, mapped mask, pelvis), so a change of the recording, of the reader, of the
  alignment window (which depends on the whole set of motions) or of the joint map changes
  the key.

Not in the key: the smoothing *code*. A digest of the source files the smoother runs
(:data:`CODE_FILES`) is stored as ``code_digest``; when it differs the folder is still
reused (an unrelated edit of the solver files must not cost another 30 min) but the run
says so per motion (``cache.code_changed``) and in its log. Use ``--no-cache`` after a
change that alters the solutions. Cached coefficients are read back from
``coefficients.csv`` (10 significant digits).

Motion folders written before this cache existed have no record; :func:`adopt` checks such a
folder against the current problem (robot, input file, repetition, slow-down, joint map,
``dt``, ``n_basis``, basis interval, tolerances, solver options, sample times) and recomputes
the tracking RMSE of its trajectory against the current aligned input (must equal the
recorded one to 1e-6 rad, which fails for any other input), then stamps it with the current
key and an ``adopted`` note listing what could not be checked (regularisation, smoothing code).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.config.problem import Problem
from casretarget.robots.joint_map import MappedMotion
from casretarget.robots.model import Robot

CACHE_FORMAT = 1
PACKAGE_DIR = Path(__file__).resolve().parent.parent
CODE_FILES = (
    "base/bspline.py",
    "base/trajectory.py",
    "base/geometry.py",
    "robots/model.py",
    "robots/symbolic.py",
    "smoothing/constraints.py",
    "smoothing/derivatives.py",
    "smoothing/nlp.py",
    "smoothing/solvers.py",
    "check/evaluation.py",
    "check/simulate.py",
    "pipeline.py",
)
MOTION_FILES = ("report.json", "trajectory.csv", "coefficients.csv")
ADOPT_RMSE_TOL = 1e-6
PROBLEM_FIELDS_IGNORED = ("name", "description", "path", "raw", "simulation")


@dataclass
class CachedMotion:
    """A smoothed motion read back from its folder.

    Attributes:
        directory: The motion folder.
        report: Its ``report.json``.
        basis: Its B-spline basis.
        coefficients: Joint coefficients (N_B, N_J) in robot joint order [rad].
        status: ``"hit"`` (record matched) or ``"adopted"`` (pre-cache folder checked).
        code_changed: The smoothing code digest differs from the recorded one.
    """

    directory: Path
    report: dict
    basis: UniformCubicBSpline
    coefficients: np.ndarray
    status: str
    code_changed: bool = False


def _sha(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def code_digest() -> str:
    """SHA-256 over the smoothing source files (:data:`CODE_FILES`) and the robot models."""
    h = hashlib.sha256()
    files = [PACKAGE_DIR / f for f in CODE_FILES]
    files += sorted((PACKAGE_DIR / "robots").glob("**/*.yaml"))
    for f in files:
        if f.is_file():
            h.update(f.relative_to(PACKAGE_DIR).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def input_digest(mapped: MappedMotion) -> str:
    """SHA-256 of the arrays the smoother reads from a prepared (aligned) motion."""
    h = hashlib.sha256()
    for name in ("time", "joints", "weights", "mapped", "pelvis", "pelvis_quat"):
        a = getattr(mapped, name)
        h.update(name.encode())
        if a is None:
            h.update(b"none")
            continue
        a = np.ascontiguousarray(a, dtype=float)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(json.dumps(list(mapped.joint_names)).encode())
    return h.hexdigest()


def smoothing_settings(problem: Problem, robot: Robot) -> dict:
    """Everything of a per-motion problem that changes its smoothing (JSON-able)."""
    p = dataclasses.asdict(problem)
    for k in PROBLEM_FIELDS_IGNORED:
        p.pop(k, None)
    return {
        "robot": {"name": robot.name, "joints": list(robot.joint_names)},
        "problem": json.loads(json.dumps(p, sort_keys=True, default=str)),
    }


def cache_record(problem: Problem, robot: Robot, mapped: MappedMotion) -> dict:
    """The ``cache`` entry of a motion's ``report.json``; ``record["key"]`` is the key."""
    from casretarget import __version__

    settings = smoothing_settings(problem, robot)
    digest = input_digest(mapped)
    key = _sha(
        {
            "format": CACHE_FORMAT,
            "version": __version__,
            "settings": settings,
            "input_digest": digest,
        }
    )
    return {
        "format": CACHE_FORMAT,
        "key": key,
        "casretarget_version": __version__,
        "code_digest": code_digest(),
        "input_digest": digest,
        "settings": settings,
    }


def _read(directory: Path, robot: Robot) -> tuple[dict, UniformCubicBSpline, np.ndarray]:
    report = json.loads((directory / "report.json").read_text())
    basis = UniformCubicBSpline.from_dict(report["basis"])
    coef = pd.read_csv(directory / "coefficients.csv", index_col=0)
    missing = [j for j in robot.joint_names if j not in coef.columns]
    if missing:
        raise ValueError(f"coefficients.csv lacks joints {missing}")
    c = coef[list(robot.joint_names)].to_numpy(dtype=float)
    if c.shape[0] != basis.n_basis or not np.all(np.isfinite(c)):
        raise ValueError(f"coefficients.csv has shape {c.shape}, basis n_basis {basis.n_basis}")
    return report, basis, c


def lookup(directory: Path, record: dict, robot: Robot) -> tuple[CachedMotion | None, str]:
    """A cached motion in ``directory`` if its record has ``record["key"]``.

    Returns:
        ``(motion or None, reason)``; reason says why not (``"no folder"``, ``"no cache
        record"``, ``"settings changed"``...) or ``"hit"``.
    """
    directory = Path(directory)
    if not all((directory / f).is_file() for f in MOTION_FILES):
        return None, "no complete motion folder"
    try:
        report, basis, c = _read(directory, robot)
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        return None, f"unreadable ({exc})"
    rec = report.get("cache")
    if not isinstance(rec, dict) or "key" not in rec:
        return None, "no cache record (folder predates the cache; see --adopt-motions)"
    if rec["key"] != record["key"]:
        what = _diff(rec, record)
        return None, f"settings changed ({what})"
    changed = rec.get("code_digest") != record["code_digest"]
    return CachedMotion(directory, report, basis, c, "hit", changed), "hit"


def _diff(old: dict, new: dict) -> str:
    """Which parts of two cache records differ (for the log)."""
    out = []
    if old.get("input_digest") != new.get("input_digest"):
        out.append("aligned input data")
    if old.get("casretarget_version") != new.get("casretarget_version"):
        out.append("package version")
    so, sn = old.get("settings", {}), new.get("settings", {})
    if so.get("robot") != sn.get("robot"):
        out.append("robot")
    po, pn = so.get("problem", {}), sn.get("problem", {})
    out += [k for k in sorted(set(po) | set(pn)) if po.get(k) != pn.get(k)]
    return ", ".join(out) or "format"


def stamp(directory: Path, record: dict, extra: dict | None = None) -> None:
    """Write ``record`` (plus ``extra``) as ``cache`` into the folder's ``report.json``.

    Written last, after every other file of the folder, so an interrupted write never leaves
    a folder that looks cached.
    """
    path = Path(directory) / "report.json"
    report = json.loads(path.read_text())
    report["cache"] = {**record, "stamped": time.strftime("%Y-%m-%dT%H:%M:%S"), **(extra or {})}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(report, indent=2))
    tmp.replace(path)


def tracking_rmse(joints: np.ndarray, mapped: MappedMotion) -> float:
    """Tracking RMSE of joint angles against a prepared motion, as ``smooth`` computes it."""
    w = mapped.weights * np.isfinite(mapped.joints)
    err = np.where(w > 0, joints - np.nan_to_num(mapped.joints), 0.0)
    return float(np.sqrt((err**2 * (w > 0)).sum() / max((w > 0).sum(), 1)))


def adopt(
    source: Path,
    destination: Path,
    problem: Problem,
    robot: Robot,
    mapped: MappedMotion,
    record: dict,
    input_path: Path | str | None = None,
) -> tuple[CachedMotion | None, str]:
    """Check a pre-cache motion folder against the current problem and adopt it.

    Args:
        source: Folder with ``report.json``, ``trajectory.csv``, ``coefficients.csv``.
        destination: The motion's folder in this run's output (files are copied there
            unless it is ``source``).
        problem: The per-motion problem.
        robot: The robot.
        mapped: The current aligned input of this motion.
        record: :func:`cache_record` of this motion.
        input_path: The resolved input file (to compare with ``input.source``).

    Returns:
        ``(motion or None, reason)``; None with the failed check as reason.
    """
    source, destination = Path(source), Path(destination)
    if not all((source / f).is_file() for f in MOTION_FILES):
        return None, f"{source}: no complete motion folder"
    try:
        report, basis, c = _read(source, robot)
        traj = pd.read_csv(source / "trajectory.csv")
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        return None, f"{source}: unreadable ({exc})"
    checks = _adopt_checks(report, problem, robot, mapped, input_path)
    for name, got, want in checks:
        if got != want:
            return None, f"{source}: {name} is {got!r}, the problem has {want!r}"
    rmse, why = _check_adopted_trajectory(source, report, traj, robot, mapped)
    if why:
        return None, why
    if source.resolve() != destination.resolve():
        destination.mkdir(parents=True, exist_ok=True)
        for f in source.iterdir():
            if f.is_file():
                shutil.copy2(f, destination / f.name)
    extra = {
        "adopted": {
            "from": str(source),
            "checked": [n for n, _, _ in checks] + ["sample times", "tracking RMSE"],
            "tracking_rmse_recomputed_rad": rmse,
            "not_checkable": ["regularisation weights", "smoothing code version"],
        }
    }
    stamp(destination, record, extra)
    report = json.loads((destination / "report.json").read_text())
    return CachedMotion(destination, report, basis, c, "adopted"), "adopted"


def _adopt_checks(
    report: dict,
    problem: Problem,
    robot: Robot,
    mapped: MappedMotion,
    input_path: Path | str | None,
) -> list[tuple[str, object, object]]:
    """``(what, recorded, wanted)`` for every setting an adopted folder must share."""
    inp = report.get("input", {})
    t = mapped.time
    expect_basis = UniformCubicBSpline(float(t[0]), float(t[-1]), problem.n_basis).to_dict()
    sol = report.get("solver", {})
    want_opts = problem.solver_options.get(problem.solver, {})
    checks: list[tuple[str, object, object]] = [
        ("robot", report.get("robot"), robot.name),
        ("repetition", inp.get("repetition"), problem.input.repetition),
        ("slowdown", inp.get("slowdown"), problem.input.slowdown),
        ("joint_map", inp.get("joint_map"), problem.input.joint_map),
        ("dt_s", report.get("dt_s"), problem.dt),
        ("n_basis", report.get("n_basis"), problem.n_basis),
        ("n_frames", report.get("n_frames"), len(t)),
        ("basis", report.get("basis"), expect_basis),
        ("tolerances", report.get("tolerances"), problem.tolerances.as_dict()),
        ("solver", sol.get("name"), problem.solver),
        (
            "solver options",
            {k: sol.get("options", {}).get(k) for k in want_opts},
            dict(want_opts),
        ),
    ]
    if input_path is not None:
        checks.append(("input file", str(inp.get("source")), str(input_path)))
    return checks


def _check_adopted_trajectory(
    source: Path, report: dict, traj: pd.DataFrame, robot: Robot, mapped: MappedMotion
) -> tuple[float | None, str]:
    """Sample times, joints and the recomputed tracking RMSE of an adopted trajectory.

    Returns:
        ``(recomputed RMSE [rad] or None, "" or the failed check)``.
    """
    t = mapped.time
    if "time" not in traj or len(traj) != len(t) or np.max(np.abs(traj["time"] - t)) > 1e-9:
        return None, f"{source}: sample times differ from the aligned input"
    missing = [j for j in robot.joint_names if j not in traj.columns]
    if missing:
        return None, f"{source}: trajectory.csv lacks joints {missing}"
    rmse = tracking_rmse(traj[list(robot.joint_names)].to_numpy(float), mapped)
    rec_rmse = report.get("tracking_rmse_rad")
    if rec_rmse is None or abs(rmse - rec_rmse) > ADOPT_RMSE_TOL:
        return rmse, (
            f"{source}: tracking RMSE against the current input {rmse:.9f} rad differs from "
            f"the recorded {rec_rmse} rad (different input)"
        )
    return rmse, ""
