"""Model discrimination over the sub-models of MODEL.md 11.

Each :class:`Variant` is a combination of mechanisms (letters of MODEL.md 11) with its free
parameters (<= 10, each inside the bounds of its ``parameters.py`` field, which cite their
source) and fixed switches.  :func:`fit_variant` fits the free parameters to the paper's Table 2
ONLY by a global search (scipy's differential evolution over the unit box, the whole population
of a generation evaluated in parallel on the sweep engine's workers); :func:`assess` then runs
Table 2, Table 3 (validation, never fitted), the temperature sweep (predicted), the five
behaviours of MODEL.md 8 and the disengagement order, and :func:`identifiability` profiles the
cost around the optimum and estimates the parameter correlations from the Gauss-Newton matrix
J^T J of the Table 2 residuals.

Objective (residuals over the tolerances of the reproduction targets, paper_targets, as
``calibration``): engagement time (relative / 10 %), disengagement time (relative / 5 %),
U_gd,sep (absolute / 0.05, the U_gd variant chosen), at 888 / 1688 / 2488 rpm; optionally
(``FitSettings.u_gd_trend``) the relative change of U_gd,sep from 888 to 2488 rpm against the
paper's (Table 2's own numbers: "slightly lower" at higher speed, -1.1 %), over
``TREND_TOLERANCE``; plus penalties that use no published number: a run that never engages,
plates still moving at 4 s, a static capacity at 1.3 MPa below 1.1 T_r, a clutch that does not
engage at 1.3 MPa and 2488 rpm (the paper's does: only that fact is used, never Table 3's
times), a friction coefficient (with its MODEL.md 11 factors) leaving 0.01..0.3 anywhere over
T, v, p_e (MODEL.md 5), and each behaviour of MODEL.md 8 that fails at 2488 rpm (a variant that
breaks one is rejected, MODEL.md 11).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wetclutch_core.parameters import ClutchParameters, ParameterError
from wetclutch_core.studies.behaviours import BEHAVIOURS
from wetclutch_core.studies.calibration import FreeParameter, holding_capacity_ratio
from wetclutch_core.studies.paper_targets import (
    CALIBRATION_TOLERANCE,
    TABLE2,
    PaperPoint,
)

LOWEST_STUDY_PRESSURE = 1.3e6
#: the lowest pressure of the paper's study at its highest speed: the clutch must engage there
#: (the paper's does; behaviour 2 of MODEL.md 8).  Only that it engages is used, never its
#: published time (Table 3 stays validation).
LOWEST_PRESSURE_POINT = PaperPoint("engagement_check", None, 2488.0, 1.3, None)
#: Table 1's own operating point (2388 rpm, 1.6 MPa, the set's base oil temperature): the
#: default run of every command.  ``check_all`` fits check its behaviours and settling too (no
#: published number: the paper gives none for it).
NOMINAL_POINT = PaperPoint("nominal_check", None, 2388.0, 1.6, None)
HOLDING_MARGIN = 1.10
NOT_ENGAGED_RESIDUAL = 20.0
NOT_SETTLED_RESIDUAL = 5.0
HOLDING_WEIGHT = 50.0
#: MODEL.md 5: the friction coefficient must stay within 0.01..0.3 (any law, any factor)
FRICTION_RANGE = (0.01, 0.3)
FRICTION_WEIGHT = 50.0
BEHAVIOUR_RESIDUAL = 3.0
#: tolerance of the U_gd speed-trend residual: 5 % of the level, half the width of the
#: acceptance band "falls slightly" (-10 % .. 0 %, studies/discrimination_study.acceptance)
TREND_TOLERANCE = 0.05


def _fp(name: str, lower: float, upper: float, log: bool, reason: str) -> FreeParameter:
    return FreeParameter(name, lower, upper, log, reason)


# free parameters shared by variants (bounds: the fields' cited bounds, or a sub-range of them)
TAU_P = _fp("pressure_lag", 0.0, 0.3, False, "actuator lag (11b)")
F_S = _fp("friction_static", 0.08, 0.25, False, "static friction coefficient (11c)")
F_D = _fp("friction_dynamic", 0.02, 0.15, False, "sliding friction coefficient (11c)")
V_S = _fp("stribeck_velocity", 0.05, 5.0, True, "Stribeck velocity (11c)")
P_EXP = _fp("friction_pressure_exponent", 0.0, 0.8, False, "pressure exponent a (11c)")
#: the hypothesis of Table 3 (slipping torque nearly independent of the clamp force): a >= 0.4
P_EXP_STRONG = _fp("friction_pressure_exponent", 0.4, 0.8, False,
                   "strong pressure exponent a (11c, Table 3's hypothesis)")
SHARP = _fp("friction_pressure_sharpness", 1.0, 4.0, False, "knee sharpness m (11c)")
P_REF = _fp("friction_pressure_reference", 1.0e4, 2.0e6, True, "reference pressure (11c)")
#: the knee below the study's contact pressures (1.3-2.4 MPa), as fill_supply_knee_low's
#: fixed 0.5 MPa but free
P_REF_BELOW = _fp("friction_pressure_reference", 1.0e4, 1.0e6, True,
                  "reference pressure below the study's contact pressures (11c)")
K_H = _fp("lift_coefficient", 1.0e-8, 1.0e-4, True, "lift coefficient k_h (11a)")
D_W = _fp("lift_taper_depth", 1.0e-6, 1.0e-4, True, "wedge height d (11a)")
K_W = _fp("waviness_stiffness", 1.0e3, 2.0e5, True, "waviness spring k_w (11h)")
H_W = _fp("waviness_free_height", 1.0e-4, 1.0e-3, False, "free wave height h_w (11h)")
L_0 = _fp("wave_spring_preload_length", 0.0, 1.0e-3, False, "wave-spring preload (11h)")
K_S = _fp("k_s", 1.0e5, 3.0e6, True, "wave-spring stiffness (MODEL.md 2)")
C_TH = _fp("thermal_capacity", 190.0, 1930.0, True, "pack heat capacity C_th (11i)")
TAU_TH = _fp("cooling_time", 0.5, 60.0, True, "cooling time tau_th (11i)")
A_P = _fp("A_p", 0.010, 0.035, False, "piston area (MODEL.md 2)")
SCALE = _fp("friction_scale", 0.5, 1.5, False, "level of the paper-fit law (MODEL.md 5)")
R_F = _fp("fill_resistance", 1.0e8, 2.0e10, True, "fill-stroke feed resistance R_f (11b)")
#: the paper does not state the oil temperature of Tables 2-3; its own sweep spans 25-85 degC
T_OIL = _fp("T_oil_nominal", 298.15, 358.15, False,
            "base oil temperature of Tables 2-3 (MODEL.md 6 [assumed]; the paper's 25-85 degC)")
R_D = _fp("drain_resistance", 1.0e7, 2.0e10, True, "chamber exhaust resistance R_d (11b)")
#: the friction plates' hub spline (MODEL.md 2 [assumed]: "about 0.055 m"): its pitch circle
#: lies inside the lining's inner radius R_i = 0.060 m with a land of at least 2 mm (upper),
#: and at most 5 mm below MODEL.md's value (lower)
R_F_SPLINE = _fp("R_f", 0.050, 0.058, False,
                 "hub spline pitch radius R_f (MODEL.md 2 [assumed]: about 0.055 m, inside R_i)")


@dataclass(frozen=True)
class Variant:
    """A combination of MODEL.md 11 mechanisms: fixed switches and free parameters."""

    name: str
    mechanisms: str  # letters of MODEL.md 11 ('-' = sections 1-8 only)
    description: str
    free: tuple[FreeParameter, ...]
    fixed: tuple[tuple[str, Any], ...] = ()

    def parameters(self, base: ClutchParameters, values: dict[str, float]) -> ClutchParameters:
        return base.replace(**dict(self.fixed), **values)


STRIBECK = (("friction_law", "stribeck"),)
#: the steep-exponent variants: a held at MODEL.md 11c's top value, the knee reference free
STEEP = STRIBECK + (("stribeck_velocity", 0.2), ("friction_pressure_sharpness", 3.9),
                    ("friction_pressure_exponent", 0.8))
STEEP_FREE = (R_F, TAU_P, F_S, F_D, P_REF, C_TH, TAU_TH, A_P, K_S, T_OIL)
#: a wave spring's smoothing length delta fit for the settling test (physics/springs.py): a
#: relaxed spring (compression c < 0) still pushes k_s delta exp(c / delta), which the films
#: let drive the separated plates apart at v ~ delta / (t - t_sep): ~0.6 um/s per spring 1.7 s
#: after the release for delta = 1 um, against the test's 1 um/s; 0.06 um/s for 0.1 um
SHARP_SPRING_SMOOTHING = 1.0e-7
#: the supply-limited fill (fill_supply_steep_oil's switches)
SUPPLY = STEEP + (("fill_pressure_exponent", 1.0),)
SUPPLY_SHARP = SUPPLY + (("wave_spring_smoothing", SHARP_SPRING_SMOOTHING),)
#: the knee fixed below the study's contact pressures (1.3-2.4 MPa), and the free values left
KNEE_LOW = (("friction_pressure_reference", 5.0e5),)
KNEE_FIXED_FREE = tuple(fp for fp in STEEP_FREE if fp is not P_REF)
VARIANTS: dict[str, Variant] = {v.name: v for v in (
    Variant("specified", "-", "MODEL.md 1-8 as specified (the paper_calibrated fit)",
            (SCALE, A_P, K_S)),
    Variant("lag", "b", "actuator pressure lag", (TAU_P, SCALE, A_P, K_S)),
    Variant("lag_friction", "bc", "pressure lag + Stribeck f_s -> f_d + pressure exponent",
            (TAU_P, F_S, F_D, V_S, P_EXP, P_REF, A_P, K_S), STRIBECK),
    Variant("lift_separation", "ah", "tapered-land lift + waviness spring (paper-fit friction)",
            (K_H, D_W, K_W, H_W, SCALE, A_P, K_S)),
    Variant("lift_lag_friction", "abc", "lift + pressure lag + Stribeck + pressure exponent",
            (K_H, D_W, TAU_P, F_S, F_D, V_S, P_EXP, A_P, K_S),
            STRIBECK + (("friction_pressure_reference", 1.0e5),)),
    Variant("wavy_lag_friction", "bch",
            "waviness spring + pressure lag + Stribeck + pressure exponent",
            (TAU_P, F_S, F_D, V_S, P_EXP, K_W, H_W, A_P, K_S),
            STRIBECK + (("friction_pressure_reference", 1.0e5),)),
    Variant("thermal_lag_friction", "bci",
            "pack temperature + pressure lag + Stribeck + pressure exponent",
            (TAU_P, F_S, F_D, V_S, P_EXP, C_TH, TAU_TH, A_P, K_S),
            STRIBECK + (("friction_pressure_reference", 1.0e5),)),
    Variant("thermal_pressure", "bci",
            "pack temperature + pressure lag + Stribeck + strong pressure exponent (a >= 0.4)",
            (TAU_P, F_S, F_D, V_S, P_EXP_STRONG, P_REF, C_TH, TAU_TH, A_P, K_S), STRIBECK),
    Variant("thermal_pressure_knee", "bci",
            "pack temperature + pressure lag + Stribeck + strong pressure exponent with a knee "
            "(f_c bounded at light contact)",
            (TAU_P, F_S, F_D, V_S, P_EXP_STRONG, P_REF, SHARP, C_TH, A_P, K_S),
            STRIBECK + (("cooling_time", 15.0),)),
    Variant("fill_friction", "bc",
            "fill-stroke feed resistance + pressure lag + Stribeck + pressure exponent",
            (R_F, TAU_P, F_S, F_D, V_S, P_EXP, P_REF, A_P, K_S), STRIBECK),
    Variant("fill_pressure_knee", "bci",
            "fill-stroke feed resistance + pack temperature + Stribeck + strong pressure "
            "exponent with a knee",
            (R_F, F_S, F_D, V_S, P_EXP_STRONG, P_REF, SHARP, C_TH, A_P, K_S),
            STRIBECK + (("cooling_time", 15.0),)),
    Variant("fill_drain_knee", "bci",
            "fill and drain resistances + pack temperature + Stribeck + strong pressure "
            "exponent with a knee",
            (R_F, R_D, F_S, F_D, P_EXP_STRONG, P_REF, SHARP, C_TH, A_P, K_S),
            STRIBECK + (("cooling_time", 15.0), ("stribeck_velocity", 0.2))),
    Variant("fill_drain_friction", "bc",
            "fill and drain resistances + Stribeck + strong pressure exponent with a knee",
            (R_F, R_D, F_S, F_D, V_S, P_EXP_STRONG, P_REF, SHARP, A_P, K_S), STRIBECK),
    Variant("fill_lag_knee", "bci",
            "fill resistance + pressure lag + pack temperature + Stribeck + strong pressure "
            "exponent with a knee",
            (R_F, TAU_P, F_S, F_D, P_EXP_STRONG, P_REF, SHARP, C_TH, A_P, K_S),
            STRIBECK + (("cooling_time", 15.0), ("stribeck_velocity", 0.2))),
    Variant("fill_lag_drain_knee", "bci",
            "fill and drain resistances + pressure lag + pack temperature + Stribeck + strong "
            "pressure exponent with a knee",
            (R_F, R_D, TAU_P, F_S, F_D, P_EXP_STRONG, P_REF, C_TH, A_P, K_S),
            STRIBECK + (("cooling_time", 15.0), ("stribeck_velocity", 0.2),
                        ("friction_pressure_sharpness", 2.7))),
    Variant("fill_lag_knee_oil", "bci",
            "fill_lag_knee with the unstated oil temperature of Tables 2-3 free (25-85 degC)",
            (R_F, TAU_P, F_S, F_D, P_EXP_STRONG, P_REF, C_TH, A_P, K_S, T_OIL),
            STRIBECK + (("cooling_time", 15.0), ("stribeck_velocity", 0.2),
                        ("friction_pressure_sharpness", 3.9))),
    Variant("fill_lag_cool_oil", "bci",
            "fill_lag_knee_oil with the pack's cooling time free (knee reference fixed)",
            (R_F, TAU_P, F_S, F_D, P_EXP_STRONG, C_TH, TAU_TH, A_P, K_S, T_OIL),
            STRIBECK + (("stribeck_velocity", 0.2), ("friction_pressure_sharpness", 3.9),
                        ("friction_pressure_reference", 8.0e5))),
    Variant("fill_cool_steep_oil", "bci",
            "fill_lag_cool_oil with the pressure exponent at the upper end of MODEL.md 11c's "
            "range (a = 0.8; Table 2, at one pressure, leaves it to its coupling with f_d) and "
            "the knee reference free", STEEP_FREE, STEEP),
    Variant("fill_supply_steep_oil", "bci",
            "fill_cool_steep_oil with a supply-limited fill (feed resistance exponent k = 1: "
            "the fill speed does not depend on the commanded pressure)", STEEP_FREE, SUPPLY),
    Variant("fill_supply_knee_low", "bci",
            "fill_supply_steep_oil with the knee reference fixed below the study's contact "
            "pressures (0.5 MPa; they are 1.3-2.4 MPa): the full exponent a = 0.8 acts over "
            "the whole study",
            KNEE_FIXED_FREE, SUPPLY + KNEE_LOW),
    Variant("fill_supply_sharp_oil", "bci",
            "fill_supply_steep_oil with the wave springs' no-pull rule smoothed over 0.1 um "
            "instead of 1 um (MODEL.md 2 [assumed]; the tail of a relaxed spring pushes the "
            "separated plates at ~ delta / (t - t_sep), the order of the settling test's 1 um/s "
            "at 4 s when delta = 1 um)", STEEP_FREE, SUPPLY_SHARP),
    Variant("fill_knee_below_sharp", "bci",
            "fill_supply_sharp_oil with the knee reference free below the study's contact "
            "pressures (0.01-1 MPa; they are 1.3-2.4 MPa)",
            tuple(P_REF_BELOW if fp is P_REF else fp for fp in STEEP_FREE), SUPPLY_SHARP),
    Variant("fill_knee_low_spline", "bci",
            "fill_knee_low_sharp with the friction plates' hub spline radius R_f free "
            "(MODEL.md 2 [assumed] 'about 0.055 m'; 0.050-0.058 m, inside the lining's R_i)",
            KNEE_FIXED_FREE + (R_F_SPLINE,), SUPPLY_SHARP + KNEE_LOW),
    Variant("fill_knee_low_sharp", "bci",
            "fill_supply_knee_low with the wave springs of fill_supply_sharp_oil (no-pull rule "
            "smoothed over 0.1 um)", KNEE_FIXED_FREE, SUPPLY_SHARP + KNEE_LOW),
    Variant("fill_lag_lift_oil", "abc",
            "fill resistance + pressure lag + tapered-land lift + Stribeck + strong pressure "
            "exponent with a knee, the oil temperature of Tables 2-3 free (no pack heating)",
            (R_F, TAU_P, K_H, D_W, F_S, F_D, P_EXP_STRONG, A_P, K_S, T_OIL),
            STRIBECK + (("stribeck_velocity", 0.2), ("friction_pressure_sharpness", 3.9),
                        ("friction_pressure_reference", 8.0e5))),
    Variant("fill_lag_oil", "bc",
            "fill resistance + pressure lag + Stribeck + strong pressure exponent with a knee, "
            "the oil temperature of Tables 2-3 free (25-85 degC)",
            (R_F, TAU_P, F_S, F_D, P_EXP_STRONG, P_REF, SHARP, A_P, K_S, T_OIL),
            STRIBECK + (("stribeck_velocity", 0.2),)),
    Variant("fill_lag_wavy", "bch",
            "fill resistance + pressure lag + waviness spring + Stribeck + strong pressure "
            "exponent with a knee",
            (R_F, TAU_P, F_S, F_D, P_EXP_STRONG, P_REF, K_W, H_W, A_P, K_S),
            STRIBECK + (("stribeck_velocity", 0.2), ("friction_pressure_sharpness", 2.0))),
    Variant("fill_lag_lift", "abc",
            "fill resistance + pressure lag + tapered-land lift + Stribeck + strong pressure "
            "exponent with a knee",
            (R_F, TAU_P, K_H, D_W, F_S, F_D, P_EXP_STRONG, P_REF, A_P, K_S),
            STRIBECK + (("stribeck_velocity", 0.2), ("friction_pressure_sharpness", 2.0))),
    Variant("thermal_wavy", "bchi",
            "pack temperature + waviness spring + pressure lag + Stribeck + pressure exponent",
            (TAU_P, F_S, F_D, V_S, P_EXP, C_TH, K_W, H_W, A_P, K_S),
            STRIBECK + (("friction_pressure_reference", 1.0e5),)),
    Variant("thermal_exact_contact", "bcei",
            "pack temperature + exact Greenwood-Tripp + pressure lag + Stribeck + pressure "
            "exponent",
            (TAU_P, F_S, F_D, V_S, P_EXP, C_TH, TAU_TH, A_P, K_S),
            STRIBECK + (("friction_pressure_reference", 1.0e5),
                        ("contact_exact_weight", 1.0))),
    Variant("all", "abcehi",
            "lift + lag + Stribeck + pressure exponent + exact contact + waviness + pack "
            "temperature",
            (K_H, TAU_P, F_S, F_D, P_EXP, C_TH, K_W, H_W, A_P, K_S),
            STRIBECK + (("friction_pressure_reference", 1.0e5), ("stribeck_velocity", 0.4),
                        ("lift_taper_depth", 5.0e-5), ("cooling_time", 30.0),
                        ("contact_exact_weight", 1.0))),
)}


# ---------------------------------------------------------------------------------------
# one member: the Table 2 runs (worker side)
# ---------------------------------------------------------------------------------------
def friction_range(params: ClutchParameters) -> tuple[float, float]:
    """(min, max) of the friction coefficient with its MODEL.md 11 factors over T_oil .. T_oil +
    100 K, v 0..30 m/s, p_e 0..5 MPa (MODEL.md 5 asks 0.01..0.3 of every reading)."""
    from wetclutch_core.model import Slot, pack_parameters
    from wetclutch_core.physics.friction import friction_coefficient
    from wetclutch_core.physics.friction_shape import pressure_factor
    from wetclutch_core.physics.thermal import temperature_factor

    coefficients = pack_parameters(params)[Slot.friction_coefficients:]
    values = []
    for theta in (0.0, 100.0 if params.thermal_capacity > 0.0 else 0.0):
        T = params.T_oil_nominal + theta
        g_t = temperature_factor(theta, params.friction_temperature_coefficient)
        for v in (0.0, 0.1, 0.5, 2.0, 10.0, 30.0):
            for p_e in (0.0, 1.0e4, 1.0e5, 1.0e6, 5.0e6):
                g_p = pressure_factor(p_e, params.friction_pressure_exponent,
                                      params.friction_pressure_reference,
                                      params.friction_pressure_sharpness)[0]
                values.append(friction_coefficient(coefficients, T, v, p_e) * g_p * g_t)
    return float(min(values)), float(max(values))


def run_point(params: ClutchParameters, point: PaperPoint, with_checks: bool) -> dict[str, Any]:
    """Metrics of the paper scenario at ``point``; optionally behaviours, order and holding."""
    from wetclutch_core.metrics import response_order
    from wetclutch_core.solver import SolverError
    from wetclutch_core.studies.behaviours import behaviour_checks
    from wetclutch_core.studies.paper_targets import oil_temperature_c, simulate_point

    row: dict[str, Any] = {"rpm": point.rotation_speed_rpm, "pressure_MPa": point.oil_pressure_MPa,
                           "oil_temp_C": oil_temperature_c(params, point)}
    try:
        result, m = simulate_point(params, point)
    except SolverError as exc:
        row.update(error=str(exc), t_e=math.nan, t_d=math.nan, U_gd=math.nan,
                   U_gd_pairs=math.nan, settled=False)
        return row
    row.update(error="", t_e=m.engagement_time_s, t_d=m.disengagement_time_s,
               U_gd=m.gap_deviation_coefficient, U_gd_pairs=m.gap_deviation_coefficient_pairs,
               settled=m.settled, wall_time_s=result.wall_time_s)
    if with_checks:
        checks = behaviour_checks(result)
        row["behaviours"] = {k: v[0] for k, v in checks.items()}
        row["behaviour_notes"] = {k: v[1] for k, v in checks.items() if not v[0]}
        row["holding_ratio_1p3MPa"] = holding_capacity_ratio(params, result) if math.isfinite(
            m.engagement_time_s) else 0.0
        if math.isfinite(m.engagement_time_s):
            order = response_order(result)
            row["disengagement_order"] = order.describe(order.disengagement_times)
            row["engagement_order"] = order.engagement_sequence()
    return row


def evaluate_member(task: tuple) -> dict[str, Any]:
    """Worker function: (variant, base, values, points, check_index) -> member record."""
    variant, base, values, points, check_index = task
    try:
        params = variant.parameters(base, values)
    except ParameterError as exc:
        return {"values": values, "error": "; ".join(exc.problems), "points": []}
    rows = [run_point(params, pt, check_index is None or i == check_index)
            for i, pt in enumerate(points)]
    low = run_point(params, LOWEST_PRESSURE_POINT, False)
    record = {"values": values, "error": "", "points": rows,
              "engages_at_lowest_pressure": bool(math.isfinite(low["t_e"])),
              "friction_range": friction_range(params)}
    if check_index is None:
        record["settles_at_lowest_pressure"] = bool(low["settled"])
        nominal = run_point(params, NOMINAL_POINT, True)
        record["nominal_behaviours_failed"] = (
            sum(not ok for ok in nominal["behaviours"].values()) if "behaviours" in nominal
            else len(BEHAVIOURS)) + (0 if nominal["settled"] else 1)
    return record


# ---------------------------------------------------------------------------------------
# residuals and cost (parent side)
# ---------------------------------------------------------------------------------------
def u_gd_key(u_gd_variant: str) -> str:
    """The record field of a U_gd variant: ``U_gd`` (printed, gaps 0..n) or ``U_gd_pairs``."""
    return "U_gd" if u_gd_variant == "printed" else "U_gd_pairs"


def relative_change(first: float, last: float) -> float:
    """(last - first) / first, nan if either is not finite or ``first`` is 0."""
    if not (math.isfinite(first) and math.isfinite(last)) or first == 0.0:
        return math.nan
    return (last - first) / first


def member_residuals(record: dict[str, Any], points: Sequence[PaperPoint], u_gd_variant: str,
                     u_gd_trend: bool = False) -> np.ndarray:
    """Table 2 residuals of a member plus its penalties (see the module docstring).

    Layout: 4 per point (t_e, t_d, U_gd, settled), then the U_gd speed-trend residual if
    ``u_gd_trend``, then the penalties (holding, behaviours, locking, friction range).
    """
    tol_e, tol_d, tol_u = CALIBRATION_TOLERANCE
    n_trend = int(u_gd_trend)
    if record["error"]:
        return np.full(4 * len(points) + n_trend + 4, NOT_ENGAGED_RESIDUAL)
    res: list[float] = []
    trend: list[float] = []
    key = u_gd_key(u_gd_variant)
    if u_gd_trend:
        rows = record["points"]
        model = relative_change(rows[0][key], rows[-1][key])
        paper = relative_change(points[0].gap_deviation_coefficient,
                                points[-1].gap_deviation_coefficient)
        trend = [(model - paper) / TREND_TOLERANCE if math.isfinite(model)
                 else NOT_ENGAGED_RESIDUAL]
    checks_seen = False
    holding, failed = 0.0, 0
    for pt, row in zip(points, record["points"], strict=True):
        model_u = row[key]
        for model, paper, tol, rel in ((row["t_e"], pt.engagement_time_s, tol_e, True),
                                       (row["t_d"], pt.disengagement_time_s, tol_d, True),
                                       (model_u, pt.gap_deviation_coefficient, tol_u, False)):
            if not math.isfinite(model):
                res.append(NOT_ENGAGED_RESIDUAL)
            else:
                res.append(((model - paper) / paper if rel else model - paper) / tol)
        res.append(0.0 if row["settled"] else NOT_SETTLED_RESIDUAL)
        if "behaviours" in row:  # the check point, or every point (FitSettings.check_all)
            checks_seen = True
            holding = HOLDING_WEIGHT * max(0.0, HOLDING_MARGIN - row["holding_ratio_1p3MPa"])
            failed += sum(not ok for ok in row["behaviours"].values())
    failed += record.get("nominal_behaviours_failed", 0)  # check_all fits: Table 1's point
    penalties = ([holding, BEHAVIOUR_RESIDUAL * failed] if checks_seen
                 else [HOLDING_WEIGHT * HOLDING_MARGIN, BEHAVIOUR_RESIDUAL * 5])
    if not record.get("engages_at_lowest_pressure", True):
        penalties.append(NOT_ENGAGED_RESIDUAL)
    else:  # recorded only by check_all fits: the pack settles there too
        penalties.append(0.0 if record.get("settles_at_lowest_pressure", True)
                         else NOT_SETTLED_RESIDUAL)
    f_min, f_max = record.get("friction_range", FRICTION_RANGE)
    penalties.append(FRICTION_WEIGHT * (max(0.0, f_max / FRICTION_RANGE[1] - 1.0)
                                        + max(0.0, 1.0 - f_min / FRICTION_RANGE[0])))
    return np.asarray(res + trend + penalties)


def cost_of(residuals: np.ndarray) -> float:
    return float(0.5 * np.sum(residuals**2))


#: target groups of Table 2 (indices into the 4 residuals per point of member_residuals)
GROUPS = ("engagement", "disengagement", "U_gd")


def group_summary(residuals: np.ndarray, n_points: int, u_gd_trend: bool = False
                  ) -> dict[str, Any]:
    """Per target group: 0.5 sum r^2 and whether every point is within its tolerance
    (|r| <= 1; the U_gd speed-trend residual, if fitted, counts in the U_gd group);
    ``admissible`` when no penalty (never engaged, not settled, holding, behaviours) is
    active."""
    per_point = residuals[:4 * n_points].reshape(n_points, 4)
    n_trend = int(u_gd_trend)
    trend = residuals[4 * n_points:4 * n_points + n_trend]
    out: dict[str, Any] = {}
    for j, name in enumerate(GROUPS):
        r = per_point[:, j] if name != "U_gd" else np.concatenate([per_point[:, j], trend])
        out[f"{name}_cost"] = float(0.5 * np.sum(r ** 2))
        out[f"{name}_met"] = bool(np.all(np.abs(r) <= 1.0))
    penalties = np.concatenate([per_point[:, 3], residuals[4 * n_points + n_trend:]])
    out["admissible"] = bool(np.all(penalties == 0.0)
                             and np.all(np.abs(per_point[:, :3]) < NOT_ENGAGED_RESIDUAL))
    return out


def pareto_front(members: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The admissible members not dominated in (engagement, disengagement, U_gd) cost."""
    pts = [m for m in members if m["admissible"]]
    if not pts:
        return []
    costs = np.array([[m[f"{g}_cost"] for g in GROUPS] for m in pts])
    front = [m for m, c in zip(pts, costs, strict=True)
             if not np.any(np.all(costs <= c, axis=1) & np.any(costs < c, axis=1))]
    return sorted(front, key=lambda m: m["engagement_cost"])


