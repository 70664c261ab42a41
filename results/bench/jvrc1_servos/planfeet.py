import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

from casretarget.base.trajectory import Trajectory
from casretarget.robots.model import load_robot

robot = load_robot("jvrc1")
traj = Trajectory.load(Path(sys.argv[1]))
m, d = robot.model, robot.model.createData()
idx = [traj.joint_names.index(j) for j in robot.joint_names]
fids = [robot.frame_id(f"{s}_sole") for s in ("left", "right")]
P = np.zeros((traj.n_frames, 2, 3))
com = np.zeros((traj.n_frames, 3))
for k in range(traj.n_frames):
    q = np.concatenate([traj.base_pos[k], traj.base_quat[k], traj.joints[k, idx]])
    pin.framesForwardKinematics(m, d, q)
    com[k] = pin.centerOfMass(m, d, q)
    P[k] = [d.oMf[f].translation for f in fids]
dt = np.diff(traj.time)[0]
print("dt", dt, "n", traj.n_frames)
for s in range(2):
    dp = P[:, s, :2] - P[0, s, :2]
    v = np.gradient(P[:, s], dt, axis=0)
    print(
        "sole",
        s,
        "max slip mm",
        1e3 * np.abs(dp).max(0),
        "max |v| mm/s",
        1e3 * np.abs(v).max(0),
        "v at t0",
        1e3 * v[0],
        "v end",
        1e3 * v[-1],
    )
vc = np.gradient(com, dt, axis=0)
ac = np.gradient(vc, dt, axis=0)
print("com v t0 mm/s", 1e3 * vc[0], "com v end", 1e3 * vc[-1])
# roughness of the sole motion: accelerations
for s in range(2):
    a = np.gradient(np.gradient(P[:, s], dt, axis=0), dt, axis=0)
    print(
        "sole", s, "rms acc m/s2", np.sqrt((a**2).mean(0)), "com rms acc", np.sqrt((ac**2).mean(0))
    )
print(
    "sole x track (mm) every 0.5 s:",
    [round(1e3 * (P[k, 0, 0] - P[0, 0, 0]), 2) for k in range(0, traj.n_frames, 50)],
)
