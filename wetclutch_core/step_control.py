"""Step-size control shared by the core's Rosenbrock solver and the drivetrain FMU's integrator.

After a step with error norm ``err`` (accepted when ``err <= 1``) the next step size is
``h * factor`` with ``factor = SAFETY * err**exponent`` (Hairer-Wanner II, IV.2; the names of
scipy's ``rk.py``): ``exponent = -1/(q + 1)`` for an embedded error estimate of order ``q``
(``-1/3`` for Rodas3's O(h^3) estimate in ``solver.py``, ``-1/2`` for ROS2's O(h^2) in
``fmu_src/drivetrain_inertia_slave.py``).  The factor is bounded by :data:`MIN_FACTOR` and
:data:`MAX_FACTOR`, does not grow right after a rejection, and is capped harder after a
repeated rejection or a non-finite error.

Plain floats in and out, standard library only: ``solver.py`` compiles
:func:`next_step_factor` with numba (this file is part of the kernel-cache key in ``_jit.py``),
and ``build_fmu.py`` ships this file in the drivetrain FMU's resources as
``wetclutch_step_control.py``, so that FMU needs neither numba nor the rest of the package.
Import nothing here.
"""

from __future__ import annotations

import math

#: safety factor on the optimal step size
SAFETY = 0.9
#: smallest cut after one rejection
MIN_FACTOR = 0.2
#: largest growth after an accepted step
MAX_FACTOR = 5.0
#: cap on the cut after a repeated rejection: the error model of the estimate has failed (a
#: stiff transient after an input step)
REPEATED_REJECTION_FACTOR = 0.1
#: cut when the error is not finite (the trial step left the domain of the laws)
NON_FINITE_FACTOR = 0.25


def next_step_factor(err: float, accepted: bool, rejected_before: bool,
                     exponent: float) -> float:
    """Factor on h after a step with error norm ``err`` (accepted when err <= 1).

    Accepted: ``min(MAX_FACTOR, SAFETY err^exponent)`` (MAX_FACTOR for err = 0), at most 1
    right after a rejection.  Rejected: ``max(MIN_FACTOR, SAFETY err^exponent)``, at most
    REPEATED_REJECTION_FACTOR when the previous step was rejected too, NON_FINITE_FACTOR for a
    non-finite error.
    """
    if accepted:
        factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err ** exponent)
        if rejected_before:
            factor = min(factor, 1.0)
        return factor
    if not math.isfinite(err):
        return NON_FINITE_FACTOR
    factor = max(MIN_FACTOR, SAFETY * err ** exponent)
    if rejected_before:
        factor = min(factor, REPEATED_REJECTION_FACTOR)
    return factor
