"""Roelands viscosity (physics/viscosity.py, MODEL.md 6)."""

from __future__ import annotations

import pytest

from wetclutch_core import load_parameters
from wetclutch_core.physics.viscosity import roelands_viscosity

P1 = load_parameters("paper_table1")


def test_roelands_gives_eta0_at_reference_and_5cst_at_100c():
    assert roelands_viscosity(P1.T_0, 0.0, P1.eta_0, P1.T_0) == pytest.approx(P1.eta_0)
    nu_100 = roelands_viscosity(373.15, 0.0, P1.eta_0, P1.T_0) / P1.rho * 1e6
    assert 4.5 < nu_100 < 6.0  # a 5 cSt turbine oil (MODEL.md 6)
    hot = roelands_viscosity(358.15, 0.0, P1.eta_0, P1.T_0)
    cold = roelands_viscosity(298.15, 0.0, P1.eta_0, P1.T_0)
    assert cold > P1.eta_0 > hot
    assert roelands_viscosity(P1.T_0, 5e6, P1.eta_0, P1.T_0) > P1.eta_0


# --- friction laws (MODEL.md 5) ----------------------------------------------------------------
