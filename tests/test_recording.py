"""Rerun recordings and PNG figures: written offline, read back with ``rerun.chunk``."""

from __future__ import annotations

import re
from collections import defaultdict

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
from rerun.chunk import RrdReader
from rerun.urdf import UrdfTree
from scipy.spatial.transform import Rotation

from casretarget.base.trajectory import Trajectory
from casretarget.output import figures
from casretarget.output.recording import FORCE_SCALE, LIMBS, limb_of, record_fpca, record_run
from casretarget.robots.model import load_robot

N = 50
DT = 0.01
_LINE = re.compile(
    r"^(\S+)\s+rows=(\d+)\s+static=(True|False)\s+timelines=\[(.*?)\]\s+cols=\[(.*)\]"
)


def read_summary(path) -> dict[str, list[dict]]:
    """Entity path (no leading '/') -> chunks (rows, static, timelines, cols) of an .rrd."""
    out: dict[str, list[dict]] = defaultdict(list)
    for line in RrdReader(path).store().summary().splitlines():
        m = _LINE.match(line.strip())
        if not m:
            continue
        ent, rows, static, tls, cols = m.groups()
        out[ent.lstrip("/")].append(
            {
                "rows": int(rows),
                "static": static == "True",
                "timelines": re.findall(r"'([^']+)'", tls),
                "cols": re.findall(r"'([^']+)'", cols),
            }
        )
    return dict(out)


def temporal_rows(summary, entity: str, timeline: str = "time") -> int:
    return sum(c["rows"] for c in summary.get(entity, []) if timeline in c["timelines"])


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


@pytest.fixture(scope="module")
def run_inputs(g1):
    t = np.arange(N) * DT
    q0 = g1.standing
    joints = np.tile(q0[7:], (N, 1))
    knees = [g1.joint_index("left_knee_joint"), g1.joint_index("right_knee_joint")]
    joints[:, knees] += 0.2 * np.sin(2 * np.pi * t)[:, None]
    smoothed = Trajectory(
        t, np.tile(q0[:3], (N, 1)), np.tile(q0[3:7], (N, 1)), joints, g1.joint_names
    )
    measured = Trajectory(
        t,
        np.full((N, 3), np.nan),
        np.full((N, 4), np.nan),
        joints + 0.01 * np.cos(7 * t)[:, None],
        g1.joint_names,
    )
    measured.joints[5, 0] = np.nan  # a missing sample
    ts = np.arange(2 * N) * DT / 2
    simulated = Trajectory(
        ts,
        np.tile(q0[:3], (2 * N, 1)),
        np.tile(q0[3:7], (2 * N, 1)),
        np.tile(q0[7:], (2 * N, 1)),
        g1.joint_names,
    )
    residuals = pd.DataFrame(
        {
            "time": t,
            "foot_tilt_left_rad": 0.001 * np.sin(t),
            "foot_slip_left_m": 0.002 * t,
            "com_margin_m": 0.04 + 0.01 * np.cos(t),
        }
    )
    tolerances = {"foot_tilt_left_rad": 0.01, "foot_slip_left_m": 0.005, "com_margin_m": 0.0}
    iterations = pd.DataFrame(
        {
            "iter": np.arange(15),
            "objective": np.exp(-np.arange(15.0)),
            "inf_pr": 1e-2 * np.exp(-np.arange(15.0)),
        }
    )
    rng = np.random.default_rng(0)
    mpos = rng.normal([0, 0, 1], 0.2, size=(N, 4, 3))
    mpos[10, 1] = np.nan
    markers = (t, ["LASI", "RASI", "LHEE", "RHEE"], mpos)
    cop = (ts, np.zeros((2 * N, 2)))
    planned = np.zeros((N, 2))
    planned[3] = np.nan  # no vertical force: no CoP, sample left out
    origins = np.zeros((N, 2, 3))
    origins[:, 1, 1] = -0.2  # right sole
    forces = np.zeros((N, 2, 3))
    forces[:, :, 2] = 150.0
    forces[7, 1] = np.nan  # an unloaded foot: that arrow left out
    return dict(
        robot=g1,
        trajectory=smoothed,
        measured=measured,
        simulated=simulated,
        residuals=residuals,
        tolerances=tolerances,
        iterations=iterations,
        markers=markers,
        cop=cop,
        planned_cop=(t, planned),
        planned_forces=(t, origins, forces),
        simulated_forces=(t, origins, 0.5 * forces),
        description="## problem\nwalk\n\n## status\nconverged",
    )


