"""Spline friction (physics/spline.py, MODEL.md 2)."""

from __future__ import annotations

import math

import pytest

from wetclutch_core import load_parameters
from wetclutch_core.physics.spline import spline_friction

P1 = load_parameters("paper_table1")


def test_spline_friction_opposes_motion_and_scales_with_torque():
    F, dF_dv, _ = spline_friction(1e-3, 100.0, 0.1, 0.1, math.cos(math.pi / 6), 1e-4)
    assert F == pytest.approx(0.1 * 100 / (0.1 * math.cos(math.pi / 6)), rel=1e-6)
    assert spline_friction(-1e-3, 100.0, 0.1, 0.1, 0.866, 1e-4)[0] < 0
    assert spline_friction(1e-3, -100.0, 0.1, 0.1, 0.866, 1e-4)[0] > 0  # |T|
    assert dF_dv >= 0


# --- the true stick (MODEL.md 11k, physics/spline.py: karnopp_force, karnopp_factor) -------
from wetclutch_core.physics.spline import (  # noqa: E402
    BREAKING_AWAY,
    SLIDING,
    STUCK,
    karnopp_factor,
    karnopp_force,
)


def test_karnopp_holds_a_body_below_its_capacity_and_damps_its_residual_speed():
    # at rest under 80 N against a 100 N capacity: the friction cancels the applied force
    R, mode, share = karnopp_force(0.0, 80.0, 100.0, 1e-4)
    assert mode == STUCK and R == pytest.approx(-80.0)
    # a residual speed inside the band: the net force -F_s v / v_b brings it to rest
    v = 0.5e-4
    R, mode, share = karnopp_force(v, 30.0, 100.0, 1e-4)
    assert mode == STUCK
    assert 30.0 + R == pytest.approx(-100.0 * v / 1e-4)
    assert share == pytest.approx(v / 1e-4)


def test_karnopp_breaks_away_above_the_capacity_and_slides_outside_the_band():
    R, mode, _ = karnopp_force(0.0, 150.0, 100.0, 1e-4)
    assert mode == BREAKING_AWAY and R == -100.0  # net +50 N: the body starts to move
    R, mode, _ = karnopp_force(-0.2, 0.0, 100.0, 1e-4)
    assert mode == SLIDING and R == 100.0  # Coulomb: opposes the motion
    # the band's edge with no applied force: both sides give the full capacity
    assert karnopp_force(1e-4 * (1 - 1e-12), 0.0, 100.0, 1e-4)[0] == pytest.approx(-100.0)
    assert karnopp_force(1e-4, 0.0, 100.0, 1e-4)[0] == -100.0


def test_karnopp_share_of_the_slip_holds_the_lock_and_saturates():
    # locked (slip 0) holding 460 N m with 900 N m of capacity: sigma C = 460 N m
    sigma, dsigma = karnopp_factor(0.0, 460.0, 900.0, 0.01)
    assert sigma * 900.0 == pytest.approx(460.0) and dsigma == pytest.approx(100.0)
    # the demand above the capacity: the clutch slips with the full capacity
    assert karnopp_factor(0.0, 1000.0, 900.0, 0.01) == (1.0, 0.0)
    assert karnopp_factor(-5.0, 460.0, 900.0, 0.01) == (-1.0, 0.0)
    assert karnopp_factor(3.0, 0.0, 0.0, 0.01)[0] == 1.0  # no capacity: a sign only
