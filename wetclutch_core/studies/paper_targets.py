"""The paper's published results (MODEL.md 10): Tables 2 and 3 and its stated trends.

Li et al., Appl. Sci. 2024, 14, 7751.  Table 2 (rotation-speed sweep at 1.6 MPa) is the
calibration set, Table 3 (oil-pressure sweep at 2488 rpm) the validation set; the oil-temperature
sweep (25 / 55 / 85 degC) has no published table and is predicted.  The abstract states one
number of that sweep: U_gd falls by 4.44 % from 25 to 85 degC (and by 1.1 % from 888 to
2488 rpm, +8.6 % from 1.3 to 1.7 MPa).  Values as the paper prints them (docs/MODEL.md 10),
so that the package carries its own reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class PaperPoint:
    """One operating point of the paper's study with its published metrics (None: unpublished)."""

    sweep: str  # rotation_speed | oil_pressure | oil_temperature
    table: int | None  # 2, 3, or None for the unpublished temperature sweep
    rotation_speed_rpm: float
    oil_pressure_MPa: float
    oil_temperature_C: float | None  # None: the set's base oil temperature T_oil_nominal
    engagement_time_s: float | None = None
    disengagement_time_s: float | None = None
    gap_deviation_coefficient: float | None = None

    @property
    def key(self) -> tuple[str, float, float, float]:
        return (self.sweep, self.rotation_speed_rpm, self.oil_pressure_MPa,
                self.oil_temperature_C)


#: the oil temperature of the speed and pressure sweeps: the paper does not state it, so their
#: points carry None and run at the parameter set's base oil temperature ``T_oil_nominal``
#: (MODEL.md 6 [assumed]: 40 degC, unless a set revises it)
SET_BASE = None

#: Table 2: rotation-speed sweep at 1.6 MPa (calibration set)
TABLE2 = (
    PaperPoint("rotation_speed", 2, 888.0, 1.6, SET_BASE, 0.8789, 2.7044, 0.6267),
    PaperPoint("rotation_speed", 2, 1688.0, 1.6, SET_BASE, 1.0882, 2.7053, 0.6238),
    PaperPoint("rotation_speed", 2, 2488.0, 1.6, SET_BASE, 1.3126, 2.7065, 0.6198),
)

#: Table 3: oil-pressure sweep at 2488 rpm (validation set, never tuned to)
TABLE3 = (
    PaperPoint("oil_pressure", 3, 2488.0, 1.3, SET_BASE, 1.4590, 2.6864, 0.5774),
    PaperPoint("oil_pressure", 3, 2488.0, 1.5, SET_BASE, 1.3878, 2.6981, 0.6228),
    PaperPoint("oil_pressure", 3, 2488.0, 1.7, SET_BASE, 1.2389, 2.7109, 0.6270),
)

#: oil-temperature sweep at 2488 rpm, 1.6 MPa: predicted, no published table
TEMPERATURE_SWEEP = (
    PaperPoint("oil_temperature", None, 2488.0, 1.6, 25.0),
    PaperPoint("oil_temperature", None, 2488.0, 1.6, 55.0),
    PaperPoint("oil_temperature", None, 2488.0, 1.6, 85.0),
)

#: the sweeps of ``wetclutch reproduce`` in order, by name
SWEEPS: dict[str, tuple[PaperPoint, ...]] = {
    "rotation_speed": TABLE2,
    "oil_pressure": TABLE3,
    "oil_temperature": TEMPERATURE_SWEEP,
}

#: the operating condition each sweep varies: (attribute of PaperPoint, axis label)
SWEEP_VARIABLE = {
    "rotation_speed": ("rotation_speed_rpm", "rotation speed [rpm]"),
    "oil_pressure": ("oil_pressure_MPa", "control oil pressure [MPa]"),
    "oil_temperature": ("oil_temperature_C", "oil temperature [degC]"),
}

#: relative change of U_gd,sep across each sweep stated in the paper's abstract
ABSTRACT_U_GD_CHANGE = {
    "rotation_speed": -0.011,
    "oil_pressure": +0.086,
    "oil_temperature": -0.0444,
}

