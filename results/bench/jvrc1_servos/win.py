"""CoP prediction error per time window of a saved plan, per servo variant and settle time.

Usage: python win.py PLAN_DIR "settle_s=0.3|gains='real',armature='real'" ...
(SimulationOptions before the bar, sim.variant() keywords after it; ROBOT=path overrides the
robot YAML.)"""

import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sim import SimulationOptions, Trajectory, load_robot, simulate, variant  # noqa: E402

robot = load_robot(os.environ.get("ROBOT", "jvrc1"))
traj = Trajectory.load(Path(sys.argv[1]))
for spec in sys.argv[2:]:
    so, _, spec2 = spec.partition("|")
    kw = eval(f"dict({spec2})")
    so = eval(f"dict({so})")
    rv = variant(robot, **kw)
    sim = simulate(
        rv, traj, hold_s=1.0, options=SimulationOptions(**{"feedforward": "inverse_dynamics", **so})
    )
    t, c = sim.time, sim.counted
    e = np.sum((sim.cop_xy - sim.cop_plan) ** 2, 1)
    edges = [-0.3, 0, 0.5, 1, 1.5, 2, 2.5, 3, 3.5, 4, 4.74, 5.2, 5.8]
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=False):
        k = (t >= a) & (t < b)
        out.append(f"[{a},{b}) {1e3 * np.sqrt(np.nanmean(e[k])):.1f}")
    print(spec, "total", round(1e3 * sim.metrics["cop_prediction_rmse_m"], 1), " | ".join(out))
