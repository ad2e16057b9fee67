"""Smooth, wall-clustered 1D meshes.

The node density is ``rho(x) ~ 1/(delta_a + x - a) + 1/(delta_b + b - x) + 1/ell``: geometric growth away
from each clustered end (first spacing about ``delta``), uniform spacing far from the walls. The nodes are the
image of a uniform grid under an analytic map, so spacing varies smoothly (``h_{i+1} - h_i = O(h^2)``), which
the fourth-order compact scheme needs. The map is inverted exactly (to 1e-13 of a cell) at anchors about 0.4
apart in its variable; between them the nodes come from an interpolant of the inverse that is C^2 as the
inverse is, checked in each interval's middle and within ~1e-6 of a cell of the exact inverse (1e-5 at
most, else solved node by node). Interior points (where a coefficient is not smooth) are clustered
smoothly, or (``interior_nodes``) carry a node with the mesh graded algebraically toward it, the map then
uniform in pieces between them.
"""

from __future__ import annotations

import math

import numpy as np

from ..defaults import WALL_SPACING, YIELD_SPACING
from ..errors import InputError, check_int, check_real
from . import _ckernels as _c

__all__ = ["clustered_mesh"]

#: Smallest clustering length, as a fraction of the interval, that double precision represents.
_MIN_RELATIVE_SPACING = 1e-12
#: Graded interior points: the grading toward a point stops at this fraction ``f`` of its clustering length
#: (cells there ~ sqrt(f) * delta * the uniform step), and beyond ``_GRADING_POINTS`` nodes at a fraction
#: growing like N**2, so that the smallest cells stop shrinking. Grading all the way (``|x - x_k| ~ t**2``
#: to the point) made cells of 1e-9 of the interval at N = 25600, and at f = 1e-2 held at every N the error
#: of S - S_y rose from ~1e-11 at N = 25600 to ~7e-10 at N = 1e5: the rows there nearly sum to zero (k -> 0
#: at yield, large 1/h), which the elimination resolves with cancellation. With f = 1e-2 the yield point's
#: own error is ~ 0.1**2.2 = 6e-3 times that of the smooth clustering: below 1e-12 of S on the paper's cases.
_GRADING_FLOOR = 1e-2
_GRADING_POINTS = 16000
#: Each anchor (and each node solved rather than interpolated) is the map's inverse to this fraction of its cell
#: in t (or to phi's rounding level).
_INVERSION_TOL = 1e-13
#: Most interior points a mesh clusters at (the compiled builder's limit; the steady solver asks for <= 8).
_MAX_INTERIOR = 64
#: The parameter vector's layout (``MESH_*`` of the compiled kernels), looked up once.
_DA, _DB, _LB, _DI, _EPS, _ROOTS = (_c.MESH_DA, _c.MESH_DB, _c.MESH_LB, _c.MESH_DI, _c.MESH_EPS, _c.MESH_ROOTS)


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
    # (the common case, a Python int, checked inline: check_int builds its message up front)
    n = n if type(n) is int and n >= 5 else check_int("points", n, low=5)
    a, b = float(a), float(b)
    if not b > a:
        raise InputError(f"the interval must have b > a, got [{a}, {b}]")
    if not (type(uniform_fraction) is float and 0.0 < uniform_fraction <= 1.0):   # (a float in range: as is)
        uniform_fraction = check_real("uniform_fraction", uniform_fraction, low=0.0, high=1.0,
                                      high_open=False)
    length = b - a
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(length)):
        raise InputError(f"the interval must be finite, got [{a}, {b}]")
    # a clustering length below 1e-12 of the interval is finer than double precision resolves next to an
    # end at |x| ~ length (and 1/delta overflows for tiny ones): refuse it by name
    smallest = _MIN_RELATIVE_SPACING * length
    da = None if spacing_a is None else _at_least("spacing_a", spacing_a, smallest) / length
    db = None if spacing_b is None else _at_least("spacing_b", spacing_b, smallest) / length
    lb = math.log1p(1.0 / db) if db is not None else 0.0
    di = _at_least("interior_spacing", interior_spacing, smallest) / length
    # an interior point within its clustering length of a clustered end is already refined by that end's
    # clustering; next to an end without one (a symmetry plane, e.g. a chute's yield point 0.05 d off its
    # centre line) it still needs its own
    lo_limit = di if da is not None else 0.0
    hi_limit = 1.0 - di if db is not None else 1.0
    centres = [(xk - a) / length for xk in interior if lo_limit < (xk - a) / length < hi_limit]
    centres = sorted(centres)
    if len(centres) > _MAX_INTERIOR:
        raise InputError(f"interior must hold at most {_MAX_INTERIOR} points inside the interval, got "
                         f"{len(centres)}")
    p = [0.0] * _c.MESH_SIZE   # the MESH_* layout (a list of floats: the C reads it as it is)
    p[_DA] = -1.0 if da is None else da
    p[_DB] = -1.0 if db is None else db
    p[_LB] = lb
    p[_DI] = di
    p[_EPS] = -1.0
    if interior_nodes:
        # density 1/sqrt((|s| + e)(|s| + di)), s = z - zk, e = f di (see _GRADING_FLOOR): ~ 1/sqrt(e di) within e
        # of the point, 1/sqrt(di |s|) out to di (spacing ~ sqrt|s|), 1/|s| beyond (geometric); its integral
        # from 0 is 2 log((sqrt(|s| + e) + sqrt(|s| + di)) / (sqrt(e) + sqrt(di)))
        eps = _GRADING_FLOOR * di * max(1.0, (n / _GRADING_POINTS) ** 2)
        p[_EPS] = eps
        p[_ROOTS] = math.sqrt(eps) + math.sqrt(di)
    # the offset, the uniform part's slope, the pieces' targets and cells, and the nodes: one compiled call
    # (``_c.mesh_build``, which documents those steps); the smooth clustering's density is
    # 1/sqrt(di**2 + (z - zk)**2), its integral asinh((z - zk)/di)
    x = np.empty(n)   # x = a + length z, strictly increasing, checked in the same call
    steps = _c.mesh_build(p, centres, uniform_fraction, interior_nodes, _INVERSION_TOL, a, b, x)
    if steps == -2:   # no clustering anywhere: uniform nodes
        return a + length * np.linspace(0.0, 1.0, n)
    if steps < 0:
        # only when the nodes' own rounding (ulp of |x|) reaches the smallest spacing
        raise InputError(f"the mesh of {n} nodes on [{a:g}, {b:g}] with clustering lengths {spacing_a}, "
                         f"{spacing_b}, {interior_spacing} cannot be represented in double precision: "
                         f"use fewer points or larger clustering lengths")
    return x


def _at_least(name, value, low):
    """``check_real(name, value, low=low, low_open=False)``; a finite float is checked inline (the common
    case, in a third of the time)."""
    if type(value) is float and low <= value < math.inf:
        return value
    return check_real(name, value, low=low, low_open=False)
