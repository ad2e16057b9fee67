"""Fit the nonlocal fluidity model (3D form) to a real DEM profile: planar shear with gravity.

Data
----
Guillard, Forterre & Pouliquen, J. Fluid Mech. 807, R1 (2016): DEM of spheres sheared between a moving top
plate (speed U) and a fixed bottom plate, under gravity and a confining pressure P_c at the top; velocity
``u/U`` against height ``z/H``, digitised (``tests/data/guillard2016-planar-shear-gravity-dem.csv``, with its
provenance header). Stated there: P_c = 1600 Pa, bulk density 1000 kg/m^3, g = 7.5 m/s^2, H = 0.075 m
(``rho g H / P_c = 0.35``), U = 2.5 m/s. *Not* stated: the grain size, so ``H/d`` is unknown.

Model (Henann & Kamrin 2013 form of Kamrin & Koval 2012, in units of d, P_c and sqrt(P_c/rho_s))::

    depth y below the moving plate,  mu(y) = S / (1 + w y),  P(y) = 1 + w y,  w = 0.35 / (H/d)
    xi**2 d2g/dy2 = g - g_loc(mu, P),  g_loc = (mu - mu_s)_+ / (b mu) sqrt(P),  xi = A / |mu - mu_s|**alpha
    u(y) = int_y^H mu g dy',  g = g_loc at both rough plates,  S set by u(0) = u_b (the material's speed next
    to the plate: fitted, at most U)

Parameters: mu_s = 0.3819, b = 0.9377, alpha = 0.5 fixed (glass beads, Henann & Kamrin 2013); A fitted; the
boundary speed u_b fitted; H/d scanned over ``HD_SCAN``. Variants at the best H/d: alpha free (rough and
zero-flux bottom plate), the slowest bins excluded (``exclude.min_velocity``), the boundary speed prescribed. The local law (A -> 0) is fitted to the same data with
mu_s free (in planar shear its u/U profile depends on mu_s and b only through the yield depth, so they cannot
both be fitted). Residuals: ln u, with an assumed 5 % digitisation uncertainty.

Run::

    python examples/fit_guillard2016.py            # prints the scan and the verdict, writes guillard2016-fit/
    ngflow fit examples/fit_guillard2016.toml      # the same fit at H/d = 80 from the command line

Reference: K. Kamrin & G. Koval, PRL 108, 178301 (2012); D. L. Henann & K. Kamrin, PNAS 110, 6730 (2013);
F. Guillard, Y. Forterre & O. Pouliquen, J. Fluid Mech. 807, R1 (2016).
"""

from __future__ import annotations

import copy
import os
import time

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG = os.path.join(HERE, "fit_guillard2016.toml")
H_METRES = 0.075
#: H/d values tried: the source does not give the grain size.
HD_SCAN = (30, 40, 60, 80, 120, 160)


def load():
    """The fit configuration, as the keyword arguments of ``ngflow.analysis.calibration.fit`` plus the raw
    dataset table (to change the grain diameter for the scan)."""
    from ngflow.analysis.calibration import load_fit_config
    from ngflow.io.datasets import tomllib

    with open(CONFIG, "rb") as fh:
        raw = tomllib.load(fh)
    return load_fit_config(CONFIG), raw["dataset"][0]


def dataset_for(spec: dict, hd: float, **changes):
    """The Guillard dataset with grain diameter H/hd (and any other sidecar keys changed)."""
    from ngflow.io.datasets import dataset_from_spec

    spec = copy.deepcopy(spec)
    spec["units"]["grain_diameter"] = f"{H_METRES / hd!r} m"
    for key, value in changes.items():
        spec.setdefault(key, {}).update(value)
    return dataset_from_spec(spec, base_dir=HERE, dimension=3)


