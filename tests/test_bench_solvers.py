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


def test_bench_writes_provenance_and_no_hard_coded_timing(tmp_path):
    """solvers.csv/md come with a sidecar naming the commit, the exact command, the date and
    the cores; the file's digest is in it; the unconstrained row has no invented solve time
    or iteration count; caps and options are columns."""
    import json
    import os
    import subprocess

    import yaml

    bench = load_bench()
    prob = tmp_path / "tiny_bench.yaml"
    prob.write_text(yaml.safe_dump(TINY))
    out = tmp_path / "bench"
    argv = ["--problems", str(prob), "--solvers", "ipopt,unconstrained", "--skip-scaling"]
    argv += ["--no-sim", "--repeat", "1", "--out", str(out)]
    bench.main(argv)
    df = pd.read_csv(out / "solvers.csv")
    unc = df[df["solver"] == "unconstrained"].iloc[0]
    assert np.isnan(unc["solve_s"]) and np.isnan(unc["iterations"]) and unc["wall_s"] > 0
    ipo = df[df["solver"] == "ipopt"].iloc[0]
    assert ipo["solve_s"] > 0 and ipo["iterations"] >= 1 and ipo["wall_s"] >= ipo["solve_s"]
    assert ipo["max_iter"] == json.loads(ipo["options"])["max_iter"]
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    for name in ("solvers.csv", "solvers.md"):
        meta = json.loads((out / f"{name}.meta.json").read_text())
        assert meta["file"] == name and meta["stale"] is None
        assert meta["commit"] == (head or "unknown")
        assert meta["command"] == "python tools/bench_solvers.py " + " ".join(argv)
        assert meta["date_utc"].endswith("Z") and meta["date_utc"][:4].isdigit()
        assert meta["machine"]["nproc"] == len(os.sched_getaffinity(0))
        assert meta["penalty_max_iter"] == 500  # per round, as the CLI
        assert bench.provenance.check(out / name) is None
    (out / "solvers.csv").write_text("edited by hand\n")
    assert "changed since it was stamped" in bench.provenance.check(out / "solvers.csv")
