"""Automatic slow-down (``input.slowdown: auto``): physics of the time scaling and its choice."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from casretarget.base.errors import ConfigError
from casretarget.config.problem import load_problem, problem_from_dict
from casretarget.pipeline import prepare_input
from casretarget.robots import timescale as ts
from casretarget.robots.joint_map import pelvis_base
from casretarget.robots.model import load_robot


def _demo(duration_s: float, slowdown="auto"):
    p = load_problem("problems/demo_squat.yaml")
    inp = dataclasses.replace(
        p.input, synthetic=dict(p.input.synthetic, duration_s=duration_s), slowdown=slowdown
    )
    return dataclasses.replace(p, input=inp)


def _dynamics(problem):
    robot = load_robot(problem.robot)
    mapped, _ = prepare_input(
        dataclasses.replace(problem, input=dataclasses.replace(problem.input, slowdown=1.0)), robot
    )
    base = pelvis_base(robot, mapped)
    return (
        robot,
        mapped,
        ts._dynamics(
            robot, mapped.time, mapped.joints, mapped.weights, problem.n_basis, base, True
        ),  # the ends at rest, as the pipeline fits them (the problem's RestAtEnds is on)
    )


def test_zmp_equals_the_one_from_the_rnea_base_wrench():
    """Centroidal-momentum ZMP == ZMP of the total external wrench that RNEA's base row needs."""
    problem = _demo(1.0)
    robot, mapped, dyn = _dynamics(problem)
    model, data = robot.model, robot.model.createData()
    pose, vb, ab = ts._base_states(mapped.time, pelvis_base(robot, mapped), problem.n_basis, True)
    qj, vj, aj = ts._joint_splines(
        mapped.time, mapped.joints, mapped.weights, problem.n_basis, True
    )
    qj = np.clip(qj, robot.q_min, robot.q_max)
    z = ts.zmp(dyn, 1.0)
    for k in range(0, len(mapped.time), 37):
        q = np.concatenate([pose[k], qj[k]])
        tau = pin.rnea(
            model, data, q, np.concatenate([vb[k], vj[k]]), np.concatenate([ab[k], aj[k]])
        )
        pin.forwardKinematics(model, data, q)
        wrench = data.oMi[1].act(pin.Force(tau[:6]))  # world axes, about the world origin
        f, n = wrench.linear, wrench.angular
        np.testing.assert_allclose(z[k], [-n[1] / f[2], n[0] / f[2]], atol=1e-9)


def test_zmp_of_a_slow_motion_tends_to_the_com_projection():
    """The ZMP-CoM offset falls with the factor and, once c_z_ddot << g, as 1/s^2."""
    _, _, dyn = _dynamics(_demo(1.0))
    off = {s: ts.zmp_offset(dyn, s).max() for s in (1.0, 2.0, 10.0, 20.0, 1e4)}
    assert off[1.0] > 0.05  # a 1 s squat throws the ZMP several cm off the CoM
    assert off[1.0] > off[2.0] > off[10.0] > off[1e4]
    assert off[20.0] * 20**2 == pytest.approx(off[10.0] * 10**2, rel=0.02)
    assert off[1e4] < 1e-6


def test_slow_motion_needs_no_slowdown_and_fast_one_does():
    robot = load_robot("g1")
    choices = {}
    for duration in (4.0, 1.0):
        mapped, _ = prepare_input(_demo(duration), robot)
        choices[duration] = mapped.meta["slowdown_auto"]
        assert mapped.meta["slowdown_used"] == choices[duration]["factor"]
    assert choices[4.0]["factor"] == 1.0 and choices[4.0]["limiting"] == "none"
    assert choices[1.0]["factor"] > 1.5 and choices[1.0]["feasible"]
    assert choices[1.0]["max_zmp_offset_m"] <= 0.02 - 0.005 + 1e-12
    # the chosen factor is the smallest on the grid: one step less breaks the limiting one
    _, _, dyn = _dynamics(_demo(1.0))
    s = choices[1.0]["factor"] - 0.05
    assert choices[1.0]["limiting"] != "zmp" or ts.zmp_offset(dyn, s).max() > 0.015


def test_too_fast_for_the_largest_factor_is_said_and_smoothed_at_it():
    """A squat of 0.25 s needs more than 4x: the run says so (a DataWarning, and
    ``input.warnings`` in report.json) and goes on at 4x, the choice marked infeasible."""
    from casretarget.base.errors import DataWarning

    with pytest.warns(DataWarning, match=r"slowdown: auto: no factor up to 4 meets"):
        mapped, _ = prepare_input(_demo(0.25), load_robot("g1"))
    choice = mapped.meta["slowdown_auto"]
    assert choice["factor"] == 4.0 and not choice["feasible"]
    assert any("slowdown: auto" in w for w in mapped.meta["warnings"])


def test_the_fit_at_rest_moves_the_largest_offset_off_the_end_samples():
    """With the ends at rest (as the plan will be), the largest ZMP-CoM offset of the fit is
    not at the two end samples, where a free least-squares fit puts its largest
    accelerations."""
    problem = _demo(1.0)
    robot, mapped, dyn = _dynamics(problem)
    free = ts._dynamics(robot, mapped.time, mapped.joints, mapped.weights, problem.n_basis,
                        pelvis_base(robot, mapped), False)  # fmt: skip
    n = len(mapped.time)
    assert int(np.argmax(ts.zmp_offset(dyn, 1.0))) not in (0, n - 1)
    np.testing.assert_allclose(dyn.qdot[[0, -1]], 0.0, atol=1e-9)
    assert np.abs(free.qdot[[0, -1]]).max() > 1e-3


def test_slowdown_field_accepts_auto_and_rejects_other_words(tmp_path):
    p = problem_from_dict(
        {
            "name": "x",
            "robot": "g1",
            "input": {
                "synthetic": {"kind": "squat"},
                "joint_map": "g1_opensim",
                "slowdown": "auto",
            },
        }
    )
    assert p.input.slowdown == "auto"
    with pytest.raises(ConfigError, match=r"input\.slowdown.*'auto'"):
        problem_from_dict(
            {
                "name": "x",
                "robot": "g1",
                "input": {
                    "synthetic": {"kind": "squat"},
                    "joint_map": "g1_opensim",
                    "slowdown": "fast",
                },
            }
        )
