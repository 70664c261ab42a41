"""Outputs: failed solves are reported, result folders are replaced atomically, runs repeat.

Everything here uses a tiny synthetic problem (21 samples, N_B = 5) so it runs in seconds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
import yaml

from casretarget.base import atomic
from casretarget.base.errors import ConfigError
from casretarget.base.trajectory import Trajectory
from casretarget.cli import main
from casretarget.config.problem import problem_from_dict
from casretarget.pipeline import smooth, write_outputs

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


def snapshot(d: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted(d.iterdir())}


def leftovers(parent: Path) -> list[str]:
    return sorted(f.name for f in parent.iterdir() if f.name.startswith("."))


@pytest.fixture(scope="module")
def unconstrained_result():
    return smooth(problem_from_dict(TINY), solver="unconstrained")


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
    # CoM 50 cm inside the feet: impossible. The ends at rest off: after 8 iterations their
    # rows are still violated by ~0.5 rad/s (or rad/s^2), which ranks above 0.3 m (raw excess)
    ends_off = {"end_velocity_rad_s": -1.0, "end_acceleration_rad_s2": -1.0}
    raw = {**TINY, "tolerances": {"com_margin_m": 0.5, **ends_off}}
    raw["solver"] = {"name": "ipopt", "options": {"max_iter": 8}}
    out = tmp_path / "out"
    assert main(["run", str(problem_file(tmp_path, raw)), "--out", str(out), *RUN]) == 1
    rep = json.loads((out / "report.json").read_text())
    assert rep["solver"]["success"] is False
    assert rep["failure"]["worst_constraint"].startswith("com_margin")


# --- atomic result folders


class Boom(RuntimeError):
    pass


def test_failure_while_writing_keeps_the_previous_result(
    tmp_path, monkeypatch, unconstrained_result
):
    out = tmp_path / "res"
    write_outputs(unconstrained_result, out, record=False, figures=False)
    before = snapshot(out)
    assert {"report.json", "trajectory.csv", "coefficients.csv", "residuals.csv"} <= set(before)

    def half_save(self, directory):  # writes one file, then dies
        (Path(directory) / "trajectory.csv").write_text("time\n0\n")
        raise Boom("disk full")

    monkeypatch.setattr(Trajectory, "save", half_save)
    with pytest.raises(Boom):
        write_outputs(unconstrained_result, out, record=False, figures=False)
    assert snapshot(out) == before
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("exc, code", [(KeyboardInterrupt, 130), (Boom, 3)])
def test_cli_interrupted_while_writing(tmp_path, monkeypatch, capsys, exc, code):
    out = tmp_path / "res"
    raw = {**TINY, "solver": {"name": "unconstrained"}}
    p = problem_file(tmp_path, raw)
    assert main(["run", str(p), "--out", str(out), *RUN]) == 0
    before = snapshot(out)

    def dies(*args, **kwargs):
        raise exc("stop")

    monkeypatch.setattr(Trajectory, "save", dies)
    assert main(["run", str(p), "--out", str(out), *RUN]) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1
    assert snapshot(out) == before
    assert leftovers(tmp_path) == []


def test_swap_keeps_the_previous_result_until_the_new_one_is_in_place(
    tmp_path, monkeypatch, unconstrained_result
):
    """At the moment the new folder is renamed to the result's name the previous result still
    exists (moved aside, complete), and if that rename fails it is put back: a swap that
    deleted the old folder first would lose the result on a crash there."""
    out = tmp_path / "res"
    write_outputs(unconstrained_result, out, record=False, figures=False)
    before = snapshot(out)
    real_rename = os.rename
    seen = []

    def checked_rename(src, dst):
        if Path(dst) == out and Path(src).name.endswith(".tmp"):
            aside = [d for d in tmp_path.iterdir() if d.name.startswith(".res.") and d.is_dir()]
            aside = [d for d in aside if not d.name.endswith(".tmp")]
            seen.append([snapshot(d) for d in aside])
            raise Boom("power cut")
        real_rename(src, dst)

    monkeypatch.setattr(atomic.os, "rename", checked_rename)
    with pytest.raises(Boom):
        write_outputs(unconstrained_result, out, record=False, figures=False)
    assert seen == [[before]]  # the old result, whole, beside the target
    assert snapshot(out) == before and leftovers(tmp_path) == []


def test_replace_dir_result_is_exactly_the_new_content(tmp_path):
    out = tmp_path / "r"
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("1")
        (tmp / "a.csv").write_text("a")
    assert snapshot(out) == {"a.csv": b"a", "report.json": b"1"}
    with atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("2")
    assert snapshot(out) == {"report.json": b"2"} and leftovers(tmp_path) == []
    with pytest.raises(Boom), atomic.replace_dir(out) as tmp:
        (tmp / "report.json").write_text("3")
        raise Boom("late")
    assert snapshot(out) == {"report.json": b"2"} and leftovers(tmp_path) == []
    (out / "report.json").unlink()
    with atomic.replace_dir(out) as tmp:  # an empty folder may be replaced
        (tmp / "report.json").write_text("4")
    assert snapshot(out) == {"report.json": b"4"}


def test_atomic_write_text_never_leaves_a_torn_file(tmp_path, monkeypatch):
    path = tmp_path / "report.json"
    atomic.atomic_write_text(path, "old")
    real = Path.write_text

    def torn(self, data, *args, **kwargs):
        real(self, data[: len(data) // 2])
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", torn)
    with pytest.raises(KeyboardInterrupt):
        atomic.atomic_write_text(path, "brand new content")
    monkeypatch.undo()
    assert path.read_text() == "old" and sorted(f.name for f in tmp_path.iterdir()) == [path.name]
    atomic.atomic_write_text(path, "new")
    assert path.read_text() == "new"


def test_replacing_drops_stale_files_and_refuses_foreign_folders(tmp_path, unconstrained_result):
    out = tmp_path / "res"
    write_outputs(unconstrained_result, out, record=False, figures=False)
    (out / "recording.rrd").write_text("from an older run")
    write_outputs(unconstrained_result, out, record=False, figures=False)
    assert not (out / "recording.rrd").exists()  # would not match the new trajectory
    assert (out.stat().st_mode & 0o777) == (0o777 & ~_umask())
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not a casretarget result: refusing to replace"):
        write_outputs(unconstrained_result, foreign, record=False, figures=False)
    assert snapshot(foreign) == {"notes.txt": b"mine"}
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="exists and is not a folder"):
        atomic.check_replaceable(tmp_path / "file")


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_cli_refuses_foreign_output_before_solving(tmp_path, capsys, monkeypatch):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    monkeypatch.setattr("casretarget.pipeline.smooth", lambda *a, **k: pytest.fail("solved"))
    assert main(["run", str(problem_file(tmp_path)), "--out", str(out), *RUN]) == 2
    assert "refusing to replace" in capsys.readouterr().err
    assert snapshot(out) == {"notes.txt": b"mine"}


class FakeSim:
    metrics = {"fell": False, "duration_s": 1.0}


def test_simulate_command_writes_atomically(tmp_path, monkeypatch, unconstrained_result):
    res = tmp_path / "res"
    write_outputs(unconstrained_result, res, record=False, figures=False)
    monkeypatch.setattr("casretarget.check.simulate.simulate_result_dir", lambda *a, **k: FakeSim())
    copy = tmp_path / "copy"
    assert main(["simulate", str(res), "--out", str(copy)]) == 0
    assert set(snapshot(copy)) == set(snapshot(res))
    assert json.loads((copy / "report.json").read_text())["simulation"]["fell"] is False
    assert "simulation" not in json.loads((res / "report.json").read_text())
    before = snapshot(copy)

    def dies(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("shutil.copy2", dies)
    assert main(["simulate", str(res), "--out", str(copy)]) == 130
    assert snapshot(copy) == before and leftovers(tmp_path) == []
    assert main(["simulate", str(res)]) == 0  # in place: only report.json is replaced
    assert json.loads((res / "report.json").read_text())["simulation"]["duration_s"] == 1.0
    # In place and interrupted while report.json is written: the old report stays whole (a
    # plain write_text would leave half a JSON file).
    before = snapshot(res)
    real = Path.write_text

    def torn(self, data, *args, **kwargs):
        real(self, data[: len(data) // 2])
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", torn)
    assert main(["simulate", str(res)]) == 130
    monkeypatch.setattr(Path, "write_text", real)
    assert snapshot(res) == before and leftovers(res) == [] and leftovers(tmp_path) == []


def test_sweep_interrupted_writes_nothing(tmp_path, monkeypatch):
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "sweep_n_basis.csv").write_text("previous")

    def dies(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("casretarget.sweep.smooth", dies)
    p = problem_file(tmp_path)
    assert main(["sweep", str(p), "--n-basis", "5,6", "--out", str(out)]) == 130
    assert snapshot(out) == {"sweep_n_basis.csv": b"previous"} and leftovers(tmp_path) == []


# --- same input, same output


TIMING_KEYS = ("_time_s", "real_time_factor")


def without_timings(x):
    """``report.json`` content without wall-clock entries (keys ending ``_time_s`` ...)."""
    if isinstance(x, dict):
        return {k: without_timings(v) for k, v in x.items() if not k.endswith(TIMING_KEYS)}
    if isinstance(x, list):
        return [without_timings(v) for v in x]
    return x


def test_two_runs_give_byte_identical_trajectories(tmp_path):
    """Three runs of a solve to convergence (44 Ipopt iterations), one in another process with
    another hash seed: exit 0 each, byte-identical tables, equal reports except timings."""
    raw = {**TINY, "solver": {"name": "ipopt", "options": {"max_iter": 200}}}
    p = problem_file(tmp_path, raw)
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert main(["run", str(p), "--out", str(a), *RUN]) == 0
    assert main(["run", str(p), "--out", str(b), *RUN]) == 0
    env = {**os.environ, "PYTHONHASHSEED": "12345"}  # another process, other set/dict orders
    root = str(Path(__file__).resolve().parent.parent)  # this checkout, not an installed copy
    env["PYTHONPATH"] = os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])
    cmd = [sys.executable, "-m", "casretarget.cli", "run", str(p), "--out", str(c), *RUN]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    rep = json.loads((a / "report.json").read_text())
    assert rep["solver"]["success"] is True and rep["solver"]["iterations"] > 20
    for name in ("trajectory.csv", "coefficients.csv", "residuals.csv"):
        ref = (a / name).read_bytes()
        assert (b / name).read_bytes() == ref, name
        assert (c / name).read_bytes() == ref, name
    for d in (b, c):
        other = json.loads((d / "report.json").read_text())
        assert without_timings(other) == without_timings(rep)
    assert "solve_time_s" in rep["solver"] and "solve_time_s" not in without_timings(rep)["solver"]


def test_run_summary_reads_in_mm_deg_and_percent():
    """The end-of-run summary converts report values (SI in report.json) to mm, deg, %."""
    from casretarget.cli import readable

    assert readable("foot_height_m", 0.00100003) == "foot_height 1 mm"
    assert readable("foot_tilt_rad", 0.008726646) == "foot_tilt 0.5 deg"
    assert readable("joint_velocity_rad_s", 0.0) == "joint_velocity 0 deg/s"
    assert readable("end_acceleration_rad_s2", 0.15) == "end_acceleration 8.59 deg/s^2"
    assert readable("end_base_speed_m_s", 0.005) == "end_base_speed 5 mm/s"
    assert readable("end_base_acceleration_m_s2", 0.1) == "end_base_acceleration 100 mm/s^2"
    assert readable("static_torque_ratio", 0.8) == "static_torque 80 %"
    assert readable("zmp_undefined_samples", 0) == "zmp_undefined_samples 0"


def test_residuals_carry_what_the_plan_asks_of_the_robot(tmp_path, unconstrained_result):
    """residuals.csv: the plan's inverse dynamics per sample. The soles together carry the
    weight plus the vertical inertia force (this 1 s squat: -17 % .. +30 %; the CoM starts
    and ends at rest, so the time average is the weight); each sole's CoP is under that sole."""
    out = tmp_path / "res"
    write_outputs(unconstrained_result, out, record=False, figures=False)
    table = pd.read_csv(out / "residuals.csv")
    robot = unconstrained_result.robot
    weight = pin.computeTotalMass(robot.model) * 9.81
    fz = table["planned_left_fz_n"] + table["planned_right_fz_n"]
    assert (fz > 0.7 * weight).all() and (fz < 1.4 * weight).all() and np.ptp(fz) > 0.2 * weight
    assert abs(np.trapezoid(fz, table["time"]) / np.ptp(table["time"]) / weight - 1) < 0.02
    assert (table["planned_torque_ratio"] > 0).all()
    left, right = table["planned_left_cop_y_m"].mean(), table["planned_right_cop_y_m"].mean()
    assert left > 0.05 > -0.05 > right
    assert table["planned_cop_x_m"].notna().all() and table["planned_cop_y_m"].notna().all()


