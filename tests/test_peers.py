"""Peer baselines (casretarget.peers, tools/bench_peers.py): per-frame mink IK and two-step."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip(
    "mink",
    reason="mink is not installed (optional peer-baseline dependency: pip install -e '.[test]')",
)

from casretarget import peers  # noqa: E402
from casretarget.base.errors import ConfigError  # noqa: E402
from casretarget.base.trajectory import Trajectory  # noqa: E402
from casretarget.check.evaluation import max_violation  # noqa: E402
from casretarget.config.problem import problem_from_dict  # noqa: E402
from casretarget.pipeline import prepare_input  # noqa: E402
from casretarget.robots.model import load_robot  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# MuJoCo slip of the IK squat: measured 0.66 mm (5 ms contacts); bound with a 3x margin [m].
SIM_SLIP_BOUND_M = 0.002
SMALL = {
    "name": "small_squat",
    "robot": "g1",
    "input": {
        "synthetic": {"kind": "squat", "duration_s": 2.0, "depth_deg": 60.0},
        "joint_map": "g1_opensim",
    },
    "dt": 0.02,
    "n_basis": 10,
}


@pytest.fixture(scope="module")
def small():
    problem = problem_from_dict(SMALL)
    robot = load_robot("g1")
    mapped, motion = prepare_input(problem, robot)
    return problem, robot, mapped, motion


def load_bench():
    spec = importlib.util.spec_from_file_location("bench_peers", ROOT / "tools/bench_peers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("iterations", [1, 5])
def test_ik_keeps_feet_limits_and_tracks(small, iterations):
    problem, robot, mapped, _ = small
    r = peers.mapped_ik(robot, mapped, peers.IKOptions(iterations=iterations))
    traj = r.trajectory
    assert traj.spline is None and traj.coefficients is None  # per-sample, nothing fitted
    assert traj.joint_names == robot.joint_names
    assert np.array_equal(traj.time, mapped.time)
    mv = max_violation(robot, traj)
    assert mv["foot_tilt_rad"] < 1e-3
    tol = 1e-3 if iterations == 1 else 1e-4  # the problem tolerance is 1 mm
    assert mv["foot_height_m"] < tol
    assert mv["foot_slip_m"] < tol
    assert mv["joint_limit_rad"] < 1e-6
    assert mv["com_outside_support_m"] == 0.0
    standing = Trajectory(
        traj.time,
        traj.base_pos,
        traj.base_quat,
        np.tile(robot.standing[7:], (len(traj.time), 1)),
        list(robot.joint_names),
    )
    assert peers.tracking_rmse(traj, mapped) < 0.5 * peers.tracking_rmse(standing, mapped)
    assert r.frames_per_s > 0 and r.solve_time_s > 0


def test_ik_reaches_feasible_targets_matched_by_name(small):
    """Arm/waist targets are reachable with the feet fixed: IK must hit them joint by joint."""
    _, robot, _, _ = small
    q = robot.standing[7:].copy()
    moves = {
        "left_shoulder_pitch_joint": -0.6,
        "right_shoulder_roll_joint": -0.4,
        "left_elbow_joint": 0.5,
        "right_wrist_yaw_joint": 0.3,
    }
    for jn, v in moves.items():
        q[robot.joint_index(jn)] = v
    t = np.arange(20) * 0.01
    r = peers.per_frame_ik(
        robot, t, np.tile(q, (20, 1)), options=peers.IKOptions(iterations=5, com_cost=0.0)
    )
    np.testing.assert_allclose(r.trajectory.joints[-1], q, atol=2e-3)
    np.testing.assert_allclose(r.trajectory.base_pos[-1], robot.standing[:3], atol=2e-3)


def test_ik_missing_targets_hold_and_bad_shapes(small):
    _, robot, _, _ = small
    targets = np.tile(robot.standing[7:], (5, 1))
    targets[:, 0] = np.nan  # no target for joint 0: held, not NaN
    r = peers.per_frame_ik(robot, np.arange(5) * 0.01, targets)
    assert np.all(np.isfinite(r.trajectory.joints))
    with pytest.raises(ConfigError, match="targets must be"):
        peers.per_frame_ik(robot, np.arange(4) * 0.01, targets)
    with pytest.raises(ConfigError, match="iterations"):
        peers.per_frame_ik(robot, np.arange(5) * 0.01, targets, options=peers.IKOptions(0))


def test_two_step_restores_contacts(small):
    problem, robot, mapped, motion = small
    sm, ik = peers.two_step(problem, robot, mapped, motion, peers.IKOptions(iterations=5))
    assert sm.solve.name == "unconstrained"
    mv_sm = max_violation(robot, sm.trajectory)
    mv_ik = max_violation(robot, ik.trajectory)
    assert mv_ik["foot_height_m"] < 1e-4 and mv_ik["foot_slip_m"] < 1e-4
    assert mv_ik["foot_slip_m"] < mv_sm["foot_slip_m"]


def _central_rms(traj: Trajectory) -> tuple[float, float]:
    """Velocity and acceleration RMS [rad/s, rad/s^2] by hand: central differences inside,
    one-sided at the ends (uniform samples)."""
    q, dt = traj.joints, traj.time[1] - traj.time[0]

    def diff(x):
        d = np.empty_like(x)
        d[1:-1] = (x[2:] - x[:-2]) / (2 * dt)
        d[0], d[-1] = (x[1] - x[0]) / dt, (x[-1] - x[-2]) / dt
        return d

    v = diff(q)
    a = diff(v)
    return float(np.sqrt(np.mean(v**2))), float(np.sqrt(np.mean(a**2)))


def test_evaluate_and_smoothness(small):
    """The row's values, recomputed here: tracking RMSE over the mapped samples, finite
    difference smoothness, the max-violation block, the tolerance verdict, a standing-safe
    MuJoCo check."""
    from casretarget.pipeline import within_tolerance

    problem, robot, mapped, _ = small
    traj = peers.mapped_ik(robot, mapped).trajectory
    row = peers.evaluate(robot, problem, mapped, traj, simulate=True)
    assert row["n_frames"] == mapped.n_frames == traj.n_frames
    used = (mapped.weights > 0) & np.isfinite(mapped.joints)
    err = (traj.joints - mapped.joints)[used]
    assert row["tracking_rmse_rad"] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-12)
    vel, acc = _central_rms(traj)
    assert row["joint_velocity_rms_rad_s"] == pytest.approx(vel, rel=1e-9)
    assert row["joint_acceleration_rms_rad_s2"] == pytest.approx(acc, rel=1e-9)
    mv = max_violation(robot, traj)
    for k, v in mv.items():  # a count keeps its name; every maximum is max_<key>
        key = k if k == "zmp_undefined_samples" else f"max_{k}"
        assert row[key] == pytest.approx(v, rel=1e-12, abs=1e-15, nan_ok=True), k
    wt = within_tolerance(mv, problem.tolerances)
    assert row["within_tolerance"] is all(wt.values())
    assert row["outside_tolerance"].split(";") == ([k for k, ok in wt.items() if not ok] or [""])
    # IK keeps the soles on the floor, so MuJoCo neither falls nor slips (see SIM_SLIP_BOUND_M).
    assert row["sim_fell"] is False and row["sim_fell_reason"] is None
    assert 0 <= row["sim_max_foot_slip_m"] < SIM_SLIP_BOUND_M
    assert row["sim_min_cop_margin_m"] > 0
    # constant-velocity ramp: velocity RMS = slope, acceleration ~ 0
    t = np.linspace(0, 1, 11)
    ramp = Trajectory(t, np.zeros((11, 3)), np.tile([0, 0, 0, 1.0], (11, 1)), 2 * t[:, None], ["j"])
    v, a = peers.smoothness(ramp)
    assert v == pytest.approx(2.0) and a == pytest.approx(0.0, abs=1e-9)
    # a parabola q = t^2: velocity 2t (exact for central differences), acceleration 2 inside
    quad = Trajectory(
        t, np.zeros((11, 3)), np.tile([0, 0, 0, 1.0], (11, 1)), (t**2)[:, None], ["j"]
    )
    assert peers.smoothness(quad) == pytest.approx(_central_rms(quad), rel=1e-12)


def test_bench_quick_writes_csv_png_and_reuses(small, tmp_path):
    bench = load_bench()
    problem, robot, mapped, _ = small
    prob_file = tmp_path / "small.yaml"
    prob_file.write_text(json.dumps(SMALL))  # JSON is YAML
    out = tmp_path / "bench"
    # a fake `casretarget run` folder (an IK trajectory labelled ipopt) to reuse
    run_dir = tmp_path / "runs" / "small_squat"
    traj = peers.mapped_ik(robot, mapped).trajectory
    traj.save(run_dir)
    rep = {
        "problem": "small_squat",
        "n_basis": 10,
        "solver": {
            "name": "ipopt",
            "status": "Solve_Succeeded",
            "build_time_s": 1.0,
            "solve_time_s": 3.0,
        },
    }
    (run_dir / "report.json").write_text(json.dumps(rep))
    code = bench.main(
        [
            str(prob_file),
            "--methods",
            "ik1,twostep1,ipopt",
            "--out",
            str(out),
            "--reuse",
            str(tmp_path / "runs"),
            "--no-sim",
        ]
    )
    assert code == 0
    rows = list(csv.DictReader((out / "peers.csv").open()))
    assert [r["method"] for r in rows] == ["ik1", "twostep1", "ipopt"]
    assert rows[2]["source"].startswith("reused") and float(rows[2]["wall_s"]) == 4.0
    assert float(rows[2]["frames_per_s"]) == pytest.approx(mapped.n_frames / 4.0)
    assert (out / "peers.png").stat().st_size > 1000
    # provenance: the stamp names the command and the reused folder (not fresh numbers)
    for name in ("peers.csv", "peers.png"):
        meta = json.loads((out / f"{name}.meta.json").read_text())
        assert meta["command"].startswith("python tools/bench_peers.py ")
        assert "--reuse" in meta["command"] and meta["reuse"] == str(tmp_path / "runs")
        assert meta["reused"] == [rows[2]["source"]] and len(meta["commit"]) in (7, 40)
        assert bench.provenance.check(out / name) is None
    assert rows[2]["options"] == rows[2]["max_iter"] == ""  # the reused report had none
    assert (out / "small_squat" / "ik1" / "trajectory.csv").is_file()
    (out / "peers.png").unlink()
    assert bench.main(["--out", str(out), "--plot-only"]) == 0  # redraw from the CSV
    assert (out / "peers.png").is_file()
    # a mismatching run folder (other frames) is not reused
    assert (
        bench.find_reusable(tmp_path / "runs", problem, "ipopt", bench.crop_mapped(mapped, 30))
        is None
    )


def test_bench_skips_missing_recording(tmp_path, monkeypatch):
    bench = load_bench()
    monkeypatch.setenv("CASRETARGET_MOCAP_DIR", str(tmp_path / "nowhere"))
    raw = {
        **SMALL,
        "name": "needs_data",
        "input": {"file": "mocap:x/y.mot", "joint_map": "g1_opensim"},
    }
    p = tmp_path / "needs_data.yaml"
    p.write_text(json.dumps(raw))
    code = bench.main([str(p), "--methods", "ik1", "--out", str(tmp_path / "b"), "--no-sim"])
    assert code == 0
    rows = list(csv.DictReader((tmp_path / "b" / "peers.csv").open()))
    assert rows[0]["note"].startswith("skipped")
