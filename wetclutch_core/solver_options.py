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
    every atol are made 100x tighter.  rtol = 3e-5, not 1e-4: with Rodas3 and the default set
    (k_s at paper Eq. 3, a slow approach to the lock) 1e-4 left the engagement time 2.9 ms
    early against rtol 1e-6 (1.2466 / 1.2493 / 1.2495 s at 1e-4 / 3e-5 / 1e-6), for 20 %
    fewer steps.
    """

    rtol: float = 3e-5
    atol_x: float = 1e-9  # m, displacements (gaps are O(10 um) when engaged)
    atol_v: float = 1e-5  # m/s, axial velocities
    atol_omega: float = 1e-3  # rad/s, output shaft speed
    atol_energy: float = 1e-2  # J, energy quadratures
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
        return atol
