"""Coarse-graining of the annulus in polar coordinates, and its dataset for the model's ``annular`` case.

The bins are rings ``edges[b] <= r < edges[b + 1]`` between the time-averaged wall surfaces (the inner ring's
centres plus their mean radius, the outer ring's minus theirs). A grain counts in a ring with the fraction of
its disk's area inside it, taken as the strip weight of :func:`ngflow.dem.coarse.disk_strip_weights` in ``r``
(exact to ``O(d / r)``); a ring's area is ``pi (r_b+1^2 - r_b^2)``. Each grain's velocity and per-atom virial
are turned into ``(r, theta)`` at its centre (``c = x / r``, ``s = y / r``)::

    v_r = c v_x + s v_y,   v_theta = c v_y - s v_x
    S_rr = c^2 S_xx + 2 c s S_xy + s^2 S_yy,   S_tt = s^2 S_xx - 2 c s S_xy + c^2 S_yy
    S_rt = c s (S_yy - S_xx) + (c^2 - s^2) S_xy

and the sums of :mod:`ngflow.dem.coarse` follow (kinetic stress from the fluctuations about the ring's mean
velocity, contact stress ``-sum w S / A``; compressive positive)::

    P = (Pi_rr + Pi_tt) / 2,   shear_stress = Pi_rt,   mu = |Pi_rt| / P,   omega = v_theta / r
    shear_rate = -r d omega / dr,   I = |shear_rate| sqrt(m / P),   torque = 2 pi r^2 Pi_rt

(``shear_stress`` is ``-sigma_rt``, positive when the inner wall turns the material anticlockwise, as the
time series' wall shear stress ``S``; in steady state ``r^2 Pi_rt = R^2 S`` across the gap.)

In 3D (``dimension = 3``, the cylindrical cell of :mod:`ngflow.dem.cylindrical`, z periodic over the box's z
extent ``W``) the bins are coaxial shells of volume ``pi (r_b+1^2 - r_b^2) W``, a sphere counts with its
volume fraction :func:`ngflow.dem.coarse.sphere_slab_weights` in ``r`` (exact to ``O(d / r)``), and the z
components join the sums: ``v_z`` in the kinetic stress, ``S_zz`` and (when dumped) ``S_rz = c S_xz + s S_yz``,
``S_tz = c S_yz - s S_xz`` in the contact stress, so the whole tensor is written in ``(r, theta, z)``. Then
``P = tr Pi / 3``, ``mu = |Pi_rt| / P`` (``mu_tau`` the ``(r, theta)`` deviator over ``P``),
``I = |shear_rate| d sqrt(rho_s / P)`` (units ``d = rho_s = 1``: the same expression), the fluctuation
``sqrt(tr Pi^k / rho)`` with all three components, and ``torque = 2 pi r^2 W Pi_rt``, the torque about z on
the cell's length ``W`` (the 2D torque is the ``W = 1`` case). Errors are the
spread of the values of ``blocks`` contiguous blocks of frames over ``sqrt(blocks)``. Wall slip: ``v_theta``
fitted linearly over the rings within ``slip_fit`` of a wall's surface and extrapolated to it; the inner wall's
is its surface speed ``Omega R`` less that, the outer wall's is the material's speed there (the wall does not
turn).
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..errors import InputError
from .coarse import Profiles, at_wall, disk_strip_weights, frame_source, grain_volume, sphere_slab_weights

__all__ = ["coarse_grain_polar", "POLAR_FIELDS", "POLAR_FIELDS_3D", "polar_units", "write_annular_datasets"]

#: Fields of the polar :class:`~ngflow.dem.coarse.Profiles`, each with an ``_error``: name -> unit.
POLAR_FIELDS = {
    "velocity": "d sqrt(P/m)", "radial_velocity": "d sqrt(P/m)", "angular_velocity": "sqrt(P/m)",
    "packing_fraction": "1", "density": "m / d^2", "pressure": "P", "shear_stress": "P", "tau": "P",
    "normal_stress_rr": "P", "normal_stress_tt": "P", "kinetic_pressure": "P", "contact_shear_stress": "P",
    "contact_normal_stress_rr": "P", "contact_normal_stress_tt": "P",
    "mu": "1", "mu_tau": "1", "shear_rate": "sqrt(P/m)", "inertial_number": "1", "fluctuation": "d sqrt(P/m)",
    "torque": "P d^2",
}
#: The 3D fields (spheres; units ``d``, ``rho_s``, ``P`` a stress) that differ from or add to :data:`POLAR_FIELDS`.
POLAR_FIELDS_3D = {
    "velocity": "sqrt(P/rho_s)", "radial_velocity": "sqrt(P/rho_s)", "axial_velocity": "sqrt(P/rho_s)",
    "angular_velocity": "sqrt(P/rho_s) / d", "density": "rho_s", "shear_rate": "sqrt(P/rho_s) / d",
    "fluctuation": "sqrt(P/rho_s)", "torque": "P d^3", "normal_stress_zz": "P", "stress_rz": "P",
    "stress_tz": "P", "contact_normal_stress_zz": "P", "contact_stress_rz": "P", "contact_stress_tz": "P",
}


def polar_units(dimension: int) -> dict:
    """Field -> unit of the polar profiles in ``dimension`` 2 or 3."""
    return dict(POLAR_FIELDS) if dimension == 2 else {**POLAR_FIELDS, **POLAR_FIELDS_3D}


def coarse_grain_polar(frames, *, bin_width: float = 1.0, blocks: int = 5, pressure_unit: float = 1.0,
                       flow_type: int = 1, outer_type: int = 2, inner_type: int = 3,
                       slip_fit: float = 2.5, dimension: int = 2) -> Profiles:
    """Profiles across the gap of an annulus centred on the origin (module docstring).

    Parameters
    ----------
    frames : sequence of Frame, or of dump file paths
        Columns ``type diameter mass x y vx vy sxx syy sxy`` (LAMMPS units); a step seen twice (a chunk
        boundary) counts once; files are read one at a time, twice.
    bin_width : float
        Target ring width [d]: the gap between the mean wall surfaces is cut into a whole number of rings.
    blocks : int
        Contiguous blocks of frames for the errors (>= 2, <= frames).
    pressure_unit : float
        ``cell.wall_pressure`` (velocities / sqrt of it, stresses / it).
    flow_type, outer_type, inner_type : int
        Grain types: flowing grains, the outer (pressure) ring and the inner (turned) ring.
    slip_fit : float
        Wall slips from a straight line through the rings within this distance [d] of each surface.
    dimension : {2, 3}
        Disks in rings, or spheres in coaxial shells over the box's z extent (columns ``z vz szz`` needed,
        ``sxz syz`` used when present; module docstring).

    Returns
    -------
    Profiles
        ``position`` the ring centres' radius ``r`` [d] (not counted from a wall), ``fields`` of
        :func:`polar_units`; scalars ``inner_surface``, ``outer_surface``, ``gap``, ``inner_wall_omega``,
        ``inner_wall_velocity`` (``Omega R``), ``inner_wall_slip``, ``outer_wall_velocity`` (the material's
        ``v_theta`` at the outer surface) and their ``_error``, ``mass_binned``/``mass_total``, ``frames``,
        ``blocks``, ``steps``, ``bin_width``, ``width`` (``W``; 1 in 2D), ``dimension``; ``flow_axis`` is
        ``-1`` (polar).
    """
    each_frame = frame_source(frames)
    if dimension not in (2, 3) or isinstance(dimension, bool):
        raise InputError(f"dimension must be 2 or 3, got {dimension!r}")
    three = dimension == 3
    weights = sphere_slab_weights if three else disk_strip_weights

    sv = math.sqrt(pressure_unit)
    inner_s, outer_s, omegas, steps, box = [], [], [], [], None
    for fr in each_frame():
        box = fr.box if box is None else box
        c = fr.columns
        t = c["type"].astype(int)
        r = np.hypot(c["x"], c["y"])
        rad = 0.5 * c["diameter"]
        if not np.any(t == inner_type) or not np.any(t == outer_type):
            raise InputError(f"frame of step {fr.step}: the annulus needs grains of the inner type {inner_type} "
                             f"and of the outer type {outer_type}")
        steps.append(fr.step)
        inner_s.append(np.mean(r[t == inner_type] + rad[t == inner_type]))
        outer_s.append(np.mean(r[t == outer_type] - rad[t == outer_type]))
        i = t == inner_type
        omegas.append(np.mean((c["x"][i] * c["vy"][i] - c["y"][i] * c["vx"][i]) / r[i] ** 2) / sv)
    n_frames = len(steps)
    if n_frames < blocks or blocks < 2:
        raise InputError(f"average.blocks must be in [2, number of frames = {n_frames}], got {blocks}")
    a, b = float(np.mean(inner_s)), float(np.mean(outer_s))
    if not b > a:
        raise InputError(f"the outer wall surface ({b:g}) is not outside the inner one ({a:g})")
    nb = max(1, int(round((b - a) / bin_width)))
    edges = a + (b - a) * np.arange(nb + 1) / nb
    W = float(box[2, 1] - box[2, 0]) if three else 1.0
    area = math.pi * (edges[1:] ** 2 - edges[:-1] ** 2) * W      # a ring's area, a shell's volume
    centres = 0.5 * (edges[1:] + edges[:-1])

    keys = ("M", "V", "Mt", "Mr", "Ktt", "Krr", "Krt", "Crr", "Ctt", "Crt",
            "Mz", "Kzz", "Krz", "Ktz", "Czz", "Crz", "Ctz")
    sums = {k: np.zeros((n_frames, nb)) for k in keys}
    mass_binned, mass_total = [], []
    for i, fr in enumerate(each_frame()):
        c = fr.columns
        sel = c["type"].astype(int) == flow_type
        x, y = c["x"][sel], c["y"][sel]
        r = np.hypot(x, y)
        co, si = x / r, y / r
        m = c["mass"][sel]
        rad = 0.5 * c["diameter"][sel]
        w = weights(r, rad, edges)
        vx, vy = c["vx"][sel] / sv, c["vy"][sel] / sv
        vr, vt = co * vx + si * vy, co * vy - si * vx
        sxx, syy, sxy = (c[k][sel] / pressure_unit for k in ("sxx", "syy", "sxy"))
        srr = co * co * sxx + 2 * co * si * sxy + si * si * syy
        stt = si * si * sxx - 2 * co * si * sxy + co * co * syy
        srt = co * si * (syy - sxx) + (co * co - si * si) * sxy
        wm = w * m[:, None]
        sums["M"][i] = wm.sum(0)
        sums["V"][i] = (w * grain_volume(rad, 3 if three else 2)[:, None]).sum(0)
        sums["Mt"][i] = wm.T @ vt
        sums["Mr"][i] = wm.T @ vr
        sums["Ktt"][i] = wm.T @ (vt * vt)
        sums["Krr"][i] = wm.T @ (vr * vr)
        sums["Krt"][i] = wm.T @ (vr * vt)
        sums["Crr"][i] = -(w.T @ srr)
        sums["Ctt"][i] = -(w.T @ stt)
        sums["Crt"][i] = -(w.T @ srt)
        if three:
            vz = c["vz"][sel] / sv
            sums["Mz"][i] = wm.T @ vz
            sums["Kzz"][i] = wm.T @ (vz * vz)
            sums["Krz"][i] = wm.T @ (vr * vz)
            sums["Ktz"][i] = wm.T @ (vt * vz)
            sums["Czz"][i] = -(w.T @ (c["szz"][sel] / pressure_unit))
            if "sxz" in c and "syz" in c:
                sxz, syz = c["sxz"][sel] / pressure_unit, c["syz"][sel] / pressure_unit
                sums["Crz"][i] = -(w.T @ (co * sxz + si * syz))
                sums["Ctz"][i] = -(w.T @ (co * syz - si * sxz))
            else:
                sums["Crz"][i] = sums["Ctz"][i] = np.nan
        mass_binned.append(float(wm.sum()))
        mass_total.append(float(m.sum()))

    def derive(tot: dict, n: int) -> dict:
        M = np.where(tot["M"] > 0, tot["M"], np.nan)
        A = n * area
        ut, ur = tot["Mt"] / M, tot["Mr"] / M
        ktt = (tot["Ktt"] - M * ut * ut) / A
        krr = (tot["Krr"] - M * ur * ur) / A
        krt = (tot["Krt"] - M * ur * ut) / A
        prr, ptt = krr + tot["Crr"] / A, ktt + tot["Ctt"] / A
        prt = krt + tot["Crt"] / A          # Pi = -sigma: > 0 under an anticlockwise inner wall
        if three:
            uz = tot["Mz"] / M
            kzz = (tot["Kzz"] - M * uz * uz) / A
            pzz = kzz + tot["Czz"] / A
            p = (prr + ptt + pzz) / 3.0
        else:
            kzz = 0.0
            p = 0.5 * (prr + ptt)
        omega = ut / centres
        rate = -centres * np.gradient(omega, centres) if nb > 1 else np.zeros(nb)
        with np.errstate(invalid="ignore", divide="ignore"):
            extra = {} if not three else {
                "axial_velocity": uz, "normal_stress_zz": pzz,
                "stress_rz": (tot["Krz"] - M * ur * uz) / A + tot["Crz"] / A,
                "stress_tz": (tot["Ktz"] - M * ut * uz) / A + tot["Ctz"] / A,
                "contact_normal_stress_zz": tot["Czz"] / A, "contact_stress_rz": tot["Crz"] / A,
                "contact_stress_tz": tot["Ctz"] / A,
            }
            return {**extra,
                "velocity": ut, "radial_velocity": ur, "angular_velocity": omega,
                "packing_fraction": tot["V"] / A, "density": tot["M"] / A, "pressure": p, "shear_stress": prt,
                "tau": np.sqrt((0.5 * (prr - ptt)) ** 2 + prt ** 2), "normal_stress_rr": prr,
                "normal_stress_tt": ptt, "kinetic_pressure": (krr + ktt + kzz) / dimension,
                "contact_shear_stress": tot["Crt"] / A, "contact_normal_stress_rr": tot["Crr"] / A,
                "contact_normal_stress_tt": tot["Ctt"] / A,
                "mu": np.abs(prt) / p, "mu_tau": np.sqrt((0.5 * (prr - ptt)) ** 2 + prt ** 2) / p,
                "shear_rate": rate, "inertial_number": np.abs(rate) / np.sqrt(np.where(p > 0, p, np.nan)),
                "fluctuation": np.sqrt(np.maximum((krr + ktt + kzz) * A / M, 0.0)),
                "torque": 2.0 * math.pi * centres ** 2 * W * prt,
            }

    total = derive({k: v.sum(0) for k, v in sums.items()}, n_frames)
    parts = np.array_split(np.arange(n_frames), blocks)
    block_values = [derive({k: v[idx].sum(0) for k, v in sums.items()}, idx.size) for idx in parts]
    errors = {k: np.std([bv[k] for bv in block_values], axis=0, ddof=1) / math.sqrt(blocks) for k in total}

    def wall_value(wall: float, values) -> float:
        return at_wall(centres, values, wall, slip_fit)

    omega_w = float(np.mean(omegas))
    v_in = omega_w * a
    block_omega = [float(np.mean(np.asarray(omegas)[idx])) for idx in parts]
    in_slip = [bo * a - wall_value(a, bv["velocity"]) for bo, bv in zip(block_omega, block_values)]
    out_v = [wall_value(b, bv["velocity"]) for bv in block_values]

    def se(values) -> float:
        return float(np.std(values, ddof=1) / math.sqrt(blocks))

    scalars = {
        "inner_surface": a, "outer_surface": b, "gap": b - a, "inner_wall_omega": omega_w,
        "inner_wall_velocity": v_in,
        "inner_wall_slip": v_in - wall_value(a, total["velocity"]), "inner_wall_slip_error": se(in_slip),
        "outer_wall_velocity": wall_value(b, total["velocity"]), "outer_wall_velocity_error": se(out_v),
        "outer_surface_error": se([np.mean(np.asarray(outer_s)[idx]) for idx in parts]),
        "mass_binned": float(np.mean(mass_binned)), "mass_total": float(np.mean(mass_total)),
        "frames": n_frames, "blocks": blocks, "steps": [int(steps[0]), int(steps[-1])],
        "bin_width": (b - a) / nb, "width": W, "dimension": dimension,
    }
    return Profiles(position=centres, edges=edges, fields=total, errors=errors, scalars=scalars, flow_axis=-1)


def write_annular_datasets(profiles: Profiles, case, folder, provenance: dict, *,
                           exclude_walls: float = 2.0) -> list:
    """Write the annulus's datasets into ``folder``: ``profile.csv/.toml`` for the model's ``annular`` case and
    ``profiles.csv`` (every field of :func:`polar_units` with its error); return the TOML paths. The 3D
    annulus writes the same (its ``profiles.csv`` with the z components and 3D units; fit with a 3D material).

    ``profile``: ``geometry.radius`` is the measured inner surface ``R``, positions are ``r`` (the model
    coordinate), only rings with ``r <= 2R`` (the model's interval; the outer ring settles where the pressure
    puts it, within a grain or so of ``2R``); the velocity ``v_theta`` with its block error; the measured
    ``mu = |Pi_rt| / P`` and ``P`` (rings within ``exclude_walls`` of a wall left out of the stress field);
    ``boundary_velocity`` the material's speed at the inner wall (``Omega R`` less the slip) and
    ``fixed_wall_velocity`` the material's at the outer wall, each with its error. A case at wall speed 0 (a
    static packing) writes ``profiles.csv`` only.
    """
    from ..io.spec import write_dataset
    from ..io.tables import write_csv

    folder = os.fspath(folder)
    f, e, s = profiles.fields, profiles.errors, profiles.scalars
    r = profiles.position
    R = s["inner_surface"]
    prov = dict(provenance)
    prov["wall_slip"] = {"inner": s["inner_wall_slip"], "inner_error": s["inner_wall_slip_error"],
                         "outer_velocity": s["outer_wall_velocity"],
                         "outer_velocity_error": s["outer_wall_velocity_error"]}
    prov["outer_surface"] = s["outer_surface"]
    written = []
    ok = np.isfinite(f["velocity"]) & np.isfinite(e["velocity"]) & (e["velocity"] > 0) & (r <= 2.0 * R)
    if case.wall_speed > 0 and ok.sum() >= 2:
        cols = {"r": r[ok], "v": f["velocity"][ok], "dv": e["velocity"][ok], "mu": f["mu"][ok],
                "P": f["pressure"][ok], "phi": f["packing_fraction"][ok]}
        bv = s["inner_wall_velocity"] - s["inner_wall_slip"]
        bv = float(bv) if np.isfinite(bv) and bv > 0 else "wall"
        velocity = {"unit": "model", "boundary_velocity": bv}
        if bv != "wall" and np.isfinite(s["inner_wall_slip_error"]) and s["inner_wall_slip_error"] > 0:
            velocity["boundary_velocity_error"] = float(s["inner_wall_slip_error"])
        ov, oe = s["outer_wall_velocity"], s["outer_wall_velocity_error"]
        if np.isfinite(ov):
            velocity["fixed_wall_velocity"] = max(0.0, float(ov))
            if ov > 0 and np.isfinite(oe) and oe > 0:
                velocity["fixed_wall_velocity_error"] = float(oe)
        desc = {"name": f"{case.name}-profile",
                "geometry": {"type": "annular", "radius": R, "wall_speed": case.wall_speed},
                "columns": {"position": "r", "velocity": "v", "velocity_error": "dv", "mu": "mu",
                            "pressure": "P", "packing_fraction": "phi"},
                "velocity": velocity,
                "stress": {"source": "measured", "exclude_walls": float(exclude_walls)}}
        written.append(write_dataset(cols, os.path.join(folder, "profile.toml"), provenance=prov,
                                     description=desc)[1])
    cols = {"r": r}
    units = polar_units(int(s.get("dimension", 2)))
    for k in units:
        cols[k] = f[k]
        cols[k + "_error"] = e[k]
    write_csv(os.path.join(folder, "profiles.csv"), cols,
              [f"# {case.name}: coarse-grained annulus profiles (ngflow.dem.polar); r from the axis [d]",
               "# units: " + ", ".join(f"{k} [{u}]" for k, u in units.items())])
    return written
