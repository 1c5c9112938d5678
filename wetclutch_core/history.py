"""History states of the clutch model: the asperities' plastic set (MODEL.md 11l).

A history state is a memory, not an integrated quantity: its rate is 0 inside a step (the
step's right-hand side and Jacobian stay smooth), and the integrator raises it after each
accepted step (``rosenbrock.integrate`` calls :func:`update_plastic_set`).  Its law is in
physics/plasticity.py; its place in the state vector in state.py (block ``plastic``).
"""

from __future__ import annotations

from numba import njit

from wetclutch_core.packing import NO_REFCOUNT, Slot
from wetclutch_core.physics.plasticity import plastic_shift, virgin_set
from wetclutch_core.state import gap_width, plastic_index


@njit(cache=True, **NO_REFCOUNT)
def contact_gap(g, h, y, ne, P):
    """(h_c, dh_c/dh): the gap the contact law of gap g reads, h + sigma (H_eff - H) with the
    remembered set D_g (physics/plasticity.py: plastic_shift); (h, 1) for gap 0 (steel on
    steel) and while ``asperity_plastic_fraction`` is 0 (elastic asperities, sections 1-8)."""
    chi = P[Slot.asperity_plastic_fraction]
    if g == 0 or chi == 0.0:
        return h, 1.0
    sigma = P[Slot.sigma]
    shift, slope = plastic_shift(h / sigma, y[plastic_index(ne) + g], chi,
                                 P[Slot.asperity_yield_separation])
    return h + shift * sigma, slope


@njit(cache=True, **NO_REFCOUNT)
def zero_plastic_rates(dydt, ne):
    """The history block's rates: 0 (the memory does not move within a step)."""
    d = plastic_index(ne)
    for g in range(ne):
        dydt[d + g] = 0.0


@njit(cache=True, **NO_REFCOUNT)
def update_plastic_set(y, P):
    """Raise each lined gap's remembered set to the virgin set of its gap now,
    D_g <- max(D_g, chi max(H_y - h_g / sigma, 0)) (MODEL.md 11l); called by the integrator
    after every accepted step.  Nothing while ``asperity_plastic_fraction`` is 0."""
    chi = P[Slot.asperity_plastic_fraction]
    if chi == 0.0:
        return
    n = int(P[Slot.n_pairs])
    d = plastic_index(n + 1)
    sigma = P[Slot.sigma]
    for g in range(1, n + 1):
        H = gap_width(g, y, n, P[Slot.h_o]) / sigma
        virgin = virgin_set(H, chi, P[Slot.asperity_yield_separation])
        if virgin > y[d + g]:
            y[d + g] = virgin
