"""Smooth, wall-clustered 1D meshes.

The node density is ``rho(x) ~ 1/(delta_a + x - a) + 1/(delta_b + b - x) + 1/ell``: geometric growth away
from each clustered end (first spacing about ``delta``), uniform spacing far from the walls. The nodes are the
image of a uniform grid under an analytic map, so spacing varies smoothly (``h_{i+1} - h_i = O(h^2)``), which
the fourth-order compact scheme needs. Interior points (where a coefficient is not smooth) are clustered
smoothly, or (``interior_nodes``) carry a node with the mesh graded algebraically toward it, the map then
uniform in pieces between them.
"""

from __future__ import annotations

import math

import numpy as np

from ..defaults import WALL_SPACING, YIELD_SPACING
from ..errors import InputError, check_int, check_real

__all__ = ["clustered_mesh"]

#: Smallest clustering length, as a fraction of the interval, that double precision represents.
_MIN_RELATIVE_SPACING = 1e-12
_EPS = float(np.finfo(float).eps)
#: Graded interior points: the grading toward a point stops at this fraction ``f`` of its clustering length
#: (cells there ~ sqrt(f) * delta * the uniform step), and beyond ``_GRADING_POINTS`` nodes at a fraction
#: growing like N**2, so that the smallest cells stop shrinking. Grading all the way (``|x - x_k| ~ t**2``
#: to the point) made cells of 1e-9 of the interval at N = 25600, and at f = 1e-2 held at every N the error
#: of S - S_y rose from ~1e-11 at N = 25600 to ~7e-10 at N = 1e5: the rows there nearly sum to zero (k -> 0
#: at yield, large 1/h), which the elimination resolves with cancellation. With f = 1e-2 the yield point's
#: own error is ~ 0.1**2.2 = 6e-3 times that of the smooth clustering: below 1e-12 of S on the paper's cases.
_GRADING_FLOOR = 1e-2
_GRADING_POINTS = 16000


