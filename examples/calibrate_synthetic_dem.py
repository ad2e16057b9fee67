"""Calibrating the nonlocal model from coarse-grained DEM-like data: the pitfalls and their fixes.

Synthetic "DEM" data of known parameters (kk2012 form, mu_s = 0.26, b = 1.05, A = 0.4, alpha = 0.5; 2D disks)
is written in the dataset format (CSV + TOML sidecar) with the artefacts of real simulations:

* a vertical chute (W = 40 mean diameters, w_g = 0.0175) whose material slides along both walls at
  u = 0.02 (model units), with the friction column written as the signed tau_xy / sigma_xx, positions in mm
  from one wall and velocities in mm/s; the plug's deficit 1 - v/v_cen is a long-time average known to 5 %
  of itself;
* polydisperse disks: diameters spread 0.8-1.2 mm, so the grain scale is the mean diameter (1 mm) and the
  mean disk mass, not those of the largest grains;
* an annulus (R = 25 d) whose driving wall slips (the material next to it moves at 0.85 V_wall), seen in the
  wall-adjacent bin to within 3 %.

The naive description (no slip, ln v residuals, the largest grains' mass as the unit) misses A and alpha;
the described one recovers them:

* ``[velocity] fixed_wall_velocity = "fit"`` (chute walls) and ``boundary_velocity = "measured"`` with
  ``boundary_velocity_error`` (a prior on the driving wall's slip);
* ``[velocity] residual = "deficit"`` for the chute: ln of 1 - v/v_cen weighs each decade of the plug creep
  alike (the paper's Fig. 3c), where ln v hardly changes across the plug;
* ``[units] grain_diameter`` and ``grain_mass`` of the mean grain (model units are per mean grain);
* the signed mu column is taken in magnitude, with a warning naming it.

Model (Kamrin & Koval 2012, eqs. 1-5): ``xi**2 lap g = g - g_loc``, ``xi = A d (c / |mu - mu_s|)**alpha``.
Run: ``python examples/calibrate_synthetic_dem.py`` (a few seconds). Reference: Kamrin & Koval, PRL 108,
178301 (2012); docs/calibration.md.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np

import ngflow
from ngflow.analysis.calibration import fit, predict_profile
from ngflow.io.datasets import ProfileDataset
from ngflow.io.spec import write_dataset

TRUTH = dataclasses.replace(ngflow.get_material("kk2012-disks"), A=0.4, alpha=0.5)
START = ngflow.get_material("kk2012-disks")
D_MEAN, D_MAX = 1e-3, 1.2e-3            # m: mean and largest disk diameters
AREAL_DENSITY = 1.0                     # kg/m^2 of a disk (2D): m = rho_a pi d^2 / 4
P_WALL = 10.0                           # N/m
MASS_MEAN = AREAL_DENSITY * math.pi / 4 * (D_MEAN ** 2 + (D_MAX - D_MEAN) ** 2 / 3)   # uniform d in [0.8, 1.2] mm
MASS_MAX = AREAL_DENSITY * math.pi / 4 * D_MAX ** 2
U0 = D_MEAN * math.sqrt(P_WALL / MASS_MEAN)   # m/s: the model's velocity unit for the mean grain
CHUTE = {"width": 40.0, "weight": 0.0175}
SLIP = 0.02
POINTS = 300


def _model(geometry, params, x, unit="model", **kw):
    ds = ProfileDataset(name="m", geometry=geometry, parameters=params, x=x, velocity=np.ones_like(x),
                        velocity_unit=unit, **kw)
    return predict_profile(ds, TRUTH, points=POINTS)[0]


def make_data(folder: Path) -> dict:
    """Write the chute and annulus datasets (CSV + TOML) into ``folder``; return their descriptions."""
    rng = np.random.default_rng(7)
    x = np.linspace(-19.75, 19.75, 80)                      # bin centres, d from the centre line
    v = _model("chute", CHUTE, x, fixed_wall_velocity=SLIP)
    v_cen = float(_model("chute", CHUTE, np.array([0.0]), fixed_wall_velocity=SLIP)[0])
    deficit = (1.0 - v / v_cen) * (1.0 + 0.05 * rng.standard_normal(x.size))
    v_noisy = v_cen * (1.0 - deficit)
    signed_mu = CHUTE["weight"] * x                         # tau_xy / sigma_xx: negative left of the centre
    write_dataset({"x_mm": (x + 20.0) * D_MEAN * 1e3, "v_mm_s": v_noisy * U0 * 1e3, "txy_over_sxx": signed_mu},
                  folder / "chute.toml", description={
                      "name": "chute", "dimension": 2,
                      "geometry": {"type": "chute", "width": "40 mm", "weight": CHUTE["weight"]},
                      "columns": {"position": "x_mm", "velocity": "v_mm_s", "mu": "txy_over_sxx"},
                      "position": {"unit": "mm", "origin": "wall"}, "velocity": {"unit": "mm/s"},
                      "stress": {"source": "measured"},
                      "units": {"grain_diameter": "1 mm", "grain_mass": MASS_MEAN, "wall_pressure": P_WALL}})
    r = np.linspace(25.0, 45.0, 41)
    params = {"radius": 25.0, "wall_speed": 1.0}
    va = _model("annular", params, r, "wall", boundary_velocity=0.85)
    va = va * (1.0 + 0.02 * rng.standard_normal(r.size))
    va[0] = 0.86                                             # the wall bin: the slipping material, to 3 %
    write_dataset({"r": r, "v": va}, folder / "annulus.toml", description={
        "name": "annulus", "geometry": {"type": "annular", **params}, "columns": {"position": "r", "velocity": "v"},
        "velocity": {"unit": "wall", "relative_error": 0.02}})
    return {"chute": folder / "chute.toml", "annulus": folder / "annulus.toml"}


def read(path: Path, **overrides):
    """A dataset from its sidecar, with table keys overridden (merged one level deep, as in a fit config)."""
    from ngflow.io.spec import read_dataset

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = read_dataset(path, dimension=2, overrides=overrides or None)
    return ds, [str(w.message) for w in caught]


def main():
    with tempfile.TemporaryDirectory() as tmp:
        files = make_data(Path(tmp))
        # naive: no slip anywhere, ln v residuals, the largest grains' mass as the unit
        chute_naive, notes = read(files["chute"], units={"grain_mass": MASS_MAX, "grain_diameter": "1 mm",
                                                         "wall_pressure": P_WALL})
        annulus_naive, _ = read(files["annulus"])
        # described: the chute's walls slip (fitted), its plug by its deficit, the mean grain as the unit;
        # the annulus's driving wall slips, measured from the wall bin with its 3 % uncertainty
        chute, _ = read(files["chute"], velocity={"unit": "mm/s", "fixed_wall_velocity": "fit",
                                                  "residual": "deficit"})
        annulus, _ = read(files["annulus"], velocity={"unit": "wall", "relative_error": 0.02,
                                                      "boundary_velocity": "measured",
                                                      "boundary_velocity_error": 0.03},
                          exclude={"driven_wall": 0.5})
    print(f"signed friction column: {notes[0].split(': ', 1)[1] if notes else 'none'}")
    opts = {"points": POINTS, "progress": False, "local_fit": False}
    naive = fit([annulus_naive, chute_naive], ["A", "alpha"], START, **opts)
    good = fit([annulus, chute], ["A", "alpha"], START, **opts)
    na, nal = naive.parameters["A"].value, naive.parameters["alpha"].value
    ga, gal = good.parameters["A"].value, good.parameters["alpha"].value
    print(f"naive:     A = {na:.3f}, alpha = {nal:.3f}  (truth A = 0.400, alpha = 0.500)")
    print(f"described: A = {ga:.3f} +- {good.parameters['A'].stderr:.3f}, alpha = {gal:.3f} +- "
          f"{good.parameters['alpha'].stderr:.3f}")
    u = good.nuisance["chute:fixed_wall_velocity"].value    # model units: mm/s were converted on reading
    bv = good.nuisance["annulus:boundary_velocity"].value
    print(f"chute wall slip u = {u:.4f} (truth {SLIP}), annulus boundary velocity = {bv:.3f} V_wall (truth 0.85)")
    print(f"tension: {good.tension()['in_tension'] or 'none'}")
    return (na, nal), (ga, gal), u, bv


if __name__ == "__main__":
    main()
