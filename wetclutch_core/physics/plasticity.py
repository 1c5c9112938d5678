"""Plastic set of the lining's asperities, a history state (MODEL.md 11l).

The paper explains U_gd's rise with the oil pressure by the asperities' plastic deformation: a
harder clamp flattens them for good, and the pack separates from a different surface than it
engaged on.  Sections 1-8 have elastic asperities: the contact law of section 4 is one curve
p(H), loaded and unloaded alike.  Here the interference beyond a yield separation H_y leaves a
permanent set.  With H = h / sigma and D the set remembered so far (in units of sigma)::

    H_eff = H + max(D, chi max(H_y - H, 0))          the contact law of section 4 reads H_eff
    D    <- max(D, chi max(H_y - H, 0))               after every accepted step (the memory)

On first loading below H_y (the virgin branch) the contact is softer, dH_eff/dH = 1 - chi: a
share chi of the further interference goes into the set.  Unloaded, or reloaded above the
deepest point reached, the asperities answer elastically from their flattened height,
dH_eff/dH = 1: the unloading curve is stiffer than the loading one and meets it at the deepest
point, where the force is continuous.  The set makes the contact end at H = 4 - D instead of 4.

chi = 0 (``asperity_plastic_fraction``, off) gives H_eff = H: sections 1-8 exactly.
"""

from numba import njit


@njit(cache=True)
def virgin_set(H: float, chi: float, H_y: float) -> float:
    """chi max(H_y - H, 0): the set [units of sigma] a first loading down to H leaves."""
    return chi * (H_y - H) if H < H_y else 0.0


@njit(cache=True)
def plastic_shift(H: float, D: float, chi: float, H_y: float) -> tuple:
    """(H_eff - H, dH_eff/dH) of the contact law with the remembered set D (module docstring).

    The virgin branch applies where it lies deeper than the memory (loading past the deepest
    point so far): shift chi (H_y - H), slope 1 - chi; elsewhere the memory: shift D, slope 1.
    """
    virgin = virgin_set(H, chi, H_y)
    if virgin > D:
        return virgin, 1.0 - chi
    return D, 1.0
