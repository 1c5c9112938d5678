"""Separation aids of the pack (MODEL.md 11h): a waviness spring of the friction pairs.

Extends MODEL.md 2 (forces between elements).  A wavy friction plate (or a wavy steel plate)
acts as a weak spring across each of its faces while the gap is narrower than its free wave
height h_w: it pushes the two plates of the pair apart and centres the friction plate between
its neighbours once the pack opens::

    F_w(h) = k_w delta softplus((h_w - h) / delta)   ->   k_w max(h_w - h, 0)  as delta -> 0

(one-sided like the wave springs of MODEL.md 2, same smoothing length delta).  k_w = 0 (the
default) switches it off.

Bounds: k_w in 0..2e5 N/m per pair (paper Eq. 3, the wave-spring law of MODEL.md 2, for a waved
plate core of delta <= 1 mm and the spring of parameter_sets/paper_table1.toml otherwise:
k = 5.42e5 (delta / 1.5 mm)^3 <= 1.6e5 N/m), h_w in 0..1 mm (at most twice the nominal gap h_o,
the clearance a released pack has per face).  The wave springs' own installed preload is a
compression offset l_0 >= 0 added to their compression (``model``), bounds 0..1 mm (the wave
springs sit in the 0.5 mm clearances of MODEL.md 1; 1 mm = an installed force of k_s x 1 mm).
"""

from numba import njit

from wetclutch_core.physics.springs import softplus


@njit(cache=True)
def waviness_spring_force(h: float, k_w: float, free_height: float, smoothing: float) -> tuple:
    """(F_w, dF_w/dh) of the one-sided waviness spring across a gap h (pushes apart)."""
    if k_w == 0.0:
        return 0.0, 0.0
    sp, logistic = softplus((free_height - h) / smoothing)
    return k_w * smoothing * sp, -k_w * logistic
