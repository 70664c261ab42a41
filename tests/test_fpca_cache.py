"""Cache of smoothed FPCA input motions (casretarget.fpca.cache): hit / miss / adopt."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from casretarget.base.bspline import UniformCubicBSpline
from casretarget.base.trajectory import Trajectory
from casretarget.config.problem import problem_from_dict
from casretarget.fpca import cache as sc
from casretarget.robots.joint_map import MappedMotion

JOINTS = ["a_joint", "b_joint", "c_joint"]


@dataclass
class _Robot:
    """The parts of a Robot the cache reads."""

    name: str = "toy"
    joint_names: list = field(default_factory=lambda: list(JOINTS))


def _problem(tmp_path, **over):
    raw = {
        "name": "toy_motion",
        "robot": "g1",
        "input": {"file": "x.mot", "joint_map": "g1_opensim", "repetition": 2, "slowdown": 2.0},
        "dt": 0.05,
        "n_basis": 8,
        "solver": {"name": "ipopt", "options": {"linear_solver": "mumps"}},
        **over,
    }
    return problem_from_dict(raw, tmp_path / "p.yaml")


def _mapped(shift=0.0):
    t = np.arange(21) * 0.05
    q = np.column_stack([np.sin(t), np.cos(t), 0.1 * t]) + shift
    w = np.ones_like(q)
    return MappedMotion(t, list(JOINTS), q, w, np.array([True, True, False]), source="x.mot")


def _write_motion(d: Path, problem, mapped: MappedMotion) -> float:
    """A motion folder as write_outputs lays it out (no cache record); returns its RMSE."""
    t = mapped.time
    basis = UniformCubicBSpline(float(t[0]), float(t[-1]), problem.n_basis)
    coef = basis.fit(t, mapped.joints)
    traj = Trajectory(
        t,
        np.zeros((len(t), 3)),
        np.tile([0, 0, 0, 1.0], (len(t), 1)),
        basis.evaluate(coef, t),
        list(JOINTS),
        basis,
        coef,
    )
    traj.save(d)
    rmse = sc.tracking_rmse(traj.joints, mapped)
    report = {
        "robot": "toy",
        "input": {
            "source": mapped.source,
            "repetition": problem.input.repetition,
            "slowdown": problem.input.slowdown,
            "joint_map": problem.input.joint_map,
        },
        "n_frames": len(t),
        "dt_s": problem.dt,
        "n_basis": problem.n_basis,
        "basis": basis.to_dict(),
        "solver": {
            "name": "ipopt",
            "status": "Solve_Succeeded",
            "success": True,
            "iterations": 3,
            "options": {"linear_solver": "mumps", "max_iter": 500},
        },
        "tracking_rmse_rad": rmse,
        "max_violation": {},
        "tolerances": problem.tolerances.as_dict(),
    }
    (d / "report.json").write_text(json.dumps(report))
    return rmse


def test_key_depends_on_settings_and_input_not_on_name(tmp_path):
    robot = _Robot()
    base = sc.cache_record(_problem(tmp_path), robot, _mapped())
    assert base["key"] == sc.cache_record(_problem(tmp_path), robot, _mapped())["key"]
    renamed = _problem(tmp_path, name="other", description="x", simulation={"hold_s": 3.0})
    assert sc.cache_record(renamed, robot, _mapped())["key"] == base["key"]
    for p in (
        _problem(tmp_path, n_basis=9),
        _problem(tmp_path, dt=0.04),
        _problem(tmp_path, tolerances={"foot_slip_m": 0.002}),
        _problem(tmp_path, solver={"name": "ipopt", "options": {"max_iter": 10}}),
        _problem(tmp_path, regularisation={"com_acceleration": 1.0}),
        _problem(
            tmp_path,
            input={"file": "x.mot", "joint_map": "g1_opensim", "repetition": 3, "slowdown": 2.0},
        ),
    ):
        assert sc.cache_record(p, robot, _mapped())["key"] != base["key"]
    assert sc.cache_record(_problem(tmp_path), robot, _mapped(1e-12))["key"] != base["key"]
    assert sc.cache_record(_problem(tmp_path), _Robot("other"), _mapped())["key"] != base["key"]


def test_lookup_hit_miss_and_code_change(tmp_path, monkeypatch):
    robot, problem, mapped = _Robot(), _problem(tmp_path), _mapped()
    d = tmp_path / "motions" / "m1"
    hit, why = sc.lookup(d, sc.cache_record(problem, robot, mapped), robot)
    assert hit is None and "no complete motion folder" in why
    _write_motion(d, problem, mapped)
    record = sc.cache_record(problem, robot, mapped)
    hit, why = sc.lookup(d, record, robot)
    assert hit is None and "no cache record" in why
    sc.stamp(d, record)
    hit, why = sc.lookup(d, record, robot)
    assert why == "hit" and hit.status == "hit" and not hit.code_changed
    expect = pd.read_csv(d / "coefficients.csv", index_col=0)[JOINTS].to_numpy()
    np.testing.assert_array_equal(hit.coefficients, expect)
    assert hit.basis.n_basis == problem.n_basis
    # the other report entries survive the stamp
    assert json.loads((d / "report.json").read_text())["solver"]["iterations"] == 3
    # a changed setting or input misses and says what changed
    hit, why = sc.lookup(d, sc.cache_record(_problem(tmp_path, n_basis=9), robot, mapped), robot)
    assert hit is None and "settings changed" in why and "n_basis" in why
    hit, why = sc.lookup(d, sc.cache_record(problem, robot, _mapped(0.01)), robot)
    assert hit is None and "aligned input data" in why
    # smoothing code edited since: still reused, but flagged
    monkeypatch.setattr(sc, "code_digest", lambda: "edited")
    hit, why = sc.lookup(d, sc.cache_record(problem, robot, mapped), robot)
    assert hit is not None and hit.code_changed
    # a broken folder is a miss, not a crash
    (d / "coefficients.csv").write_text("basis,a_joint\n0,1\n")
    hit, why = sc.lookup(d, record, robot)
    assert hit is None and "unreadable" in why


def test_adopt_checks_settings_and_input(tmp_path):
    robot, problem, mapped = _Robot(), _problem(tmp_path), _mapped()
    old = tmp_path / "old" / "motions" / "m1"
    _write_motion(old, problem, mapped)
    dst = tmp_path / "new" / "motions" / "m1"
    record = sc.cache_record(problem, robot, mapped)

    hit, why = sc.adopt(old, dst, problem, robot, _mapped(0.01), record, "x.mot")
    assert hit is None and "tracking RMSE" in why and not dst.exists()
    other = _problem(tmp_path, n_basis=9)
    hit, why = sc.adopt(old, dst, other, robot, mapped, record, "x.mot")
    assert hit is None and "n_basis" in why
    hit, why = sc.adopt(old, dst, problem, robot, mapped, record, "y.mot")
    assert hit is None and "input file" in why
    other = _problem(tmp_path, tolerances={"foot_slip_m": 0.002})
    hit, why = sc.adopt(old, dst, other, robot, mapped, record, "x.mot")
    assert hit is None and "tolerances" in why

    hit, why = sc.adopt(old, dst, problem, robot, mapped, record, "x.mot")
    assert why == "adopted" and hit.status == "adopted"
    rep = json.loads((dst / "report.json").read_text())
    assert rep["cache"]["key"] == record["key"]
    assert rep["cache"]["adopted"]["from"] == str(old)
    assert "regularisation weights" in rep["cache"]["adopted"]["not_checkable"]
    assert "cache" not in json.loads((old / "report.json").read_text())  # source untouched
    # from now on it is an ordinary hit
    hit, why = sc.lookup(dst, record, robot)
    assert why == "hit"


def test_adopt_in_place(tmp_path):
    robot, problem, mapped = _Robot(), _problem(tmp_path), _mapped()
    d = tmp_path / "motions" / "m1"
    _write_motion(d, problem, mapped)
    record = sc.cache_record(problem, robot, mapped)
    hit, why = sc.adopt(d, d, problem, robot, mapped, record, "x.mot")
    assert why == "adopted"
    assert sc.lookup(d, record, robot)[1] == "hit"


def _package_copy(tmp_path, monkeypatch) -> Path:
    """The digest's inputs copied to a scratch package folder that ``sc`` then reads."""
    root = tmp_path / "pkg"
    for rel in [
        *sc.CODE_FILES,
        *(
            p.relative_to(sc.PACKAGE_DIR).as_posix()
            for p in (sc.PACKAGE_DIR / "robots").glob("**/*.yaml")
        ),
    ]:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes((sc.PACKAGE_DIR / rel).read_bytes())
    (root / "cli.py").write_text("# not a smoothing file\n")
    monkeypatch.setattr(sc, "PACKAGE_DIR", root)
    return root


