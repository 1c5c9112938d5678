"""Friction coefficient laws (physics/friction.py, MODEL.md 5)."""

from __future__ import annotations

import numpy as np
import pytest

from wetclutch_core import load_parameters
from wetclutch_core.model import Slot, pack_parameters
from wetclutch_core.parameters import FRICTION_LAWS
from wetclutch_core.physics.friction import friction_coefficient, paper_fit_coefficient

P1 = load_parameters("paper_table1")


@pytest.mark.parametrize("law", list(FRICTION_LAWS))
def test_friction_laws_stay_in_the_envelope_and_can_lock(law):
    P = pack_parameters(P1.replace(friction_law=law))
    coeffs = P[Slot.friction_coefficients:]
    grid = [(T, v, pe) for T in np.linspace(293.15, 393.15, 11) for v in np.linspace(0, 30, 31)
            for pe in np.linspace(0, 5e6, 11)]
    values = np.array([friction_coefficient(coeffs, T, v, pe) for T, v, pe in grid])
    assert values.min() >= 0.01 and values.max() <= 0.3
    for T in (293.15, 343.15, 393.15):
        for pe in (0.0, 1e6, 5e6):
            assert friction_coefficient(coeffs, T, 0.0, pe) > 0.0


def test_paper_fit_is_smooth_at_zero_speed_and_pressure():
    f0 = paper_fit_coefficient(313.15, 0.0, 0.0)
    assert paper_fit_coefficient(313.15, 1e-9, 1e-3) == pytest.approx(f0, rel=1e-6)


# --- springs, stop, spline (MODEL.md 2) ------------------------------------------------------
