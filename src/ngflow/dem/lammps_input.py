"""LAMMPS inputs of a DEM case: the data file of the initial packing and the input script of one run chunk.

The script (``units lj``, ``dimension 2``, ``atom_style sphere``) uses ``pair_style granular`` with
``hooke`` or ``hertz`` normal contacts, ``damping coeff_restitution`` (the asked restitution at every pair,
whatever the masses) and ``tangential linear_history``; grains are disks (``set ... density/disc``,
``fix nve/sphere disc``, ``fix enforce2d``). Walls are rows of glued grains: the fixed wall is held by
``fix freeze`` (infinite mass in the contact damping); the moving wall's grains all have mass ``m`` and get
one force each from ``fix aveforce`` (the average contact force plus ``-P L / n`` across the flow), so the
wall moves as one rigid body under the pressure ``P``; ``fix setforce`` keeps its speed along the flow
(the wall speed, planar) or holds it (chute); the annulus has its own script (:func:`_annular_script`).
``fix ave/time`` writes the time series the run control reads: time, kinetic energy per grain, wall shear
and normal stress, centre velocity and the wall gap, all in the case's units (``d``, ``m``, ``P``; LAMMPS's
own force unit is ``P`` times ``cell.wall_pressure``). In 3D (spheres) the same script has ``dimension 3``,
``set density 1`` (rho_s), ``nve/sphere`` without ``disc``, no ``enforce2d`` and the wall force ``P L W``.

Chunk ``0`` reads the data file; every later chunk reads the restart file the previous one wrote (grains,
velocities, masses, groups, the step count); the pair style, fixes, computes and neighbour settings are
issued again (after ``read_restart`` the granular pair style was not in effect with LAMMPS 2025.7: a zero
pair cutoff and lost atoms). Issued again with the same style, the pair style gets its tangential contact
history back from the restart file (LAMMPS re-assigns the per-atom state of ``NEIGH_HISTORY_GRANULAR``, as
its log says), and ``fix move`` its origin: measured on a 200-grain shear, the first samples after a chunk
boundary differ from an unbroken run's by 5e-4 of the wall stress, against 1e-2 when the history is dropped
(``write_data``/``read_data``); both then decorrelate as chaotic trajectories do (docs/dem.md).
"""

from __future__ import annotations

import math

import numpy as np

from .cases import DISK_DENSITY, FIXED_WALL, FLOW, MOVING_WALL, DemCase, Packing
from .packing import initial_packing

__all__ = ["data_file", "input_script", "write_inputs", "SERIES_COLUMNS", "DUMP_COLUMNS", "chunk_steps"]

#: Columns of the time-series file after the step (case units): time, kinetic energy per flowing grain,
#: shear and normal stress on the moving wall, mean flow velocity of the central tenth, wall gap.
SERIES_COLUMNS = ("time", "kinetic_energy", "wall_shear_stress", "wall_normal_stress", "centre_velocity", "gap")
#: Columns of the particle dumps (LAMMPS units; ``sxx, syy, sxy`` the virial part of ``compute stress/atom``).
DUMP_COLUMNS = ("id", "type", "diameter", "mass", "x", "y", "vx", "vy", "omegaz", "fx", "fy", "sxx", "syy",
                "sxy")
#: The same in 3D (``z``, ``vz``, ``fz`` and ``szz`` added).
DUMP_COLUMNS_3D = ("id", "type", "diameter", "mass", "x", "y", "z", "vx", "vy", "vz", "omegaz", "fx", "fy", "fz",
                   "sxx", "syy", "szz", "sxy")
#: Mass per volume of the spheres in 3D: the unit of mass is rho_s d^3.
SPHERE_DENSITY = 1.0


