"""Wave springs, return spring, piston stop (physics/springs.py, MODEL.md 2)."""

from __future__ import annotations

import math

import pytest

from wetclutch_core import load_parameters
from wetclutch_core.physics.springs import (
    TABLE1_WAVE_SPRING,
    eq3_thickness,
    piston_stop_force,
    single_turn_rate,
    single_turn_stress,
    single_turn_thickness,
    wave_spring_force,
    wave_spring_stiffness,
)

P1 = load_parameters("paper_table1")


def test_wave_spring_default_is_eq3_with_the_documented_spring():
    """paper_table1 documents k=1, E=206 GPa, b=8 mm, delta=1.5 mm, N=6, D_M=0.19 m."""
    assert P1.k_s == pytest.approx(wave_spring_stiffness(1.0, 206e9, 8e-3, 1.5e-3, 6, 0.19))
    assert P1.k_s == pytest.approx(wave_spring_stiffness(**TABLE1_WAVE_SPRING))


def test_a_stiffness_reads_back_as_the_spring_that_gives_it():
    """Eq. 3 and the spring makers' single-turn rate, each solved for the thickness, give back
    the thickness they were evaluated at; the makers' rate of paper_table1's spring is 0.73 of
    Eq. 3 at k = 1 (their wave factor K = 2.90 for 4.5-6.5 waves and the OD / ID ratio)."""
    w = TABLE1_WAVE_SPRING
    geometry = (w["E"], w["b"], w["N"], w["D_M"])
    k_s = wave_spring_stiffness(**w)
    assert eq3_thickness(k_s, w["k"], *geometry) == pytest.approx(w["delta"], rel=1e-12)
    rate = single_turn_rate(w["E"], w["b"], w["delta"], w["N"], w["D_M"])
    assert rate / k_s == pytest.approx(math.pi**3 * (0.19 + 8e-3) / (16 * 2.90 * (0.19 - 8e-3)),
                                       rel=1e-12)
    assert single_turn_thickness(rate, *geometry) == pytest.approx(w["delta"], rel=1e-12)
    # the wave factor follows the number of waves (3.88 up to 4, 2.30 for 7-9.5)
    assert (single_turn_rate(w["E"], w["b"], w["delta"], 4, w["D_M"])
            / single_turn_rate(w["E"], w["b"], w["delta"], 8, w["D_M"])
            == pytest.approx((4 / 8) ** 4 * 2.30 / 3.88, rel=1e-12))


def test_the_operating_stress_is_the_makers_beam_formula():
    # S = 3 pi P D_M / (4 b delta^2 N^2): 100 N on paper_table1's spring
    w = TABLE1_WAVE_SPRING
    expected = 3 * math.pi * 100.0 * 0.19 / (4 * 8e-3 * (1.5e-3) ** 2 * 36)
    assert single_turn_stress(100.0, w["b"], w["delta"], w["N"], w["D_M"]) == pytest.approx(
        expected, rel=1e-12)
    assert single_turn_stress(200.0, w["b"], w["delta"], w["N"], w["D_M"]) == pytest.approx(
        2 * expected, rel=1e-12)  # linear in the load


def test_wave_spring_cannot_pull_and_stop_cannot_pull():
    delta = 1e-6
    assert wave_spring_force(-1e-4, 1e5, delta)[0] < 1e-30  # extended: no pull
    assert wave_spring_force(1e-4, 1e5, delta)[0] == pytest.approx(10.0, rel=1e-6)
    assert wave_spring_force(0.0, 1e5, delta)[0] == pytest.approx(1e5 * delta * math.log(2))
    assert piston_stop_force(1e-5, 0.0, 1e9, 1e5, 1e-7)[0] < 1e-30  # off the stop
    assert piston_stop_force(-1e-5, 0.0, 1e9, 1e5, 1e-7)[0] == pytest.approx(1e4, rel=1e-6)
    assert piston_stop_force(-1e-6, 1.0, 1e9, 1e5, 1e-7)[0] == 0.0  # leaving fast: no pull


@pytest.mark.parametrize("x", [-3e-6, -1e-7, 0.0, 2e-7, 5e-6])
def test_smoothed_one_sided_laws_have_consistent_slopes(x):
    F, dF = wave_spring_force(x, 1e5, 1e-6)
    dx = 1e-10
    num = (wave_spring_force(x + dx, 1e5, 1e-6)[0] - wave_spring_force(x - dx, 1e5, 1e-6)[0])
    assert dF == pytest.approx(num / (2 * dx), rel=1e-5, abs=1e-6)
    F, dFx, dFv = piston_stop_force(x, -1e-3, 1e9, 1e5, 1e-7)
    fx = [piston_stop_force(x + s * dx, -1e-3, 1e9, 1e5, 1e-7)[0] for s in (1, -1)]
    fv = [piston_stop_force(x, -1e-3 + s * 1e-7, 1e9, 1e5, 1e-7)[0] for s in (1, -1)]
    assert dFx == pytest.approx((fx[0] - fx[1]) / (2 * dx), rel=1e-4, abs=1e-3)
    assert dFv == pytest.approx((fv[0] - fv[1]) / 2e-7, rel=1e-4, abs=1e-3)


def test_relaxed_spring_tail_is_what_keeps_the_separated_plates_creeping():
    """The softplus tail k_s delta exp(c / delta) of an extended spring (c < 0) drives the
    separated steel plates apart against their films at v ~ delta / (t - t_sep): the residual
    speed at the end of the paper scenario scales with delta (the reason the fitted variants
    fix delta = 0.1 um: wave_spring_smoothing of studies/variants.toml)."""
    import numpy as np

    from wetclutch_core import paper_scenario, simulate
    from wetclutch_core.model import StateLayout
    from wetclutch_core.studies.variants import load_variants

    sharp = dict(load_variants()["fill_knee_low_spline"].fixed)["wave_spring_smoothing"]
    base = load_parameters("paper_reproduction_85C")  # the set this was found on
    creep = {}
    for delta in (1e-6, sharp):
        p = base.replace(wave_spring_smoothing=delta)
        r = simulate(p, paper_scenario(rpm=2388.0, oil_temp_c=80.0))
        v = r.states[-1, StateLayout(p.n_pairs).v]
        creep[delta] = float(np.max(np.abs(v[3::2])))  # steel plates 3, 5, 7 (springs only)
    assert creep[1e-6] > 2e-7  # the order of the settling test's 1 um/s (metrics.py)
    assert creep[sharp] < 0.2 * creep[1e-6]
