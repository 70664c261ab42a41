"""``casretarget export``: every format read back and compared with ``trajectory.csv``.

Checks: root pose and joints equal ``trajectory.csv`` at frames that coincide with its
samples; joints between samples come from the spline; link poses equal an independent
Pinocchio forward kinematics of the ``trajectory.csv`` row; velocities equal finite
differences of the exported positions; the URDF joint order is the file's ``<joint>`` order.
"""

from __future__ import annotations

import pickle
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from casretarget.base.trajectory import BASE_COLUMNS
from casretarget.cli import main
from casretarget.config.problem import problem_from_dict
from casretarget.output.export import (
    FORMATS,
    export_result,
    load_result,
    resample_result,
    urdf_joint_order,
)
from casretarget.pipeline import run
from casretarget.robots.model import load_robot

LINK = "left_ankle_roll_link"  # a G1 link far from the root: exercises the whole leg chain


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    """A tiny unconstrained G1 result (1 s synthetic squat at 50 Hz, N_B 8)."""
    raw = {
        "name": "tiny",
        "robot": "g1",
        "input": {
            "synthetic": {"kind": "squat", "duration_s": 1.0, "depth_deg": 50.0},
            "joint_map": "g1_opensim",
        },
        "dt": 0.02,
        "n_basis": 8,
        "solver": {"name": "unconstrained"},
    }
    out = tmp_path_factory.mktemp("export") / "tiny"
    run(problem_from_dict(raw), out, simulate=False, record=False)
    return out


def table(result):
    df = pd.read_csv(result / "trajectory.csv")
    return df, [c for c in df.columns if c not in ["time", *BASE_COLUMNS]]


def fk(robot, row: pd.Series, names) -> pin.SE3:
    q = np.concatenate([row[BASE_COLUMNS].to_numpy(float), row[names].to_numpy(float)])
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.model.getFrameId(LINK)].copy()


def test_beyondmimic_csv_matches_trajectory(result, tmp_path):
    df, names = table(result)
    path = export_result(result, "beyondmimic-csv", fps=50, out=tmp_path / "m.csv")
    first = path.read_text().splitlines()[0].split(",")
    float(first[0])  # no header: the first row is numbers
    rows = np.loadtxt(path, delimiter=",")
    robot = load_robot("g1")
    order = [names.index(n) for n in urdf_joint_order(robot)]
    assert rows.shape == (len(df), 7 + len(names))
    np.testing.assert_allclose(rows[:, :7], df[BASE_COLUMNS].to_numpy(), atol=1e-8)
    np.testing.assert_allclose(rows[:, 7:], df[names].to_numpy()[:, order], atol=1e-8)


def test_frames_between_samples_come_from_the_spline(result):
    traj, robot = load_result(result)
    m = resample_result(traj, robot, fps=30)
    assert m.time[0] == traj.time[0] and m.time[-1] <= traj.time[-1] + 1e-12
    assert np.allclose(np.diff(m.time), 1 / 30)
    # an independent evaluation: the cubic B-spline written out from its knots (scipy)
    from scipy.interpolate import BSpline

    assert traj.spline is not None
    sp = BSpline(traj.spline.knots, traj.coefficients, 3, extrapolate=False)
    np.testing.assert_allclose(m.joint_pos, sp(m.time), atol=1e-12)
    np.testing.assert_allclose(m.joint_vel, sp.derivative()(m.time), atol=1e-10)
    # frame t = 0.1 s is sample 5 of trajectory.csv
    k = int(np.argmin(abs(m.time - 0.1)))
    np.testing.assert_allclose(m.joint_pos[k], traj.joints[5], atol=1e-8)


def test_gmr_pkl_matches_trajectory_and_pinocchio(result, tmp_path):
    df, names = table(result)
    path = export_result(result, "gmr-pkl", fps=50, out=tmp_path / "m.pkl")
    with open(path, "rb") as f:
        d = pickle.load(f)
    assert set(d) == {"fps", "root_pos", "root_rot", "dof_pos", "local_body_pos", "link_body_list"}
    assert d["fps"] == 50
    np.testing.assert_allclose(d["root_pos"], df[BASE_COLUMNS[:3]].to_numpy(), atol=1e-8)
    np.testing.assert_allclose(d["root_rot"], df[BASE_COLUMNS[3:]].to_numpy(), atol=1e-8)
    robot = load_robot("g1")
    order = [names.index(n) for n in urdf_joint_order(robot)]
    np.testing.assert_allclose(d["dof_pos"], df[names].to_numpy()[:, order], atol=1e-8)
    j = d["link_body_list"].index(LINK)
    for k in (0, 25, len(df) - 1):
        o = fk(robot, df.iloc[k], names)
        r = Rotation.from_quat(df.iloc[k][BASE_COLUMNS[3:]].to_numpy(float))
        local = r.inv().apply(o.translation - df.iloc[k][BASE_COLUMNS[:3]].to_numpy(float))
        np.testing.assert_allclose(d["local_body_pos"][k, j], local, atol=1e-7)


