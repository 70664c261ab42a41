"""Contact-model study: foot slip and CoP margin of one result under MuJoCo contact variants.

Re-simulates a ``casretarget run`` result folder with the foot/floor contact time constant
(``solref``), friction, MuJoCo's noslip solver and elliptic cones varied, to show where the
sole creep of the default soft contact comes from (see ``CONTACT_SOLREF`` in
:mod:`casretarget.robots.mujoco_model`).

Usage: ``python tools/bench_contacts.py results/g1_squat_opencap [--robot g1]``
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

from casretarget.check.simulate import SimulationOptions, simulate_result_dir
from casretarget.robots.model import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/provenance.py
import provenance  # noqa: E402

# name -> (solref time constant [s], friction, noslip iterations, elliptic cone + impratio 10)
VARIANTS = {
    "default 20 ms": (0.02, 1.0, 0, False),
    "20 ms + noslip 10": (0.02, 1.0, 10, False),
    "20 ms + elliptic": (0.02, 1.0, 0, True),
    "8 ms": (0.008, 1.0, 0, False),
    "5 ms (shipped)": (0.005, 1.0, 0, False),
    "5 ms, friction 0.7": (0.005, 0.7, 0, False),
    "5 ms, friction 2.0": (0.005, 2.0, 0, False),
    "4 ms": (0.004, 1.0, 0, False),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result_dir")
    ap.add_argument("--robot", help="default: the robot named in report.json")
    a = ap.parse_args()
    print(provenance.header(__file__), flush=True)  # commit, command, date, cores
    d = Path(a.result_dir)
    name = a.robot or json.loads((d / "report.json").read_text())["robot"]
    robot = load_robot(name)
    mr = robot.mujoco()
    shipped = copy.copy(mr.model)
    print(f"{'variant':22s} fell   slip mm  CoP margin mm")
    try:
        for label, (tc, mu, noslip, elliptic) in VARIANTS.items():
            m = copy.copy(shipped)
            m.geom_solref[:, 0] = tc
            m.geom_friction[:, 0] = mu
            if elliptic:
                m.opt.cone, m.opt.impratio = 1, 10.0  # mjCONE_ELLIPTIC
            mr.model = m
            res = simulate_result_dir(robot, d, options=SimulationOptions(noslip_iterations=noslip))
            s = res.metrics
            cop = s["min_cop_margin_m"]
            print(
                f"{label:22s} {str(s['fell']):6s} {s['max_foot_slip_m'] * 1e3:7.2f}  "
                f"{cop * 1e3 if cop is not None else float('nan'):8.2f}",
                flush=True,
            )
    finally:
        mr.model = shipped


if __name__ == "__main__":
    main()