def test_code_digest_is_the_sha256_of_the_listed_files(tmp_path, monkeypatch):
    """Independent SHA-256 over (relative path, bytes) of the smoothing files then the robot
    YAMLs (sorted): equal to the module's digest, 64 hex digits."""
    real = sc.code_digest()
    root = _package_copy(tmp_path, monkeypatch)
    h = hashlib.sha256()
    for rel in [
        *sc.CODE_FILES,
        *sorted(p.relative_to(root).as_posix() for p in (root / "robots").glob("**/*.yaml")),
    ]:
        h.update(rel.encode())
        h.update((root / rel).read_bytes())
    assert sc.code_digest() == h.hexdigest() == real
    assert len(real) == 64 and int(real, 16) >= 0


@pytest.mark.parametrize(
    "name", [*sc.CODE_FILES, "robots/g1.yaml", "robots/joint_maps/g1_opensim.yaml"]
)
def test_code_digest_changes_with_every_smoothing_file(tmp_path, monkeypatch, name):
    """Each listed file exists and one appended byte changes the digest (a file that was
    renamed or is no longer hashed would leave it unchanged)."""
    root = _package_copy(tmp_path, monkeypatch)
    before = sc.code_digest()
    assert (root / name).is_file(), f"{name} is listed but does not exist"
    with open(root / name, "ab") as f:
        f.write(b" ")
    assert sc.code_digest() != before


def test_code_digest_ignores_files_that_do_not_smooth(tmp_path, monkeypatch):
    root = _package_copy(tmp_path, monkeypatch)
    before = sc.code_digest()
    (root / "cli.py").write_text("# edited\n")
    assert sc.code_digest() == before
