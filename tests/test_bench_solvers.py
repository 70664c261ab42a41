"""tools/bench_solvers.py: one small problem through every solver variant, cropping, table."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pandas as pd

from casretarget.config.problem import problem_from_dict
from casretarget.pipeline import prepare_input
from casretarget.robots.model import load_robot

ROOT = Path(__file__).resolve().parents[1]
TINY = {
    "name": "tiny_bench",
    "robot": "g1",
    "input": {
        "synthetic": {"kind": "squat", "duration_s": 1.0, "depth_deg": 30.0},
        "joint_map": "g1_opensim",
    },
    "dt": 0.04,
    "n_basis": 6,
}


def load_bench():
    spec = importlib.util.spec_from_file_location("bench_solvers", ROOT / "tools/bench_solvers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_crop_keeps_every_per_sample_array_aligned():
    bench = load_bench()
    prob = problem_from_dict(TINY)
    robot = load_robot("g1")
    mapped, _ = prepare_input(prob, robot)
    sub = bench.crop(mapped, 10)
    assert len(sub.time) == 10 and sub.joints.shape == (10, robot.n_joints)
    assert sub.weights.shape == (10, robot.n_joints)
    np.testing.assert_array_equal(sub.joints, mapped.joints[:10])
    assert sub.mapped.shape == mapped.mapped.shape  # per joint, not per sample


def test_run_case_rows_and_markdown():
    bench = load_bench()
    prob = problem_from_dict(TINY)
    robot = load_robot("g1")
    mapped, motion = prepare_input(prob, robot)
    rows = []
    for variant in ("ipopt", "unconstrained"):
        rows.append(bench.run_case(prob, variant, robot, mapped, motion, 2, 60.0, sim=False))
    df = pd.DataFrame(rows)
    for col in ("n_vars", "n_constraints", "build_s", "solve_s", "iterations", "success"):
        assert col in df
    assert (df["repeats"] == 2).all() and (df["n_frames"] == len(mapped.time)).all()
    table = bench.markdown(df)
    assert table.count("\n") == 2 + len(df) and "tiny_bench | ipopt" in table
