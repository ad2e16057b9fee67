"""The 3D annulus: a cylindrical Couette cell of spheres, periodic along its axis z (``dimension = 3``,
``geometry = "annular"``).

Geometry (centred on the z axis, ``0 <= z < W`` with ``W = cell.width`` periodic, no gravity)::

    inner cylinder   glued spheres on a staggered grid (n_theta around, n_z layers along z, every other layer
                     turned by half a pitch) whose mean surface, centre radius + grain radius, is at R =
                     cell.radius; turned about z at Omega = V / R (fix move rotate), so its surface moves at V
    outer cylinder   the same kind of grid with its mean surface, centre radius - grain radius, built at 2R but
                     placed just outside the loose packing on the same angles and heights; it does not turn and
                     moves along its radii only, under the inward pressure P (a stress)
    flowing spheres  d uniform in grains.diameter_range, on coaxial rings of spacing 1.001 d_max in r and z,
                     with random offsets that keep them apart

The pressure control is the 2D annulus's (:func:`ngflow.dem.lammps_input._annular_script`) with the wall's
area in place of its length: every outer grain gets the force ``(F_r - 2 pi r_s W P) / n`` along its own
radial direction in the (x, y) plane and none along z, with ``F_r`` the cylinder's total outward radial
contact force and ``r_s`` its mean surface radius; starting at rest, each grain stays on its ray and at its
height, so the cylinder breathes as one body (one degree of freedom, its radius) under ``P`` and never turns.
The time series carry the inner wall's shear stress ``S = -T / (2 pi R^2 W)`` (``T`` the contacts' torque
about z on the inner cylinder) and the outer wall's normal stress ``F_r / (2 pi r_s W)``.

The grid is staggered so that the largest hole between wall spheres is the circumcircle of a triangle of
neighbours, not the diagonal of a square: with the outer cylinder starting further out than 2R (the loose
packing fills about twice the final volume), a square grid stretched along theta would let the smallest
flowing spheres through its holes; :func:`wall_hole_diameter` gives the hole, tested against ``d_min``.

The coarse-graining is :func:`ngflow.dem.polar.coarse_grain_polar` with ``dimension = 3`` (shells of volume
``pi (r_b+1^2 - r_b^2) W``, the spheres' volume fractions in them from
:func:`ngflow.dem.coarse.sphere_slab_weights` in ``r``, the stress tensor in ``(r, theta, z)``,
``P = tr Pi / 3``, ``mu = |Pi_rt| / P``, ``I = gamma_dot d sqrt(rho_s / P)``, torque ``2 pi r^2 W Pi_rt``);
the datasets are the 2D annulus's (:func:`ngflow.dem.polar.write_annular_datasets`): fit them with a 3D
material.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from .cases import FIXED_WALL, FLOW, MOVING_WALL, DemCase, Packing

__all__ = ["cylindrical_packing", "cylinder_wall", "wall_hole_diameter"]


def cylinder_wall(rng, lo: float, hi: float, surface: float, side: int, width: float, scale: float = 1.0):
    """One cylinder of glued spheres whose mean surface (centre radius ``+ side`` grain radius) is at
    ``surface``: ``side = +1`` faces outwards (inner wall), ``-1`` inwards (outer wall).

    A staggered grid: ``n_t`` spheres around (pitch about ``scale``), an even number ``n_z`` of layers over
    the period ``width`` (pitch at most ``scale``) (layer ``k`` turned by ``k mod 2`` half pitches, so the stagger is periodic too),
    diameters uniform in ``[lo, hi]`` times the larger pitch (the slab walls' rule: neighbours touch or
    overlap; wall grains do not interact with each other).

    Returns
    -------
    angle, z, diameter : ndarray, shape (n_t * n_z,)
    centre_radius : float
    pitches : (float, float)
        The theta pitch at the centre radius and the z pitch.
    """
    n_z = max(2, 2 * math.ceil(width / (2.0 * scale)))          # even, and a z pitch of at most scale
    n_t = max(8, int(round(2.0 * math.pi * (surface - 0.5 * side * scale) / scale)))
    u = rng.uniform(lo, hi, n_t * n_z)
    pz = width / n_z
    mean_u = float(u.mean())
    # mean surface rc + side * u_mean * max(2 pi rc / n_t, pz) / 2 = surface, on the branch that holds
    rc = surface / (1.0 + side * math.pi * mean_u / n_t)
    if 2.0 * math.pi * rc / n_t < pz:
        rc = surface - side * 0.5 * mean_u * pz
    pt = 2.0 * math.pi * rc / n_t
    d = u * max(pt, pz)
    k = np.repeat(np.arange(n_z), n_t)
    j = np.tile(np.arange(n_t), n_z)
    angle = (j + 0.5 + 0.5 * (k % 2)) * 2.0 * math.pi / n_t
    z = (k + 0.5) * pz
    return angle, z, d, rc, (pt, pz)


def wall_hole_diameter(centre_radius: float, n_theta: int, pz: float, d_min: float) -> float:
    """Diameter of the largest sphere that fits through the staggered wall grid at ``centre_radius`` (flat
    approximation): the circumcircle of the triangle of neighbours (sides ``p_t`` and twice
    ``sqrt((p_t/2)^2 + p_z^2)``) less the smallest wall sphere, ``2 (R_c - d_min / 2)``."""
    pt = 2.0 * math.pi * centre_radius / n_theta
    a, b = pt, math.hypot(0.5 * pt, pz)
    area = 0.5 * a * pz
    circum = a * b * b / (4.0 * area)
    return 2.0 * circum - d_min


def cylindrical_packing(case: DemCase) -> Packing:
    """The 3D annulus's initial state (module docstring), reproducible from ``case.seed``.

    ``wall_positions`` are the inner cylinder's centre radius and the outer one's target centre radius (its
    mean surface at 2R); positions ``(x, y, z)`` with ``0 <= z < W``.
    """
    rng = np.random.default_rng(case.seed)
    lo, hi = case.diameter_range
    R, W, ws = case.radius, case.width, case.wall_scale
    a_in, z_in, d_in, rc_in, _ = cylinder_wall(rng, ws * lo, ws * hi, R, +1, W, ws)
    a_out, z_out, d_out, rc_out, (pt_out, pz_out) = cylinder_wall(rng, ws * lo, ws * hi, 2.0 * R, -1, W, ws)
    d_flow = rng.uniform(lo, hi, case.grains)
    spacing = 1.001 * hi
    n_layers = max(1, int(math.floor(W / spacing)))
    dz = W / n_layers
    rows_r, rows_t, rows_z = [], [], []
    r = rc_in + 0.5 * d_in.max() + 0.5 * spacing + 0.001
    while len(rows_r) < case.grains:
        # the chord, not the arc, between neighbours on a ring is at least the spacing
        per_ring = int(math.floor(math.pi / math.asin(min(1.0, spacing / (2.0 * r)))))
        for layer in range(n_layers):
            take = min(per_ring, case.grains - len(rows_r))
            rows_r += [r] * take
            rows_t += list((np.arange(take) + 0.5) * 2.0 * math.pi / per_ring)
            rows_z += [(layer + 0.5) * dz] * take
            if len(rows_r) == case.grains:
                break
        r += spacing
    r_c, th, zc = np.array(rows_r), np.array(rows_t), np.array(rows_z)
    gap = np.maximum(0.0, spacing - d_flow) / 2.0
    jitter = rng.uniform(-1.0, 1.0, (case.grains, 3)) * gap[:, None]
    r_c = r_c + jitter[:, 0]
    th = th + jitter[:, 1] / r_c          # an arc shift of at most the gap: the chord stays >= (d_i + d_j) / 2
    zc = zc + jitter[:, 2]
    r_out = max(rc_out, r_c.max() + 0.5 * hi + 0.5 * d_out.max() + 0.05)
    hole = wall_hole_diameter(r_out, int(round(2.0 * math.pi * rc_out / pt_out)), pz_out, float(d_out.min()))
    if hole >= lo:
        raise InputError(f"{case._where('grains.wall_scale')}: the outer cylinder starts at r = {r_out:.4g} d, where "
                         f"its grid has holes of {hole:.3g} d, not smaller than the smallest flowing sphere "
                         f"({lo:g} d; the loose start, spacing 1.001 d_max, puts it that far out): narrow "
                         "grains.diameter_range or change grains.wall_scale (in [0.5, 5])")
    radius = np.concatenate([r_c, np.full(d_in.size, rc_in), np.full(d_out.size, r_out)])
    angle = np.concatenate([th, a_in, a_out])
    z = np.concatenate([zc, z_in, z_out])
    diameter = np.concatenate([d_flow, d_in, d_out])
    kind = np.concatenate([np.full(case.grains, FLOW), np.full(d_in.size, MOVING_WALL),
                           np.full(d_out.size, FIXED_WALL)])
    position = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), np.mod(z, W)])
    velocity = np.zeros_like(position)
    velocity[:case.grains] = rng.normal(0.0, 0.1, (case.grains, 3))
    half = r_out + 0.5 * d_out.max() + 2.0 * hi
    box = np.array([[-half, half], [-half, half], [0.0, W]])
    return Packing(position=position, diameter=diameter, kind=kind, velocity=velocity, box=box,
                   wall_positions=(rc_in, rc_out))
