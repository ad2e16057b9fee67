"""Coarse-graining of dumped grains into profiles across the flow, with block errors, and their datasets.

Each grain is spread over the bins (strips across the gradient direction, spanning the periodic length)
in proportion to the area of its disk inside each one: a disk of radius ``r`` centred at ``c`` has
``A(h) = r^2 acos(-h/r) + h sqrt(r^2 - h^2)`` of its area below ``c + h``, so the weight of bin
``[a, b]`` is ``(A(b - c) - A(a - c)) / (pi r^2)``. With these weights ``w_ib`` and bin area
``A_b = L * width``, summed over the frames of a block::

    rho_b   = sum w m / A_b                    phi_b = sum w pi r^2 / A_b
    u_b     = sum w m v / sum w m              (mass-weighted mean velocity)
    Pi^k_b  = (sum w m v v - M_b u_b u_b) / A_b       kinetic stress (fluctuations about u_b)
    Pi^c_b  = -sum w S_i / A_b                 contact stress (S_i: compute stress/atom virial, stress*area)
    P = tr(Pi) / 2,  tau = sqrt(((Pi_ff - Pi_gg)/2)^2 + Pi_fg^2),  mu = tau / P
    shear_stress = -Pi_fg  (the traction along +f on a plane across g from the side of larger g: the
                            moving wall's shear stress on the material, same sign as the time series')
    gamma_dot = d u_f / d g,  I = |gamma_dot| sqrt(m / P),  dv = sqrt(tr(Pi^k) A_b / M_b)

(``f`` the flow and ``g`` the gradient direction; compressive stresses positive; 2D, so ``P`` is a force
per length and ``I`` uses the mass ``m = 1`` of a disk of the mean diameter, as ngflow's 2D materials.)
Only flowing grains are binned: the per-atom virial of a grain--wall contact is shared half with the wall
grain, so the bins touching a wall under-count the contact stress (leave them out of a fit with
``stress.exclude_walls``).

Every field is computed for each of ``blocks`` contiguous groups of frames; the value given is the one of
all frames together and its error the spread of the block values over ``sqrt(blocks)``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

__all__ = ["Frame", "read_dump", "at_wall", "disk_strip_weights", "coarse_grain", "Profiles", "write_slab_datasets",
           "PROFILE_FIELDS"]

#: Fields of a :class:`Profiles`, each with an ``_error``: name -> unit.
PROFILE_FIELDS = {
    "velocity": "d sqrt(P/m)", "gradient_velocity": "d sqrt(P/m)", "packing_fraction": "1",
    "density": "m / d^2", "pressure": "P", "shear_stress": "P", "tau": "P", "normal_stress_flow": "P",
    "normal_stress_gradient": "P", "kinetic_pressure": "P", "mu": "1", "mu_xy": "1",
    "shear_rate": "sqrt(P/m)", "inertial_number": "1", "fluctuation": "d sqrt(P/m)",
    "normal_stress_vorticity": "P",
}


@dataclass(frozen=True)
class Frame:
    """One dumped frame.

    Attributes
    ----------
    step : int
    box : ndarray, shape (2, 2)
        ``[[xlo, xhi], [ylo, yhi]]``.
    columns : dict of str -> ndarray
        The dump's columns (``c_st[1]`` etc. renamed ``sxx``, ``syy``, ``sxy``).
    """

    step: int
    box: np.ndarray
    columns: dict


_RENAME = {"c_st[1]": "sxx", "c_st[2]": "syy", "c_st[3]": "szz", "c_st[4]": "sxy", "c_st[5]": "sxz",
           "c_st[6]": "syz"}


def read_dump(path) -> list:
    """Frames of a LAMMPS ``dump custom`` text file (any columns), in file order.

    Raises :class:`InputError` naming the file for a truncated or malformed frame.
    """
    path = os.fspath(path)
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    frames = []
    for part in text.split("ITEM: TIMESTEP")[1:]:
        lines = part.strip("\n").split("\n")
        try:
            step = int(lines[0])
            n = int(lines[2])
            box = np.array([[float(v) for v in lines[i].split()[:2]] for i in (4, 5, 6)])
            header = lines[7].split()
            if header[:2] != ["ITEM:", "ATOMS"]:
                raise ValueError("no ITEM: ATOMS line")
            names = [_RENAME.get(h, h) for h in header[2:]]
            body = lines[8:8 + n]
            if len(body) != n:
                raise ValueError(f"{len(body)} atom lines of {n}")
            data = np.array(" ".join(body).split(), dtype=float).reshape(n, len(names))
        except (ValueError, IndexError) as exc:
            raise InputError(f"{path}: malformed dump frame {len(frames)} ({exc})") from None
        frames.append(Frame(step=step, box=box, columns={k: data[:, i] for i, k in enumerate(names)}))
    return frames


def frame_source(frames):
    """A function yielding every distinct step of ``frames`` once, in order, each time it is called (the
    coarse-graining reads them twice); ``frames`` are :class:`Frame` objects or dump file paths (not a mix),
    the files read one at a time, so that little is held in memory."""
    sources = list(frames)
    if sources and not all(isinstance(f, Frame) for f in sources):
        if not all(isinstance(f, (str, os.PathLike)) for f in sources):
            raise InputError("frames must be Frame objects or dump file paths, not a mix")

    def each_frame():
        seen = set()
        for src in sources:
            for fr in ([src] if isinstance(src, Frame) else read_dump(src)):
                if fr.step not in seen:
                    seen.add(fr.step)
                    yield fr

    return each_frame


def at_wall(centres, values, wall: float, width: float) -> float:
    """A binned profile continued to a wall: the straight line through the finite bins whose centres lie
    within ``width`` of it (at least the two nearest), evaluated at the wall; NaN with fewer than two."""
    centres = np.asarray(centres, dtype=float)
    near = np.abs(centres - wall) <= width
    if near.sum() < 2:
        near = np.argsort(np.abs(centres - wall))[:2]
    x, y = centres[near], np.asarray(values, dtype=float)[near]
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return float("nan")
    slope, intercept = np.polyfit(x[ok], y[ok], 1)
    return float(slope * wall + intercept)


def sphere_slab_weights(centre, radius, edges) -> np.ndarray:
    """Fraction of each sphere's volume inside each slab ``edges[b] <= g < edges[b + 1]`` (3D analogue of
    :func:`disk_strip_weights`): the volume below ``c + h`` is ``pi (r^2 (h + r) - (h^3 + r^3) / 3)``.

    Returns
    -------
    ndarray, shape (n, nb)
    """
    c = np.asarray(centre, dtype=float)[:, None]
    r = np.asarray(radius, dtype=float)[:, None]
    h = np.clip(np.asarray(edges, dtype=float)[None, :] - c, -r, r)
    below = math.pi * (r ** 2 * (h + r) - (h ** 3 + r ** 3) / 3.0)
    return np.diff(below, axis=1) / (4.0 / 3.0 * math.pi * r ** 3)


def grain_volume(radius, dimension: int):
    """A grain's area (disk, 2D) or volume (sphere, 3D) from its radius."""
    return math.pi * radius ** 2 if dimension == 2 else 4.0 / 3.0 * math.pi * radius ** 3