@pytest.fixture(scope="module")
def run_rrd(tmp_path_factory, run_inputs):
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    out = record_run(path, **run_inputs)
    assert out == path
    return path


def test_limb_of_g1_and_talos():
    assert limb_of("left_hip_pitch_joint") == "left_leg"
    assert limb_of("right_ankle_roll_joint") == "right_leg"
    assert limb_of("waist_yaw_joint") == "torso"
    assert limb_of("left_elbow_joint") == "left_arm"
    assert limb_of("right_wrist_yaw_joint") == "right_arm"
    assert limb_of("leg_left_4_joint") == "left_leg"
    assert limb_of("leg_right_1_joint") == "right_leg"
    assert limb_of("torso_2_joint") == "torso"
    assert limb_of("arm_left_3_joint") == "left_arm"
    assert limb_of("arm_right_7_joint") == "right_arm"
    assert limb_of("head_1_joint") == "other"
    assert set(LIMBS) == {"left_leg", "right_leg", "torso", "left_arm", "right_arm", "other"}


def test_record_run_entities(run_rrd, run_inputs):
    assert run_rrd.is_file() and run_rrd.stat().st_size > 0
    assert not run_rrd.with_suffix(".rrd.tmp").exists()
    s = read_summary(run_rrd)
    for e in [
        "world/floor",
        "world/markers",
        "world/com",
        "world/com_ground",
        "world/support",
        "world/cop",
        "world/cop_plan",
        "plots/solver/objective",
        "plots/solver/inf_pr",
        "description",
    ]:
        assert e in s, e
    # both robots: meshes + animated transforms
    for key in ("robot", "simulated"):
        assert any(
            e.startswith(f"world/{key}/visual_geometries/")
            and any("Asset3D:blob" in c["cols"] for c in s[e])
            for e in s
        ), key
        assert f"world/{key}/tf_static" in s
    assert temporal_rows(s, "world/cop_plan") == N - 1
    for entity, scale in (("world/forces_plan", 1.0), ("world/forces_sim", 0.5)):
        assert temporal_rows(s, entity) == N
        chunks = RrdReader(run_rrd).store().stream().filter(content=entity).to_chunks()
        batches = [c.to_record_batch() for c in chunks]
        rows = [r for b in batches if "Arrows3D:vectors" in b.schema.names
                for r in b.column("Arrows3D:vectors").to_pylist()]  # fmt: skip
        vec = np.array([v for row in rows if row for v in row])
        assert vec.shape == (2 * N - 1, 3)  # one arrow per loaded sole
        np.testing.assert_allclose(vec[:, 2], FORCE_SCALE * scale * 150.0)
    g1 = run_inputs["robot"]
    for j in g1.joint_names:
        limb = limb_of(j)
        for kind in ("smoothed", "simulated"):
            assert temporal_rows(s, f"plots/joints/{limb}/{j}/{kind}") == (
                N if kind == "smoothed" else 2 * N
            )
        exp = N - 1 if j == g1.joint_names[0] else N  # one NaN sample left out
        assert temporal_rows(s, f"plots/joints/{limb}/{j}/measured") == exp
        assert temporal_rows(s, f"world/robot/joints/{j}") == N
        assert temporal_rows(s, f"world/simulated/joints/{j}") == 2 * N
    assert temporal_rows(s, "world/robot/base") == N
    for e in ("world/com", "world/com_ground", "world/support", "world/markers"):
        assert temporal_rows(s, e) == N, e
    assert temporal_rows(s, "world/cop") == 2 * N
    for c in ("foot_tilt_left_rad", "foot_slip_left_m", "com_margin_m"):
        assert temporal_rows(s, f"plots/residuals/{c}") == N
        assert temporal_rows(s, f"plots/residuals/{c}/tolerance") == 2
    assert temporal_rows(s, "plots/solver/objective", "iteration") == 15
    assert temporal_rows(s, "plots/solver/inf_pr", "iteration") == 15
    # no collision meshes (visual only) and one static description
    assert not any("collision_geometries" in e for e in s)
    assert all(c["static"] for c in s["description"])
    reader = RrdReader(run_rrd)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    (chunk,) = reader.store().stream().filter(content="/description").to_chunks()
    text = chunk.to_record_batch().column("TextDocument:text").to_pylist()[0][0]
    assert "g1" in text and "converged" in text