def test_npz_matches_pinocchio_and_finite_differences(result, tmp_path):
    df, names = table(result)
    path = export_result(result, "npz", fps=50, out=tmp_path / "m.npz")
    d = np.load(path)  # plain arrays: no pickle needed
    assert set(d.files) == {
        "fps",
        "joint_pos",
        "joint_vel",
        "body_pos_w",
        "body_quat_w",
        "body_lin_vel_w",
        "body_ang_vel_w",
        "body_names",
        "joint_names",
    }
    assert d["fps"].tolist() == [50.0]
    robot = load_robot("g1")
    assert list(d["joint_names"]) == urdf_joint_order(robot)
    order = [names.index(n) for n in d["joint_names"]]
    np.testing.assert_allclose(d["joint_pos"], df[names].to_numpy()[:, order], atol=1e-8)
    j = list(d["body_names"]).index(LINK)
    for k in (0, 25, len(df) - 1):
        o = fk(robot, df.iloc[k], names)
        np.testing.assert_allclose(d["body_pos_w"][k, j], o.translation, atol=1e-7)
        wxyz = d["body_quat_w"][k, j]
        r = Rotation.from_quat(wxyz[[1, 2, 3, 0]])
        assert np.linalg.norm((r * Rotation.from_matrix(o.rotation).inv()).as_rotvec()) < 1e-7
    # the root link (pelvis) is the floating base itself
    np.testing.assert_allclose(d["body_pos_w"][:, 0], df[BASE_COLUMNS[:3]].to_numpy(), atol=1e-8)


def test_npz_velocities_are_the_derivatives_of_the_positions(result, tmp_path):
    # at 1000 frames/s, central differences of the exported poses approximate the exported
    # velocities to O(dt^2); the base pose between samples is linear, so compare on frames
    # strictly inside one sample interval (no kink of the interpolated base in the stencil)
    d = np.load(export_result(result, "npz", fps=1000, out=tmp_path / "m.npz"))
    dt = 1e-3
    k = np.arange(len(d["body_pos_w"]))
    inner = k[(k % 20 >= 2) & (k % 20 <= 18)][1:-1]
    inner = inner[inner < len(k) - 1]
    lin_fd = (d["body_pos_w"][inner + 1] - d["body_pos_w"][inner - 1]) / (2 * dt)
    scale = np.abs(d["body_lin_vel_w"]).max()
    assert scale > 0.05  # the squat moves
    assert np.abs(lin_fd - d["body_lin_vel_w"][inner]).max() < 1e-3 * scale
    qv = (d["joint_pos"][inner + 1] - d["joint_pos"][inner - 1]) / (2 * dt)
    assert np.abs(qv - d["joint_vel"][inner]).max() < 1e-3 * np.abs(d["joint_vel"]).max()
    q = d["body_quat_w"][..., [1, 2, 3, 0]]
    r1 = Rotation.from_quat(q[inner + 1].reshape(-1, 4))
    r0 = Rotation.from_quat(q[inner - 1].reshape(-1, 4))
    ang_fd = (r1 * r0.inv()).as_rotvec().reshape(len(inner), -1, 3) / (2 * dt)
    ang_scale = np.abs(d["body_ang_vel_w"]).max()
    assert np.abs(ang_fd - d["body_ang_vel_w"][inner]).max() < 1e-3 * ang_scale


def test_urdf_joint_order_is_the_files_order():
    robot = load_robot("talos")  # Pinocchio reorders TALOS (legs first), the URDF does not
    root = ET.parse(robot.urdf_path).getroot()
    listed = [j.get("name") for j in root.findall("joint")]
    order = urdf_joint_order(robot)
    assert sorted(order) == sorted(robot.joint_names)
    assert order == sorted(order, key=listed.index)
    assert order != robot.joint_names


def test_cli_export_default_names_and_errors(result, capsys):
    for fmt, name in FORMATS.items():
        assert main(["export", str(result), "--format", fmt]) == 0
        assert (result / name).is_file()
    assert main(["export", str(result), "--format", "npz", "--fps", "0"]) == 2
    assert main(["export", str(result.parent), "--format", "npz"]) == 2
    err = capsys.readouterr().err
    assert "--fps must be > 0" in err and "not a result folder" in err