def disk_strip_weights(centre, radius, edges) -> np.ndarray:
    """Fraction of each disk's area inside each strip ``edges[b] <= g < edges[b + 1]``.

    Parameters
    ----------
    centre, radius : array, shape (n,)
        Gradient coordinate of the centres and radii.
    edges : array, shape (nb + 1,)
        Increasing strip edges.

    Returns
    -------
    ndarray, shape (n, nb)
        Weights in [0, 1]; a row sums to 1 when its disk lies inside ``[edges[0], edges[-1]]``.
    """
    c = np.asarray(centre, dtype=float)[:, None]
    r = np.asarray(radius, dtype=float)[:, None]
    h = np.clip(np.asarray(edges, dtype=float)[None, :] - c, -r, r)
    below = r ** 2 * np.arccos(np.clip(-h / r, -1.0, 1.0)) + h * np.sqrt(np.maximum(r ** 2 - h ** 2, 0.0))
    return np.diff(below, axis=1) / (math.pi * r ** 2)


@dataclass(frozen=True)
class Profiles:
    """Coarse-grained profiles across the flow (units :data:`PROFILE_FIELDS`; positions in d).

    Attributes
    ----------
    position : ndarray, shape (nb,)
        Bin centres, gradient coordinate from the fixed wall's surface.
    edges : ndarray, shape (nb + 1,)
    fields, errors : dict of str -> ndarray, shape (nb,)
        Each field of :data:`PROFILE_FIELDS` and its standard error from the block values.
    scalars : dict
        ``gap`` (wall surface to wall surface), ``fixed_wall_slip``, ``moving_wall_slip`` (the wall's speed
        along the flow minus the material's, extrapolated to the wall surface) and their ``_error``,
        ``moving_wall_velocity``, ``mass_binned`` / ``mass_total`` (per frame, flowing grains),
        ``frames``, ``blocks``, ``steps`` (first, last).
    flow_axis : int
    """

    position: np.ndarray
    edges: np.ndarray
    fields: dict
    errors: dict
    scalars: dict = field(default_factory=dict)
    flow_axis: int = 0

    def columns(self) -> dict:
        """Position, every field and its error, as CSV columns."""
        out = {"g": self.position}
        for k in PROFILE_FIELDS:
            if k not in self.fields:        # normal_stress_vorticity: 3D only
                continue
            out[k] = self.fields[k]
            out[k + "_error"] = self.errors[k]
        return out


