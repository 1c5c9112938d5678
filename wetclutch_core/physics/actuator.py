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
"""

import math

from numba import njit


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
