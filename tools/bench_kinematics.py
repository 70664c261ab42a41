"""Benchmark: SX foot poses + CoM (and their Jacobian) mapped over 400 frames.

Usage: ``python tools/bench_kinematics.py [--frames 400] [--repeat 50]``. Prints the build
time, expression size and median evaluation times per robot, plus the worst error against
numeric Pinocchio on random configurations.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from casretarget.robots.model import SIDES, load_robot
from casretarget.robots.symbolic import SymbolicKinematics

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
import provenance  # noqa: E402


def bench(name: str, frames: int, repeat: int) -> None:
    robot = load_robot(name)
    model = robot.model
    t0 = time.perf_counter()
    kin = SymbolicKinematics(model)
    q = ca.SX.sym("q", model.nq)
    soles = [robot.soles[s].frame for s in SIDES]
    pl, com = kin.forward(q, soles)
    out = ca.vertcat(*[ca.vertcat(pl[f][1], ca.vec(pl[f][0])) for f in soles], com)
    f = ca.Function("feet_com", [q], [out])
    jf = ca.Function("feet_com_jac", [q], [ca.jacobian(out, q)])
    fm, jm = f.map(frames), jf.map(frames)
    build = time.perf_counter() - t0
    lo = np.r_[-np.ones(7), model.lowerPositionLimit[7:]]
    hi = np.r_[np.ones(7), model.upperPositionLimit[7:]]
    qs = np.column_stack([pin.randomConfiguration(model, lo, hi) for _ in range(frames)])
    qs[3:7] /= np.linalg.norm(qs[3:7], axis=0)
    ts, tj = [], []
    for _ in range(repeat):
        a = time.perf_counter()
        fm(qs)
        b = time.perf_counter()
        jm(qs)
        c = time.perf_counter()
        ts.append(b - a)
        tj.append(c - b)
    data = model.createData()
    err = 0.0
    vals = np.array(fm(qs))
    for k in range(min(frames, 200)):
        pin.framesForwardKinematics(model, data, qs[:, k])
        com_ref = pin.centerOfMass(model, data, qs[:, k])
        ref = np.concatenate(
            [
                np.r_[
                    data.oMf[robot.frame_id(s)].translation,
                    data.oMf[robot.frame_id(s)].rotation.T.ravel(),
                ]
                for s in soles
            ]
            + [com_ref]
        )
        err = max(err, np.abs(vals[:, k] - ref).max())
    print(
        f"{name}: build {build * 1e3:.1f} ms, {f.n_instructions()} instructions "
        f"(jacobian {jf.n_instructions()}); {frames} frames: eval {np.median(ts) * 1e3:.2f} ms, "
        f"jacobian {np.median(tj) * 1e3:.2f} ms; max error vs pinocchio {err:.1e}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=50)
    a = ap.parse_args()
    print(provenance.header(__file__), flush=True)  # commit, command, date, cores
    for name in ("g1", "talos"):
        bench(name, a.frames, a.repeat)


if __name__ == "__main__":
    main()