def coarse_grain(frames, flow_axis: int, *, bin_width: float = 1.0, blocks: int = 5, pressure_unit: float = 1.0,
                 flow_type: int = 1, fixed_type: int = 2, moving_type: int = 3, slip_fit: float = 2.5,
                 dimension: int = 2) -> Profiles:
    """Profiles across the flow from dumped frames (module docstring).

    Parameters
    ----------
    frames : sequence of Frame, or of dump file paths
        With columns ``type diameter mass x y vx vy sxx syy sxy`` (LAMMPS units); frames of the same step
        (a chunk boundary) are counted once. Files are read one at a time, twice (wall positions, then sums),
        so the dumps of a long run need not fit in memory together.
    flow_axis : {0, 1}
        The periodic flow direction (0 = x); the other is the gradient direction.
    bin_width : float
        Target bin width [d]; the gap between the time-averaged wall surfaces is cut into a whole number of
        bins.
    blocks : int
        Contiguous blocks of frames for the standard errors (>= 2, <= frames).
    pressure_unit : float
        The LAMMPS force per length of ``P`` (``cell.wall_pressure``): velocities are divided by its square
        root and stresses by it.
    flow_type, fixed_type, moving_type : int
        Grain types of the flowing grains and of the two walls (a wall type absent from the frames is taken
        as a flat wall at the box edge, for synthetic data).
    slip_fit : float
        Wall slip: the velocity is fitted linearly over the bins within this distance [d] of each wall surface
        and extrapolated to it.
    dimension : {2, 3}
        Disks (area weights, bins of area ``L width``, ``P = tr / 2``) or spheres (volume weights of
        :func:`sphere_slab_weights`, bins of volume ``L W width`` with ``W`` the box's z extent, the z
        components ``vz``, ``szz`` in the kinetic and contact stress, ``P = tr / 3``; the shear plane is
        still flow--gradient).

    Returns
    -------
    Profiles
    """
    each_frame = frame_source(frames)

    fa = check_axis(flow_axis)
    ga = 1 - fa
    if dimension not in (2, 3) or isinstance(dimension, bool):
        raise InputError(f"dimension must be 2 or 3, got {dimension!r}")
    weights = disk_strip_weights if dimension == 2 else sphere_slab_weights
    fk, gk = "xy"[fa], "xy"[ga]
    sv = math.sqrt(pressure_unit)

    # wall surfaces (gradient coordinate), time-averaged
    lo_s, hi_s, vwall, steps, box = [], [], [], [], None
    for fr in each_frame():
        steps.append(fr.step)
        box = fr.box if box is None else box
        c = fr.columns
        t = c["type"].astype(int)
        r = 0.5 * c["diameter"]
        lo_s.append(np.mean(c[gk][t == fixed_type] + r[t == fixed_type]) if np.any(t == fixed_type)
                    else fr.box[ga, 0])
        hi_s.append(np.mean(c[gk][t == moving_type] - r[t == moving_type]) if np.any(t == moving_type)
                    else fr.box[ga, 1])
        vwall.append(np.mean(c["v" + fk][t == moving_type]) / sv if np.any(t == moving_type) else 0.0)
    n_frames = len(steps)
    if n_frames < blocks or blocks < 2:
        raise InputError(f"average.blocks must be in [2, number of frames = {n_frames}], got {blocks}")
    lo, hi = float(np.mean(lo_s)), float(np.mean(hi_s))
    L = float(box[fa, 1] - box[fa, 0])
    nb = max(1, int(round((hi - lo) / bin_width)))
    edges = lo + (hi - lo) * np.arange(nb + 1) / nb
    width = (hi - lo) / nb
    W = float(box[2, 1] - box[2, 0]) if dimension == 3 else 1.0
    area = L * W * width          # a bin's area (2D) or volume (3D)

    # per-frame sums in each bin
    keys = ("M", "V", "Mf", "Mg", "Kff", "Kgg", "Kfg", "Cff", "Cgg", "Cfg", "Mz", "Kzz", "Czz")
    sums = {k: np.zeros((n_frames, nb)) for k in keys}
    mass_binned, mass_total = [], []
    for i, fr in enumerate(each_frame()):
        c = fr.columns
        sel = c["type"].astype(int) == flow_type
        m = c["mass"][sel]
        r = 0.5 * c["diameter"][sel]
        w = weights(c[gk][sel], r, edges)
        vf, vg = c["v" + fk][sel] / sv, c["v" + gk][sel] / sv
        s = {"xx": c["sxx"][sel], "yy": c["syy"][sel], "xy": c["sxy"][sel]}
        sff, sgg = (s["xx"], s["yy"]) if fa == 0 else (s["yy"], s["xx"])
        wm = w * m[:, None]
        sums["M"][i] = wm.sum(0)
        sums["V"][i] = (w * grain_volume(r, dimension)[:, None]).sum(0)
        sums["Mf"][i] = wm.T @ vf
        sums["Mg"][i] = wm.T @ vg
        sums["Kff"][i] = wm.T @ (vf * vf)
        sums["Kgg"][i] = wm.T @ (vg * vg)
        sums["Kfg"][i] = wm.T @ (vf * vg)
        sums["Cff"][i] = -(w.T @ sff) / pressure_unit
        sums["Cgg"][i] = -(w.T @ sgg) / pressure_unit
        sums["Cfg"][i] = -(w.T @ s["xy"]) / pressure_unit
        if dimension == 3:
            vz = c["vz"][sel] / sv
            sums["Mz"][i] = wm.T @ vz
            sums["Kzz"][i] = wm.T @ (vz * vz)
            sums["Czz"][i] = -(w.T @ c["szz"][sel]) / pressure_unit
        mass_binned.append(float(wm.sum()))
        mass_total.append(float(m.sum()))

    centres = 0.5 * (edges[1:] + edges[:-1])

    def derive(tot: dict, n: int) -> dict:
        M = np.where(tot["M"] > 0, tot["M"], np.nan)
        u_f, u_g = tot["Mf"] / M, tot["Mg"] / M
        kff = (tot["Kff"] - M * u_f * u_f) / (n * area)
        kgg = (tot["Kgg"] - M * u_g * u_g) / (n * area)
        kfg = (tot["Kfg"] - M * u_f * u_g) / (n * area)
        pff = kff + tot["Cff"] / (n * area)
        pgg = kgg + tot["Cgg"] / (n * area)
        pfg = kfg + tot["Cfg"] / (n * area)
        if dimension == 3:
            u_z = tot["Mz"] / M
            kzz = (tot["Kzz"] - M * u_z * u_z) / (n * area)
            pzz = kzz + tot["Czz"] / (n * area)
            p = (pff + pgg + pzz) / 3.0
        else:
            kzz = pzz = 0.0
            p = 0.5 * (pff + pgg)
        tau = np.sqrt((0.5 * (pff - pgg)) ** 2 + pfg ** 2)
        rate = np.gradient(u_f, centres) if nb > 1 else np.zeros(nb)
        with np.errstate(invalid="ignore", divide="ignore"):
            out = {
                "velocity": u_f, "gradient_velocity": u_g, "packing_fraction": tot["V"] / (n * area),
                "density": tot["M"] / (n * area), "pressure": p, "shear_stress": -pfg, "tau": tau,
                "normal_stress_flow": pff, "normal_stress_gradient": pgg,
                "kinetic_pressure": (kff + kgg + kzz) / dimension,
                "mu": tau / p, "mu_xy": np.abs(pfg) / p, "shear_rate": rate,
                "inertial_number": np.abs(rate) * np.sqrt(1.0 / np.where(p > 0, p, np.nan)),
                "fluctuation": np.sqrt(np.maximum((kff + kgg + kzz) * n * area / M, 0.0)),
            }
        if dimension == 3:
            out["normal_stress_vorticity"] = pzz
        return out

    total = derive({k: v.sum(0) for k, v in sums.items()}, n_frames)
    parts = np.array_split(np.arange(n_frames), blocks)
    block_values = [derive({k: v[idx].sum(0) for k, v in sums.items()}, idx.size) for idx in parts]
    errors = {k: np.std([b[k] for b in block_values], axis=0, ddof=1) / math.sqrt(blocks) for k in total}

    def slip_at(wall: float, velocity: float, values) -> float:
        return velocity - at_wall(centres, values, wall, slip_fit)

    vw = float(np.mean(vwall))
    fixed_slip = [slip_at(lo, 0.0, b["velocity"]) for b in block_values]
    moving_slip = [slip_at(hi, vw, b["velocity"]) for b in block_values]
    scalars = {
        "gap": hi - lo, "fixed_wall_surface": lo, "moving_wall_surface": hi, "moving_wall_velocity": vw,
        "fixed_wall_slip": slip_at(lo, 0.0, total["velocity"]),
        "fixed_wall_slip_error": float(np.std(fixed_slip, ddof=1) / math.sqrt(blocks)),
        "moving_wall_slip": slip_at(hi, vw, total["velocity"]),
        "moving_wall_slip_error": float(np.std(moving_slip, ddof=1) / math.sqrt(blocks)),
        "mass_binned": float(np.mean(mass_binned)), "mass_total": float(np.mean(mass_total)),
        "frames": n_frames, "blocks": blocks, "steps": [int(steps[0]), int(steps[-1])],
        "length": L, "bin_width": width, "width": W, "dimension": dimension,
    }
    return Profiles(position=centres - lo, edges=edges - lo, fields=total, errors=errors, scalars=scalars,
                    flow_axis=fa)


