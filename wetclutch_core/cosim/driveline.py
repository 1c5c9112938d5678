"""The driveline beyond the clutch: a compliant shaft and the load it drives (docs/COSIMULATION.md).

The paper's output shaft (MODEL.md 5) is one rigid inertia ``I_f`` with the resistance torque
``T_r``.  For co-simulation it is split at a physically real element, a torsionally compliant
shaft (stiffness ``k``, damping ``c``):

    clutch FMU   I_hub w_h' = T_c + T_v - T_load       (hub: I_f := I_hub, shaft mode LOAD_TORQUE)
    drivetrain   theta' = w_h - w_L,   T_load = k theta + c (w_h - w_L)
                 I_load w_L' = T_load - T_r tanh(w_L / eps) - c_v w_L

with ``I_hub + I_load = I_f``, so the rigid limit (k -> inf) is the monolithic model.  The
clutch's stiff slip law stays inside the clutch FMU (its own implicit solver integrates the
hub), and what crosses the interface is the hub speed and the shaft torque, whose coupling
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


#: Units and descriptions of the drivetrain FMU's shaft parameters (SSP .ssv, FMU variables).
DRIVETRAIN_FIELDS = {
    "I_load": ("kg*m2", "load inertia beyond the shaft, I_f - hub_inertia"),
    "T_r": ("N*m", "resistance torque of the load, opposing rotation (paper Table 1)"),
    "shaft_speed_eps": ("rad/s", "speed scale of tanh(w/eps) in the resistance torque"),
    "k_shaft": ("N*m/rad", "torsional stiffness of the shaft"),
    "c_shaft": ("N*m*s/rad", "torsional damping of the shaft"),
}


def drivetrain_values(clutch: ClutchParameters,
                      driveline: DrivelineParameters | None = None) -> dict[str, float]:
    """Parameter values of the drivetrain FMU for this clutch set (names of DRIVETRAIN_FIELDS)."""
    driveline = driveline or DrivelineParameters()
    driveline.validate(clutch)
    return {"I_load": driveline.load_inertia(clutch), "T_r": float(clutch.T_r),
            "shaft_speed_eps": float(clutch.shaft_speed_eps),
            "k_shaft": driveline.shaft_stiffness, "c_shaft": driveline.shaft_damping}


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
