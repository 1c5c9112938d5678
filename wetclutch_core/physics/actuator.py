"""Actuator pressure response: the piston chamber lags the control pressure (MODEL.md 11b).

Extends MODEL.md 2 (the piston force ``p A_p``): the piston sees a chamber pressure p_pist that
follows the control pressure through a first-order lag,

    tau_p dp_pist/dt = p_control - p_pist,

tau_p = 0 (the default) meaning p_pist = p_control exactly (MODEL.md 2 as specified).

Inside one call of the integrator the control pressure is linear, p_c(t) = p0 + s (t - t_ref)
(``model.control_pressure``), so the lag has a closed form from its value q0 at the call's start
t_l (no extra state in the ODE; the caller carries q0 from call to call)::

    p_pist(t) = p_c(t) - s tau_p + (q0 - p_c(t_l) + s tau_p) exp(-(t - t_l) / tau_p)

exact for every piecewise-linear schedule whose pieces do not cross zero (the paper's do not).
Bounds of tau_p: 0..0.3 s, fill and pressure-rise times of wet-clutch actuators of tens to
hundreds of ms (MODEL.md 11b; the "pressure hysteresis time" of the applied pressure studied for
a wet clutch's torque response in Shock and Vibration 2021, article 5522998).

The fill stroke (MODEL.md 11b, "a fill stroke before the piston bears load") is a feed
resistance R_f on the oil that flows into the chamber while the piston advances
(:func:`fill_force`).  Bounds of R_f: 0 (off) to 2e10 Pa s/m^3, a fill flow of at least
0.05 L/s at 1 MPa; automatic-transmission clutches fill in 0.1-0.5 s at fill flows of
0.1-1 L/s (clutch-fill studies such as Song, Zulkefli and Sun, ASME J. Dyn. Syst. Meas.
Control 2011, and Watechagit and Srinivasan, SAE 2003-01-0314).

Where the fill's flow comes from (:func:`fill_resistance_at`): a laminar feed from the control
pressure (R_f constant, k = 0) makes the fill speed p / (R_f A_p) proportional to the commanded
pressure.  In a clutch whose pressure-regulating valve is wide open while the piston strokes
(the chamber pressure is then only what the return spring needs, far below the set-point), the
flow is set by the valve's opening and the supply pressure, not by the set-point: the fill
speed does not depend on the commanded pressure (Watechagit and Srinivasan 2003: valve flow
C_d A_v sqrt(2 (p_s - p_c) / rho) with p_c << p_s during the fill).  Both are one law,
R_f(p) = R_f (p / P_FILL_REF)^k: k = 1 is the supply-limited fill (p_pist = p (1 - v / v_f),
v_f = P_FILL_REF / (R_f A_p) the fill speed), k in 0..1 in between.  P_FILL_REF = 1.6 MPa is
Table 1's control pressure, so R_f keeps its meaning there whatever k.

Viscosity in the oil paths (MODEL.md 11b: "a laminar path scales with eta(T), a sharp orifice
does not").  Each path's parameter is its value at the viscosity's reference temperature T_0
(40 degC, MODEL.md 6: the base oil temperature of Tables 2-3); at another oil temperature it is
multiplied by (eta(T_oil) / eta(T_0))^n (:func:`line_viscosity_factor`), n its
``*_viscosity_exponent``.  The laws are the textbook ones (H. E. Merritt, *Hydraulic Control
Systems*, Wiley 1967, ch. 2-3: the laminar resistance of a line 128 eta L / (pi d^4) and the
sharp-edged orifice C_d A sqrt(2 dp / rho), whose discharge coefficient is independent of the
viscosity at the Reynolds numbers of valve metering edges):

* the pressure lag tau_p is the time constant R C of the chamber's compliance C = V / beta
  (the oil's bulk modulus, weakly temperature-dependent: taken constant) charged through the
  feed line and the shaft's drillings between the control valve and the chamber, a long
  narrow path: laminar, n = 1 (``pressure_lag_viscosity_exponent``).  This is the path that
  paces the piston's return on release, so it is also what makes the release faster in warm
  oil (with the films, MODEL.md 10's explanation of the temperature sweep);
* the fill resistance R_f of the supply-limited fill is the wide-open valve's metering
  orifice (Watechagit and Srinivasan 2003, above): n = 0 (``fill_viscosity_exponent``);
  a laminar feed from the control pressure (k = 0) would take n = 1;
* the exhaust resistance R_d is the valve's exhaust port, an orifice: n = 0
  (``drain_viscosity_exponent``).

The oil temperature here is the supply's, the input T_oil: the lines carry sump oil, not the
pack's (MODEL.md 11i heats the films only).
"""

import math

from numba import njit

from wetclutch_core.physics.viscosity import roelands_viscosity


