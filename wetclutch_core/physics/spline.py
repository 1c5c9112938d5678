"""Spline friction on the plates (MODEL.md 2, paper Eqs. 5-6) and the true stick (MODEL.md 11k).

Eqs. 5-6 are Coulomb friction, F = sgn(v) F_s with the capacity F_s = mu_s |T| / (R cos alpha).
Two readings of sgn():

* ``stick_friction = 0``: tanh(v / v_eps), a numerical device (:func:`spline_friction`); its
  metrics move with v_eps (docs/VALIDATION.md, "Convergence");
* ``stick_friction = 1`` (the shipped sets): Karnopp's stick band (Karnopp 1985,
  :func:`karnopp_force`): a plate slower than the band ``v_b`` is held while the net axial
  force on it stays below the capacity, and its residual speed decays with the rate
  F_s / (m v_b); outside the band the friction is F_s sgn(v).  Its limit v_b -> 0 is the true
  stick, and the metrics reach it (bench/bench_convergence.py).
"""

import math

from numba import njit

from wetclutch_core.physics.smooth import smooth_sign

#: Karnopp modes (:func:`karnopp_force`)
SLIDING, STUCK, BREAKING_AWAY = 0, 1, 2


@njit(cache=True)
def spline_friction(v: float, torque: float, mu_s: float, radius: float, cos_alpha: float,
                    v_eps: float) -> tuple:
    """F = sgn(v) mu_s |T| / (R cos alpha), sgn ~ tanh(v / v_eps); opposes the plate's motion.

    ``torque`` is the torque the plate passes to its spline (sum over its two faces).
    Returns (F, dF/dv, dF/dtorque).
    """
    sgn, dsgn = smooth_sign(v, v_eps)
    scale = mu_s / (radius * cos_alpha)
    mag = abs(torque)
    return sgn * scale * mag, dsgn * scale * mag, sgn * scale * math.copysign(1.0, torque)


@njit(cache=True)
def karnopp_force(v: float, applied: float, capacity: float, band: float) -> tuple:
    """Karnopp's stick band for a body of speed ``v`` under the ``applied`` force (every other
    force on it) with a Coulomb friction of ``capacity`` >= 0 (MODEL.md 11k).

    Returns (R, mode, slope): the friction force R on the body and

    * ``SLIDING`` (|v| >= band): R = -capacity sgn(v);
    * ``STUCK`` (|v| < band, |applied + capacity v / band| <= capacity): R = -(applied +
      capacity v / band), so that the net force is -capacity v / band: the body is held and its
      residual speed decays; ``slope`` = v / band is dR/dcapacity of the net force's
      -capacity v / band;
    * ``BREAKING_AWAY`` (|v| < band, the demand above the capacity): R = -capacity
      sgn(applied + capacity v / band).

    ``slope`` is the sign the capacity enters with: R = -slope capacity when sliding or breaking
    away, and the net force = -slope capacity when stuck.  At |v| = band with ``applied`` = 0
    the two sides agree; the one jump left (a decelerating body entering the band) is where the
    stick begins.
    """
    if abs(v) >= band:
        s = math.copysign(1.0, v)
        return -capacity * s, SLIDING, s
    demand = applied + capacity * v / band
    if abs(demand) <= capacity:
        return -demand, STUCK, v / band
    s = math.copysign(1.0, demand)
    return -capacity * s, BREAKING_AWAY, s


@njit(cache=True)
def karnopp_factor(x: float, demand: float, capacity: float, band: float) -> tuple:
    """The share sigma in [-1, 1] of a Coulomb capacity that a stick band (Karnopp) applies
    at the relative speed ``x``, where ``demand`` is what holding x at 0 needs (MODEL.md 11k;
    used for the clutch's slip: the friction torque is sigma C).

    |x| >= band: sigma = sgn(x); inside the band sigma = (demand + capacity x / band) /
    capacity, clamped to [-1, 1].  Returns (sigma, dsigma/dx) with dsigma/dx = 1 / band while
    held (its dependence on the demand and the capacity is left out of the Jacobian).
    """
    if abs(x) >= band or capacity <= 0.0:
        return math.copysign(1.0, x), 0.0
    sigma = (demand + capacity * x / band) / capacity
    if sigma > 1.0:
        return 1.0, 0.0
    if sigma < -1.0:
        return -1.0, 0.0
    return sigma, 1.0 / band