def main(out_dir: str = "guillard2016-fit") -> dict:
    import dataclasses

    from ngflow.analysis.calibration import fit
    from ngflow.commands.fit import write_outputs

    cfg, spec = load()
    options = dataclasses.replace(cfg["options"], progress=False)
    common = dict(material=cfg["material"], bounds=cfg["bounds"], options=options)
    start = time.perf_counter()

    print("H/d  w_g      U/sqrt(P/rho)  | nonlocal: A (+-)        u_b/U   rms  | local: mu_s   u_b/U   rms"
          "   (? = not determined)")
    scan = {}
    for hd in HD_SCAN:
        ds = dataset_for(spec, hd)
        res = fit(ds, ["A"], **common)
        a, ub = res.parameters["A"], res.nuisance["guillard2016:boundary_velocity"]
        loc = res.local
        lmu, lub = loc.parameters["mu_s"], loc.nuisance["guillard2016:boundary_velocity"]
        scan[hd] = res
        flag = lambda p: " " if p.determined else "?"  # noqa: E731 - ? marks "not determined"
        print(f"{hd:4d} {ds.parameters['weight']:.5f}  {ds.parameters['wall_speed']:.4f}         | "
              f"{a.value:6.3f} (+-{a.stderr:.3f}){flag(a)}  {ub.value:5.3f}{flag(ub)} "
              f"{res.datasets[0].rms:5.2f} | {lmu.value:6.4f}{flag(lmu)} {lub.value:5.3f}{flag(lub)} "
              f"{loc.datasets[0].rms:5.2f}")
    best_hd = min(scan, key=lambda h: scan[h].cost)
    best = scan[best_hd]

    # what the profile cannot pin down: free alpha too, at the best H/d, with the paper's rough walls and with
    # a zero-flux bottom plate (a modelling choice the data cannot confirm either)
    two = fit(dataset_for(spec, best_hd), ["A", "alpha"], **common)
    flux = fit(dataset_for(spec, best_hd, walls={"fixed": "zero_flux"}), ["A", "alpha"], **common)
    # the slowest creep is the least steady in DEM: leave out bins below 0.005 U and see what moves
    slow = fit(dataset_for(spec, best_hd, exclude={"min_velocity": 0.005}), ["A"], **common)
    # and a prescribed (not fitted) boundary speed: the plate's own (no slip)
    noslip = fit(dataset_for(spec, best_hd, velocity={"boundary_velocity": "wall"}), ["A"], **common)
    files = write_outputs(best, out_dir, force=True)
    elapsed = time.perf_counter() - start

    def line(r):
        return ", ".join(f"{k.split(':')[-1]} = {p.value:.3g} +- {p.stderr:.2g}"
                         + ("" if p.determined else " (NOT determined)")
                         for k, p in {**r.parameters, **r.nuisance}.items())

    print(f"\nbest H/d in the scan: {best_hd} (rms residual {best.datasets[0].rms:.2f} in units of the assumed 5 % "
          f"error; local law {best.local.datasets[0].rms:.2f})")
    print(f"A and alpha free, rough walls:      {line(two)}; rms {two.datasets[0].rms:.2f}")
    print(f"A and alpha free, zero-flux bottom: {line(flux)}; rms {flux.datasets[0].rms:.2f}")
    print(f"A-alpha correlation (rough walls): {two.correlation[0, 1]:.3f}")
    print(f"bins below 0.005 U excluded ({slow.datasets[0].summary['excluded_rows']} rows): {line(slow)}; "
          f"rms {slow.datasets[0].rms:.2f}")
    print(f"boundary speed prescribed = U (no slip): {line(noslip)}; rms {noslip.datasets[0].rms:.2f}")
    rel = [scan[h].parameters["A"].relative_stderr for h in HD_SCAN]
    rms = [scan[h].datasets[0].rms for h in HD_SCAN]
    amp = [scan[h].parameters["A"].value for h in HD_SCAN]
    local_rms = [scan[h].local.datasets[0].rms for h in HD_SCAN]
    local_mu = [scan[h].local.parameters["mu_s"].value for h in HD_SCAN]
    near = [h for h, r in zip(HD_SCAN, rms) if r <= 1.1 * min(rms)]
    near_a = [scan[h].parameters["A"].value for h in near]
    print(f"""
What this profile determines, and what it does not:
  * It can: with mu_s, b, alpha fixed at the glass-bead values and H/d given, the nonlocal amplitude A (relative
    standard error {min(rel):.0%}-{max(rel):.0%} across the scan) and the speed of the material at the top plate
    (slip shrinks as the assumed H/d grows; at the largest H/d it sits on the no-slip bound). The nonlocal model
    follows the creep over the lower half of the cell, where the best local law predicts no flow: rms residual
    {min(rms):.2f}-{max(rms):.2f} against {min(local_rms):.2f} for the local law at every H/d.
  * It cannot: H/d (not given). A and H/d trade off: A grows {amp[0]:.2f} -> {amp[-1]:.2f} across the scan, and
    the rms stays within 10 % of its minimum ({min(rms):.2f}, at H/d = {best_hd}) for H/d in {near}, where A
    ranges over {min(near_a):.2f}-{max(near_a):.2f}: A is known only *given* H/d.
    alpha: with alpha free, rough walls give A and alpha undetermined (correlation {two.correlation[0, 1]:.3f}).
    mu_s and b: no stress was measured (mu(z), P(z) are the ideal formula with rho g H / P_c = 0.35) and a u/U
    profile fixes one combination of them; the local law's fitted mu_s ({min(local_mu):.3f}-{max(local_mu):.3f},
    scaling as d/H) is far from any glass-bead value, so it is a curve fit, not a material property.
    The bottom-plate condition: with A and alpha free, a zero-flux bottom plate lowers the rms residual to
    {flux.datasets[0].rms:.2f} (rough plate: {two.datasets[0].rms:.2f}) and gives alpha = {flux.parameters["alpha"].value:.2f} +- {flux.parameters["alpha"].stderr:.2f}
    with A {"undetermined" if not flux.parameters["A"].determined else "determined"}: what is inferred depends on a wall condition that this profile
    cannot check on its own.
  * The slowest bin(s) (u < 0.005 U, next to the bottom plate, where DEM creep is least steady) carry much of
    the misfit: leaving them out lowers the rms from {best.datasets[0].rms:.2f} to {slow.datasets[0].rms:.2f} and moves A by
    {slow.parameters["A"].value / best.parameters["A"].value - 1:+.0%}.
  * The systematic S-shaped residual is larger than the assumed 5 % digitisation error: with these fixed values
    the model does not reproduce this profile exactly. Calibrating a material needs more than one profile
    (other H, U, P_c), measured stresses and the grain size.""")
    print(f"\nwrote {', '.join(files)} to {out_dir}/; {elapsed:.1f} s in all")
    return {"best_hd": best_hd, "scan": scan, "two": two, "flux": flux, "slow": slow, "noslip": noslip}


if __name__ == "__main__":
    main()
