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

    target = np.linspace(0.0, total, n)
    table = np.linspace(0.0, 1.0, 1025)
    z = np.interp(target, phi(table), table)
    for _ in range(12):   # Newton from a close start: quadratic, 3-4 steps reach rounding
        step = (phi(z) - target) / dphi(z)
        z = np.clip(z - step, 0.0, 1.0)
        if np.max(np.abs(step)) < 1e-14:
            break
    z[0], z[-1] = 0.0, 1.0
    return a + length * z