def check_axis(axis) -> int:
    if axis not in (0, 1) or isinstance(axis, bool):
        raise InputError(f"flow_axis must be 0 (x) or 1 (y), got {axis!r}")
    return int(axis)


# ---------------------------------------------------------------------------------------------------------
# datasets
# ---------------------------------------------------------------------------------------------------------
def _measured_wall(key: str, value, error) -> dict:
    """``velocity.<key>`` (and its ``_error``) for a measured wall velocity: a slip the format takes as >= 0
    (a small negative one, noise, is written as 0 without an error); nothing for a non-finite value."""
    if isinstance(value, str) or not np.isfinite(value):
        return {}
    out = {} if key == "boundary_velocity" else {key: max(0.0, float(value))}
    if value > 0 and np.isfinite(error) and error > 0:
        out[f"{key}_error"] = float(error)
    return out


def write_slab_datasets(profiles: Profiles, case, folder, provenance: dict, *, exclude_walls: float = 2.0) -> list:
    """Write the datasets of a planar or chute case's profiles into ``folder`` (which must exist); return the
    TOML paths (:func:`ngflow.dem.pipeline.write_profile_datasets` picks this or the annulus's writer).

    ``profile`` (every case): the model's geometry (``planar`` for both planar cases, with ``weight``
    ``= rho g d / P``, ``rho`` the binned mass over the cell's area; ``chute``), positions in the model coordinate (depth
    below the moving wall surface; from the centre line), the velocity and its error, the measured ``mu``,
    ``P`` (stress source ``measured``, bins within ``exclude_walls`` of a wall left out of the stress field)
    and ``phi``; the planar boundary velocity is the material's at the moving wall (the wall speed less the
    measured slip) and ``fixed_wall_velocity`` the material's at the fixed wall (the chute: the mean at its two
    walls), each with its block error as ``_error`` (so the fit treats them as measured, with a prior).
    ``mu_I`` (``planar_shear`` only): the bins further than ``exclude_walls`` from both walls
    as (I, mu) pairs for the local law. ``profiles.csv``: every field with its error. A planar case at wall
    speed 0 (a static packing) writes ``profiles.csv`` only.

    Parameters
    ----------
    profiles : Profiles
    case : DemCase
    folder : str
    provenance : dict
        The ``[provenance]`` table (LAMMPS version, case, seeds, averaging window, ...).
    exclude_walls : float
        Distance [d] from a wall within which bins are left out of the stress field and of ``mu_I``.
    """
    from ..io.spec import write_dataset
    from ..io.tables import write_csv

    folder = os.fspath(folder)
    f, e, s = profiles.fields, profiles.errors, profiles.scalars
    x = profiles.position
    gap = s["gap"]
    # the column's weight per area (per volume in 3D): every grain in the bins
    rho = s["mass_binned"] / (s["length"] * s.get("width", 1.0) * gap)
    prov = dict(provenance)
    prov["wall_slip"] = {"fixed": s["fixed_wall_slip"], "fixed_error": s["fixed_wall_slip_error"],
                         "moving": s["moving_wall_slip"], "moving_error": s["moving_wall_slip_error"]}
    # a bin some block left empty has no error: left out (the format allows empty cells only in the stress)
    ok = np.isfinite(f["velocity"]) & np.isfinite(e["velocity"]) & (e["velocity"] > 0)
    written = []
    if case.geometry in ("planar_shear", "planar_gravity"):
        depth = gap - x
        order = np.argsort(depth[ok])
        cols = {"x": depth[ok][order], "v": f["velocity"][ok][order], "dv": e["velocity"][ok][order],
                "mu": f["mu"][ok][order], "P": f["pressure"][ok][order],
                "phi": f["packing_fraction"][ok][order]}
        bv = s["moving_wall_velocity"] - s["moving_wall_slip"]
        bv = float(bv) if np.isfinite(bv) and bv > 0 else "wall"    # the format takes a speed > 0 or "wall"
        velocity = {"unit": "model", "boundary_velocity": bv,
                    **_measured_wall("boundary_velocity", bv, s["moving_wall_slip_error"]),
                    **_measured_wall("fixed_wall_velocity", -s["fixed_wall_slip"], s["fixed_wall_slip_error"])}
        desc = {"name": f"{case.name}-profile", "geometry": {"type": "planar", "height": gap,
                                                             "weight": rho * case.gravity,
                                                             "wall_speed": case.wall_speed},
                "columns": {"position": "x", "velocity": "v", "velocity_error": "dv", "mu": "mu",
                            "pressure": "P", "packing_fraction": "phi"},
                "velocity": velocity,
                "stress": {"source": "measured", "exclude_walls": float(exclude_walls)}}
    else:
        raw = x - 0.5 * gap
        # exactly antisymmetric about the centre line (the bins are symmetric but their centres only to rounding):
        # a fit folds a chute's measured stress to |x|, where positions 1e-15 apart would be distinct samples
        centre = 0.5 * (raw - raw[::-1])
        cols = {"x": centre[ok], "v": -f["velocity"][ok], "dv": e["velocity"][ok], "mu": f["mu"][ok],
                "P": f["pressure"][ok], "phi": f["packing_fraction"][ok]}
        desc = {"name": f"{case.name}-profile", "geometry": {"type": "chute", "width": gap,
                                                             "weight": rho * case.gravity},
                "columns": {"position": "x", "velocity": "v", "velocity_error": "dv", "mu": "mu",
                            "pressure": "P", "packing_fraction": "phi"},
                # the material's downward speed at the walls (both held along the flow): their mean slip
                "velocity": {"unit": "model", **_measured_wall(
                    "fixed_wall_velocity", 0.5 * (s["fixed_wall_slip"] + s["moving_wall_slip"]),
                    0.5 * math.hypot(s["fixed_wall_slip_error"], s["moving_wall_slip_error"]))},
                "stress": {"source": "measured", "exclude_walls": float(exclude_walls)}}
    # a static cell (planar at wall speed 0) has no profile to fit: the model's planar case needs a speed
    if case.geometry == "chute" or case.wall_speed > 0:
        written.append(write_dataset(cols, os.path.join(folder, "profile.toml"), provenance=prov,
                                     description=desc)[1])
    if case.geometry == "planar_shear":
        inner = ok & (x > exclude_walls) & (x < gap - exclude_walls) & np.isfinite(f["mu"]) \
            & (f["inertial_number"] > 0) & np.isfinite(e["mu"])
        if inner.any():
            cols = {"I": f["inertial_number"][inner], "mu": f["mu"][inner],
                    "mu_error": np.maximum(e["mu"][inner], 1e-12)}
            desc = {"name": f"{case.name}-mu_I", "kind": "mu_I",
                    "columns": {"inertial_number": "I", "mu": "mu", "mu_error": "mu_error"}}
            written.append(write_dataset(cols, os.path.join(folder, "mu_I.toml"), provenance=prov,
                                         description=desc)[1])
    write_csv(os.path.join(folder, "profiles.csv"), profiles.columns(),
              [f"# {case.name}: coarse-grained profiles (ngflow.dem.coarse); g from the fixed wall surface [d]",
               "# units: " + ", ".join(f"{k} [{u}]" for k, u in PROFILE_FIELDS.items())])
    return written
