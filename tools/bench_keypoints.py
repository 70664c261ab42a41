"""Marker/BVH keypoint input end to end (issue #17): one row per keypoint problem.

For each problem (default :data:`PROBLEMS`: the shipped ``problems/*_markers*.yaml``), runs
``casretarget run`` (Ipopt, MuJoCo check, no recording) into ``RUNS/<name>/`` unless
``--reuse`` finds a ``report.json`` there, and writes ``OUT/keypoints.csv`` and
``OUT/keypoints.md`` (default ``results/bench/``): marker set, scale, keypoint fit RMSE
(legs), solver status/iterations/solve time, within tolerance, fell, and the peak knee
flexion of the smoothed robot motion against the same trial's ``.mot`` (the same
repetition, split the same way) where the recording folder has one.

Usage::

    python tools/bench_keypoints.py                    # run everything (minutes per problem)
    python tools/bench_keypoints.py --reuse            # tables from existing RUNS/<name>/
    python tools/bench_keypoints.py --runs DIR problems/g1_squat_markers.yaml
    python tools/bench_keypoints.py --onboard g1=example-robot-data://g1_description/urdf/g1_29dof_rev_1_0.urdf

``--onboard NAME=URDF`` (repeatable) writes ``RUNS/robots/NAME_onboarded.yaml`` with
``casretarget robot init`` (no review by hand) and adds a row of ``--onboard-problem``
(default ``problems/g1_squat_markers.yaml``) run on that robot.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
import provenance  # noqa: E402

from casretarget.base.data_paths import resolve_input_path  # noqa: E402
from casretarget.config.problem import load_problem  # noqa: E402
from casretarget.io.motion_ops import split_repetitions  # noqa: E402
from casretarget.io.readers import read_mot  # noqa: E402
from casretarget.pipeline import run  # noqa: E402

PROBLEMS = sorted(str(p) for p in (ROOT / "problems").glob("*_markers*.yaml"))
KNEES = {
    "g1": ("left_knee_joint", "right_knee_joint"),
    "talos": ("leg_left_4_joint", "leg_right_4_joint"),
    "jvrc1": ("L_KNEE", "R_KNEE"),
}
LEG_KEYPOINTS = ("hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r")


def mot_peak_knees(problem) -> tuple[float, float] | None:
    """Peak knee flexion (left, right) [rad] of the same trial's ``.mot`` and repetition."""
    path = resolve_input_path(problem.input.file, problem.path)
    mot = next(
        (
            p
            for p in (path.with_suffix(".mot"), path.with_name(path.stem + "_ik.mot"))
            if p.is_file()
        ),
        None,
    )
    if mot is None:
        return None
    m = read_mot(mot)
    if problem.input.repetition is not None:
        m = split_repetitions(m, signal="knee_angle_r")[problem.input.repetition - 1]
    return float(np.nanmax(m.coordinate("knee_angle_l"))), float(
        np.nanmax(m.coordinate("knee_angle_r"))
    )


def knee_joints(robot: str, joints: list[str]) -> tuple[str, str] | None:
    """The (left, right) knee joints: by robot name, else the joints named ``*knee*``."""
    if robot in KNEES:
        return KNEES[robot]
    knees = [j for j in joints if "knee" in j.lower()]
    left = [j for j in knees if j.lower().startswith(("l", "left"))]
    right = [j for j in knees if j.lower().startswith(("r", "right"))]
    return (left[0], right[0]) if len(left) == 1 and len(right) == 1 else None


def onboard(spec: str, runs: Path, template: str):
    """``NAME=URDF``: robot YAML by ``casretarget robot init``, and the template problem on it."""
    name, _, urdf = spec.partition("=")
    if not urdf:
        raise SystemExit(f"--onboard {spec!r}: expected NAME=URDF")
    out = runs / "robots" / f"{name}_onboarded.yaml"
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "casretarget.cli", "robot", "init", urdf, "--out", str(out)]
    subprocess.run([*cmd, "--name", f"{name}_onboarded", "--force"], check=True)
    problem = load_problem(template)
    return dataclasses.replace(problem, robot=str(out), name=f"{name}_onboarded_squat_markers")


def row(path, runs: Path, reuse: bool) -> dict:
    problem = path if not isinstance(path, (str, Path)) else load_problem(path)
    folder = runs / problem.name
    if not (reuse and (folder / "report.json").is_file()):
        run(problem, folder, record=False)
    rep = json.loads((folder / "report.json").read_text())
    traj = pd.read_csv(folder / "trajectory.csv")
    kp = rep["input"].get("keypoints", {})
    knees = knee_joints(rep["robot"], list(traj.columns))
    peak = [float(traj[j].max()) for j in knees] if knees else [np.nan, np.nan]
    ref = mot_peak_knees(problem)
    sim = rep.get("simulation", {})
    return {
        "problem": problem.name,
        "robot": rep["robot"],
        "set": kp.get("set"),
        "scale": kp.get("scale"),
        "leg_fit_rmse_m": max(kp.get("fit_rmse_m", {}).get(k, np.nan) for k in LEG_KEYPOINTS),
        "n_frames": rep["n_frames"],
        "masked_frames": kp.get("n_masked_frames"),
        "status": rep["solver"]["status"],
        "iterations": rep["solver"]["iterations"],
        "solve_time_s": rep["solver"]["solve_time_s"],
        "within_tolerance": all(rep["within_tolerance"].values()),
        "fell": sim.get("fell"),
        "peak_knee_l_rad": peak[0],
        "peak_knee_r_rad": peak[1],
        "mot_peak_knee_l_rad": ref[0] if ref else np.nan,
        "mot_peak_knee_r_rad": ref[1] if ref else np.nan,
        "max_knee_diff_rad": max(abs(peak[0] - ref[0]), abs(peak[1] - ref[1])) if ref else np.nan,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="*", default=PROBLEMS)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    ap.add_argument("--runs", type=Path, default=ROOT / "results" / "keypoints")
    ap.add_argument("--reuse", action="store_true", help="use existing RUNS/<name>/report.json")
    ap.add_argument("--onboard", action="append", default=[], metavar="NAME=URDF")
    ap.add_argument("--onboard-problem", default=str(ROOT / "problems" / "g1_squat_markers.yaml"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    todo = [*args.problems, *(onboard(s, args.runs, args.onboard_problem) for s in args.onboard)]
    rows = [row(p, args.runs, args.reuse) for p in todo]
    with open(args.out / "keypoints.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (args.out / "keypoints.md").write_text(markdown(rows))
    for name in ("keypoints.csv", "keypoints.md"):
        provenance.stamp(args.out / name, __file__, argv, reuse=args.reuse, runs=str(args.runs))
    print(pd.DataFrame(rows).to_string(index=False))


def markdown(rows: list[dict]) -> str:
    """A Markdown table of the rows (numbers to 3 significant digits)."""

    def cell(v) -> str:
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    head = list(rows[0])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cell(r[k]) for k in head) + " |" for r in rows]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