@njit(cache=True)
def lagged_pressure(t: float, p0: float, slope: float, t_ref: float, q0: float, t_lag: float,
                    tau: float) -> tuple:
    """(p_pist, dp_pist/dt) at ``t`` of the lag above; ``tau <= 0`` returns the control law.

    The control pressure is p_c(t) = max(0, p0 + slope (t - t_ref)); ``q0`` is p_pist at
    ``t_lag`` (the start of the call, <= t).
    """
    p_c = p0 + slope * (t - t_ref)
    if tau <= 0.0:
        if p_c <= 0.0:
            return 0.0, 0.0
        return p_c, slope
    p_c = max(p_c, 0.0)
    p_start = max(p0 + slope * (t_lag - t_ref), 0.0)
    decay = math.exp(-(t - t_lag) / tau)
    p = p_c - slope * tau + (q0 - p_start + slope * tau) * decay
    return p, (p_c - p) / tau


#: control pressure at which the feed resistance is R_f whatever its exponent k (Table 1) [Pa]
P_FILL_REF = 1.6e6


@njit(cache=True)
def line_viscosity_factor(T_oil: float, eta_0: float, T_0: float, exponent: float) -> float:
    """(eta(T_oil, 0) / eta_0)^n: how a hydraulic path's resistance or time constant scales
    with the oil temperature (module docstring, "Viscosity in the oil paths").

    n = 1 for a laminar path (Hagen-Poiseuille, R = 128 eta L / (pi d^4)), n = 0 for a sharp
    orifice (C_d A sqrt(2 dp / rho), no viscosity); eta is Roelands' (MODEL.md 6) at the oil
    temperature and ambient pressure, eta_0 its value at T_0, the temperature at which the
    path's parameter is stated.  Returns exactly 1.0 for n = 0.
    """
    if exponent == 0.0:
        return 1.0
    return (roelands_viscosity(T_oil, 0.0, eta_0, T_0) / eta_0) ** exponent


@njit(cache=True)
def fill_resistance_at(p: float, resistance: float, exponent: float) -> float:
    """R_f(p) = R_f (max(p, 0) / P_FILL_REF)^k (module docstring); k = 0 returns R_f."""
    if exponent == 0.0 or resistance <= 0.0:
        return resistance
    return resistance * (max(p, 0.0) / P_FILL_REF) ** exponent


@njit(cache=True)
def fill_resistance_slope(p: float, resistance_at_p: float, exponent: float) -> float:
    """dR_f/dp of :func:`fill_resistance_at` from its value R_f(p): k R_f(p) / p (0 for k = 0
    or p <= 0)."""
    if exponent == 0.0 or resistance_at_p <= 0.0 or p <= 0.0:
        return 0.0
    return exponent * resistance_at_p / p


@njit(cache=True)
def fill_share(v: float, eps: float) -> float:
    """s(v) = (1 + tanh(v / eps)) / 2, the advancing share of :func:`fill_force` (its
    derivative in c_fill is -v s)."""
    return 0.5 * (1.0 + math.tanh(v / eps))


@njit(cache=True)
def fill_force(v: float, c_fill: float, c_drain: float, eps: float) -> tuple:
    """Feed and drain resistance force on the piston (MODEL.md 11b, fill stroke).

    The oil that fills the chamber behind an advancing piston (v > 0) comes through a feed path
    of laminar resistance R_f, so the chamber pressure is p_pist = p - R_f Q with Q = A_p v: the
    piston feels a damping force -c_fill v, c_fill = R_f A_p^2, while it advances.  On release
    (v < 0) the oil leaves through the exhaust of resistance R_d: p_pist = p + R_d |Q|, a force
    -c_drain v, c_drain = R_d A_p^2 (0: a free drain).  The switch is smoothed over ``eps``:

        F = -v (c_fill s(v) + c_drain (1 - s(v))),   s(v) = (1 + tanh(v / eps)) / 2,
        dF/dv = -(c_fill s + c_drain (1 - s)) - v (c_fill - c_drain) s'(v).

    With p constant and no other load the piston advances at v = p A_p / c_fill = p / (R_f A_p):
    the fill of a stroke s takes s R_f A_p / p, the classic flow-limited clutch fill; on release
    a return spring k_r pulls it back with the time constant c_drain / k_r.
    Returns (F, dF/dv); both resistances 0 give (0, 0).
    """
    if c_fill <= 0.0 and c_drain <= 0.0:
        return 0.0, 0.0
    t = math.tanh(v / eps)
    s = 0.5 * (1.0 + t)
    ds = 0.5 * (1.0 - t * t) / eps
    c = c_fill * s + c_drain * (1.0 - s)
    return -c * v, -c - v * (c_fill - c_drain) * ds
