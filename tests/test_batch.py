"""``casretarget batch``: parallel runs equal single runs, the cache, failures, Ctrl-C, Ray.

Problems are tiny synthetic squats (1 s at 50 Hz, N_B 8) with the ``unconstrained`` solver
(about 1 s each): the batch machinery is under test, not the solver.
"""

from __future__ import annotations

import io
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from casretarget import batch
from casretarget.cli import EXPORT_FORMATS, EXPORT_FPS, main
from casretarget.config.problem import load_problem
from casretarget.output.export import DEFAULT_FPS, FORMATS

TINY = """name: {name}
robot: g1
input:
  synthetic: {{kind: squat, duration_s: 1.0, depth_deg: {depth}}}
  joint_map: g1_opensim
dt: 0.02
n_basis: {n_basis}
solver: {{name: unconstrained}}
"""


def write_problem(folder: Path, name: str, depth: float = 40.0, n_basis: int = 8) -> Path:
    """A tiny synthetic problem file (``n_basis`` > 51 samples fails at solve time)."""
    p = folder / f"{name}.yaml"
    p.write_text(TINY.format(name=name, depth=depth, n_basis=n_basis))
    return p


def mtimes(out: Path, names) -> dict:
    return {n: (out / n / "trajectory.csv").stat().st_mtime_ns for n in names}


def test_cli_constants_match_the_export_module():
    assert EXPORT_FORMATS == tuple(FORMATS)
    assert EXPORT_FPS == DEFAULT_FPS


def test_batch_jobs2_equals_run_then_cache_change_and_force(tmp_path, capsys):
    probs = tmp_path / "problems"
    probs.mkdir()
    files = [write_problem(probs, "a", 40), write_problem(probs, "b", 55)]
    files.append(write_problem(probs, "bad", 40, n_basis=200))  # fails inside the worker
    out = tmp_path / "out"
    args = ["batch", *map(str, files), "--jobs", "2", "--out", str(out), "--no-sim"]
    assert main([*args, "--no-record", "--no-progress"]) == 1  # one failed, listed
    printed = capsys.readouterr().out
    assert "FAILED bad" in printed and "deg" in printed
    df = pd.read_csv(out / "summary.csv")
    assert list(df.columns) == batch.SUMMARY_COLUMNS
    assert list(df["name"]) == ["a", "b", "bad"]
    bad = df.set_index("name").loc["bad"]
    assert not bad["success"] and "n_basis" in bad["error"].lower().replace(" ", "_")
    assert not (out / "bad").exists()
    # the batch result is the single run's result (same pipeline, other process)
    from casretarget.pipeline import run

    run(load_problem(files[1]), tmp_path / "single_b", simulate=False, record=False)
    a = pd.read_csv(out / "b" / "trajectory.csv")
    s = pd.read_csv(tmp_path / "single_b" / "trajectory.csv")
    np.testing.assert_allclose(a.to_numpy(), s.to_numpy(), atol=1e-9)
    rmse = df.set_index("name").loc["b", "tracking_rmse_rad"]
    import json

    assert rmse == pytest.approx(
        json.loads((out / "b/report.json").read_text())["tracking_rmse_rad"]
    )
    assert (out / "summary.md").read_text().count("\n| ") == 4  # header + 3 rows
    assert (out / "summary.png").stat().st_size > 10_000

    # rerun: a and b are cached (untouched), bad is tried again
    before = mtimes(out, ["a", "b"])
    files[2].write_text(files[2].read_text().replace("n_basis: 200", "n_basis: 8"))
    assert main([*args, "--no-record", "--no-progress", "--jobs", "1"]) == 0
    assert mtimes(out, ["a", "b"]) == before
    df = pd.read_csv(out / "summary.csv").set_index("name")
    assert df["cached"].to_dict() == {"a": True, "b": True, "bad": False}

    # a changed problem file is recomputed, the others stay cached
    files[0].write_text(files[0].read_text() + "# edited\n")
    assert main([*args, "--no-record", "--no-progress", "--jobs", "1"]) == 0
    after = mtimes(out, ["a", "b"])
    assert after["b"] == before["b"] and after["a"] != before["a"]
    # a result made without the MuJoCo check does not stand in for one with it: key differs
    key_sim = batch.task_key(load_problem(files[1]), simulate=True, record=False)
    key_nosim = batch.task_key(load_problem(files[1]), simulate=False, record=False)
    assert key_sim != key_nosim

    # --force recomputes everything
    assert main([*args, "--no-record", "--no-progress", "--jobs", "1", "--force"]) == 0
    assert all(v != after[k] for k, v in mtimes(out, ["a", "b"]).items())
    assert not pd.read_csv(out / "summary.csv")["cached"].any()