#: the reproduction targets (MODEL.md 10): Table 2 (fitted) and Table 3 (validation) within
#: (engagement rel., disengagement rel., U_gd absolute)
CALIBRATION_TOLERANCE = (0.10, 0.05, 0.05)
VALIDATION_TOLERANCE = (0.20, 0.05, None)
#: U_gd's printed resolution: a change below it across a sweep is no trend
U_GD_RESOLUTION = 1.0e-3
#: "disengagement time nearly unchanged" across a sweep, as a relative spread
DISENGAGEMENT_SPREAD_TOLERANCE = 0.03


@dataclass
class PointResult:
    """The model's metrics at one point of a sweep, beside the paper's published values."""

    point: PaperPoint
    engagement_time_s: float
    disengagement_time_s: float
    gap_deviation_coefficient: float
    gap_deviation_coefficient_pairs: float
    settled: bool
    error: str = ""
    #: the oil temperature the point ran at [degC] (the point's, or the set's base)
    oil_temperature_C: float = math.nan

    @property
    def sweep(self) -> str:
        return self.point.sweep

    def relative_error(self, metric: str) -> float:
        """(model - paper) / paper for ``metric``; NaN where the paper publishes none.

        ``metric`` is an attribute name; the ``_pairs`` U_gd compares with the same published
        U_gd (the paper prints one value: which variant it is, is the question).
        """
        paper_name = metric.replace("_pairs", "")
        paper = getattr(self.point, paper_name)
        model = getattr(self, metric)
        if paper is None or not math.isfinite(model):
            return math.nan
        return (model - paper) / paper

    def as_row(self) -> dict[str, object]:
        p = self.point
        return {
            "sweep": p.sweep, "rotation_speed_rpm": p.rotation_speed_rpm,
            "oil_pressure_MPa": p.oil_pressure_MPa, "oil_temperature_C": self.oil_temperature_C,
            "engagement_time_s": self.engagement_time_s,
            "disengagement_time_s": self.disengagement_time_s,
            "gap_deviation_coefficient": self.gap_deviation_coefficient,
            "gap_deviation_coefficient_pairs": self.gap_deviation_coefficient_pairs,
            "settled": self.settled,
            "paper_engagement_time_s": p.engagement_time_s,
            "paper_disengagement_time_s": p.disengagement_time_s,
            "paper_gap_deviation_coefficient": p.gap_deviation_coefficient,
            "rel_error_engagement_time": self.relative_error("engagement_time_s"),
            "rel_error_disengagement_time": self.relative_error("disengagement_time_s"),
            "rel_error_gap_deviation_coefficient":
                self.relative_error("gap_deviation_coefficient"),
            "rel_error_gap_deviation_coefficient_pairs":
                self.relative_error("gap_deviation_coefficient_pairs"),
        }


def oil_temperature_c(params, point: PaperPoint) -> float:
    """The oil temperature [degC] ``point`` runs at: its own, or (None) the set's base
    ``T_oil_nominal``."""
    from wetclutch_core.units import kelvin_to_celsius

    if point.oil_temperature_C is not None:
        return float(point.oil_temperature_C)
    return float(kelvin_to_celsius(params.T_oil_nominal))


def simulate_point(params, point: PaperPoint, t_end: float = 4.0):
    """Run the paper's scenario (MODEL.md 8) at ``point``; returns (result, metrics)."""
    from wetclutch_core.metrics import compute_metrics
    from wetclutch_core.scenarios import paper_scenario
    from wetclutch_core.solver import simulate

    scenario = paper_scenario(rpm=point.rotation_speed_rpm, pressure_mpa=point.oil_pressure_MPa,
                              oil_temp_c=oil_temperature_c(params, point), t_end=t_end)
    result = simulate(params, scenario)
    return result, compute_metrics(result)


def evaluate_point(params, point: PaperPoint, t_end: float = 4.0) -> tuple[PointResult, object]:
    """Metrics at one point and its result (None on failure): a solver failure is recorded,
    not raised."""
    from wetclutch_core.solver import SolverError

    oil_c = oil_temperature_c(params, point)
    try:
        result, m = simulate_point(params, point, t_end)
    except SolverError as exc:
        nan = math.nan
        return PointResult(point, nan, nan, nan, nan, False, str(exc), oil_c), None
    return PointResult(point, m.engagement_time_s, m.disengagement_time_s,
                       m.gap_deviation_coefficient, m.gap_deviation_coefficient_pairs,
                       m.settled, "", oil_c), result
