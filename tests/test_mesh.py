"""The clustered mesh: its nodes are the map's inverse images of piecewise-uniform targets.

The map phi (``ngflow.numerics.mesh``, compiled) is written again here in NumPy from its documented
density, independently of the C code, and evaluated at the returned nodes, over intervals from 2 d to 1e5 d,
5 to 20000 nodes, ends clustered or not, and interior points smooth or graded (a node exactly on each): the
anchors (every S-th node of a piece, S = MESH_SPAN / its cell in t, in [2, 64], and each piece's ends) must
map to their targets to 1e-12 of the mesh's smallest cell (plus phi's rounding), the nodes between them,
which may come from the interpolant through the anchors, to 1e-5 of their piece's cell.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from ngflow.errors import InputError
from ngflow.numerics import mesh as mesh_module
from ngflow.numerics.mesh import clustered_mesh

EPS = np.finfo(float).eps
#: the anchors' spacing in t (``MESH_SPAN`` of ngflow/numerics/_mesh.h)
MESH_SPAN = 0.42


def reference_map(length, n, spacing_a, spacing_b, uniform_fraction, centres, di, graded):
    """``phi(z)`` on [0, 1], its total and ``phi'``, from the density the docstring gives (NumPy, not the C)."""
    da = None if spacing_a is None else spacing_a / length
    db = None if spacing_b is None else spacing_b / length
    if graded:
        e = mesh_module._GRADING_FLOOR * di * max(1.0, (n / mesh_module._GRADING_POINTS) ** 2)

        def bump(s):
            a = np.abs(s)
            return 2.0 * np.sign(s) * np.log((np.sqrt(a + e) + np.sqrt(a + di)) / (np.sqrt(e) + np.sqrt(di)))

        def density(s):
            return 1.0 / np.sqrt((np.abs(s) + e) * (np.abs(s) + di))
    else:
        def bump(s):
            return np.arcsinh(s / di)

        def density(s):
            return 1.0 / np.sqrt(di * di + s * s)

    def logs_part(z):
        out = np.zeros_like(z)
        if da is not None:
            out += np.log1p(z / da)
        if db is not None:
            out += np.log1p(1.0 / db) - np.log1p((1.0 - z) / db)
        for zk in centres:
            out += bump(z - zk) + bump(zk)
        return out

    logs = float(logs_part(np.array([1.0]))[0])
    slope = uniform_fraction / (1.0 - uniform_fraction) * logs

    def dphi(z):
        out = slope + np.zeros_like(z)
        if da is not None:
            out += 1.0 / (da + z)
        if db is not None:
            out += 1.0 / (db + 1.0 - z)
        for zk in centres:
            out += density(z - zk)
        return out

    return (lambda z: slope * z + logs_part(z)), logs + slope, dphi


CASES = list(itertools.product(
    (2.0, 40.0, 1000.0, 1e5),          # interval length
    (5, 37, 250, 2000, 20000),         # nodes (250: coarse pieces, S down to 3)
    ((0.01, 0.01), (1e-4, 0.3), (None, 0.05)),
    ((), (0.37,), (0.05, 0.5, 0.93)),  # interior points, as fractions of the interval
    (False, True),                     # graded (a node on each point)
))


@pytest.mark.parametrize("length,n,spacing,fractions,graded", CASES)
def test_nodes_are_the_maps_inverse_images(length, n, spacing, fractions, graded):
    check_inverse(10.0, length, n, spacing, fractions, graded)


def test_nodes_where_x_is_near_zero():
    """An interval through x = 0, a graded point where |x| << length (ulp(x) << length ulp(z)): the nodes
    there must still be the inverse to the level, not merely to the ulp of z (a start next to the point used
    to pass the ulp exit at 7x the level)."""
    fractions = (0.173274706220741, 0.3934385445963628, 0.6880968433497113, 0.8596186718614709,
                 0.9750124179451247)
    check_inverse(-50.0, 45.665197195138745, 40000, (None, None), fractions, True, di_len=0.01385991404784598,
                  uniform=0.6043084561733129)