def data_file(case: DemCase, packing: Packing | None = None) -> str:
    """The LAMMPS data file (``atom_style sphere``: id type diameter density x y z) of the initial packing;
    velocities in LAMMPS units (``sqrt(wall_pressure)`` per unit of the case). Density: ``4/pi`` per area for
    disks (``m = 1`` at ``d = 1``), 1 per volume for spheres (``rho_s = 1``)."""
    pk = initial_packing(case) if packing is None else packing
    n = pk.diameter.size
    (xlo, xhi), (ylo, yhi) = pk.box[:2]
    zlo, zhi = pk.box[2] if case.dimension == 3 else (-0.5, 0.5)
    density = DISK_DENSITY if case.dimension == 2 else SPHERE_DENSITY
    lines = [f"ngflow.dem {case.name}: {case.grains} grains, seed {case.seed}", "",
             f"{n} atoms", "3 atom types", "",
             f"{xlo:.12g} {xhi:.12g} xlo xhi", f"{ylo:.12g} {yhi:.12g} ylo yhi", f"{zlo:.12g} {zhi:.12g} zlo zhi",
             "", "Atoms # sphere", ""]
    z = pk.position[:, 2] if case.dimension == 3 else np.zeros(n)
    for i in range(n):
        lines.append(f"{i + 1} {int(pk.kind[i])} {pk.diameter[i]:.12g} {density:.12g} "
                     f"{pk.position[i, 0]:.12g} {pk.position[i, 1]:.12g} {z[i]:.12g}")
    scale = math.sqrt(case.wall_pressure)
    vz = pk.velocity[:, 2] if case.dimension == 3 else np.zeros(n)
    lines += ["", "Velocities", ""]
    for i in range(n):
        lines.append(f"{i + 1} {pk.velocity[i, 0] * scale:.12g} {pk.velocity[i, 1] * scale:.12g} "
                     f"{vz[i] * scale:.12g} 0 0 0")
    return "\n".join(lines) + "\n"


def chunk_steps(case: DemCase, time: float) -> tuple[int, int]:
    """``(steps, sample_steps)``: the steps of a chunk of ``time``, a whole number of sampling intervals."""
    sample = 10 * max(1, int(round(case.steps(case.sample_interval) / 10)))   # ave/time: 10 samples each
    return max(1, int(round(time / (sample * case.timestep)))) * sample, sample


def input_script(case: DemCase, chunk: int, steps: int, *, restart_in: str | None, restart_out: str,
                 series: str, dump: str | None = None, dump_every: int | None = None,
                 data: str = "data.lammps") -> str:
    """The input script of one run chunk.

    Parameters
    ----------
    case : DemCase
    chunk : int
        Chunk number (for the header).
    steps : int
        Time steps to run (a multiple of the sampling interval, :func:`chunk_steps`).
    restart_in : str or None
        Restart file to continue from; ``None`` starts from ``data``.
    restart_out : str
        Restart file written at the end.
    series : str
        Time-series file of this chunk (:data:`SERIES_COLUMNS` after the step).
    dump, dump_every : str and int, optional
        Particle dump file (:data:`DUMP_COLUMNS`) and its interval in steps (a multiple of the sampling one).
    """
    if case.geometry == "annular":
        return _annular_script(case, chunk, steps, restart_in=restart_in, restart_out=restart_out,
                               series=series, dump=dump, dump_every=dump_every, data=data)
    p = case.wall_pressure
    sp = math.sqrt(p)
    fa, ga = case.flow_axis, case.gradient_axis
    f_ax, g_ax = "xy"[fa], "xy"[ga]
    L = case.length
    area = L if case.dimension == 2 else L * case.width     # the pressure-controlled wall's length or area
    _, sample = chunk_steps(case, case.sample_interval)
    boundary = "p m p" if fa == 0 else "m p p"
    # the moving wall's grains share one mass so that aveforce's equal forces move them as one body
    lines = _common_head(case, chunk, steps, restart_in, data, MOVING_WALL, boundary)
    n_wall = "count(wall)"
    force = f"{p * area:.12g}"
    lines += [
        f"group flow type {FLOW}", f"group fixed type {FIXED_WALL}", f"group wall type {MOVING_WALL}",
        f"variable push equal -{force}/{n_wall}",
        "fix integrate flow nve/sphere" + (" disc" if case.dimension == 2 else ""),
        "fix hold_fixed fixed freeze",
        # aveforce first: its vector is the wall's total contact force, before any fix changes it
        ("fix press wall aveforce NULL v_push NULL" if ga == 1 else "fix press wall aveforce v_push NULL NULL"),
        ("fix slide wall setforce 0.0 NULL 0.0" if ga == 1 else "fix slide wall setforce NULL 0.0 0.0"),
        "fix move wall nve",
    ]
    if case.gravity > 0.0:
        lines.append(f"fix weight flow gravity {case.gravity * p:.12g} vector 0 -1 0")
    if case.dimension == 2:
        lines.append("fix plane all enforce2d")
    lines += [
        "compute ke flow ke",
        f"variable lo equal xcm(fixed,{g_ax})",
        f"variable hi equal xcm(wall,{g_ax})",
        "variable gap equal v_hi-v_lo",
        f"variable inmid atom abs({g_ax}-0.5*(v_lo+v_hi))<0.05*v_gap",
        f"variable vmid atom v_inmid*v{f_ax}",
        "compute mid flow reduce sum v_inmid v_vmid",
        f"variable t equal time*{sp:.12g}",
        f"variable kpg equal c_ke/count(flow)/{p:.12g}",
        f"variable tau equal -f_press[{fa + 1}]/{area * p:.12g}",
        f"variable sn equal f_press[{ga + 1}]/{area * p:.12g}",
        f"variable vc equal c_mid[2]/(c_mid[1]+(c_mid[1]==0))/{sp:.12g}",
        f"fix series all ave/time {sample // 10} 10 {sample} "
        f"v_t v_kpg v_tau v_sn v_vc v_gap file {series}",
        "thermo_style custom step v_t v_kpg v_tau v_sn v_vc v_gap",
        "thermo_modify norm no flush yes",
        f"thermo {max(sample, steps // 20 // sample * sample)}",
    ]
    if dump is not None:
        columns = ("id type diameter mass x y vx vy omegaz fx fy c_st[1] c_st[2] c_st[4]" if case.dimension == 2
                   else "id type diameter mass x y z vx vy vz omegaz fx fy fz c_st[1] c_st[2] c_st[3] c_st[4]")
        lines += ["compute st all stress/atom NULL virial",
                  f"dump grains all custom {dump_every} {dump} {columns}",
                  "dump_modify grains sort id format float %.10g"]
    lines += [f"run {steps}", f"write_restart {restart_out}"]
    return "\n".join(lines) + "\n"