def clustered_mesh(a: float, b: float, n: int, spacing_a: float | None = WALL_SPACING,
                   spacing_b: float | None = WALL_SPACING, uniform_fraction: float = 0.5,
                   interior: tuple = (), interior_spacing: float = YIELD_SPACING,
                   interior_nodes: bool = False) -> np.ndarray:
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
        ``mu = mu_s``; points within ``interior_spacing`` of a clustered end are ignored (that end's
        clustering refines them already).
    interior_spacing : float
        Clustering length at the interior points (> 0).
    interior_nodes : bool
        Put a node exactly on every interior point and grade the mesh algebraically toward it (density
        ``1/sqrt((|x - x_k| + delta/100) (|x - x_k| + delta))``: spacing ~ ``sqrt(|x - x_k|)`` within
        ``delta``, geometric beyond), instead of the smooth ``1/sqrt(delta**2 + (x - x_k)**2)``. Where a
        coefficient behaves like ``|x - x_k|**p`` (``1/xi**2`` at yield, ``p = 2 alpha``), a node there and
        this grading keep a fourth-order scheme fourth order and its error independent of where ``x_k``
        falls in a cell; the smooth clustering leaves an error ~ ``h**(p + 1)`` whose sign depends on that
        position. The map is uniform in pieces between the points (each piece gets a whole number of cells).
    """
    n = check_int("points", n, low=5)
    a, b = float(a), float(b)
    if not b > a:
        raise InputError(f"the interval must have b > a, got [{a}, {b}]")
    uniform_fraction = check_real("uniform_fraction", uniform_fraction, low=0.0, high=1.0, high_open=False)
    length = b - a
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(length)):
        raise InputError(f"the interval must be finite, got [{a}, {b}]")
    # a clustering length below 1e-12 of the interval is finer than double precision resolves next to an
    # end at |x| ~ length (and 1/delta overflows for tiny ones): refuse it by name
    smallest = _MIN_RELATIVE_SPACING * length
    da = None if spacing_a is None else check_real("spacing_a", spacing_a, low=smallest, low_open=False) / length
    db = None if spacing_b is None else check_real("spacing_b", spacing_b, low=smallest, low_open=False) / length
    la = np.log1p(1.0 / da) if da is not None else 0.0
    lb = np.log1p(1.0 / db) if db is not None else 0.0
    di = check_real("interior_spacing", interior_spacing, low=smallest, low_open=False) / length
    # an interior point within its clustering length of a clustered end is already refined by that end's
    # clustering; next to an end without one (a symmetry plane, e.g. a chute's yield point 0.05 d off its
    # centre line) it still needs its own
    lo_limit = di if da is not None else 0.0
    hi_limit = 1.0 - di if db is not None else 1.0
    centres = [(xk - a) / length for xk in interior if lo_limit < (xk - a) / length < hi_limit]
    centres = sorted(centres)
    if interior_nodes:
        # density 1/sqrt((|s| + e)(|s| + di)), s = z - zk, e = f di (see _GRADING_FLOOR): ~ 1/sqrt(e di) within e
        # of the point, 1/sqrt(di |s|) out to di (spacing ~ sqrt|s|), 1/|s| beyond (geometric); its integral
        # from 0 is 2 log((sqrt(|s| + e) + sqrt(|s| + di)) / (sqrt(e) + sqrt(di)))
        eps = _GRADING_FLOOR * di * max(1.0, (n / _GRADING_POINTS) ** 2)
        root_e, root_d = math.sqrt(eps), math.sqrt(di)

        def bump(s):
            a_s = np.abs(s)
            return 2.0 * np.sign(s) * np.log((np.sqrt(a_s + eps) + np.sqrt(a_s + di)) / (root_e + root_d))

        def dbump(s):
            a_s = np.abs(s)
            return 1.0 / np.sqrt((a_s + eps) * (a_s + di))
    else:
        def bump(s):
            return np.arcsinh(s / di)

        def dbump(s):
            return 1.0 / np.sqrt(di * di + s * s)
    li = [bump(1.0 - zk) + bump(zk) for zk in centres]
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
            out = out + bump(z - zk) + bump(zk)
        return out

    def dphi(z):
        out = slope + 0.0 * z
        if da is not None:
            out = out + 1.0 / (da + z)
        if db is not None:
            out = out + 1.0 / (db + 1.0 - z)
        for zk in centres:
            out = out + dbump(z - zk)
        return out

    # Invert phi(z) = t on a uniform grid of t (uniform in pieces between graded points).
    if interior_nodes and centres:
        # uniform in t in pieces between the points, each a whole number of cells (largest remainders)
        marks = np.concatenate([[0.0], phi(np.array(centres)), [total]])
        share = np.diff(marks) / total * (n - 1)
        cells = np.maximum(np.floor(share).astype(np.int64), 1)
        for j in np.argsort(cells - share)[: max(0, n - 1 - int(cells.sum()))]:
            cells[j] += 1
        while cells.sum() > n - 1:        # only when some piece needed its one cell more than its share
            cells[np.argmax(cells)] -= 1
        target = np.concatenate([np.linspace(marks[j], marks[j + 1], cells[j] + 1)[:-1]
                                 for j in range(cells.size)] + [[total]])
        on_points = np.cumsum(cells)[:-1]
    else:
        target = np.linspace(0.0, total, n)
        on_points = np.zeros(0, dtype=np.int64)
    table = _start_table(da, db, centres, di, interior_nodes)
    z = _invert_from_table(phi, dphi, table, target, centres if interior_nodes else [], total)
    if z is None:
        z = _invert_bracketed(phi, dphi, table, target, on_points, centres, n, total)
    if on_points.size:
        z[on_points] = centres
    z[0], z[-1] = 0.0, 1.0
    x = a + length * z
    x[0], x[-1] = a, b
    if not np.all(np.diff(x) > 0.0):
        # only when the nodes' own rounding (ulp of |x|) reaches the smallest spacing
        raise InputError(f"the mesh of {n} nodes on [{a:g}, {b:g}] with clustering lengths {spacing_a}, "
                         f"{spacing_b}, {interior_spacing} cannot be represented in double precision: "
                         f"use fewer points or larger clustering lengths")
    return x


def _invert_from_table(phi, dphi, table, target, centres, total, tol=1e-13, passes=4):
    """The nodes ``z = phi^-1(target)`` by cubic Hermite interpolation of the inverse through a clustered
    table of exact images (slopes ``1/phi'``), then Newton steps kept inside each table interval until every
    residual is below ``tol`` of its node's cell or at the rounding level that :func:`_bracketed_newton`
    accepts. About five times cheaper than bracketing every node (the cold path of a solve was half mesh
    construction). Returns None (the caller then brackets every node) if a residual stays above that or the
    nodes come out not strictly increasing.
    """
    if centres:
        table = np.union1d(table, centres)    # a graded point is a table point: the inverse kinks there
    images = phi(table)
    keep = np.concatenate([[True], np.diff(images) > 0.0])
    table, images = table[keep], images[keep]
    slopes = 1.0 / dphi(table)
    j = np.clip(np.searchsorted(images, target, side="right") - 1, 0, images.size - 2)
    lo, hi = table[j], table[j + 1]
    dt = images[j + 1] - images[j]
    tau = (target - images[j]) / dt
    z = np.clip(_hermite(lo, hi, dt * slopes[j], dt * slopes[j + 1], tau), lo, hi)
    # each node's cell in t: the smaller of its two target gaps
    gaps = np.diff(target)
    cell_t = np.minimum(np.concatenate([gaps[:1], gaps]), np.concatenate([gaps, gaps[-1:]]))
    level = np.maximum(tol * cell_t, 16.0 * _EPS * total)
    for _ in range(passes):
        f = phi(z) - target
        small = np.abs(f) <= level    # the first test of _resolved, which needs no slope: usually all
        slope = None if not small.all() else 0.0
        if slope is None:
            slope = dphi(z)
            small = _resolved(f, z, slope, level)
        if np.all(small):
            z[0], z[-1] = 0.0, 1.0
            return z if np.all(np.diff(z) > 0.0) else None
        z = np.clip(z - f / slope, lo, hi)
    return None


def _invert_bracketed(phi, dphi, table, target, on_points, centres, n, total):
    """Every node by bracketed Newton: exact at <= 257 knots from the clustered table, then a cubic Hermite
    start between knots polished inside its knot interval (a plain Newton from a uniform table diverged on
    long domains, where delta/L ~ 1e-5, and clipping to [0, 1] then produced backward steps)."""
    phi_table = phi(table)
    knots = np.linspace(0.0, total, min(n, 257))
    if on_points.size:
        # the graded points are knots too, so that no knot interval holds one (there the inverse has the
        # point's square-root-like kink, the Hermite start is poor and Newton falls back to bisection)
        knots = np.union1d(knots, target[on_points])
    zk = _bracketed_newton(phi, dphi, knots, np.interp(knots, phi_table, table), np.zeros_like(knots),
                           np.ones_like(knots), total)
    zk[0], zk[-1] = 0.0, 1.0
    if on_points.size:
        zk[np.searchsorted(knots, target[on_points])] = centres
    if n > knots.size or on_points.size:
        i = np.clip(np.searchsorted(knots, target, side="right") - 1, 0, knots.size - 2)
        dt = knots[i + 1] - knots[i] if on_points.size else knots[1] - knots[0]
        tau = (target - knots[i]) / dt
        slope_k = 1.0 / dphi(zk)
        z = _hermite(zk[i], zk[i + 1], dt * slope_k[i], dt * slope_k[i + 1], tau)
        z = _bracketed_newton(phi, dphi, target, z, zk[i], zk[i + 1], total)
    else:
        z = zk
    return z


def _hermite(z0, z1, dz0, dz1, tau):
    """Cubic Hermite interpolant between ``z0`` and ``z1`` with end slopes ``dz0``, ``dz1`` (per unit
    ``tau``), at ``tau`` in [0, 1]."""
    return (z0 * (1 + 2 * tau) * (1 - tau) ** 2 + dz0 * tau * (1 - tau) ** 2
            + z1 * tau * tau * (3 - 2 * tau) + dz1 * tau * tau * (tau - 1))


def _resolved(f, z, slope, tol):
    """Where ``phi(z) - target = f`` needs no further Newton step: ``|f| <= tol`` (phi's rounding level),
    or the correction ``f / phi'`` is below two ulp of ``z`` (on a steep phi, e.g. next to a graded point,
    one ulp of z moves phi by more than that level)."""
    return (np.abs(f) <= tol) | (np.abs(f) <= 2.0 * _EPS * np.abs(z) * slope)


def _start_table(da, db, centres, di, graded=False):
    """Points of [0, 1] clustered like the mesh (geometric from each clustered point), whose image under phi
    gives a close start for the inversion everywhere, including inside clusters of width 1e-9."""
    parts = [np.linspace(0.0, 1.0, 257)]
    for centre, width in [(0.0, da), (1.0, db)] + [(zk, di) for zk in centres]:
        if width is None:
            continue
        offsets = width * np.expm1(np.linspace(0.0, np.log1p(1.0 / width), 96))
        parts.extend([centre + offsets, centre - offsets])
    if graded:   # spacing ~ sqrt(|z - zk|) within di of a graded point
        offsets = di * np.linspace(0.0, 1.0, 48) ** 2
        parts.extend([zk + sign * offsets for zk in centres for sign in (1.0, -1.0)])
    table = np.concatenate(parts)
    return np.unique(table[(table >= 0.0) & (table <= 1.0)])


def _bracketed_newton(phi, dphi, target, z, lo, hi, total, maxiter=100):
    """Solve ``phi(z) = target`` (phi increasing) for each entry, keeping ``lo <= z <= hi``.

    A Newton step that would leave the current bracket is replaced by bisection, so every entry converges;
    iteration stops per entry once ``|phi(z) - target|`` is at the rounding level of phi (a few ulp of
    ``total``), i.e. the node is exact to a 1e-16 * n fraction of its cell, or once the Newton correction is
    below two ulp of ``z`` (where phi is so steep that z cannot resolve that level).
    """
    z = np.clip(np.asarray(z, dtype=float), lo, hi).copy()
    lo, hi = np.array(lo, dtype=float, copy=True), np.array(hi, dtype=float, copy=True)
    tol = 16.0 * np.finfo(float).eps * total
    active = np.arange(z.size)
    for _ in range(maxiter):
        zi, ti = z[active], target[active]
        f = phi(zi) - ti
        slope = dphi(zi)
        done = _resolved(f, zi, slope, tol)
        below = f < 0.0
        lo[active] = np.where(below, zi, lo[active])
        hi[active] = np.where(below, hi[active], zi)
        step = zi - f / slope
        l, h = lo[active], hi[active]
        inside = (step > l) & (step < h)
        new = np.where(inside, step, 0.5 * (l + h))
        z[active] = np.where(done, zi, new)
        # an entry whose bracket has closed to adjacent floats is as exact as double allows
        active = active[~done & (h - l > 2.0 * np.finfo(float).eps * np.maximum(np.abs(h), 1e-300))]
        if active.size == 0:
            break
    return z