def test_record_run_talos(tmp_path):
    talos = load_robot("talos")
    n, q0 = 10, talos.standing
    traj = Trajectory(
        np.arange(n) * DT,
        np.tile(q0[:3], (n, 1)),
        np.tile(q0[3:7], (n, 1)),
        np.tile(q0[7:], (n, 1)),
        talos.joint_names,
    )
    s = read_summary(record_run(tmp_path / "talos.rrd", robot=talos, trajectory=traj))
    assert temporal_rows(s, "world/robot/joints/leg_left_4_joint") == n
    assert temporal_rows(s, "plots/joints/left_leg/leg_left_4_joint/smoothed") == n
    assert temporal_rows(s, "plots/joints/other/head_1_joint/smoothed") == n
    assert temporal_rows(s, "world/support") == n


def test_record_run_minimal_and_two_in_one_process(tmp_path, run_inputs):
    a = record_run(
        tmp_path / "a.rrd", robot=run_inputs["robot"], trajectory=run_inputs["trajectory"]
    )
    b = record_run(
        tmp_path / "sub" / "b.rrd",
        robot=run_inputs["robot"],
        trajectory=run_inputs["trajectory"],
        application_id="other",
    )
    sa, sb = read_summary(a), read_summary(b)
    assert temporal_rows(sa, "world/robot/base") == N and temporal_rows(sb, "world/robot/base") == N
    assert "world/simulated/base" not in sa and "world/markers" not in sa
    assert temporal_rows(sa, "plots/joints/left_leg/left_knee_joint/smoothed") == N


def test_record_run_error_leaves_nothing(tmp_path, run_inputs):
    bad = (np.arange(3) * 0.1, ["a", "b"], np.zeros((3, 5, 3)))  # 5 positions, 2 names
    path = tmp_path / "bad.rrd"
    with pytest.raises(Exception, match="markers"):
        record_run(
            path, robot=run_inputs["robot"], trajectory=run_inputs["trajectory"], markers=bad
        )
    assert list(tmp_path.iterdir()) == []


def test_urdf_transforms_match_pinocchio(g1):
    """The per-joint transforms logged by rerun.urdf compose to Pinocchio's link placements."""
    q = g1.standing.copy()
    q[7:] += np.linspace(-0.3, 0.3, g1.n_joints)
    data = g1.model.createData()
    pin.framesForwardKinematics(g1.model, data, q)
    tree = UrdfTree.from_file_path(str(g1.urdf_path))
    by_child = {j.child_link: j for j in tree.joints()}
    root = tree.root_link().name
    base = pin.XYZQUATToSE3(q[:7])
    for link in ("left_ankle_roll_link", "right_wrist_yaw_link", "torso_link"):
        m, name = pin.SE3.Identity(), link
        while name != root:
            j = by_child[name]
            val = q[7 + g1.joint_index(j.name)] if j.joint_type != "fixed" else 0.0
            tf = j.compute_transform(float(val), clamp=False)
            p = np.array(tf.translation.as_arrow_array().to_pylist()[0])
            r = Rotation.from_quat(tf.quaternion.as_arrow_array().to_pylist()[0]).as_matrix()
            m = pin.SE3(r, p) * m
            name = j.parent_link
        expected = data.oMf[g1.model.getFrameId(link)]
        got = base * m
        np.testing.assert_allclose(got.translation, expected.translation, atol=1e-4)
        np.testing.assert_allclose(got.rotation, expected.rotation, atol=1e-4)


