"""``casretarget fpca`` end to end on a tiny synthetic problem (fast, no real data)."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import yaml

from casretarget.errors import ConfigError
from casretarget.fpca_pipeline import load_fpca_config, run_fpca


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
    }
    raw.update(over)
    return raw


def _write(tmp_path, raw: dict):
    p = tmp_path / "fpca.yaml"
    p.write_text(yaml.safe_dump(raw, sort_keys=False))
    return p


def test_run_fpca_synthetic(tmp_path):
    p = _write(tmp_path, _problem(tmp_path))
    out = tmp_path / "out"
    rep = run_fpca(p, out=out, record=False, simulate=False, log=lambda *a, **k: None)

    scores = pd.read_csv(out / "scores.csv")
    assert list(scores.columns[:4]) == ["motion_id", "class", "source_file", "repetition"]
    assert list(scores.columns[4:]) == ["fpc1", "fpc2", "fpc3"]  # N - 1 components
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
    ],
)
def test_config_errors_name_file_and_field(tmp_path, over, match):
    p = _write(tmp_path, _problem(tmp_path, **over))
    with pytest.raises(ConfigError, match=match) as e:
        load_fpca_config(p)
    assert str(p) in str(e.value)