def test_input_digest_follows_the_input(tmp_path):
    p1 = load_problem(write_problem(tmp_path, "x", 40))
    (tmp_path / "y").mkdir()
    p2 = load_problem(write_problem(tmp_path / "y", "x", 40))
    p3 = load_problem(write_problem(tmp_path, "z", 45))
    assert batch.input_digest(p1) == batch.input_digest(p2)
    assert batch.input_digest(p1) != batch.input_digest(p3)


@pytest.mark.parametrize(
    "extra",
    [
        ["missing.yaml"],
        ["--glob", "nothing*.yaml"],
        ["DUP", "DUP2"],
        ["A", "--export", "fbx"],
        ["A", "--jobs", "0"],
    ],
)
def test_bad_input_exits_2_and_writes_nothing(tmp_path, extra, capsys):
    a = write_problem(tmp_path, "a")
    dup = tmp_path / "dup"
    dup.mkdir()
    d2 = write_problem(dup, "a")
    repl = {"A": str(a), "DUP": str(a), "DUP2": str(d2)}
    extra = [repl.get(x, x) for x in extra]
    out = tmp_path / "out"
    assert main(["batch", *extra, "--out", str(out), "--no-sim", "--no-record"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("casretarget: error:") and err.count("\n") == 1
    assert not out.exists()


def test_ray_missing_says_how_to_install(tmp_path, monkeypatch, capsys):
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *a, **k):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    a = write_problem(tmp_path, "a")
    assert main(["batch", str(a), "--engine", "ray", "--out", str(tmp_path / "o")]) == 2
    assert "pip install 'casretarget[cluster]'" in capsys.readouterr().err


def test_interrupt_keeps_finished_folders_and_reports_them(tmp_path, monkeypatch):
    files = [write_problem(tmp_path, n, 40 + i) for i, n in enumerate("abc")]
    out = tmp_path / "out"
    tasks = batch.plan_tasks(files, out, simulate=False, record=False)
    real = batch.run_task

    def interrupted_on_b(task):
        if task.name == "b":
            (out / ".b.partial.tmp").mkdir()  # what a killed worker leaves behind
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(batch, "run_task", interrupted_on_b)
    with pytest.raises(KeyboardInterrupt):
        batch.run_batch(tasks, out, jobs=1, progress=False)
    assert (out / "a" / "report.json").is_file() and (out / "a" / batch.STAMP).is_file()
    assert not (out / "b").exists() and not (out / "c").exists()
    assert not list(out.glob(".b.*.tmp"))
    assert list(pd.read_csv(out / "summary.csv")["name"]) == ["a"]
    monkeypatch.setattr(batch, "run_task", real)
    res = batch.run_batch(tasks, out, jobs=1, progress=False)
    assert [r["cached"] for r in res.rows] == [True, False, False]


def test_end_of_run_summary_in_deg_mm_percent():
    row: dict = {c: None for c in batch.SUMMARY_COLUMNS}
    row.update(
        name="p",
        success=True,
        status="Solve_Succeeded",
        within_tolerance=True,
        tracking_rmse_rad=math.radians(1.234),
        build_time_s=1.0,
        solve_time_s=2.0,
        fell=False,
        min_cop_margin_m=0.0234,
        max_foot_slip_m=0.00042,
        cached=False,
        error="",
        n_frames=100,
    )
    failed = dict(row, name="q", success=False, status="Maximum_Iterations_Exceeded")
    res = batch.BatchResult([row, failed], 12.34, Path("/x"))
    buf = io.StringIO()
    batch.print_summary(res, buf)
    text = buf.getvalue()
    assert "1 succeeded (50 %)" in text and "1.23 deg" in text and "23 mm" in text
    assert "FAILED q" in text and "0.4 mm" in text
    assert "| p | " in batch.summary_markdown(res) and "| 30 |" in batch.summary_markdown(res)


# --- Ray (optional extra casretarget[cluster]) ---------------------------------------------


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray instance with 2 CPUs for this module (skips without Ray)."""
    ray = pytest.importorskip(
        "ray", reason="Ray not installed (pip install 'casretarget[cluster]')"
    )
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.cluster
def test_ray_engine_equals_local(tmp_path, local_ray):
    files = [write_problem(tmp_path, "a", 40), write_problem(tmp_path, "bad", 40, n_basis=200)]
    out = tmp_path / "ray"
    tasks = batch.plan_tasks(files, out, simulate=False, record=False, export="npz")
    res = batch.run_batch(tasks, out, engine="ray", progress=False)
    assert res.failed == ["bad"] and "n_basis" in res.rows[1]["error"].replace(" ", "_").lower()
    assert (out / "a" / "motion.npz").is_file() and (out / "a" / batch.STAMP).is_file()
    local = tmp_path / "local"
    batch.run_batch(batch.plan_tasks(files[:1], local, False, False), local, jobs=1)
    np.testing.assert_allclose(
        pd.read_csv(out / "a/trajectory.csv").to_numpy(),
        pd.read_csv(local / "a/trajectory.csv").to_numpy(),
        atol=1e-9,
    )
    assert os.environ.get("OMP_NUM_THREADS") == "1"


def test_swallowed_ctrl_c_is_raised_again_after_the_block():
    import signal

    from casretarget.base.interrupts import reraise_interrupt

    # A process started in the background by a non-interactive shell inherits SIGINT ignored
    # (POSIX job control): give it Python's handler, as an interactive run has.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _swallowed_ctrl_c_case(reraise_interrupt)
    finally:
        signal.signal(signal.SIGINT, previous)


def _swallowed_ctrl_c_case(reraise_interrupt):
    import signal

    swallowed = False
    with pytest.raises(KeyboardInterrupt):
        with reraise_interrupt():
            try:  # what CasADi's Ipopt does with Ctrl-C: stop, return, forget it
                os.kill(os.getpid(), signal.SIGINT)
                import time

                time.sleep(1.0)
            except KeyboardInterrupt:
                swallowed = True
    assert swallowed
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with reraise_interrupt():  # no Ctrl-C: nothing raised
        pass


def test_tidy_up_after_killed_workers(tmp_path):
    """A worker killed inside replace_dir leaves a .tmp (removed) or, between its two renames,
    only the previous result as .old (put back)."""
    out = tmp_path / "out"
    (out / ".a.x1.tmp").mkdir(parents=True)
    (out / ".b.x2.old").mkdir()
    (out / ".b.x2.old" / "report.json").write_text("{}")
    files = [write_problem(tmp_path, "a"), write_problem(tmp_path, "b")]
    batch._remove_partial(batch.plan_tasks(files, out, False, False))
    assert sorted(p.name for p in out.iterdir()) == ["b"]
    assert (out / "b" / "report.json").is_file()


def test_glob_skips_fpca_problem_files(tmp_path, capsys):
    """`--glob 'problems/*.yaml'` holds the FPCA problem: skipped with a note, not an error."""
    from casretarget.batch import collect_problem_files

    files = collect_problem_files([], ["problems/*.yaml"])
    names = {f.name for f in files}
    assert "g1_squat_fpca.yaml" not in names and "demo_squat.yaml" in names
    assert "casretarget fpca problems/g1_squat_fpca.yaml" in capsys.readouterr().err
