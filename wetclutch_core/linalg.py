"""The linear algebra of a Rosenbrock step: W = I - h d J on the reduced unknowns (k_v, k_w).

x' = v holds exactly, so W k = b reduces to an (n+2)-square system in (k_v, k_w): a banded
block (half-width 2, the wave springs' reach) bordered by the shaft's row and column, solved by
a banded LU with partial pivoting and a Schur complement, O(n) per step (solver.py's docstring
has the method; model.py returns the Jacobian in these blocks).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from wetclutch_core.state import omega_out_index, quadrature_index, velocity_index

#: half-bandwidth of the reduced matrix: wave springs couple element i to i +- 2
BAND = 2


@njit(cache=True)
def band_lu_factor(A, piv, kl, ku):
    """In-place LU with partial pivoting of a banded matrix held in dense storage.

    A has kl sub- and ku super-diagonals; row interchanges fill in up to kl + ku above the
    diagonal, which the caller must have zeroed.  Multipliers of step k stay in column k
    (applied progressively by :func:`band_lu_solve`, as LAPACK's gbtrf/gbtrs).  O(m kl (kl+ku)).
    Returns False if a pivot is zero or not finite.
    """
    m = A.shape[0]
    for k in range(m):
        i_max = min(k + kl, m - 1)
        p = k
        best = abs(A[k, k])
        for i in range(k + 1, i_max + 1):
            a = abs(A[i, k])
            if a > best:
                best = a
                p = i
        piv[k] = p
        if best == 0.0 or not np.isfinite(best):
            return False
        j_max = min(k + kl + ku, m - 1)
        if p != k:
            for j in range(k, j_max + 1):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[k, k]
        for i in range(k + 1, i_max + 1):
            A[i, k] *= inv
            lik = A[i, k]
            if lik != 0.0:
                for j in range(k + 1, j_max + 1):
                    A[i, j] -= lik * A[k, j]
    return True


@njit(cache=True)
def band_lu_solve(A, piv, b, kl, ku):
    """Solve A x = b in place with the factors of :func:`band_lu_factor`."""
    m = A.shape[0]
    for k in range(m):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        for i in range(k + 1, min(k + kl, m - 1) + 1):
            b[i] -= A[i, k] * b[k]
    for i in range(m - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, min(i + kl + ku, m - 1) + 1):
            s -= A[i, j] * b[j]
        b[i] = s / A[i, i]


@njit(cache=True)
def factor_w(hd, Jvx, Jvv, Jvw, Jwx, J_ww, M, piv, z, r, schur):
    """Factor the reduced W = I - h d J on (k_v, k_w) (see module docstring)::

        [[A, u], [r, d]],  A = I - hd Jvv - hd^2 Jvx (banded),  u = -hd Jvw,
        r = -hd^2 Jwx,  d = 1 - hd J_ww,

    by a banded LU of A and the bordering: z = A^-1 u, schur = d - r z.
    """
    ne = Jvx.shape[0]
    hd2 = hd * hd
    for i in range(ne):
        for j in range(max(0, i - BAND), min(ne, i + 3 * BAND + 1)):
            M[i, j] = 0.0  # band plus the fill-in of pivoting
        for j in range(max(0, i - BAND), min(ne, i + BAND + 1)):
            M[i, j] = -hd * Jvv[i, j] - hd2 * Jvx[i, j]
        M[i, i] += 1.0
        z[i] = -hd * Jvw[i]
        r[i] = -hd2 * Jwx[i]
    if not band_lu_factor(M, piv, BAND, BAND):
        return False
    band_lu_solve(M, piv, z, BAND, BAND)
    s = 1.0 - hd * J_ww
    for i in range(ne):
        s -= r[i] * z[i]
    schur[0] = s
    return s != 0.0 and np.isfinite(s)


@njit(cache=True)
def solve_w(hd, Jvx, Jwx, M, piv, z, r, schur, b, out, rhs):
    """out = W^-1 b using the factors of :func:`factor_w`; x and quadrature rows explicit."""
    ne = Jvx.shape[0]
    iv, iw = velocity_index(ne), omega_out_index(ne)
    e = b[iw]
    for i in range(ne):
        s = b[iv + i]
        for j in range(max(0, i - BAND), min(ne, i + BAND + 1)):
            s += hd * Jvx[i, j] * b[j]
        rhs[i] = s
        e += hd * Jwx[i] * b[i]
    band_lu_solve(M, piv, rhs, BAND, BAND)
    for i in range(ne):
        e -= r[i] * rhs[i]
    k_w = e / schur[0]
    for i in range(ne):
        k_v = rhs[i] - z[i] * k_w
        out[iv + i] = k_v
        out[i] = b[i] + hd * k_v
    out[iw] = k_w
    for i in range(quadrature_index(ne), b.shape[0]):
        out[i] = b[i]