@dataclass
class FitSettings:
    """Knobs of one variant's global fit."""

    u_gd_variant: str = "printed"
    maxiter: int = 25
    popsize: int = 8
    seed: int = 20261215
    tol: float = 1e-3
    #: also fit Table 2's U_gd speed trend (member_residuals)
    u_gd_trend: bool = False
    #: check the behaviours at every Table 2 point (not only at 2488 rpm) and at Table 1's
    #: own point (NOMINAL_POINT), and that the pack settles there and at the 1.3 MPa
    #: engagement check (none of it uses a published number)
    check_all: bool = False
    points: tuple[PaperPoint, ...] = field(default=TABLE2)

    @property
    def check_index(self) -> int | None:
        """Point whose run is checked for the behaviours and the holding capacity: the highest
        speed (2488 rpm), or None = every point (``check_all``; holding from the last)."""
        return None if self.check_all else len(self.points) - 1


@dataclass
class FitResult:
    """The best member of a variant's fit and what it cost."""

    variant: Variant
    values: dict[str, float]
    cost: float
    residuals: list[float]
    evaluations: int
    wall_time_s: float
    history: list[float]  # best cost after each generation
    front: list[dict[str, Any]] = field(default_factory=list)  # Pareto set of the members
    combinations: dict[str, int] = field(default_factory=dict)  # members meeting groups
    locking: dict[str, int] = field(default_factory=dict)  # engagement met vs 1.3 MPa lock
    #: how the values were found: the global fit, or a local continuation (refine_variant)
    method: str = "differential evolution"


