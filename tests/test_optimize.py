"""Power-optimal kinematics (mjflap.flight.optimize, paper §4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjflap.core import aero, coefficients
from mjflap.core.wing import hawkmoth_planform
from mjflap.flight import optimize

FAST = {"maxiter": 15, "popsize": 6, "random_starts": 2, "starts_polished": 2,
        "samples_verify": 400}


@pytest.fixture(scope="module")
def bem():
    return coefficients.load("bem", planform=hawkmoth_planform(), density=1.225)


@pytest.fixture(scope="module")
def fast_result(bem):
    return optimize.optimize(bem, seed=3, **FAST)


def test_fast_path_equals_tethered(bem):
    x = optimize.table2_vector()
    p = optimize.performance(bem, x, 300)
    _, res = aero.tethered(bem, optimize.kinematics_of(x), samples=300)
    w = optimize.PAPER_MASS * optimize.GRAVITY
    assert p.power == pytest.approx(res.power.mean(), rel=1e-12)
    assert p.weight_support == pytest.approx(res.force[:, 2].mean() / w, rel=1e-12)
    assert p.horizontal_ratio == pytest.approx(res.force[:, 1].mean() / w, rel=1e-9)
    assert abs(res.force[:, 0].mean()) < 1e-15


def test_table2_feasible_for_bem(bem):
    assert optimize.performance(bem, optimize.table2_vector(), 1000).feasible()


def test_reproducible(bem, fast_result):
    again = optimize.optimize(bem, seed=3, **FAST)
    np.testing.assert_array_equal(again.vector, fast_result.vector)


def test_constraints_and_power(fast_result):
    r = fast_result
    assert r.success
    p = r.performance
    assert p.weight_support >= 1 - 1e-6
    assert abs(p.horizontal_ratio) <= optimize.HORIZONTAL_LIMIT + 1e-6
    assert 2 * r.parameters["a_p"] <= optimize.AMPLITUDE_LIMIT + 1e-12
    # Table 2 is feasible for the BEM, so the optimum must not need more power
    assert r.table2.feasible()
    assert p.power <= r.table2.power


def test_amplitude_at_bound(fast_result):
    """Berman & Wang (2007) and Nakata et al. (2015, §4): the amplitude goes to
    its upper bound when power is minimised."""
    assert math.degrees(2 * fast_result.parameters["a_p"]) > 118.0


def test_bad_settings(bem):
    from mjflap.errors import InputError

    with pytest.raises(InputError, match="maxiter"):
        optimize.optimize(bem, maxiter=0)


def test_leading_edge_constraint(bem, fast_result):
    """Constraint 4: Table 2 keeps one leading edge (max |alpha_4.1| = 1.18 rad < pi/2,
    from its published coefficients); a feathering swing past the stroke plane
    (a_f1 = 90 deg added) alternates it and is infeasible; the optimum keeps it."""
    x = optimize.table2_vector()
    assert 0.3 < optimize.performance(bem, x).leading_edge_margin < 0.45
    flip = x.copy()
    flip[2] = math.pi / 2
    p = optimize.performance(bem, flip)
    assert p.leading_edge_margin < 0 and not p.feasible()
    assert fast_result.performance.leading_edge_margin >= -optimize.CONSTRAINT_TOLERANCE
