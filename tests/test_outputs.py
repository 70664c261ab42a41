"""Outputs: failed solves are reported in report.json with the worst constraint.

Everything here uses a tiny synthetic problem (21 samples, N_B = 5) so it runs in seconds.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from casretarget.cli import main

TINY = {
    "name": "tiny",
    "robot": "g1",
    "input": {
        "synthetic": {"kind": "squat", "duration_s": 1.0, "depth_deg": 40.0},
        "joint_map": "g1_opensim",
    },
    "dt": 0.05,
    "n_basis": 5,
    "solver": {"name": "ipopt", "options": {"max_iter": 2}},
}
RUN = ["--no-sim", "--no-record"]


def problem_file(tmp_path, raw=TINY, name="tiny.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(raw))
    return p


# --- solver failure


def test_max_iterations_gives_failure_report_and_exit_1(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(problem_file(tmp_path)), "--out", str(out), *RUN]) == 1
    assert "FAILED: solver ipopt did not succeed" in capsys.readouterr().out
    rep = json.loads((out / "report.json").read_text())
    assert rep["solver"]["success"] is False
    assert rep["solver"]["status"] == "Maximum_Iterations_Exceeded"
    f = rep["failure"]
    assert f["status"] == "Maximum_Iterations_Exceeded"
    assert isinstance(f["worst_constraint"], str) and f["worst_constraint"]
    assert 0 <= f["worst_sample"] < rep["n_frames"] and f["worst_excess"] > 0
    assert f["worst_constraint"] == f["violations"][0]["constraint"]
    assert f["worst_constraint"] in f["message"] and f"sample {f['worst_sample']}" in f["message"]
    assert (out / "trajectory.csv").is_file()  # the failed result is still written


def test_infeasible_problem_reports_the_constraint(tmp_path):
    raw = {**TINY, "tolerances": {"com_margin_m": 0.5}}  # CoM 50 cm inside the feet: impossible
    raw["solver"] = {"name": "ipopt", "options": {"max_iter": 8}}
    out = tmp_path / "out"
    assert main(["run", str(problem_file(tmp_path, raw)), "--out", str(out), *RUN]) == 1
    rep = json.loads((out / "report.json").read_text())
    assert rep["solver"]["success"] is False
    assert rep["failure"]["worst_constraint"].startswith("com_margin")
