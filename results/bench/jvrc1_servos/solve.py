import dataclasses
import json
import sys
from pathlib import Path

from casretarget.config.problem import load_problem
from casretarget.pipeline import smooth

p = load_problem(Path(__file__).resolve().parents[3] / "problems" / "jvrc1_squat_markers.yaml")
ch = {k: float(v) for k, v in (a.split("=") for a in sys.argv[2:])}
p = dataclasses.replace(p, tolerances=dataclasses.replace(p.tolerances, **ch))
r = smooth(p, "interior-point")
print("it", r.solve.iterations, r.solve.status, "rmse", r.tracking_rmse_rad, ch)
r.trajectory.save(Path(sys.argv[1]))
(Path(sys.argv[1]) / "report.json").write_text(json.dumps({"basis": r.trajectory.spline.to_dict()}))
