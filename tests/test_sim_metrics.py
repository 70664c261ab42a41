"""Simulation outcome metrics on hand-made series (casretarget.check.metrics): each metric
against a value worked out by hand, so that a changed sign, index, norm or reduction fails."""

import numpy as np
import pytest

from casretarget.check.metrics import max_anchored_slip, outcome_metrics, prediction_metrics


def _series(n=5, nj=2):
    t = np.arange(n) * 0.1
    sole = np.zeros((n, 2, 3))
    sole[:, 0, 0] = [0.0, 0.001, 0.003, 0.002, 0.004]  # left sole creeps in x
    sole[:, 1, 1] = [0.0, 0.0, -0.002, -0.002, -0.002]  # right sole in y
    sole[:, 0, 2] = [0.01, 0.01, 0.013, 0.011, 0.01]  # left lifts 3 mm at sample 2
    sole[:, 1, 2] = 0.02
    contact = np.ones((n, 2), bool)
    base = np.zeros((n, 3))
    base[:, 0] = [0.0, 0.01, 0.02, 0.0, 0.0]
    base[:, 1] = [0.0, 0.0, 0.0, 0.03, 0.0]
    joints = np.zeros((n, nj))
    joints[:, 0] = [0.0, 0.1, 0.0, 0.0, 0.0]
    margin = np.array([0.05, np.nan, 0.02, 0.04, 0.03])
    return t, {"sole_pos": sole, "in_contact": contact, "base_pos": base, "joints": joints,
               "cop_margin": margin}  # fmt: skip


def test_anchored_slip_restarts_with_each_contact():
    sole = np.zeros((6, 2, 2))
    sole[:, 0, 0] = [0.0, 0.002, 0.05, 0.05, 0.051, 0.0]
    contact = np.ones((6, 2), bool)
    contact[2, 0] = False  # lift-off: the next touchdown (0.05) is a new anchor
    assert max_anchored_slip(sole, contact) == pytest.approx(0.05)  # last sample vs 0.05
    contact[5, 0] = False
    assert max_anchored_slip(sole, contact) == pytest.approx(0.002)  # 0.002 and 0.001
    sole[:, 1, :] = [[0, 0], [0.003, 0.004], [0, 0], [0, 0], [0, 0], [0, 0]]
    assert max_anchored_slip(sole, contact) == pytest.approx(0.005)  # the right sole's norm
    three = np.zeros((6, 3, 2))  # any number of soles: the third slides 7 mm
    three[:, 2, 1] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.007]
    assert max_anchored_slip(three, np.ones((6, 3), bool)) == pytest.approx(0.007)


def test_outcome_metrics_by_hand():
    t, s = _series()
    counted = np.array([True, True, True, True, False])
    q_ref = np.zeros((5, 2))
    q_ref[1] = [0.05, 0.2]  # errors 0.05 and -0.2 at sample 1
    base_ref = np.zeros((5, 3))
    base_ref[:, 0] = 0.01  # the base follows x = 0.01 on samples 1 and 4 only
    base_ref[3, 1] = 0.01  # sample 3: y is 0.02 off
    s["base_pos"][3, 0] = 0.01
    peak, effort = np.array([10.0, 30.0]), np.array([20.0, 40.0])
    m = outcome_metrics(s, counted, t, q_ref, base_ref, peak, effort, None, None, 25.0)
    assert m["fell"] is False and m["fell_reason"] is None and m["fell_time_s"] is None
    assert m["duration_s"] == pytest.approx(0.3)
    assert m["base_drift_m"] == pytest.approx(0.02)  # samples 2 (x) and 3 (y)
    assert m["max_foot_slip_m"] == pytest.approx(0.003)  # left sole at sample 2
    assert m["max_foot_lift_m"] == pytest.approx(0.003)
    assert m["tracking_rmse_rad"] == pytest.approx(np.sqrt(0.0425 / 8))
    no_peak = outcome_metrics(s, counted, t, q_ref, base_ref, peak[:0], effort[:0], None, None, 1)
    assert no_peak["max_torque_ratio"] == 0.0
    assert m["max_torque_ratio"] == pytest.approx(0.75)
    assert m["min_cop_margin_m"] == pytest.approx(0.02)  # NaN skipped, sample 4 not counted
    assert m["real_time_factor"] == 25.0


def test_outcome_metrics_of_a_fall_and_of_nothing_counted():
    t, s = _series()
    args = (t, np.zeros((5, 2)), np.zeros((5, 3)), np.array([5.0]), np.array([10.0]))
    m = outcome_metrics(s, np.array([False, True, True, False, False]), *args, "tilt", 0.2, 1.0)
    assert m["fell"] is True and m["fell_reason"] == "tilt" and m["fell_time_s"] == 0.2
    assert m["duration_s"] == pytest.approx(0.1)
    assert m["max_foot_lift_m"] == pytest.approx(0.003)  # from the first counted sample
    assert m["max_foot_slip_m"] == pytest.approx(0.002)  # anchored at sample 1 (0.001)
    none = outcome_metrics(s, np.zeros(5, bool), *args, "tilt", -0.1, 1.0)
    assert none["duration_s"] == 0.0 and none["max_torque_ratio"] == pytest.approx(0.5)
    for key in ("base_drift_m", "max_foot_slip_m", "max_foot_lift_m", "tracking_rmse_rad",
                "min_cop_margin_m"):  # fmt: skip
        assert none[key] is None
    s["sole_pos"][:, 0, 2] = [0.01, 0.009, 0.008, 0.009, 0.01]  # only sinks: lift 0
    assert outcome_metrics(s, np.ones(5, bool), *args, None, None, 1.0)["max_foot_lift_m"] == 0


def test_prediction_metrics_by_hand():
    n = 4
    series = {
        "cop_xy": np.array([[0.0, 0.0], [0.03, 0.04], [np.nan, np.nan], [0.0, 0.0]]),
        "torques": np.array([[1.0, 2.0], [0.0, 0.0], [0.0, 0.0], [9.0, 9.0]]),
        "foot_cop_margin": np.array([0.01, -0.002, np.nan, -0.5]),
    }
    cop_plan = np.full((n, 2), 0.01)
    cop_plan[0] = [np.nan, 0.0]
    tau_plan = np.ones((n, 2))
    counted = np.array([True, True, True, False])
    m = prediction_metrics(series, counted, cop_plan, tau_plan)
    assert m["cop_prediction_rmse_m"] == pytest.approx(np.hypot(0.02, 0.03))  # sample 1 only
    assert m["torque_prediction_rmse_nm"] == pytest.approx(np.sqrt(5.0 / 6.0))  # 0 1 1 1 1 1
    assert m["min_foot_cop_margin_m"] == pytest.approx(-0.002)  # sample 3 not counted
    empty = prediction_metrics(series, np.zeros(n, bool), cop_plan, tau_plan)
    assert empty == {"cop_prediction_rmse_m": None, "torque_prediction_rmse_nm": None,
                     "min_foot_cop_margin_m": None}  # fmt: skip


def test_outcome_keys_are_in_report_order():
    t, s = _series()
    args = (t, np.zeros((5, 2)), np.zeros((5, 3)), np.array([5.0]), np.array([10.0]))
    from casretarget.check.metrics import OUTCOME_KEYS

    for counted in (np.ones(5, bool), np.zeros(5, bool)):
        assert tuple(outcome_metrics(s, counted, *args, None, None, 1.0)) == OUTCOME_KEYS