def _common_head(case: DemCase, chunk: int, steps: int, restart_in, data: str, equal_mass_type: int,
                 boundary: str) -> list:
    """The lines every script starts with: units, the grains (or the restart), the contact law, the time step
    and the neighbour lists; the grains of ``equal_mass_type`` (a wall moved as one body) get one mass."""
    p = case.wall_pressure
    k_n = case.stiffness_ratio * p
    k_t = case.tangential_ratio * k_n
    lines = [f"# ngflow.dem: {case.name} ({case.geometry}), chunk {chunk}, {steps} steps",
             "units lj", f"dimension {case.dimension}", "atom_style sphere", f"boundary {boundary}", "newton off",
             "comm_modify vel yes"]
    if restart_in is None:
        lines += [f"read_data {data}",
                  # mass from the diameter (disk area density 4/pi: m = 1 at d = 1; spheres rho_s = 1); a wall's
                  # grains that fixes move as one body share one mass, so that equal forces move them alike
                  (f"set type * density/disc {DISK_DENSITY:.12g}" if case.dimension == 2
                   else f"set type * density {SPHERE_DENSITY:.12g}"),
                  f"set type {equal_mass_type} mass 1.0"]
    else:
        lines += [f"read_restart {restart_in}"]
    # issued again after read_restart too: with LAMMPS 2025.7 the granular pair style was not in effect after it
    lines += ["pair_style granular",
              f"pair_coeff * * {case.contact_model} {k_n:.12g} {case.restitution:.12g} "
              f"damping coeff_restitution tangential linear_history {k_t:.12g} 1.0 {case.friction:.12g}",
              f"timestep {case.timestep / math.sqrt(p):.12g}",
              "neighbor 0.3 bin",
              f"neigh_modify delay 0 every 1 check yes exclude type {FIXED_WALL} {FIXED_WALL} "
              f"exclude type {MOVING_WALL} {MOVING_WALL} exclude type {FIXED_WALL} {MOVING_WALL}"]
    return lines


