"""Static vs dynamic balance on a fast squat-like sway (issue: dynamic feasibility).

A sway whose CoM projection stays well inside the support at every instant is statically
balanced; done fast, its contact wrench puts the centre of pressure outside the feet. The
static term (:class:`ComInSupport`) accepts it, the dynamic one (:class:`ZmpInSupport`,
cart-table) rejects it, and so does the full dynamics: the CoP of the whole-body inverse
dynamics (:func:`plan_feedforward`, Pinocchio's RNEA, angular momentum included). The same
motion done slowly passes all three.

Measured on the way (G1, same sway, amplitude 0.15 rad, period 0.4 s): the cart-table ZMP
is the more cautious of the two dynamic measures (-11 mm against +40 mm for the RNEA CoP),
as the legs' and the trunk's angular momenta partly cancel in a squat.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_feedforward import sway

from casretarget.check.evaluation import sample_trajectory
from casretarget.check.feedforward import plan_feedforward
from casretarget.robots.model import load_robot
from casretarget.smoothing.constraints import ComInSupport, ZmpInSupport, support_margins


@pytest.fixture(scope="module")
def g1():
    return load_robot("g1")


def _margins(robot, amplitude: float, period: float) -> dict:
    """Smallest margin inside the support [m] of the CoM projection, the cart-table ZMP and
    the inverse-dynamics CoP (inner samples: the ends' accelerations are one-sided), and
    whether each term accepts the motion (its own ``within`` on its own measure)."""
    tr = sway(robot, amplitude=amplitude, period=period)
    s = sample_trajectory(robot, tr)
    com = next(iter(ComInSupport().measure(s).values()))
    zmp = ZmpInSupport().measure(s)["zmp_margin_m"]
    cop = support_margins(plan_feedforward(robot, tr).cop, s.support)
    accepts = {
        type(term).__name__: all(term.within(term.violation(term.measure(s))).values())
        for term in (ComInSupport(margin_m=0.02), ZmpInSupport(margin_m=0.01))
    }
    return {
        "com": float(np.nanmin(com)),
        "zmp": float(np.nanmin(zmp[1:-1])),
        "cop": float(np.nanmin(cop[1:-1])),
        "accepts": accepts,
    }


def test_fast_sway_is_statically_inside_but_dynamically_outside(g1):
    fast = _margins(g1, amplitude=0.2, period=0.4)
    assert fast["com"] > 0.05  # static balance: 5 cm inside at every sample
    assert fast["accepts"] == {"ComInSupport": True, "ZmpInSupport": False}
    assert fast["zmp"] < -0.01  # the dynamic term rejects it ...
    assert fast["cop"] < -0.005  # ... and the full dynamics agree: the CoP leaves the feet


def test_the_same_sway_done_slowly_passes_every_measure(g1):
    slow = _margins(g1, amplitude=0.2, period=2.0)
    assert slow["accepts"] == {"ComInSupport": True, "ZmpInSupport": True}
    assert min(slow["com"], slow["zmp"], slow["cop"]) > 0.05
    assert abs(slow["zmp"] - slow["com"]) < 0.01  # slow: the ZMP is the CoM projection


def test_cart_table_zmp_is_the_cautious_dynamic_measure_on_a_squat(g1):
    mid = _margins(g1, amplitude=0.15, period=0.4)
    assert mid["zmp"] < 0.0 < mid["cop"]
    assert mid["zmp"] <= mid["cop"]
