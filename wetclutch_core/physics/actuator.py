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
