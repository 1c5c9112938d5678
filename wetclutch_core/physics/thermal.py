"""Lumped temperature of the friction interface (MODEL.md 11i).

Extends MODEL.md 5-6 (friction law and viscosity at the constant oil temperature): the films and
the friction law see T_oil + theta, the temperature rise theta of the pack, heated by the
friction and film-shear power and cooled by the oil flow::

    C_th dtheta/dt = P_fric + P_visc - C_th theta / tau_th

Wet-clutch engagement models carry this heating as a matter of course: the viscosity falls with
the frictional heat (Natsumeda & Miyoshi, "Numerical simulation of engagement of paper based wet
clutch facing", ASME J. Tribol. 116(2) 232, 1994; the interface temperature in the modified
Berger model, Yang et al., SAE 981097, 1998).  C_th = 0 (the default) switches it off
(theta stays 0: MODEL.md 5-6 exactly).  The friction
coefficient may carry a temperature factor exp(-b theta) (MODEL.md 11c: the fit's e^{-0.005 T}).

Bounds: C_th in 190..1930 J/K: the pack's steel (4 steel plates 0.45 kg and 4 friction-plate
cores ~0.6 kg, MODEL.md 9 / Table 1, c_p = 460 J/(kg K) for steel) is 1930 J/K; 10 % of it is the
surface layer a 0.1 s heat pulse reaches (sqrt(alpha t) ~ 1.2 mm for alpha = 1.4e-5 m^2/s of
steel, of the 2-3 mm plates, and the lining is a poor conductor).  tau_th in 0.5..60 s: cooling
of the plates by the lubricating oil flow, from an immersed pack to a dry-running one.
b in 0..0.01 1/K: twice the fit's 0.005 1/K (paper Eq. 16, MODEL.md 5).
"""

import math

from numba import njit


@njit(cache=True)
def heating_rate(power: float, theta: float, capacity: float, tau: float) -> float:
    """dtheta/dt = power / C_th - theta / tau_th; 0 when C_th = 0 (off)."""
    if capacity <= 0.0:
        return 0.0
    return power / capacity - theta / tau


@njit(cache=True)
def temperature_factor(theta: float, b: float) -> float:
    """exp(-b theta): the friction coefficient's fall with the interface temperature rise."""
    if b == 0.0:
        return 1.0
    return math.exp(-b * theta)