class _Search:
    """The vectorised objective: one generation at a time through ``map_fn``."""

    def __init__(self, variant: Variant, base: ClutchParameters, settings: FitSettings,
                 map_fn: Callable, progress: Callable[[int, float], None] | None) -> None:
        self.variant, self.base, self.settings = variant, base, settings
        self.map_fn, self.progress = map_fn, progress
        self.evaluations = 0
        self.best: tuple[float, dict[str, float], list[float]] = (math.inf, {}, [])
        self.history: list[float] = []
        self.members: list[dict[str, Any]] = []
        self.combinations: dict[str, int] = {}
        self.locking: dict[str, int] = {}

    def values_of(self, u: Sequence[float]) -> dict[str, float]:
        return {fp.name: fp.from_unit(float(x)) for fp, x in zip(self.variant.free, u,
                                                                   strict=True)}

    def records(self, members: Sequence[dict[str, float]]) -> list[dict[str, Any]]:
        s = self.settings
        tasks = [(self.variant, self.base, vals, s.points, s.check_index) for vals in members]
        return list(self.map_fn(evaluate_member, tasks))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        members = [self.values_of(x[:, j]) for j in range(x.shape[1])]
        costs = np.empty(len(members))
        for j, rec in enumerate(self.records(members)):
            s = self.settings
            r = member_residuals(rec, s.points, s.u_gd_variant, s.u_gd_trend)
            costs[j] = cost_of(r)
            summary = group_summary(r, len(s.points), s.u_gd_trend)
            if summary["admissible"]:
                self.members.append({**summary, "values": members[j]})
                met = "+".join(g for g in GROUPS if summary[f"{g}_met"]) or "none"
                self.combinations[met] = self.combinations.get(met, 0) + 1
            if summary["engagement_met"]:  # the conflict with locking at 1.3 MPa
                key = ("engagement met, locks at 1.3 MPa"
                       if rec.get("engages_at_lowest_pressure", False)
                       else "engagement met, does not lock at 1.3 MPa")
                self.locking[key] = self.locking.get(key, 0) + 1
            if costs[j] < self.best[0]:
                self.best = (costs[j], members[j], [float(v) for v in r])
        self.evaluations += len(members)
        self.history.append(self.best[0])
        if self.progress is not None:
            self.progress(len(members), self.best[0])
        return costs

    def result(self, wall_time_s: float, method: str = "differential evolution") -> FitResult:
        """The best member so far and what the search saw, as a :class:`FitResult`."""
        cost, values, residuals = self.best
        return FitResult(self.variant, values, cost, residuals, self.evaluations, wall_time_s,
                         self.history, pareto_front(self.members), self.combinations,
                         self.locking, method)


