"""Time :func:`casretarget.check.simulate.simulate` on a synthetic squat and print the metrics.

Usage: ``python tools/bench_simulate.py [g1 talos ...] [--duration 4] [--amplitude 0.3]``

The squat is built from ``robot.standing``: per leg ``hip pitch -a, knee +2a, ankle pitch -a``
with ``a(t) = A (1 - cos(2 pi t / T)) / 2`` (two squats in 4 s). The three pitch angles sum
to zero, so each foot stays parallel to the pelvis (flat); the base position is set by
forward kinematics so that the mid-point of the soles stays where it is at standing.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from casretarget.base.trajectory import Trajectory
from casretarget.check.simulate import simulate
from casretarget.robots.model import SIDES, Robot, load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
import provenance  # noqa: E402

# (hip pitch, knee, ankle pitch) joint names per robot and side.
SQUAT_JOINTS = {
    "g1": {s: (f"{s}_hip_pitch_joint", f"{s}_knee_joint", f"{s}_ankle_pitch_joint") for s in SIDES},
    "talos": {s: (f"leg_{s}_3_joint", f"leg_{s}_4_joint", f"leg_{s}_5_joint") for s in SIDES},
}


def squat_trajectory(
    robot: Robot, duration: float = 4.0, amplitude: float = 0.3, period: float = 2.0, rate=100.0
) -> Trajectory:
    """Squat-like trajectory (feet flat, base following the legs) sampled at ``rate`` Hz."""
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    a = amplitude * (1 - np.cos(2 * np.pi * t / period)) / 2
    joints = np.tile(robot.standing[7:], (len(t), 1))
    for side in SIDES:
        hip, knee, ankle = (robot.joint_index(n) for n in SQUAT_JOINTS[robot.name][side])
        joints[:, hip] -= a
        joints[:, knee] += 2 * a
        joints[:, ankle] -= a
    model, data = robot.model, robot.model.createData()
    sole_ids = [model.getFrameId(robot.soles[s].frame) for s in SIDES]

    def soles_mid(q):
        pin.framesForwardKinematics(model, data, q)
        return np.mean([data.oMf[f].translation for f in sole_ids], axis=0)

    ref = soles_mid(robot.standing)
    base = np.zeros((len(t), 3))
    for i in range(len(t)):
        q = robot.configuration(robot.standing[:3], robot.standing[3:7], joints[i])
        base[i] = robot.standing[:3] - (soles_mid(q) - ref)
    quat = np.tile(robot.standing[3:7], (len(t), 1))
    return Trajectory(t, base, quat, joints, list(robot.joint_names))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robots", nargs="*", default=["g1", "talos"])
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--amplitude", type=float, default=0.3, help="hip/ankle amplitude [rad]")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(provenance.header(__file__), flush=True)  # commit, command, date, cores
    for name in args.robots:
        robot = load_robot(name)
        t = time.perf_counter()
        robot.mujoco()
        build = time.perf_counter() - t
        traj = squat_trajectory(robot, args.duration, args.amplitude)
        rtfs, walls = [], []
        for _ in range(args.repeat):
            t = time.perf_counter()
            res = simulate(robot, traj)
            walls.append(time.perf_counter() - t)
            rtfs.append(res.metrics["real_time_factor"])
        m = res.metrics
        print(
            f"{name}: build {build:.2f} s, simulate {min(walls):.3f} s wall "
            f"(best of {args.repeat}), real-time factor {max(rtfs):.1f}x "
            f"(median {np.median(rtfs):.1f}x)"
        )
        for k, v in m.items():
            print(f"    {k}: {round(v, 4) if isinstance(v, float) else v}")


if __name__ == "__main__":
    main()