def _annular_script(case: DemCase, chunk: int, steps: int, *, restart_in, restart_out: str, series: str,
                    dump=None, dump_every=None, data: str = "data.lammps") -> str:
    """The annulus (centred on the origin): the inner ring (``MOVING_WALL``) turned by ``fix move rotate`` at
    ``Omega = V / R`` (``R`` its mean surface radius, so that its surface moves at ``V``); the outer ring
    (``FIXED_WALL``, grains of equal mass) moved along the radius only: every grain gets the force
    ``(F_r - 2 pi r_s P) / n`` along its own radial direction, with ``F_r`` the ring's total outward radial
    contact force (stored by ``fix store/force`` before any fix changes it) and ``r_s`` its mean surface radius.
    Starting at rest, each grain then stays on its ray and the ring keeps its shape: it breathes as one body
    under the pressure and does not turn. Time series: the inner wall's shear stress ``S = -T / (2 pi R^2)``
    (``T`` the torque of the contacts on it about the axis, grain torques included), the outer wall's normal
    stress ``F_r / (2 pi r_s)``, the mean ``v_theta`` within 5 % of the gap around mid-gap and the gap
    ``r_s - R``.

    In 3D (:mod:`ngflow.dem.cylindrical`: cylinders of spheres, z periodic over ``W = cell.width``) the same
    script with ``dimension 3``, spheres of density 1, no ``enforce2d``, no force along z on the outer
    cylinder, its wall force ``2 pi r_s W P``, the stresses per area ``2 pi R^2 W`` and ``2 pi r_s W``, and
    dumps with ``z vz fz`` and the ``zz``, ``xz``, ``yz`` virials."""
    p = case.wall_pressure
    sp = math.sqrt(p)
    _, sample = chunk_steps(case, case.sample_interval)
    lines = _common_head(case, chunk, steps, restart_in, data, FIXED_WALL, "m m p")
    omega = case.wall_speed * sp / case.radius          # LAMMPS time: V in d sqrt(P/m) is V sqrt(p) there
    three = case.dimension == 3
    W = case.width if three else 1.0                    # the cylinders' length: stresses are forces over 2 pi r W
    lines += [
        f"group flow type {FLOW}", f"group outer type {FIXED_WALL}", f"group inner type {MOVING_WALL}",
        "variable rr atom sqrt(x*x+y*y)",
        "variable rad atom radius",
        "compute r_in inner reduce ave v_rr v_rad",
        "compute r_out outer reduce ave v_rr v_rad",
        "variable ri equal c_r_in[1]+c_r_in[2]",          # inner wall surface
        "variable rs equal c_r_out[1]-c_r_out[2]",        # outer wall surface
        "fix integrate flow nve/sphere" + ("" if three else " disc"),
        # store/force before setforce: the outer ring's contact forces as the pair style left them
        "fix contact outer store/force",
        "variable fr atom (f_contact[1]*x+f_contact[2]*y)/v_rr",
        "compute fring outer reduce sum v_fr",
        f"variable fnet equal (c_fring-2*PI*v_rs*{W * p:.12g})/count(outer)",
        "variable fxo atom v_fnet*x/v_rr", "variable fyo atom v_fnet*y/v_rr",
        "fix press outer setforce v_fxo v_fyo 0.0",
        "fix ring outer nve",
    ]
    if case.wall_speed > 0.0:
        lines.append(f"fix turn inner move rotate 0 0 0 0 0 1 {2.0 * math.pi / omega:.15g}")
    else:
        lines.append("fix turn inner move linear 0 0 0")
    if not three:
        lines.append("fix plane all enforce2d")
    lines += [
        "compute ke flow ke",
        "compute tq inner property/atom tqz",
        "variable tz atom x*fy-y*fx+c_tq",
        "compute torque inner reduce sum v_tz",
        "variable vt atom (x*vy-y*vx)/v_rr",
        "variable inmid atom abs(v_rr-0.5*(v_ri+v_rs))<0.05*(v_rs-v_ri)",
        "variable vmid atom v_inmid*v_vt",
        "compute mid flow reduce sum v_inmid v_vmid",
        f"variable t equal time*{sp:.12g}",
        f"variable kpg equal c_ke/count(flow)/{p:.12g}",
        f"variable tau equal -c_torque/(2*PI*v_ri*v_ri)/{W * p:.12g}",
        f"variable sn equal c_fring/(2*PI*v_rs)/{W * p:.12g}",
        f"variable vc equal c_mid[2]/(c_mid[1]+(c_mid[1]==0))/{sp:.12g}",
        "variable gap equal v_rs-v_ri",
        f"fix series all ave/time {sample // 10} 10 {sample} v_t v_kpg v_tau v_sn v_vc v_gap file {series}",
        "thermo_style custom step v_t v_kpg v_tau v_sn v_vc v_gap",
        "thermo_modify norm no flush yes",
        f"thermo {max(sample, steps // 20 // sample * sample)}",
    ]
    if dump is not None:
        columns = ("id type diameter mass x y z vx vy vz omegaz fx fy fz c_st[1] c_st[2] c_st[3] c_st[4] c_st[5] "
                   "c_st[6]" if three else "id type diameter mass x y vx vy omegaz fx fy c_st[1] c_st[2] c_st[4]")
        lines += ["compute st all stress/atom NULL virial",
                  f"dump grains all custom {dump_every} {dump} {columns}",
                  "dump_modify grains sort id format float %.10g"]
    lines += [f"run {steps}", f"write_restart {restart_out}"]
    return "\n".join(lines) + "\n"


def write_inputs(case: DemCase, folder) -> list:
    """Write ``case.toml`` and ``data.lammps`` for ``case`` into ``folder`` (each file whole); return the
    paths. The chunk scripts are written by :func:`ngflow.dem.run.run_case` as it goes."""
    import os

    from ..io.atomic import write_files
    from .cases import case_to_toml

    return write_files(os.fspath(folder), {"case.toml": case_to_toml(case), "data.lammps": data_file(case)})