def fit_variant(variant: Variant, base: ClutchParameters, settings: FitSettings,
                map_fn: Callable = map,
                progress: Callable[[int, float], None] | None = None) -> FitResult:
    """Differential evolution of ``variant.free`` over the unit box, generation-parallel."""
    from scipy.optimize import differential_evolution

    search = _Search(variant, base, settings, map_fn, progress)
    t0 = time.perf_counter()
    differential_evolution(search, [(0.0, 1.0)] * len(variant.free), maxiter=settings.maxiter,
                           popsize=settings.popsize, seed=settings.seed, polish=False,
                           init="latinhypercube", tol=settings.tol, vectorized=True,
                           updating="deferred")
    return search.result(time.perf_counter() - t0)


class _BudgetSpent(Exception):
    """refine_variant's evaluation budget is used up."""


def refine_variant(variant: Variant, base: ClutchParameters, settings: FitSettings,
                   start: dict[str, float], max_evaluations: int, origin: str,
                   progress: Callable[[int, float], None] | None = None) -> FitResult:
    """A local continuation of a fit: Nelder-Mead over the unit box from ``start`` (a value
    of every free parameter of ``variant``, e.g. another fit's optimum) on the same objective
    as :func:`fit_variant`, at most ``max_evaluations`` members, one at a time.

    For a change of the model a fit's values should survive (a regularisation tightened, a
    fixed value moved): it follows the optimum the start sits in instead of searching the box
    again.  ``origin`` names the start in :attr:`FitResult.method`.
    """
    from scipy.optimize import minimize

    missing = [fp.name for fp in variant.free if fp.name not in start]
    if missing:
        raise ValueError(f"the start has no value of {', '.join(missing)}")
    search = _Search(variant, base, settings, map, progress)
    t0 = time.perf_counter()
    u0 = np.array([min(max(fp.to_unit(start[fp.name]), 0.0), 1.0) for fp in variant.free])
    search(u0[:, None])  # the start itself is a member

    def objective(u: np.ndarray) -> float:
        if search.evaluations >= max_evaluations:  # Nelder-Mead may overrun maxfev
            raise _BudgetSpent
        return float(search(np.clip(u, 0.0, 1.0)[:, None])[0])

    try:
        minimize(objective, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * len(u0),
                 options={"maxfev": max_evaluations, "xatol": 1e-4, "fatol": 1e-4})
    except _BudgetSpent:
        pass
    return search.result(time.perf_counter() - t0, f"Nelder-Mead from {origin}")


def expected_evaluations(variant: Variant, settings: FitSettings) -> int:
    """Upper bound of member evaluations of :func:`fit_variant` (for a progress bar)."""
    return settings.popsize * len(variant.free) * (settings.maxiter + 1)
