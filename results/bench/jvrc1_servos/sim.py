"""Simulate a saved plan (solve.py OUT) with JVRC-1 servo variants (issue #16 diagnosis).

"shipped" = the gains of the loaded robot YAML; gains="real" = the published PDgains_sim.dat
kp/kd; armature="real" = xml/jvrc1.xml; kd_ratio={"ANKLE": r, ...}: kd = r kp on matching joints.
Usage: python sim.py PLAN_DIR "name:gains='real',armature='real'" ...
"""

import copy
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from casretarget.base.trajectory import Trajectory
from casretarget.check.simulate import SimulationOptions, simulate
from casretarget.robots.model import load_robot
from casretarget.robots.mujoco_model import joint_armature

# isri-aist/jvrc_mj_description pdgains/PDgains_sim.dat, mc_rtc JVRC1 ref_joint_order
ORDER = """
R_HIP_P R_HIP_R R_HIP_Y R_KNEE R_ANKLE_R R_ANKLE_P L_HIP_P L_HIP_R L_HIP_Y L_KNEE L_ANKLE_R
L_ANKLE_P WAIST_Y WAIST_P WAIST_R NECK_Y NECK_R NECK_P R_SHOULDER_P R_SHOULDER_R R_SHOULDER_Y
R_ELBOW_P R_ELBOW_Y R_WRIST_R R_WRIST_Y R_UTHUMB R_LTHUMB R_UINDEX R_LINDEX R_ULITTLE
R_LLITTLE L_SHOULDER_P L_SHOULDER_R L_SHOULDER_Y L_ELBOW_P L_ELBOW_Y L_WRIST_R L_WRIST_Y
L_UTHUMB L_LTHUMB L_UINDEX L_LINDEX L_ULITTLE L_LLITTLE
""".split()
PD = [(5000, 30)] * 3 + [(6000, 50), (3000, 20), (3000, 20)]
PD = PD * 2 + [(5000, 32)] * 3 + [(1000, 21)] * 3
ARM = [(1100, 70)] * 3 + [(1200, 80)] * 2 + [(500, 24)] * 2 + [(501, 25)] * 6
PD += ARM * 2
REAL = dict(zip(ORDER, PD, strict=False))
# armature from jvrc_mj_description xml/jvrc1.xml
ARMAT = dict(
    HIP_P=0.1925,
    HIP_R=0.1813,
    HIP_Y=0.1237,
    KNEE=0.1305,
    ANKLE_R=0.0653,
    ANKLE_P=0.1337,
    WAIST_Y=0.1221,
    WAIST_P=0.1813,
    WAIST_R=0.1054,
    NECK_Y=0.0567,
    NECK_R=0.0596,
    NECK_P=0.0596,
    SHOULDER_P=0.1210,
    SHOULDER_R=0.1210,
    SHOULDER_Y=0.1231,
    ELBOW_P=0.1054,
    ELBOW_Y=0.1240,
    WRIST_R=0.0876,
    WRIST_Y=0.1240,
    UTHUMB=0.0130,
    LTHUMB=0.0320,
    UINDEX=0.0073,
    LINDEX=0.0039,
    ULITTLE=0.0073,
    LLITTLE=0.0039,
)
assert len(REAL) == 44


def variant(
    robot,
    gains="shipped",
    armature=None,
    kpscale=1.0,
    kdscale=1.0,
    kd_over=None,
    kd_mul=None,
    kd_ratio=None,
):
    cfg = copy.deepcopy(robot.config)
    g = robot.gains.copy()
    if gains == "real":
        g = np.array([REAL[j] for j in robot.joint_names], float)
    g[:, 0] *= kpscale
    g[:, 1] *= kdscale
    if kd_over is not None:
        g[:, 1] = g[:, 0] / kd_over
    for pat, mul in (kd_mul or {}).items():
        for i, j in enumerate(robot.joint_names):
            if pat in j:
                g[i, 1] *= mul
    for pat, r in (kd_ratio or {}).items():
        for i, j in enumerate(robot.joint_names):
            if pat in j:
                g[i, 1] = r * g[i, 0]
    rules = []
    for j in robot.joint_names:
        r = {
            "match": j,
            "kp": float(g[robot.joint_index(j), 0]),
            "kd": float(g[robot.joint_index(j), 1]),
        }
        if armature == "real":
            r["armature"] = ARMAT[j[2:] if j[:2] in ("L_", "R_") else j]
        elif armature is not None:
            r["armature"] = float(armature)
        else:  # the loaded robot YAML's
            r["armature"] = float(joint_armature(robot)[robot.joint_index(j)])
        rules.append(r)
    # exact-name rules first so substring matching cannot pick a wrong one
    cfg["gains"] = rules
    return dataclasses.replace(robot, gains=g, config=cfg)


KEYS = (
    "fell",
    "cop_prediction_rmse_m",
    "cop_model_rmse_m",
    "cop_execution_rmse_m",
    "max_base_orientation_error_deg",
    "min_cop_margin_m",
    "max_foot_lift_m",
    "max_torque_ratio",
    "tracking_rmse_rad",
    "max_foot_slip_m",
    "base_drift_m",
)


def run(robot, traj, name, modes=("inverse_dynamics", "gravity"), **kw):
    rv = variant(robot, **kw)
    for mode in modes:
        sim = simulate(rv, traj, hold_s=1.0, options=SimulationOptions(feedforward=mode))
        m = sim.metrics

        def f(k, m=m):
            return (
                m[k]
                if isinstance(m[k], (bool, str)) or m[k] is None
                else round(1e3 * m[k], 2)
                if k.endswith("_m")
                else round(m[k], 3)
            )

        print(
            json.dumps(
                {
                    "variant": name,
                    "ff": mode,
                    **{k: f(k) for k in KEYS},
                    "fell_reason": m["fell_reason"],
                }
            ),
            flush=True,
        )
    return sim


if __name__ == "__main__":
    robot = load_robot("jvrc1")
    traj = Trajectory.load(Path(sys.argv[1]))
    for spec in sys.argv[2:]:
        kw = dict(eval(f"dict({spec.split(':', 1)[1]})")) if ":" in spec else {}
        run(robot, traj, spec, **kw)
