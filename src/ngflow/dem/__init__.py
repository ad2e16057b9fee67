"""From grains to parameters: DEM cases (2D disks and 3D spheres) run with LAMMPS,
coarse-grained into ngflow datasets (issue 13).

The pipeline, one module per step:

- :mod:`ngflow.dem.cases`: a DEM case read from TOML (contact law, cell, grains, run and averaging
  controls; every quantity in the units of the mean grain diameter ``d``, the mass ``m`` of a grain of that
  diameter and the wall pressure ``P``), and its initial packing (walls of glued grains, seeded
  polydispersity).
- :mod:`ngflow.dem.lammps_input`: the LAMMPS data file and input scripts (``pair_style granular``,
  pressure-controlled wall, time series of wall stress, kinetic energy and centre velocity).
- :mod:`ngflow.dem.run`: running ``lmp`` in chunks from saved states, progress, and steady-state detection
  from the time series.
- :mod:`ngflow.dem.coarse`: profiles across the flow from dumped particles (velocity, packing fraction,
  kinetic and contact stress, ``mu``, ``I``, fluctuations, wall slip) with block errors, written as datasets
  that ``ngflow fit`` reads; :mod:`ngflow.dem.polar` the same in rings (2D) or coarse-grained cylindrical
  shells (3D) for the annulus; :mod:`ngflow.dem.cylindrical` the 3D annulus's cell of spheres.

LAMMPS is an optional extra (``pip install 'ngflow[dem]'``); nothing here imports it: the ``lmp`` program
is run as a subprocess. See ``docs/dem.md``.
"""

from __future__ import annotations

from .._lazy import lazy_namespace

__all__ = ["DemCase", "load_case", "initial_packing", "write_inputs", "run_case", "detect_steady",
           "read_dump", "coarse_grain", "coarse_grain_case", "coarse_grain_polar", "Profiles",
           "write_profile_datasets", "annulus_grain_count"]

__getattr__, __dir__ = lazy_namespace(__name__, {
    "DemCase": ".cases", "load_case": ".cases", "initial_packing": ".packing", "annulus_grain_count": ".packing",
    "write_inputs": ".lammps_input",
    "run_case": ".run", "detect_steady": ".run",
    "read_dump": ".coarse", "coarse_grain": ".coarse", "Profiles": ".coarse",
    "write_profile_datasets": ".pipeline", "coarse_grain_case": ".pipeline", "coarse_grain_polar": ".polar",
}, ("cases", "lammps_input", "run", "coarse", "polar", "cylindrical"))