@pytest.fixture(scope="module")
def fpca_inputs():
    rng = np.random.default_rng(1)
    classes = ["walk"] * 4 + ["run"] * 3
    scores = pd.DataFrame(rng.normal(size=(7, 4)), columns=[f"fpc{k}" for k in range(1, 5)])
    scores.insert(0, "class", classes)
    scores.insert(0, "motion_id", [f"m{i}" for i in range(7)])
    t = np.linspace(0, 1, 60)
    comps = {
        "right_ankle_pitch_joint": (t, np.array([np.sin((k + 1) * np.pi * t) for k in range(4)])),
        "left_knee_joint": (t, np.array([np.cos((k + 1) * np.pi * t) for k in range(4)])),
    }
    means = {j: (t, 0.1 * np.sin(2 * np.pi * t)) for j in comps}
    return dict(
        scores=scores,
        representatives={"walk": np.zeros(4), "run": np.ones(4)},
        synthesized={"u=0.3": np.full(4, 0.3), "u=0.5": np.full(4, 0.5)},
        components_curves=comps,
        mean_curves=means,
        motion_recordings={f"m{i}": f"motions/m{i}.rrd" for i in range(7)},
        description="FPCA of test motions",
    )


def test_record_fpca(tmp_path, fpca_inputs):
    path = record_fpca(tmp_path / "fpca.rrd", **fpca_inputs)
    s = read_summary(path)
    for cls in ("walk", "run"):
        assert any("Points2D:positions" in c["cols"] for c in s[f"fpca/scores2d/{cls}"])
        assert any("Points3D:positions" in c["cols"] for c in s[f"fpca/scores3d/{cls}"])
    for e in ("fpca/representatives", "fpca/synthesized"):
        cols = {c for ch in s[e] for c in ch["cols"]}
        assert {"Points2D:positions", "Points3D:positions"} <= cols
    for j in fpca_inputs["components_curves"]:
        for k in range(1, 5):
            assert temporal_rows(s, f"fpca/components/{j}/fpc{k}") == 60
        assert temporal_rows(s, f"fpca/components/{j}/mean") == 60
    assert "fpca/motions" in s and "description" in s
    assert not path.with_suffix(".rrd.tmp").exists()


def _png(path):
    assert path.is_file()
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert not path.with_name(path.name + ".tmp").exists()
    return img


def test_figures(tmp_path, run_inputs, fpca_inputs):
    ri, fi = run_inputs, fpca_inputs
    p = figures.plot_joint_curves(
        tmp_path / "joints.png", ri["measured"], ri["trajectory"], ri["simulated"]
    )
    _png(p)
    p = figures.plot_joint_curves(
        tmp_path / "knee.png", None, ri["trajectory"], joints=["left_knee_joint"]
    )
    _png(p)
    _png(figures.plot_residuals(tmp_path / "res.png", ri["residuals"], ri["tolerances"]))
    _png(
        figures.plot_fpca_scores(
            tmp_path / "scores.png", fi["scores"], fi["representatives"], fi["synthesized"]
        )
    )
    _png(figures.plot_fpca_scores(tmp_path / "scores13.png", fi["scores"], None, None, dims=(1, 3)))
    t, _ = fi["mean_curves"]["right_ankle_pitch_joint"]
    curves = {
        "walk": np.sin(2 * np.pi * t),
        "run": 1.5 * np.sin(2 * np.pi * t),
        "u=0.3": 1.15 * np.sin(2 * np.pi * t),
    }
    _png(
        figures.plot_fpca_joint(
            tmp_path / "ankle.png", t, curves, "right_ankle_pitch_joint", "angle [rad]"
        )
    )


def test_a_residual_of_two_samples_is_drawn_as_markers(tmp_path, monkeypatch):
    """``end_speed_rad_s`` has values at the first and last sample only: a plain line draws
    nothing between NaNs, so such columns get markers; full columns stay lines."""
    import pandas as pd

    from casretarget.output import figures

    seen = {}
    monkeypatch.setattr(figures, "_save", lambda fig, path: seen.setdefault("fig", fig) and path)
    t = np.linspace(0.0, 1.0, 50)
    ends = np.full(50, np.nan)
    ends[[0, -1]] = 0.03
    figures.plot_residuals(
        tmp_path / "r.png", pd.DataFrame({"time": t, "full": np.sin(t), "end_speed_rad_s": ends})
    )
    full, few = (ax.get_lines()[0] for ax in seen["fig"].axes[:2])
    assert full.get_marker() in ("None", None, "") and few.get_marker() == "o"
