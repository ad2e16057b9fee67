"""Initial packings of the DEM cases: flowing grains between walls of glued grains, reproducible from a seed.

The planar cells (2D strips, 3D slabs) and the 2D annulus are built here; the 3D annulus's cylinders are
:mod:`ngflow.dem.cylindrical`'s. :func:`initial_packing` picks the one a case needs.
"""

from __future__ import annotations

import math

import numpy as np

from .cases import FIXED_WALL, FLOW, MOVING_WALL, DemCase, Packing
from .cylindrical import cylindrical_packing

__all__ = ["initial_packing", "annulus_grain_count"]


def initial_packing(case: DemCase) -> Packing:
    """A loose packing between two walls of glued grains, reproducible from ``case.seed``.

    Flowing grains (diameters uniform in ``case.diameter_range``) sit on a square lattice of spacing
    ``1.001 d_max`` with a random offset each that keeps them apart; each wall is one row of touching grains
    drawn from the same distribution (the roughness), centred on a line across the gradient direction.
    The flowing region is ``length`` along the flow and as tall as the lattice needs; the pressure then
    compacts it in the first time units of the run.
    """
    if case.geometry == "annular":
        if case.dimension == 3:
            return cylindrical_packing(case)
        return _annular_packing(case)
    if case.dimension == 3:
        return _slab_packing_3d(case)
    rng = np.random.default_rng(case.seed)
    lo, hi = case.diameter_range
    d_flow = rng.uniform(lo, hi, case.grains)
    L = case.length
    spacing = 1.001 * hi
    per_row = max(1, int(math.floor(L / spacing)))
    rows = int(math.ceil(case.grains / per_row))
    pitch = L / per_row
    i = np.arange(case.grains)
    gap = np.maximum(0.0, spacing - d_flow) / 2.0
    jitter = rng.uniform(-1.0, 1.0, (case.grains, 2)) * gap[:, None]
    flow_c = (i % per_row + 0.5) * pitch + jitter[:, 0]
    wall0 = 0.0
    ws = case.wall_scale
    grad_c = wall0 + 0.5 * ws * hi + 0.5 * spacing + (i // per_row) * spacing + jitter[:, 1]
    wall1 = wall0 + 0.5 * ws * hi + rows * spacing + 0.5 * ws * hi + 0.05

    def wall_row():
        n = max(4, int(round(L / ws)))
        d = ws * rng.uniform(lo, hi, n)
        d *= L / d.sum()                 # touching, filling the periodic length exactly (d rescaled by < ~5 %)
        centres = np.cumsum(d) - 0.5 * d
        return centres, d

    c0, dw0 = wall_row()
    c1, dw1 = wall_row()
    flow = np.concatenate([flow_c, c0, c1])
    grad = np.concatenate([grad_c, np.full(c0.size, wall0), np.full(c1.size, wall1)])
    diameter = np.concatenate([d_flow, dw0, dw1])
    kind = np.concatenate([np.full(case.grains, FLOW), np.full(c0.size, FIXED_WALL),
                           np.full(c1.size, MOVING_WALL)])
    vel_fg = np.zeros((diameter.size, 2))
    vel_fg[:case.grains] = rng.normal(0.0, 0.1, (case.grains, 2))
    vel_fg[kind == MOVING_WALL, 0] = case.wall_speed
    fa, ga = case.flow_axis, case.gradient_axis
    position = np.empty((diameter.size, 2))
    position[:, fa], position[:, ga] = np.mod(flow, L), grad
    velocity = np.empty_like(vel_fg)
    velocity[:, fa], velocity[:, ga] = vel_fg[:, 0], vel_fg[:, 1]
    box = np.empty((2, 2))
    box[fa] = (0.0, L)
    box[ga] = (wall0 - 2.0 * ws * hi, wall1 + 2.0 * ws * hi)   # shrink-wrapped ('m') in LAMMPS: only a starting size
    return Packing(position=position, diameter=diameter, kind=kind, velocity=velocity, box=box,
                   wall_positions=(wall0, wall1))


def _slab_packing_3d(case: DemCase) -> Packing:
    """Spheres between two walls across the gradient direction, periodic along the flow (``length``) and z
    (``width``): flowing spheres on a cubic lattice of spacing ``1.001 d_max`` with random offsets that keep
    them apart; each wall a square grid of glued spheres (pitch about ``wall_scale`` d, diameters drawn from
    the same spread times the pitch: neighbours touch or overlap, so no flowing grain passes between them).
    Positions are ``(x, y, z)``; the flow and gradient axes are those of the 2D case."""
    rng = np.random.default_rng(case.seed)
    lo, hi = case.diameter_range
    d_flow = rng.uniform(lo, hi, case.grains)
    L, W, ws = case.length, case.width, case.wall_scale
    spacing = 1.001 * hi
    nf, nz = max(1, int(math.floor(L / spacing))), max(1, int(math.floor(W / spacing)))
    layers = int(math.ceil(case.grains / (nf * nz)))
    i = np.arange(case.grains)
    gap = np.maximum(0.0, spacing - d_flow) / 2.0
    jitter = rng.uniform(-1.0, 1.0, (case.grains, 3)) * gap[:, None]
    flow_c = (i % nf + 0.5) * (L / nf) + jitter[:, 0]
    z_c = ((i // nf) % nz + 0.5) * (W / nz) + jitter[:, 2]
    wall0 = 0.0
    grad_c = wall0 + 0.5 * ws * hi + 0.5 * spacing + (i // (nf * nz)) * spacing + jitter[:, 1]
    wall1 = wall0 + 0.5 * ws * hi + layers * spacing + 0.5 * ws * hi + 0.05

    def wall_grid():
        mf, mz = max(4, int(round(L / ws))), max(4, int(round(W / ws)))
        pf, pz = L / mf, W / mz
        f, z = np.meshgrid((np.arange(mf) + 0.5) * pf, (np.arange(mz) + 0.5) * pz, indexing="ij")
        d = rng.uniform(lo, hi, f.size) * max(pf, pz)
        return f.ravel(), z.ravel(), d

    f0, z0, dw0 = wall_grid()
    f1, z1, dw1 = wall_grid()
    flow = np.concatenate([flow_c, f0, f1])
    grad = np.concatenate([grad_c, np.full(f0.size, wall0), np.full(f1.size, wall1)])
    zz = np.concatenate([z_c, z0, z1])
    diameter = np.concatenate([d_flow, dw0, dw1])
    kind = np.concatenate([np.full(case.grains, FLOW), np.full(f0.size, FIXED_WALL),
                           np.full(f1.size, MOVING_WALL)])
    fa, ga = case.flow_axis, case.gradient_axis
    position = np.empty((diameter.size, 3))
    position[:, fa], position[:, ga], position[:, 2] = np.mod(flow, L), grad, np.mod(zz, W)
    velocity = np.zeros((diameter.size, 3))
    velocity[:case.grains] = rng.normal(0.0, 0.1, (case.grains, 3))
    velocity[kind == MOVING_WALL] = 0.0
    velocity[kind == MOVING_WALL, fa] = case.wall_speed
    box = np.empty((3, 2))
    box[fa] = (0.0, L)
    box[ga] = (wall0 - 2.0 * ws * hi, wall1 + 2.0 * ws * hi)
    box[2] = (0.0, W)
    return Packing(position=position, diameter=diameter, kind=kind, velocity=velocity, box=box,
                   wall_positions=(wall0, wall1))


def annulus_grain_count(radius: float, packing_fraction: float | None = None, diameter_range=(0.8, 1.2),
                        width: float | None = None) -> int:
    """Flowing grains that fill ``R <= r <= 2R`` at ``packing_fraction`` (a helper for writing case files).

    2D (``width`` None): disks, ``phi 3 pi R^2 / (pi <d^2> / 4)`` with ``<d^2> = (hi^3 - lo^3) / (3 (hi - lo))``,
    ``phi`` 0.80 by default. 3D (``width`` the axial period W): spheres, ``phi 3 pi R^2 W / (pi <d^3> / 6)``
    with ``<d^3> = (hi^4 - lo^4) / (4 (hi - lo))``, ``phi`` 0.60 by default (a sheared dense packing of spheres).
    """
    lo, hi = diameter_range
    if width is None:
        phi = 0.8 if packing_fraction is None else packing_fraction
        mean_d2 = (hi ** 3 - lo ** 3) / (3.0 * (hi - lo)) if hi > lo else lo ** 2
        return int(round(phi * 3.0 * radius ** 2 / (0.25 * mean_d2)))
    phi = 0.6 if packing_fraction is None else packing_fraction
    mean_d3 = (hi ** 4 - lo ** 4) / (4.0 * (hi - lo)) if hi > lo else lo ** 3
    return int(round(phi * 3.0 * radius ** 2 * width / (mean_d3 / 6.0)))


def _ring(rng, lo, hi, surface, side):
    """One ring of touching wall grains whose mean surface (centre radius -/+ grain radius) is at ``surface``:
    ``side = +1`` faces outwards (inner wall), ``-1`` inwards (outer wall). Returns angles, diameters and the
    centre radius; the diameters are rescaled by a few % so that they fill the circle of their centres."""
    mean = 0.5 * (lo + hi)
    n = max(8, int(round(2.0 * math.pi * (surface - 0.5 * side * mean) / mean)))
    d = rng.uniform(lo, hi, n)
    # centre radius rc = s sum(d) / (2 pi) and surface rc + side s mean(d) / 2 = surface: solve for the scale s
    s = surface / (d.sum() / (2.0 * math.pi) + side * 0.5 * d.mean())
    d *= s
    rc = d.sum() / (2.0 * math.pi)
    angle = (np.cumsum(d) - 0.5 * d) / rc
    return angle, d, rc


def _annular_packing(case: DemCase) -> Packing:
    """The annulus: an inner ring of touching grains with its surface at ``R``; the flowing grains on circles of
    spacing ``1.001 d_max`` outwards from it (random offsets that keep them apart); an outer ring sized to
    touch along a circle with its surface at ``2R`` but placed just outside the loose packing (same angles), so
    that the pressure draws it in. Centred on the origin; ``wall_positions`` are the inner ring's centre radius
    and the outer ring's target centre radius."""
    rng = np.random.default_rng(case.seed)
    lo, hi = case.diameter_range
    R = case.radius
    ws = case.wall_scale
    a_in, d_in, rc_in = _ring(rng, ws * lo, ws * hi, R, +1)
    a_out, d_out, rc_out = _ring(rng, ws * lo, ws * hi, 2.0 * R, -1)
    d_flow = rng.uniform(lo, hi, case.grains)
    spacing = 1.001 * hi
    radius_row, angle_row = [], []
    r = rc_in + 0.5 * d_in.max() + 0.5 * spacing + 0.001
    while len(radius_row) < case.grains:
        per_row = int(math.floor(2.0 * math.pi * r / spacing))
        take = min(per_row, case.grains - len(radius_row))
        radius_row += [r] * take
        angle_row += list((np.arange(take) + 0.5) * 2.0 * math.pi / take)
        r += spacing
    r_c, th = np.array(radius_row), np.array(angle_row)
    gap = np.maximum(0.0, spacing - d_flow) / 2.0
    jitter = rng.uniform(-1.0, 1.0, (case.grains, 2)) * gap[:, None]
    r_c = r_c + jitter[:, 0]
    th = th + jitter[:, 1] / r_c          # an arc shift of at most the gap: the neighbours stay apart
    r_out = max(rc_out, r_c.max() + 0.5 * hi + 0.5 * d_out.max() + 0.05)
    radius = np.concatenate([r_c, np.full(d_in.size, rc_in), np.full(d_out.size, r_out)])
    angle = np.concatenate([th, a_in, a_out])
    diameter = np.concatenate([d_flow, d_in, d_out])
    kind = np.concatenate([np.full(case.grains, FLOW), np.full(d_in.size, MOVING_WALL),
                           np.full(d_out.size, FIXED_WALL)])
    position = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    velocity = np.zeros_like(position)
    velocity[:case.grains] = rng.normal(0.0, 0.1, (case.grains, 2))
    half = r_out + 0.5 * d_out.max() + 2.0 * hi
    box = np.array([[-half, half], [-half, half]])
    return Packing(position=position, diameter=diameter, kind=kind, velocity=velocity, box=box,
                   wall_positions=(rc_in, rc_out))
