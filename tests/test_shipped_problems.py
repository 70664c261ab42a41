"""Every shipped problem file (``problems/*.yaml``) loads and validates, and the embedded demo
runs through the whole pipeline (solve, tolerance check, MuJoCo check, outputs).

The full-size demo solve (401 frames, N_B 30, ~25 s) is marked ``slow``; it stays part of the
default test command (README), ``-m "not slow"`` leaves it out.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from casretarget.base.errors import DataWarning
from casretarget.cli import main
from casretarget.config.problem import check_n_basis, load_problem
from casretarget.fpca.pipeline import load_fpca_config
from casretarget.pipeline import prepare_input, within_tolerance
from casretarget.robots.model import load_robot

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
SHIPPED = sorted(p.name for p in PROBLEMS.glob("*.yaml"))
FPCA = {"g1_squat_fpca.yaml"}
# MuJoCo check of the demo's Ipopt result: measured slip 1.08 mm, base drift 27 mm, joint
# tracking 0.0034 rad (20 ms contacts: slip several mm); bounds about 2x that [m, m, rad].
SIM_BOUNDS = {"max_foot_slip_m": 0.0025, "base_drift_m": 0.05, "tracking_rmse_rad": 0.008}


def _needs_data(path: Path) -> bool:
    return "mocap:" in path.read_text()


def test_the_readme_problems_are_shipped():
    assert set(SHIPPED) >= {
        "demo_squat.yaml",
        "g1_squat_opencap.yaml",
        "talos_squat_opencap.yaml",
        "g1_squats1_full.yaml",
        "g1_squat_fpca.yaml",
    }


@pytest.mark.parametrize("name", sorted(set(SHIPPED) - FPCA))
def test_shipped_problem_loads_and_its_input_fits_the_basis(name, request):
    """Loading checks fields, robot, joint map, joint names and the input file; preparing the
    input checks N_B against the samples (4 <= N_B <= samples) and the targets' shape."""
    path = PROBLEMS / name
    if _needs_data(path):
        request.getfixturevalue("mocap_dir")  # skips without the recordings
    problem = load_problem(path)
    assert problem.name == path.stem  # results/<name>/ is the file's name
    tol = problem.tolerances.as_dict()
    # < 0: term (or rows) off
    switches = {"zmp_margin_m", "leg_torque_ratio", "end_velocity_rad_s", "end_acceleration_rad_s2",
                "end_base_speed_m_s", "end_base_rate_rad_s", "end_base_acceleration_m_s2",
                "end_base_angular_acceleration_rad_s2", "torque_ratio", "cop_margin_m"}  # fmt: skip
    assert all(v > 0 for k, v in tol.items() if k not in switches)
    robot = load_robot(problem.robot)
    if problem.name == "g1_squat_video":  # faster than the slow-down scan's 4x: said
        with pytest.warns(DataWarning, match=r"slowdown: auto: no factor up to 4"):
            mapped, motion = prepare_input(problem, robot)
    else:
        mapped, motion = prepare_input(problem, robot)
    check_n_basis(problem, mapped.n_frames)
    assert mapped.joints.shape == (mapped.n_frames, robot.n_joints)
    np.testing.assert_allclose(np.diff(mapped.time), problem.dt, rtol=1e-9)
    assert np.isfinite(mapped.joints[mapped.weights > 0]).mean() > 0.99


@pytest.mark.parametrize("name", sorted(FPCA))
def test_shipped_fpca_problem_loads(name, request):
    path = PROBLEMS / name
    if _needs_data(path):
        request.getfixturevalue("mocap_dir")
    cfg = load_fpca_config(path)
    assert cfg.name == path.stem
    assert len(cfg.classes) >= 2 and all(len(v) >= 2 for v in cfg.classes.values())


@pytest.mark.slow
def test_demo_runs_through_the_whole_pipeline(tmp_path):
    """``casretarget run problems/demo_squat.yaml`` (no recording: tested in
    test_recording.py): exit 0, Ipopt succeeds, every max violation recomputed from the
    written trajectory is within the tolerances, and the MuJoCo check stands, does not slip
    and tracks (measured: tracking 0.032 rad; MuJoCo: SIM_BOUNDS)."""
    out = tmp_path / "demo"
    assert main(["run", str(PROBLEMS / "demo_squat.yaml"), "--out", str(out), "--no-record"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["solver"]["success"] is True and rep["solver"]["status"] == "Solve_Succeeded"
    assert rep["n_frames"] == 401 and rep["n_basis"] == 30
    problem = load_problem(PROBLEMS / "demo_squat.yaml")
    assert all(within_tolerance(rep["max_violation"], problem.tolerances).values())
    assert all(rep["within_tolerance"].values())
    assert rep["max_violation"]["foot_height_m"] <= 1.01e-3
    assert rep["max_violation"]["foot_slip_m"] <= 1.01e-3
    assert rep["max_violation"]["com_min_margin_m"] >= 0.02 - 1e-4
    assert 0 < rep["tracking_rmse_rad"] < 0.05
    traj = pd.read_csv(out / "trajectory.csv")
    assert len(traj) == 401 and np.isfinite(traj.to_numpy()).all()
    sim = rep["simulation"]
    assert sim["fell"] is False
    assert sim["max_foot_slip_m"] < SIM_BOUNDS["max_foot_slip_m"]
    assert sim["base_drift_m"] < SIM_BOUNDS["base_drift_m"]
    assert sim["tracking_rmse_rad"] < SIM_BOUNDS["tracking_rmse_rad"]
    for f in ("coefficients.csv", "residuals.csv"):  # figures: with recording only
        assert (out / f).stat().st_size > 0, f
