"""The Rosenbrock solver's tolerances and step limits (solver.py re-exports them)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from wetclutch_core.state import StateLayout

MAX_RTOL = 1e-2
#: the velocities' absolute tolerance as a share of the splines' stick band (at most)
STICK_BAND_RESOLUTION = 0.01


@dataclass(frozen=True)
class SolverOptions:
    """Tolerances and step limits of the Rosenbrock solver.

    Defaults were chosen by convergence study (bench/bench_convergence.py, README,
    tests/test_solver.py): no printed metric moves by more than its resolution when rtol and
    every atol are made 100x tighter.  rtol = 5e-6 and atol_energy = 1e-3 J: the default set
    (the splines loaded by the friction torque alone, k_s fitted low) approaches the lock
    slowly, so its engagement time is sensitive to the solver's error.  At rtol 3e-5 t_e came
    5.5 ms early at the default point (1.2483 s against 1.2539 s at 1e-6), and a fit made at
    3e-5 locked at 1.3 MPa only through the solver's error (converged, that set never locked
    there).  At 5e-6 with atol_energy = 1e-2 J the FMU's step-pressure scenario
    (studies/fmu_metric_outputs.py) still came 2.3 ms early (1.2112 s against 1.2136 s with
    every tolerance 300x tighter), and rtol 3e-6 alone left 1.4 ms: the energy quadratures
    (the pack's heat, which the friction law sees through 11i) start from 0 J, where their
    absolute tolerance sets the step.  atol_energy = 1e-3 J brings it to 1.2134 s for 22 %
    more CPU time than 1e-2 on six paper scenarios.  The default set was fitted at rtol 5e-6
    (atol_energy 1e-2 J) and is assessed with these defaults.  The earlier default set was
    converged at 3e-5.
    """

    rtol: float = 5e-6
    atol_x: float = 1e-9  # m, displacements (gaps are O(10 um) when engaged)
    atol_v: float = 1e-5  # m/s, axial velocities
    atol_omega: float = 1e-3  # rad/s, output shaft speed
    atol_energy: float = 1e-3  # J, energy quadratures (the pack's heat feeds the friction law)
    h_initial: float = 1e-6  # s
    h_min: float = 1e-14  # s
    h_max: float = 0.02  # s
    max_steps: int = 5_000_000

    def tightened(self, factor: float) -> SolverOptions:
        """All tolerances divided by ``factor``."""
        return SolverOptions(
            rtol=self.rtol / factor, atol_x=self.atol_x / factor, atol_v=self.atol_v / factor,
            atol_omega=self.atol_omega / factor, atol_energy=self.atol_energy / factor,
            h_initial=self.h_initial, h_min=self.h_min, h_max=self.h_max,
            max_steps=self.max_steps)

    def validate(self) -> None:
        problems = [f"{f.name} = {getattr(self, f.name)!r} must be a finite number > 0"
                    for f in fields(self)
                    if not (math.isfinite(getattr(self, f.name)) and getattr(self, f.name) > 0)]
        if not problems and self.h_min >= self.h_max:
            problems.append("h_min must be smaller than h_max")
        if not problems and self.rtol > MAX_RTOL:
            problems.append(f"rtol = {self.rtol!r} must be <= {MAX_RTOL:g} (looser tolerances "
                            "give wrong metrics, e.g. engagement 2.1 s instead of 0.5 s at 1)")
        if problems:
            raise ValueError("solver options: " + "; ".join(problems))

    def atol_vector(self, layout: StateLayout, stick_band: float = math.inf,
                    slip_band: float = math.inf) -> np.ndarray:
        """Absolute tolerances per kind of state.  With the stick bands of MODEL.md 11k (the
        splines' ``spline_velocity_eps``, the lock-up's ``slip_eps``), the velocities' and
        the output speed's tolerances are at most :data:`STICK_BAND_RESOLUTION` times their
        band: the error control must see a plate or the slip enter its band, or the stick/slip
        switches become noise below the tolerance (measured: a band at or below the
        tolerance chatters, up to 60x the steps, and a chattering lock reverses its torque)."""
        atol = np.empty(layout.size)
        atol[layout.x] = self.atol_x
        atol[layout.v] = min(self.atol_v, STICK_BAND_RESOLUTION * stick_band)
        atol[layout.omega_out] = min(self.atol_omega, STICK_BAND_RESOLUTION * slip_band)
        atol[layout.quadratures] = self.atol_energy
        atol[layout.plastic] = 1.0  # a memory in units of sigma, never integrated (11l)
        return atol
