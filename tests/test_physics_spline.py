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