def check_inverse(a, length, n, spacing, fractions, graded, di_len=0.05, uniform=None):
    b = a + length
    points = tuple(a + f * length for f in fractions)
    if uniform is None:
        uniform = 0.5 * min(1.0, math.sqrt(1000.0 / length))
    x = clustered_mesh(a, b, n, spacing[0], spacing[1], uniform_fraction=uniform, interior=points,
                       interior_spacing=di_len, interior_nodes=graded)
    assert x.shape == (n,) and x[0] == a and x[-1] == b
    assert np.all(np.diff(x) > 0.0)
    di = di_len / length
    lo = di if spacing[0] is not None else 0.0
    hi = 1.0 - di if spacing[1] is not None else 1.0
    centres = sorted((p - a) / length for p in points if lo < (p - a) / length < hi)
    phi, total, dphi = reference_map(length, n, spacing[0], spacing[1], uniform, centres, di, graded)
    z = (x - a) / length
    if graded:
        for c in centres:   # a node exactly on every graded point
            assert np.min(np.abs(x - (a + c * length))) <= 4 * EPS * abs(b)
        marks = np.concatenate([[0.0], phi(np.array(centres)), [total]])
        on = np.searchsorted(z, centres)
        edges = np.concatenate([[0], on, [n - 1]])
        target = np.concatenate([np.linspace(marks[j], marks[j + 1], edges[j + 1] - edges[j] + 1)[:-1]
                                 for j in range(len(marks) - 1)] + [[total]])
    else:
        target = np.linspace(0.0, total, n)
        edges = np.array([0, n - 1])
    gap = np.minimum(np.diff(target, prepend=-np.inf)[1:].min(), np.diff(target).min())
    # the anchors: every S-th node of each piece from its start, S from the piece's cell in t, and its end;
    # the cell of each node's piece (at a piece's end, the smaller of the two)
    anchor = np.zeros(n, dtype=bool)
    cell = np.full(n, np.inf)
    for start, end in itertools.pairwise(edges):
        step = (target[end] - target[start]) / (end - start)
        stride = min(max(int(MESH_SPAN / step), 2), 64)
        anchor[start:end:stride] = True
        anchor[end] = True
        cell[start:end + 1] = np.minimum(cell[start:end + 1], step)
    # beyond the rounding of x = a + L z itself (one ulp of x moves phi by phi' ulp(x) / L: 2e-11 next to a
    # 5e-5 wall cluster at x ~ 10)
    err = np.abs(phi(z) - target)
    rounding = 64.0 * EPS * total + 4.0 * EPS * (np.abs(x) / length) * dphi(z)
    assert np.all(err[anchor] <= 1e-12 * gap + rounding[anchor])
    assert np.all(err <= 1e-5 * cell + rounding)


def test_spacing_varies_smoothly_away_from_graded_points():
    x = clustered_mesh(50.0, 100.0, 2000, 0.05, 0.05)
    h = np.diff(x)
    assert np.max(np.abs(np.diff(h)) / h[:-1]) < 0.02
    doubled = clustered_mesh(50.0, 100.0, 4000, 0.05, 0.05)
    h2 = np.diff(doubled)
    # second differences shrink with N (smooth map): ratio of the worst relative growth ~ 1/2
    ratio = np.max(np.abs(np.diff(h2)) / h2[:-1]) / np.max(np.abs(np.diff(h)) / h[:-1])
    assert 0.4 < ratio < 0.6


def test_unrepresentable_mesh_is_refused_by_name():
    with pytest.raises(InputError, match="cannot be represented in double precision"):
        clustered_mesh(1e5, 1e5 + 1.0, 20000, 1e-12, 1e-12)


def test_the_inverse_check_detects_a_loose_inversion(monkeypatch):
    """The check above can fail: nodes inverted to 1e-6 of a cell instead of 1e-13 do not pass it."""
    monkeypatch.setattr(mesh_module, "_INVERSION_TOL", 1e-6)
    with pytest.raises(AssertionError):
        test_nodes_are_the_maps_inverse_images(40.0, 2000, (0.01, 0.01), (0.37,), True)


@pytest.mark.parametrize("n,fractions", [(37, (0.05, 0.5, 0.93)), (2000, (0.37,)), (101, (0.1, 0.2, 0.3, 0.9)),
                                         (12, (0.11, 0.12, 0.5, 0.51, 0.52, 0.97)), (7, (0.3, 0.6))])
def test_graded_pieces_get_their_cells_by_largest_remainder(n, fractions):
    """Each piece between graded points gets floor(share) cells (at least one), the cells left over going to
    the largest remainders (ties to the first piece), where share = its part of phi(1) times n - 1."""
    length, spacing, di_len = 40.0, (0.01, 0.01), 0.05
    points = tuple(f * length for f in fractions)
    x = clustered_mesh(0.0, length, n, *spacing, uniform_fraction=0.5, interior=points, interior_spacing=di_len,
                       interior_nodes=True)
    centres = sorted(points)
    on = [int(np.argmin(np.abs(x - c))) for c in centres]
    got = np.diff([0, *on, n - 1])
    phi, total, _ = reference_map(length, n, *spacing, 0.5, [c / length for c in centres], di_len / length, True)
    marks = [0.0, *phi(np.array(centres) / length), total]
    share = [(hi - lo) / total * (n - 1) for lo, hi in zip(marks[:-1], marks[1:])]
    cells = [max(math.floor(v), 1) for v in share]
    for j in sorted(range(len(cells)), key=lambda j: cells[j] - share[j])[: max(0, n - 1 - sum(cells))]:
        cells[j] += 1
    while sum(cells) > n - 1:
        cells[cells.index(max(cells))] -= 1
    assert got.tolist() == cells


def test_too_few_nodes_for_the_graded_points_is_refused():
    with pytest.raises(ValueError, match="at least one cell"):
        clustered_mesh(0.0, 40.0, 5, 0.01, 0.01, interior=tuple(np.linspace(2.0, 38.0, 8)), interior_nodes=True)
    with pytest.raises(InputError, match="at most 64 points"):
        clustered_mesh(0.0, 40.0, 500, 0.01, 0.01, interior=tuple(np.linspace(2.0, 38.0, 65)))
