"""The driveline beyond the clutch: a compliant shaft and the load it drives (docs/COSIMULATION.md).

The paper's output shaft (MODEL.md 5) is one rigid inertia ``I_f`` with the resistance torque
``T_r``.  For co-simulation it is split at a physically real element, a torsionally compliant
shaft (stiffness ``k``, damping ``c``):

    clutch FMU   I_hub w_h' = T_c + T_v - T_load       (hub: I_f := I_hub, shaft mode LOAD_TORQUE)
    drivetrain   theta' = w_h - w_L,   T_load = k theta + c (w_h - w_L)
                 I_load w_L' = T_load - T_r tanh(w_L / eps) - c_v w_L

with ``I_hub + I_load = I_f``, so the rigid limit (k -> inf) is the monolithic model.  The
clutch's stiff slip law stays inside the clutch FMU (its own implicit solver integrates the
hub), and what crosses the interface is the hub speed and the shaft torque (its mean over the
drivetrain's step, so that hub and load exchange the same impulse), whose coupling
stiffness is ``k`` (a few kN m/rad), not dT/d(slip) (~4e4 N m s): docs/COSIMULATION.md gives the
stability analysis per master.

Values (SI):

- ``hub_inertia`` 0.1 kg m^2 [assumed]: the output hub, the four friction plates and the
  output gear on the clutch side of the shaft, a third of the paper's I_f = 0.3 kg m^2.
- ``shaft_stiffness`` 5e3 N m/rad: k = G pi (D^4 - d^4) / (32 L) of an aluminium-alloy tube
  (G = 26 GPa), D = 76.2 mm, wall 1.65 mm, L = 2.8 m: the tubing of a helicopter tail-rotor
  drive shaft (e.g. the AH-1's, aluminium tube sections with couplings, aircav.com/cobra/
  dshaft.html); twist at T_r = 460 N m: 0.09 rad.
- ``shaft_damping`` 10 N m s/rad [assumed]: damping ratio 0.16 of the locked torsional mode
  (25 Hz); the tube's material damping is ~1e-3, the couplings and splines of a drive train
  supply the rest (torsional damping of helicopter drive trains: Banerjee & Needham,
  "Engine/Airframe/Drive Train Dynamic Interface Documentation", USAAMRDL, 1978, DTIC
  ADA056956; damping ratios of 0.1-0.2 are those of elastomeric couplings).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from wetclutch_core.interface import SHAFT_FIELDS
from wetclutch_core.parameters import ClutchParameters


@dataclass(frozen=True)
class DrivelineParameters:
    """The compliant shaft between the clutch hub and the load (SI units)."""

    hub_inertia: float = 0.1  # kg*m2, clutch side of the shaft
    shaft_stiffness: float = 5.0e3  # N*m/rad
    shaft_damping: float = 10.0  # N*m*s/rad

    def validate(self, clutch: ClutchParameters) -> None:
        """Raise ValueError naming every value that is not physical for this clutch."""
        problems = []
        for name, value in asdict(self).items():
            if not (math.isfinite(value) and value > 0):
                problems.append(f"{name} = {value!r}: must be finite and > 0")
        if not problems and not self.hub_inertia < clutch.I_f:
            problems.append(f"hub_inertia = {self.hub_inertia!r} kg*m2 must be below the "
                            f"clutch set's I_f = {clutch.I_f!r} kg*m2 (the load takes the rest)")
        if problems:
            raise ValueError("; ".join(problems))

    def load_inertia(self, clutch: ClutchParameters) -> float:
        """I_load = I_f - I_hub [kg m^2]: the rigid limit is the monolithic shaft."""
        return clutch.I_f - self.hub_inertia


@dataclass(frozen=True)
class ShaftField:
    """One shaft parameter of the drivetrain FMU (SI), declared once for its FMU variable
    (``fmu_src/drivetrain_inertia_slave.py``, via the file build_fmu.py writes into the FMU)
    and its .ssv entry (``ssp_package``)."""

    unit: str
    description: str
    tunable: bool = False  # FMI variability tunable (settable between steps), else fixed
    positive: bool = True  # must be > 0 (else >= 0)


#: The drivetrain FMU's shaft parameters in its value-reference order.  ``T_r`` and
#: ``shaft_speed_eps`` are the clutch's fields of the same name (interface.SHAFT_FIELDS: the
#: load side takes them over), ``I_load`` the rest of its ``I_f``.
DRIVETRAIN_FIELDS: dict[str, ShaftField] = {
    "I_load": ShaftField("kg*m2", "load inertia beyond the shaft (paper Table 1's I_f minus "
                                  "the clutch hub's)"),
    "T_r": ShaftField("N*m", "resistance torque of the load, opposing rotation, vanishing at "
                             "standstill (paper Table 1; MODEL.md 5)",
                      tunable=True, positive=False),
    "shaft_speed_eps": ShaftField("rad/s", "speed scale of tanh(w/eps) replacing sgn(w) in the "
                                           "resistance torque (MODEL.md 5 [assumed])"),
    "k_shaft": ShaftField("N*m/rad", "torsional stiffness of the shaft (docs/COSIMULATION.md)"),
    "c_shaft": ShaftField("N*m*s/rad", "torsional damping of the shaft (docs/COSIMULATION.md)",
                          positive=False),
}


def drivetrain_values(clutch: ClutchParameters,
                      driveline: DrivelineParameters | None = None) -> dict[str, float]:
    """Parameter values of the drivetrain FMU for this clutch set (names of DRIVETRAIN_FIELDS):
    the clutch's shaft fields but I_f as they are, I_load = I_f - I_hub, the shaft's k and c."""
    driveline = driveline or DrivelineParameters()
    driveline.validate(clutch)
    taken_over = {name: float(getattr(clutch, name)) for name in SHAFT_FIELDS if name != "I_f"}
    values = {"I_load": driveline.load_inertia(clutch), **taken_over,
              "k_shaft": driveline.shaft_stiffness, "c_shaft": driveline.shaft_damping}
    return {name: values[name] for name in DRIVETRAIN_FIELDS}


def drivetrain_declarations(clutch: ClutchParameters,
                            driveline: DrivelineParameters | None = None) -> dict[str, dict]:
    """``{name: {"start", "unit", "description", "tunable", "positive"}}`` of every shaft
    parameter: what build_fmu.py writes into the drivetrain FMU (which imports nothing from
    this package at run time)."""
    return {name: {"start": value, **asdict(DRIVETRAIN_FIELDS[name])}
            for name, value in drivetrain_values(clutch, driveline).items()}


def clutch_hub_values(driveline: DrivelineParameters | None = None) -> dict[str, float]:
    """Clutch FMU parameters overridden in the coupled system: its shaft is the hub only (in
    the kernel's LOAD_TORQUE shaft mode the load's resistance T_r lives on the load side)."""
    driveline = driveline or DrivelineParameters()
    return {"I_f": driveline.hub_inertia}


def paper_profile() -> dict[str, float]:
    """The pressure-profile FMU's parameters: the paper scenario's trapezoid (MODEL.md 8)."""
    from wetclutch_core.scenarios import paper_scenario

    scenario = paper_scenario()
    t, p = scenario.pressure_times, scenario.pressure_values
    return {"p_max": float(p.max()), "t_onset": float(t[1]), "t_full": float(t[2]),
            "t_release": float(t[3]), "t_off": float(t[4])}
