"""Smooth, wall-clustered 1D meshes.

The node density is ``rho(x) ~ 1/(delta_a + x - a) + 1/(delta_b + b - x) + 1/ell``: geometric growth away
from each clustered end (first spacing about ``delta``), uniform spacing far from the walls. The nodes are the
image of a uniform grid under an analytic map, so spacing varies smoothly (``h_{i+1} - h_i = O(h^2)``), which
the fourth-order compact scheme needs.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, check_real

__all__ = ["clustered_mesh"]


def clustered_mesh(a: float, b: float, n: int, spacing_a: float | None = 0.05,
                   spacing_b: float | None = 0.05, uniform_fraction: float = 0.5,
                   interior: tuple = (), interior_spacing: float = 0.05) -> np.ndarray:
    """Return ``n`` increasing nodes on ``[a, b]``, clustered at the ends and at given interior points.

    Parameters
    ----------
    a, b : float
        Ends of the interval, ``a < b``.
    n : int
        Number of nodes, >= 5.
    spacing_a, spacing_b : float or None
        Clustering length ``delta`` at each end (same units as ``x``); ``None`` for no clustering there.
    uniform_fraction : float
        Share of the map given to the uniform part, in (0, 1].
    interior : tuple of float
        Interior points to cluster at (density ``1/sqrt(delta**2 + (x - x_k)**2)``, smooth), e.g. where
        ``mu = mu_s``; points within ``interior_spacing`` of an end are ignored.
    interior_spacing : float
        Clustering length at the interior points (> 0).
    """
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 5:
        raise InputError(f"points must be an integer >= 5, got {n!r}")
    if not b > a:
        raise InputError(f"the interval must have b > a, got [{a}, {b}]")
    uniform_fraction = check_real("uniform_fraction", uniform_fraction, low=0.0, high=1.0, high_open=False)
    length = b - a
    da = None if spacing_a is None else check_real("spacing_a", spacing_a, low=0.0) / length
    db = None if spacing_b is None else check_real("spacing_b", spacing_b, low=0.0) / length
    la = np.log1p(1.0 / da) if da is not None else 0.0
    lb = np.log1p(1.0 / db) if db is not None else 0.0
    di = check_real("interior_spacing", interior_spacing, low=0.0) / length
    centres = [(xk - a) / length for xk in interior if di < (xk - a) / length < 1.0 - di]
    li = [np.arcsinh((1.0 - zk) / di) + np.arcsinh(zk / di) for zk in centres]
    logs = la + lb + sum(li)
    if logs == 0.0 or uniform_fraction == 1.0:
        return a + length * np.linspace(0.0, 1.0, n)
    slope = uniform_fraction / (1.0 - uniform_fraction) * logs   # = 1/ell in units of the length
    total = logs + slope

    def phi(z):
        out = slope * z
        if da is not None:
            out = out + np.log1p(z / da)
        if db is not None:
            out = out + lb - np.log1p((1.0 - z) / db)
        for zk in centres:
            out = out + np.arcsinh((z - zk) / di) + np.arcsinh(zk / di)
        return out

    def dphi(z):
        out = slope + 0.0 * z
        if da is not None:
            out = out + 1.0 / (da + z)
        if db is not None:
            out = out + 1.0 / (db + 1.0 - z)
        for zk in centres:
            out = out + 1.0 / np.sqrt(di * di + (z - zk) ** 2)
        return out

    # invert phi(z) = target: exactly at 257 knots uniform in the target (Newton from a table), then a cubic
    # Hermite interpolant of the smooth inverse map (dz/dt = 1/phi'), polished by Newton at every node
    table = np.linspace(0.0, 1.0, 1025)
    phi_table = phi(table)
    knots = np.linspace(0.0, total, min(n, 257))
    zk = _newton_inverse(phi, dphi, knots, np.interp(knots, phi_table, table), 12)
    if n > knots.size:
        target = np.linspace(0.0, total, n)
        dt = knots[1] - knots[0]
        i = np.minimum((target / dt).astype(np.int64), knots.size - 2)
        tau = target / dt - i
        slope_k = dt / dphi(zk)
        z = (zk[i] * (1 + 2 * tau) * (1 - tau) ** 2 + slope_k[i] * tau * (1 - tau) ** 2
             + zk[i + 1] * tau * tau * (3 - 2 * tau) + slope_k[i + 1] * tau * tau * (tau - 1))
        z = _newton_inverse(phi, dphi, target, np.clip(z, 0.0, 1.0), 12, quadratic_stop=1e-7)
    else:
        z = zk
    z[0], z[-1] = 0.0, 1.0
    return a + length * z


def _newton_inverse(phi, dphi, target, z, iterations, quadratic_stop=1e-14):
    """Newton for ``phi(z) = target`` (phi increasing on [0, 1]) from a close start, to rounding.

    Stops once a step is below ``quadratic_stop``: from there the next error is its square (times phi''/phi',
    O(1) on the unit interval), so a step of 1e-7 leaves ~1e-14.
    """
    for _ in range(iterations):
        step = (phi(z) - target) / dphi(z)
        z = np.clip(z - step, 0.0, 1.0)
        if np.max(np.abs(step)) < quadratic_stop:
            break
    return z