@pytest.mark.parametrize("mode", ["inverse_dynamics", "none"])
def test_feedforward_reaches_the_simulation_from_cli_and_problem_file(tmp_path, monkeypatch, mode):
    """`casretarget simulate --feedforward MODE` and `simulation.feedforward` in the problem
    file both reach the MuJoCo check, which reports the mode it used; a bad mode is refused
    by argparse (exit 2) before anything runs."""
    import casretarget.check.simulate as sim

    real = sim.simulate
    seen = []

    def spy(robot, trajectory, hold_s=1.0, options=None):
        seen.append(options.feedforward)
        return real(robot, trajectory, hold_s=0.0, options=options)

    monkeypatch.setattr(sim, "simulate", spy)
    p = problem_file(tmp_path, {**TINY, "simulation": {"hold_s": 0.0, "feedforward": mode}})
    out = tmp_path / "run"
    assert main(["run", str(p), "--out", str(out), "--no-record", "--solver", "unconstrained"]) in (
        0,
        1,
    )
    assert seen == [mode]
    assert json.loads((out / "report.json").read_text())["simulation"]["feedforward"] == mode
    other = "gravity"
    assert main(["simulate", str(out), "--feedforward", other, "--hold", "0"]) in (0, 1)
    assert seen == [mode, other]
    assert json.loads((out / "report.json").read_text())["simulation"]["feedforward"] == other
    with pytest.raises(SystemExit) as e:
        main(["simulate", str(out), "--feedforward", "bogus"])
    assert e.value.code == 2
