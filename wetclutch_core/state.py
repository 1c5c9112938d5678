"""The state vector of the clutch model, declared once (MODEL.md 1-2, 5, 11i).

For n friction pairs and elements i = 0..n (n_e = n + 1)::

    y = [ x_0 .. x_n | v_0 .. v_n | w2 | W_in  W_res  E_fric  E_visc  theta | D_0 .. D_n ]

D_g is the plastic set of gap g's asperities in units of sigma (MODEL.md 11l): a history
state, constant within a step (its rate is 0) and raised after each accepted one
(``history.update_plastic_set``); 0 while that sub-model is off.

:data:`STATE_BLOCKS` lists the blocks in order with their size (a multiple of n_e plus a fixed
count), :data:`QUADRATURES` the quadratures with their meaning.  Everything else is generated
from these two: the offsets (:class:`StateLayout` for Python, the compiled index functions
:func:`velocity_index`, :func:`omega_out_index`, :func:`quadrature_index` for the kernels), the
state names, the quadrature indices ``Q_*`` and which quadratures are outputs
(:data:`QUADRATURE_OUTPUTS`, by the output's name in ``interface.OUTPUTS``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from wetclutch_core.interface import SCALAR_OUTPUT_NAMES

#: the quadratures, in order: (name, what it integrates); theta is the one that feeds back
#: (viscosity and friction at T_oil + theta, MODEL.md 11i; 0 when that sub-model is off)
QUADRATURES = (
    ("W_in", "work taken from the input, int T w1 dt"),
    ("W_res", "work of the resistance torque, int T_r sgn(w2) w2 dt"),
    ("E_fric", "energy dissipated by asperity friction, int T_c (w1 - w2) dt"),
    ("E_visc", "energy dissipated by film shear, int T_v (w1 - w2) dt"),
    ("theta", "temperature rise of the pack [K] (MODEL.md 11i)"),
)
QUADRATURE_NAMES = tuple(name for name, _ in QUADRATURES)
N_QUADRATURES = len(QUADRATURES)
Q_IN, Q_RES, Q_FRIC, Q_VISC, Q_HEAT = (QUADRATURE_NAMES.index(name) for name in
                                       ("W_in", "W_res", "E_fric", "E_visc", "theta"))

#: the blocks of the state vector, in order: (name, size per element, fixed size, name of
#: entry k: a format with {k})
STATE_BLOCKS = (
    ("x", 1, 0, "x_{k}"),  # axial displacement of element k (0 = piston, MODEL.md 1)
    ("v", 1, 0, "v_{k}"),  # its velocity
    ("omega_out", 0, 1, "omega_out"),  # output shaft speed w2
    ("quadratures", 0, N_QUADRATURES, None),  # QUADRATURE_NAMES
    ("plastic", 1, 0, "D_{k}"),  # plastic set of gap k [sigma] (MODEL.md 11l), a memory
)


def block_offset(block: str) -> tuple[int, int]:
    """(a, b): block ``block`` of :data:`STATE_BLOCKS` starts at a n_e + b."""
    a = b = 0
    for name, per_element, fixed, _ in STATE_BLOCKS:
        if name == block:
            return a, b
        a += per_element
        b += fixed
    raise KeyError(f"no state block {block!r} (blocks: "
                   f"{', '.join(name for name, *_ in STATE_BLOCKS)})")


_V = block_offset("v")
_W = block_offset("omega_out")
_Q = block_offset("quadratures")
_D = block_offset("plastic")
#: (output index in interface's scalar outputs, quadrature index) of every quadrature that is
#: also an output of the same name
QUADRATURE_OUTPUTS = np.array([(SCALAR_OUTPUT_NAMES.index(name), q)
                               for q, name in enumerate(QUADRATURE_NAMES)
                               if name in SCALAR_OUTPUT_NAMES], dtype=np.int64)


@dataclass(frozen=True)
class StateLayout:
    """Where each block of :data:`STATE_BLOCKS` lives in the state vector of ``n_pairs``."""

    n_pairs: int

    @property
    def n_elements(self) -> int:
        return self.n_pairs + 1

    def _slice(self, block: str) -> slice:
        a, b = block_offset(block)
        start = a * self.n_elements + b
        _, per_element, fixed, _ = next(s for s in STATE_BLOCKS if s[0] == block)
        return slice(start, start + per_element * self.n_elements + fixed)

    @property
    def x(self) -> slice:
        return self._slice("x")

    @property
    def v(self) -> slice:
        return self._slice("v")

    @property
    def omega_out(self) -> int:
        return self._slice("omega_out").start

    @property
    def quadratures(self) -> slice:
        return self._slice("quadratures")

    @property
    def plastic(self) -> slice:
        return self._slice("plastic")

    @property
    def size(self) -> int:
        return sum(per_element * self.n_elements + fixed
                   for _, per_element, fixed, _ in STATE_BLOCKS)

    def names(self) -> list[str]:
        """The name of every state, in order."""
        out: list[str] = []
        for name, per_element, fixed, entry in STATE_BLOCKS:
            if entry is None:
                out += QUADRATURE_NAMES if name == "quadratures" else []
            elif per_element:
                out += [entry.format(k=k) for k in range(per_element * self.n_elements + fixed)]
            else:
                out.append(entry)
        return out


# the kernels' form of the offsets (numba reads the module constants at compile time)
@njit(cache=True, _nrt=False)
def velocity_index(n_elements):
    """Index of v_0 in the state vector."""
    return _V[0] * n_elements + _V[1]


@njit(cache=True, _nrt=False)
def omega_out_index(n_elements):
    """Index of w2 in the state vector."""
    return _W[0] * n_elements + _W[1]


@njit(cache=True, _nrt=False)
def quadrature_index(n_elements):
    """Index of the first quadrature in the state vector."""
    return _Q[0] * n_elements + _Q[1]


@njit(cache=True, _nrt=False)
def plastic_index(n_elements):
    """Index of D_0, the plastic set of gap 0, in the state vector (MODEL.md 11l)."""
    return _D[0] * n_elements + _D[1]


@njit(cache=True, _nrt=False)
def gap_width(g, y, n, h_o):
    """h_g = h_o + x_{g+1} - x_g, x_{n+1} = 0 (MODEL.md 1): gap g of the state y, n pairs."""
    x_next = y[g + 1] if g < n else 0.0
    return h_o + x_next - y[g]
