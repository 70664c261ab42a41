"""``casretarget fpca`` end to end on a tiny synthetic problem (fast, no real data)."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import yaml

from casretarget.base.errors import ConfigError
from casretarget.fpca import pipeline as fpca_pipeline
from casretarget.fpca.pipeline import load_fpca_config, run_fpca, subject_of
from casretarget.pipeline import smooth


def _syn(depth: float) -> dict:
    return {"synthetic": {"kind": "squat", "duration_s": 1.6, "depth_deg": depth, "n_reps": 1}}


def _problem(tmp_path, **over) -> dict:
    raw = {
        "name": "tiny_fpca",
        "description": "synthetic shallow vs deep squats",
        "robot": "g1",
        "joint_map": "g1_opensim",
        "dt": 0.04,
        "slowdown": 1.0,
        "n_basis": 10,
        "tolerances": {
            "foot_height_m": 0.001,
            "foot_tilt_deg": 0.5,
            "foot_slip_m": 0.001,
            "foot_yaw_deg": 0.5,
            "com_margin_m": 0.02,
        },
        "alignment": {"method": "landmark"},
        "classes": {"shallow": [_syn(40), _syn(50)], "deep": [_syn(65), _syn(75)]},
        "synthesis": {"pair": ["shallow", "deep"], "u": [0.5], "variance": 0.99},
        # measured: 4 s for this whole test's first run against 98 s with Ipopt, whose MUMPS
        # (automatic ordering) takes ~0.4 s per iteration on these 41-sample problems
        "solver": {"name": "interior-point"},
    }
    raw.update(over)
    return raw


def _write(tmp_path, raw: dict):
    p = tmp_path / "fpca.yaml"
    p.write_text(yaml.safe_dump(raw, sort_keys=False))
    return p


def test_run_fpca_synthetic(tmp_path, monkeypatch):
    p = _write(tmp_path, _problem(tmp_path))
    out = tmp_path / "out"
    rep = run_fpca(p, out=out, record=False, simulate=False, log=lambda *a, **k: None)

    scores = pd.read_csv(out / "scores.csv")
    assert list(scores.columns[:5]) == [
        "motion_id",
        "class",
        "source_file",
        "repetition",
        "subject",
    ]
    assert list(scores.columns[5:]) == ["fpc1", "fpc2", "fpc3"]  # N - 1 components
    assert set(scores["subject"]) == {"synthetic"}
    assert len(scores) == 4
    assert scores["class"].tolist() == ["shallow", "shallow", "deep", "deep"]
    ev = pd.read_csv(out / "explained_variance.csv")
    assert list(ev.columns) == ["component", "explained_variance", "ratio", "cumulative"]
    assert ev["cumulative"].iloc[-1] == pytest.approx(1.0)
    assert (ev["ratio"].diff().dropna() <= 1e-12).all()

    for mid in scores["motion_id"]:
        d = out / "motions" / mid
        assert (d / "trajectory.csv").is_file() and (d / "report.json").is_file()
    for name in ("u0.5",):
        r = json.loads((out / f"synth_{name}" / "report.json").read_text())
        assert all(r["within_tolerance"].values()), r["max_violation"]
        assert r["input"]["synthetic"] is True
        assert (out / f"synth_{name}" / "trajectory.csv").is_file()
    for png in (
        "scores_fpc1_fpc2.png",
        "scores_fpc1_fpc3.png",
        "joint_right_knee.png",
        "joint_right_ankle_pitch.png",
    ):
        assert (out / png).is_file(), png

    saved = json.loads((out / "report.json").read_text())
    assert saved["n_motions"] == 4
    assert saved["classes"] == {"shallow": 2, "deep": 2}
    assert saved["alignment"]["method"] == "landmark"
    # depth is the dominant mode: the two classes separate on fpc1
    assert saved["separability"]["loo_nearest_centroid_accuracy_2"] == 1.0
    assert saved["explained_variance_ratio_2"] > 0.9
    assert [s["u"] for s in saved["synthesis"]["motions"]] == [0.5]
    assert rep["ok"] is True and saved["ok"] is True
    assert rep["summary"]["synthesized"]["u0.5"]["within_tolerance"] is True
    assert [m["cache"] for m in saved["motions"]] == ["computed"] * 4
    assert saved["fpca_setup"]["centring"] == "grand"
    assert {r["variant"] for r in saved["separability"]["comparison"]} == {
        "grand-centred",
        "grand-centred, standardised",
        "subject-centred",
        "subject-centred, standardised",
    }
    assert (out / "separability.png").is_file()

    # --- second run, other FPCA options: the 4 smoothed inputs come from the cache
    raw = _problem(tmp_path, centring="subject", standardise=True)
    for cls in ("shallow", "deep"):  # subject s1 = the shallower of each class
        for i, e in enumerate(raw["classes"][cls]):
            e["subject"] = f"s{i + 1}"
    p2 = _write(tmp_path, raw)
    calls = []

    def spy(problem, *a, **k):
        calls.append(problem.name)
        return smooth(problem, *a, **k)

    monkeypatch.setattr(fpca_pipeline, "smooth", spy)
    rep2 = run_fpca(p2, out=out, record=False, simulate=False, log=lambda *a, **k: None)
    assert calls == ["tiny_fpca_synth_u0.5"]  # only the synthesized motion was smoothed
    assert [m["cache"] for m in rep2["motions"]] == ["hit"] * 4
    assert rep2["summary"]["input_motions_cache"] == {"hit": 4, "adopted": 0, "computed": 0}
    s2 = pd.read_csv(out / "scores.csv")
    assert s2["subject"].tolist() == ["s1", "s2", "s1", "s2"]
    assert list(s2.columns[5:]) == ["fpc1", "fpc2"]  # N - 2 subjects components
    assert rep2["fpca_setup"]["centring"] == "subject"
    assert rep2["fpca"]["centring"] == "group" and rep2["fpca"]["dof"] == 2
    assert rep2["separability"]["loo_nearest_centroid_accuracy_2"] is not None
    assert rep2["synthesis"]["motions"][0]["all_within_tolerance"] is True


def test_worker_processes_smooth_the_same_motions(tmp_path):
    """``jobs`` > 1 smooths the input motions and the syntheses in spawned worker processes:
    the same coefficients and trajectories (bit for bit: the same code on the same inputs)
    and report rows, in input order, as in this process."""
    raw = _problem(tmp_path)
    raw["synthesis"]["u"] = [0.3, 0.7]  # two syntheses: they go to the workers too
    p = _write(tmp_path, raw)
    quiet = {"record": False, "simulate": False, "log": lambda *a, **k: None}
    one = run_fpca(p, out=tmp_path / "one", jobs=1, **quiet)
    two = run_fpca(p, out=tmp_path / "two", jobs=2, **quiet)
    assert two["jobs"] == 2
    assert one["synthesis"]["motions"] == two["synthesis"]["motions"]
    for name in ("u0.3", "u0.7"):
        a = pd.read_csv(tmp_path / "one" / f"synth_{name}" / "trajectory.csv")
        b = pd.read_csv(tmp_path / "two" / f"synth_{name}" / "trajectory.csv")
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    for mid in ("shallow_synthetic1", "deep_synthetic2"):
        a = pd.read_csv(tmp_path / "one" / "motions" / mid / "coefficients.csv")
        b = pd.read_csv(tmp_path / "two" / "motions" / mid / "coefficients.csv")
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    strip = lambda rows: [{k: v for k, v in r.items() if "time" not in k} for r in rows]  # noqa: E731
    assert strip(one["motions"]) == strip(two["motions"])
    s1, s2 = (
        pd.read_csv(tmp_path / "one" / "scores.csv"),
        pd.read_csv(tmp_path / "two" / "scores.csv"),
    )
    pd.testing.assert_frame_equal(s1, s2, check_exact=True)


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"bogus": 1}, "bogus"),
        ({"classes": {"a": [_syn(40)]}}, "classes"),
        ({"classes": {"a": [{"nofile": 1}], "b": [_syn(40)]}}, r"classes\.a\[0\]"),
        ({"synthesis": {"pair": ["shallow", "nope"]}}, "synthesis.pair"),
        ({"synthesis": {"u": [1.5]}}, "synthesis.u"),
        ({"alignment": {"method": "dtw"}}, "alignment.method"),
        ({"n_basis": 2}, "n_basis"),
        ({"max_motions_per_file": 0}, "max_motions_per_file"),
        ({"centring": "class"}, "centring"),
        ({"standardise": "yes"}, "standardise"),
        ({"standardise_floor": -1}, "standardise_floor"),
        ({"joint_weights": {"left_knee_joint": 0}}, "joint_weights"),
        ({"classes": {"a": [{**_syn(40), "subject": 3}], "b": [_syn(50)]}}, "subject"),
        ({"slowdown": True}, r": slowdown: must be a number, got True"),  # was read as 1.0
        ({"synthesis": {"u": [True]}}, r"synthesis\.u\[0\]: must be a number"),
        ({"joint_map": "nomap"}, r": joint_map: unknown joint map 'nomap'"),
        ({"name": "a/b"}, r": name: must be a plain folder name"),
        ({"alignment": {"n_samples": 1.5}}, r"alignment\.n_samples: must be an integer"),
    ],
)
def test_config_errors_name_file_and_field(tmp_path, over, match):
    p = _write(tmp_path, _problem(tmp_path, **over))
    with pytest.raises(ConfigError, match=match) as e:
        load_fpca_config(p)
    assert str(p) in str(e.value)


def test_fpca_options_and_subjects(tmp_path):
    cfg = load_fpca_config(_write(tmp_path, _problem(tmp_path)))
    assert (cfg.centring, cfg.standardise, cfg.standardise_floor) == ("grand", False, 0.1)
    raw = _problem(tmp_path, centring="subject", standardise=True, standardise_floor=0.2)
    raw["joint_weights"] = {"left_knee_joint": 2}
    cfg = load_fpca_config(_write(tmp_path, raw))
    assert (cfg.centring, cfg.standardise, cfg.standardise_floor) == ("subject", True, 0.2)
    assert cfg.joint_weights == {"left_knee_joint": 2.0}
    assert subject_of({"file": "mocap:opencap_lab_expert1/squats1.mot"}) == "opencap_lab_expert1"
    assert subject_of({"file": "a/b/c.mot", "subject": "me"}) == "me"
    assert subject_of({"synthetic": {"kind": "squat"}}) == "synthetic"
    assert subject_of({"file": "c.mot"}) == "default"


def test_interrupted_worker_pool_leaves_no_temporary_folders(tmp_path, monkeypatch):
    """Ctrl-C while the workers smooth: the interruption propagates, and the temporary
    sibling a killed worker leaves inside ``replace_dir`` is removed."""
    import casretarget.base.pool as pool

    def interrupted(fn, tasks, jobs, on_result):
        d = tasks[0][3]  # (index, motion, mapped, folder, why, record)
        d.parent.mkdir(parents=True, exist_ok=True)
        (d.parent / f".{d.name}.killed.tmp").mkdir()
        raise KeyboardInterrupt

    monkeypatch.setattr(pool, "run_pool", interrupted)
    p = _write(tmp_path, _problem(tmp_path))
    with pytest.raises(KeyboardInterrupt):
        run_fpca(p, out=tmp_path / "out", record=False, simulate=False,
                 log=lambda *a, **k: None, jobs=2)  # fmt: skip
    assert not list((tmp_path / "out" / "motions").glob(".*.tmp"))


def test_fpca_jobs_below_one_is_a_one_line_error(tmp_path, capsys):
    from casretarget.cli import main

    p = _write(tmp_path, _problem(tmp_path))
    code = main(["fpca", str(p), "--jobs", "0", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "--jobs 0" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
