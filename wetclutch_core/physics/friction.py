"""Friction coefficient laws and the asperity friction torque (MODEL.md 5, paper Eqs. 15-16).

Three laws behind one interface, ``friction_coefficient(coefficients, T, v, p_e)`` (the law's
code is ``coefficients[C_LAW]``, the packed block of ``model.pack_parameters``):

* ``constant`` (code 0): f = f_const.
* ``stribeck`` (code 1): f = f_d + (f_s - f_d) exp(-(v / v_s)^2), smooth in v, f(0) = f_s.
* ``paper_fit`` (code 2): this project's reading of the garbled paper Eq. 16, term by term
  (T_C oil temperature in degC, floored at 1 degC for the logarithm; v sliding speed in m/s;
  28.3 p_e the pin load in N of the pin-on-disc fit, p_e in MPa)::

      f = scale * [ 0.035                                            boundary-friction floor
                    + 0.023 exp(-2.67 (ln T_C - 3.2)^2) (1 + 28.3 p_e)^-0.4
                                                                     temperature hump ("23 e^..."
                                                                     read as 23e-3; the pressure
                                                                     power shifted by 1 so that it
                                                                     stays finite at p_e = 0)
                    + 0.0087 (5.16 + 0.08 e^{0.005 T_C}) e^{-0.005 T_C}
                             (1 - e^{-0.2 v}) (1 + 0.01 ln(4 v + 1))
                                                                     speed build-up ("0.87" read
                                                                     as 0.87e-2), thinned by heat
                    + 0.005 ln(1 + 28.3 p_e) ]                       pressure term (ln shifted
                                                                     by 1: finite at p_e = 0)

  With scale = 1 it spans 0.035 .. 0.11 over T 20-120 degC, v 0-30 m/s, p_e 0-5 MPa, and
  f(v -> 0) >= 0.035 > 0, so the clutch can lock (tested).
"""

import math

from numba import njit

from wetclutch_core.parameters import FRICTION_LAWS
from wetclutch_core.units import ZERO_CELSIUS_K

#: law codes, from the one table of them (parameters.FRICTION_LAWS); anything else is the
#: paper fit
LAW_CONSTANT = FRICTION_LAWS["constant"]
LAW_STRIBECK = FRICTION_LAWS["stribeck"]

#: indices in the coefficient array passed to friction_coefficient
C_LAW, C_CONSTANT, C_STATIC, C_DYNAMIC, C_STRIBECK_V, C_SCALE = range(6)
N_COEFFICIENTS = 6

PIN_AREA_MM2 = 28.3  # pin face of the pin-on-disc fit (MODEL.md 5)


@njit(cache=True)
def paper_fit_coefficient(T: float, v: float, p_e: float) -> float:
    """The paper-fit reading above; T in K, v in m/s, p_e in Pa. Unscaled."""
    T_C = max(T - ZERO_CELSIUS_K, 1.0)
    load = PIN_AREA_MM2 * max(p_e, 0.0) * 1e-6
    v = max(v, 0.0)
    hump = 0.023 * math.exp(-2.67 * (math.log(T_C) - 3.2) ** 2) * (1.0 + load) ** -0.4
    speed = (0.0087 * (5.16 + 0.08 * math.exp(0.005 * T_C)) * math.exp(-0.005 * T_C)
             * (1.0 - math.exp(-0.2 * v)) * (1.0 + 0.01 * math.log(4.0 * v + 1.0)))
    pressure = 0.005 * math.log(1.0 + load)
    return 0.035 + hump + speed + pressure


@njit(cache=True)
def friction_coefficient(coefficients, T: float, v: float, p_e: float) -> float:
    """f_c(T [K], v [m/s] sliding speed, p_e [Pa] effective contact pressure) of the chosen law."""
    law = int(coefficients[C_LAW])
    if law == LAW_CONSTANT:
        return coefficients[C_CONSTANT]
    if law == LAW_STRIBECK:
        f_s = coefficients[C_STATIC]
        f_d = coefficients[C_DYNAMIC]
        x = v / coefficients[C_STRIBECK_V]
        return f_d + (f_s - f_d) * math.exp(-x * x)
    return coefficients[C_SCALE] * paper_fit_coefficient(T, v, p_e)  # FRICTION_LAWS["paper_fit"]


@njit(cache=True)
def friction_coefficient_slopes(coefficients, T: float, v: float, p_e: float) -> tuple:
    """(f, df/dv, df/dp_e) by one-sided differences (the laws are smooth; used in the Jacobian)."""
    f = friction_coefficient(coefficients, T, v, p_e)
    dv = 1e-6 * (1.0 + abs(v))
    dp = 1e-6 * (1.0e6 + abs(p_e))
    f_v = (friction_coefficient(coefficients, T, v + dv, p_e) - f) / dv
    f_p = (friction_coefficient(coefficients, T, v, p_e + dp) - f) / dp
    return f, f_v, f_p


@njit(cache=True)
def asperity_friction_torque(P: float, f: float, sgn: float, moment_factor: float) -> float:
    """T_c = A_red C f_c p_c (2 pi/3)(R_o^3 - R_i^3) sgn(dw) = P f (2pi/3)(...) sgn (Eq. 15).

    P = A_red C p_c is the mean asperity pressure; ``moment_factor`` = (2 pi/3)(R_o^3 - R_i^3).
    """
    return P * f * moment_factor * sgn
