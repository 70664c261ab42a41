"""Time :func:`casretarget.output.recording.record_run` on a synthetic 391-frame G1 run.

Usage: ``python tools/bench_recording.py [--frames 391] [--robot g1] [--repeat 3] [--out DIR]``

Prints the wall time per recording (smoothed + simulated robot, measured angles, markers,
residuals, solver log, CoP) and the file size. Requirement: recording adds <= 20 % to a
retargeting run of 10-30 s, i.e. it should stay well under ~2 s.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from casretarget.base.trajectory import Trajectory
from casretarget.output.recording import record_run
from casretarget.robots.model import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
import provenance  # noqa: E402


def synthetic_inputs(robot_name: str, n: int, dt: float = 1 / 120) -> dict:
    robot = load_robot(robot_name)
    t = np.arange(n) * dt
    q0 = robot.standing
    phase = 2 * np.pi * t / 1.1
    joints = np.tile(q0[7:], (n, 1))
    for i, j in enumerate(robot.joint_names):
        amp = 0.4 if ("knee" in j or "_4_" in j) else 0.15
        sign = -1.0 if "right" in j else 1.0
        joints[:, i] += amp * np.sin(phase + (np.pi if sign < 0 else 0.0))
    base = np.tile(q0[:3], (n, 1))
    base[:, 0] += 0.8 * t
    quat = np.tile(q0[3:7], (n, 1))
    smoothed = Trajectory(t, base, quat, joints, robot.joint_names)
    rng = np.random.default_rng(0)
    measured = Trajectory(
        t, base, quat, joints + rng.normal(0, 0.02, joints.shape), robot.joint_names
    )
    simulated = Trajectory(t, base + [0, 0.0, -0.005], quat, joints + 0.01, robot.joint_names)
    residuals = pd.DataFrame({"time": t})
    for side in ("left", "right"):
        residuals[f"foot_tilt_{side}_rad"] = 0.002 * np.abs(np.sin(phase))
        residuals[f"foot_height_{side}_m"] = 0.05 * np.clip(np.sin(phase), 0, None)
        residuals[f"foot_slip_{side}_m"] = 0.001 * rng.random(n)
    residuals["com_margin_m"] = 0.03 + 0.01 * np.cos(phase)
    residuals["joint_limit_margin_rad"] = 0.1 + 0.05 * np.sin(phase)
    tolerances = {c: 0.01 for c in residuals.columns if c != "time"}
    iterations = pd.DataFrame(
        {
            "iter": np.arange(60),
            "objective": 10 * np.exp(-0.1 * np.arange(60)),
            "inf_pr": np.exp(-0.3 * np.arange(60)),
        }
    )
    names = [f"M{k:02d}" for k in range(41)]
    markers = (t, names, rng.normal([0, 0, 0.8], 0.3, size=(n, len(names), 3)))
    cop = (t, np.column_stack([0.8 * t, 0.05 * np.sin(phase)]))
    return dict(
        robot=robot,
        trajectory=smoothed,
        measured=measured,
        simulated=simulated,
        residuals=residuals,
        tolerances=tolerances,
        iterations=iterations,
        markers=markers,
        cop=cop,
        description="## problem\nsynthetic benchmark\n\n## status\nok",
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=391)
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None, help="keep the recordings in DIR")
    args = ap.parse_args()
    print(provenance.header(__file__), flush=True)  # commit, command, date, cores
    t0 = time.perf_counter()
    inputs = synthetic_inputs(args.robot, args.frames)
    print(f"load robot + inputs: {time.perf_counter() - t0:.2f} s")
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        times = []
        for k in range(args.repeat):
            path = out / f"bench_{k}.rrd"
            t0 = time.perf_counter()
            record_run(path, **inputs)
            times.append(time.perf_counter() - t0)
            size = path.stat().st_size
        print(
            f"record_run {args.robot}, {args.frames} frames: "
            f"{min(times):.2f} s best, {np.mean(times):.2f} s mean of {args.repeat} "
            f"(first {times[0]:.2f} s); file {size / 1e6:.1f} MB"
        )


if __name__ == "__main__":
    main()
