"""Compiled inner loop of the steady solver (numba): assembly and tridiagonal solves of one iterate.

Numerics only: the material law is evaluated by :mod:`ngflow.rheology` (NumPy) and arrives here as arrays.
Each kernel replaces a few dozen NumPy calls, whose fixed cost dominated a solve at N ~ 2000. Compiled
code is cached on disk (``cache=True``), so the one-time compilation happens once per installation.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["iterate"]

# boundary-data layout of the ``bc`` array passed to :func:`iterate`
BC_DIRICHLET_A, BC_DIRICHLET_B = 0, 1
BC_VALUE_A, BC_VALUE_B = 2, 3          # u at a Dirichlet end
BC_DVALUE_A, BC_DVALUE_B = 4, 5        # du/dS at a Dirichlet end
BC_NEUMANN_A = 6                       # 6, 7, 8: compact zero-flux weights at a
BC_NEUMANN_B = 9                       # 9, 10, 11: at b
BC_H_A, BC_H_B = 12, 13                # first and last cell
BC_BETA_A, BC_BETA_B = 14, 15          # J'/(2J) at the ends
BC_SIZE = 16


@njit(cache=True)
def _rows(q, g, wl, wd, wu, dl0, d0, du0, bc, dl, d, du, r):
    """Tridiagonal rows of the compact scheme for u'' = q u - g; returns the zero-flux eliminations."""
    n = q.size
    for i in range(1, n - 1):
        j = i - 1
        dl[i] = dl0[j] - wl[j] * q[i - 1]
        d[i] = d0[j] - wd[j] * q[i]
        du[i] = du0[j] - wu[j] * q[i + 1]
        r[i] = -(wl[j] * g[i - 1] + wd[j] * g[i] + wu[j] * g[i + 1])
    lam_a = 0.0
    lam_b = 0.0
    dl[0] = 0.0
    if bc[BC_DIRICHLET_A] > 0.5:
        d[0], du[0], r[0] = 1.0, 0.0, bc[BC_VALUE_A]
    else:
        wa, wb, wc = bc[BC_NEUMANN_A], bc[BC_NEUMANN_A + 1], bc[BC_NEUMANN_A + 2]
        c0 = -1.0 - bc[BC_H_A] * bc[BC_BETA_A] - wa * q[0]   # zero flux: u' = beta u
        c1 = 1.0 - wb * q[1]
        c2 = -wc * q[2]
        r0 = -(wa * g[0] + wb * g[1] + wc * g[2])
        lam_a = c2 / du[1]
        d[0], du[0], r[0] = c0 - lam_a * dl[1], c1 - lam_a * d[1], r0 - lam_a * r[1]
    m = n - 1
    du[m] = 0.0   # not part of the matrix; keeps the factor sweep free of uninitialised values
    if bc[BC_DIRICHLET_B] > 0.5:
        d[m], dl[m], r[m] = 1.0, 0.0, bc[BC_VALUE_B]
    else:
        wa, wb, wc = bc[BC_NEUMANN_B], bc[BC_NEUMANN_B + 1], bc[BC_NEUMANN_B + 2]
        c0 = -1.0 + bc[BC_H_B] * bc[BC_BETA_B] - wa * q[m]
        c1 = 1.0 - wb * q[m - 1]
        c2 = -wc * q[m - 2]
        r0 = -(wa * g[m] + wb * g[m - 1] + wc * g[m - 2])
        lam_b = c2 / dl[m - 1]
        d[m], dl[m], r[m] = c0 - lam_b * du[m - 1], c1 - lam_b * d[m - 1], r0 - lam_b * r[m - 1]
    return lam_a, lam_b


@njit(cache=True)
def _factor_solve(dl, d, du, r, cp, inv, u):
    """Thomas algorithm (no pivoting: the rows are diagonally dominant); keeps the factors in ``cp`` and the
    reciprocal pivots in ``inv`` (one division per row on the sequential chain)."""
    n = d.size
    inv[0] = 1.0 / d[0]
    cp[0] = du[0] * inv[0]
    u[0] = r[0] * inv[0]
    for i in range(1, n):
        inv[i] = 1.0 / (d[i] - dl[i] * cp[i - 1])
        cp[i] = du[i] * inv[i]
        u[i] = (r[i] - dl[i] * u[i - 1]) * inv[i]
    for i in range(n - 2, -1, -1):
        u[i] -= cp[i] * u[i + 1]


@njit(cache=True)
def _resolve(dl, cp, inv, r, u):
    """Second right-hand side with the factors of :func:`_factor_solve`."""
    n = inv.size
    u[0] = r[0] * inv[0]
    for i in range(1, n):
        u[i] = (r[i] - dl[i] * u[i - 1]) * inv[i]
    for i in range(n - 2, -1, -1):
        u[i] -= cp[i] * u[i + 1]


@njit(cache=True)
def iterate(k, dk, gl, dgl, shape, sqrt_j, liouville, wl, wd, wu, dl0, d0, du0, bc, cu, s, derivative):
    """One drive iterate: solve u'' = Q u - G (Q = k - c, G = k g_loc sqrt J) and return
    ``(u, V, dV/dS)`` with ``V = s * cu @ u``; ``dV/dS`` from the sensitivity equation when ``derivative``.

    ``wl, wd, wu, dl0, d0, du0`` have length n - 2 (interior rows); ``bc`` follows the ``BC_*`` layout.
    """
    n = k.size
    q = k - liouville
    g = k * gl * sqrt_j
    dl = np.empty(n)
    d = np.empty(n)
    du = np.empty(n)
    r = np.empty(n)
    lam_a, lam_b = _rows(q, g, wl, wd, wu, dl0, d0, du0, bc, dl, d, du, r)
    cp = np.empty(n)
    inv = np.empty(n)
    u = np.empty(n)
    _factor_solve(dl, d, du, r, cp, inv, u)
    speed = 0.0
    for i in range(n):
        speed += cu[i] * u[i]
    speed *= s
    if not derivative:
        return u, speed, np.nan
    # sensitivity: A u_S = W (Q_S u - G_S), the same weights and eliminations as the rows
    fs = dk * shape * u - (dk * gl + k * dgl) * shape * sqrt_j
    for i in range(1, n - 1):
        j = i - 1
        r[i] = wl[j] * fs[i - 1] + wd[j] * fs[i] + wu[j] * fs[i + 1]
    if bc[BC_DIRICHLET_A] > 0.5:
        r[0] = bc[BC_DVALUE_A]
    else:
        r[0] = (bc[BC_NEUMANN_A] * fs[0] + bc[BC_NEUMANN_A + 1] * fs[1] + bc[BC_NEUMANN_A + 2] * fs[2]
                - lam_a * r[1])
    m = n - 1
    if bc[BC_DIRICHLET_B] > 0.5:
        r[m] = bc[BC_DVALUE_B]
    else:
        r[m] = (bc[BC_NEUMANN_B] * fs[m] + bc[BC_NEUMANN_B + 1] * fs[m - 1] + bc[BC_NEUMANN_B + 2] * fs[m - 2]
                - lam_b * r[m - 1])
    us = np.empty(n)
    _resolve(dl, cp, inv, r, us)
    dot = 0.0
    for i in range(n):
        dot += cu[i] * us[i]
    return u, speed, speed / s + s * dot


@njit(cache=True)
def compact_weights(x):
    """Interior weights of the compact scheme on nodes ``x`` (each of length n - 2).

    ``(u_{i+1} - u_i)/h+ - (u_i - u_{i-1})/h- = wl u''_{i-1} + wd u''_i + wu u''_{i+1}`` is exact for
    polynomials of degree 4 on any mesh; returns ``(wl, wd, wu, dl0, d0, du0, guard)`` with ``dl0 = 1/h-``,
    ``du0 = 1/h+``, ``d0 = -(dl0 + du0)`` and ``guard = max(wu h+, wl h-)`` (the M-matrix test's scale).
    """
    m = x.size - 2
    wl, wd, wu = np.empty(m), np.empty(m), np.empty(m)
    dl0, d0, du0 = np.empty(m), np.empty(m), np.empty(m)
    guard = 0.0
    for j in range(m):
        hm, hp = x[j + 1] - x[j], x[j + 2] - x[j + 1]
        wu[j] = (hp * hp + hp * hm - hm * hm) / (12.0 * hp)
        wl[j] = (hm * hm + hp * hm - hp * hp) / (12.0 * hm)
        wd[j] = 0.5 * (hp + hm) - wu[j] - wl[j]
        dl0[j] = 1.0 / hm
        du0[j] = 1.0 / hp
        d0[j] = -(dl0[j] + du0[j])
        guard = max(guard, wu[j] * hp, wl[j] * hm)
    return wl, wd, wu, dl0, d0, du0, guard
