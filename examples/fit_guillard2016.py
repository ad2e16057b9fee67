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
    from ngflow.io.spec import dataset_from_spec

    spec = copy.deepcopy(spec)
    spec["units"]["grain_diameter"] = f"{H_METRES / hd!r} m"
    for key, value in changes.items():
        spec.setdefault(key, {}).update(value)
    return dataset_from_spec(spec, base_dir=HERE, dimension=3)


def scan(hd_scan=HD_SCAN, points: int | None = None, variants: bool = True) -> dict:
    """Fit the profile at every H/d of ``hd_scan``, the local law beside it, and A with alpha at the best H/d.

    Parameters
    ----------
    hd_scan : sequence of int
        The H/d values tried (default :data:`HD_SCAN`, the full scan).
    points : int, optional
        Mesh nodes per model evaluation (default the configuration's, 400).
    variants : bool
        Also fit, at the best H/d, a zero-flux bottom plate, the slowest bins excluded and a prescribed
        (no-slip) boundary speed.

    Returns
    -------
    dict
        ``best_hd``; ``scan`` (H/d -> the nonlocal :class:`~ngflow.CalibrationResult`, its ``local`` the local
        law's); ``datasets`` (H/d -> the dataset fitted); ``rms`` (H/d -> (nonlocal rms, local-law rms), in
        units of the assumed 5 % error); ``two`` (A and alpha free at the best H/d, rough walls) and
        ``correlation`` (its A-alpha correlation); with ``variants`` also ``flux``, ``slow`` and ``noslip``.
    """
    import dataclasses

    from ngflow.analysis.calibration import fit

    cfg, spec = load()
    options = dataclasses.replace(cfg["options"], progress=False,
                                  **({} if points is None else {"points": int(points)}))
    common = dict(material=cfg["material"], bounds=cfg["bounds"], options=options)
    datasets = {hd: dataset_for(spec, hd) for hd in hd_scan}
    fits = {hd: fit(ds, ["A"], **common) for hd, ds in datasets.items()}
    best_hd = min(fits, key=lambda h: fits[h].cost)
    out = {"best_hd": best_hd, "scan": fits, "datasets": datasets,
           "rms": {hd: (r.datasets[0].rms, r.local.datasets[0].rms) for hd, r in fits.items()}}
    # what the profile cannot pin down: free alpha too, at the best H/d, with the paper's rough walls
    out["two"] = two = fit(dataset_for(spec, best_hd), ["A", "alpha"], **common)
    out["correlation"] = float(two.correlation[0, 1])
    if variants:
        # a zero-flux bottom plate (a modelling choice the data cannot confirm either)
        out["flux"] = fit(dataset_for(spec, best_hd, walls={"fixed": "zero_flux"}), ["A", "alpha"], **common)
        # the slowest creep is the least steady in DEM: leave out bins below 0.005 U and see what moves
        out["slow"] = fit(dataset_for(spec, best_hd, exclude={"min_velocity": 0.005}), ["A"], **common)
        # and a prescribed (not fitted) boundary speed: the plate's own (no slip)
        out["noslip"] = fit(dataset_for(spec, best_hd, velocity={"boundary_velocity": "wall"}), ["A"], **common)
    return out


def main(out_dir: str | None = "guillard2016-fit", hd_scan=HD_SCAN, points: int | None = None,
         variants: bool = True) -> dict:
    """Run :func:`scan`, print the table and the verdict, write the best fit's files; return :func:`scan`'s dict.

    ``python examples/fit_guillard2016.py`` runs the full scan with the variants (about 10 s). The arguments
    are :func:`scan`'s, for a cheaper run (tests/test_examples.py: two H/d values, 200 points, no variants):
    without ``variants`` the verdict is not printed, only the table, the best H/d and the A-alpha
    correlation. ``out_dir=None`` writes nothing.
    """
    from ngflow.commands.fit import write_outputs

    start = time.perf_counter()
    out = scan(hd_scan, points, variants)
    fits, best_hd, two = out["scan"], out["best_hd"], out["two"]
    best = fits[best_hd]
    print("H/d  w_g      U/sqrt(P/rho)  | nonlocal: A (+-)        u_b/U   rms  | local: mu_s   u_b/U   rms"
          "   (? = not determined)")
    flag = lambda p: " " if p.determined else "?"  # noqa: E731 - ? marks "not determined"
    for hd, res in fits.items():
        a, ub = res.parameters["A"], res.nuisance["guillard2016:boundary_velocity"]
        loc = res.local
        lmu, lub = loc.parameters["mu_s"], loc.nuisance["guillard2016:boundary_velocity"]
        params = out["datasets"][hd].parameters
        print(f"{hd:4d} {params['weight']:.5f}  {params['wall_speed']:.4f}         | "
              f"{a.value:6.3f} (+-{a.stderr:.3f}){flag(a)}  {ub.value:5.3f}{flag(ub)} "
              f"{res.datasets[0].rms:5.2f} | {lmu.value:6.4f}{flag(lmu)} {lub.value:5.3f}{flag(lub)} "
              f"{loc.datasets[0].rms:5.2f}")
    files = write_outputs(best, out_dir, force=True) if out_dir is not None else []

    def line(r):
        return ", ".join(f"{k.split(':')[-1]} = {p.value:.3g} +- {p.stderr:.2g}"
                         + ("" if p.determined else " (NOT determined)")
                         for k, p in {**r.parameters, **r.nuisance}.items())

    print(f"\nbest H/d in the scan: {best_hd} (rms residual {best.datasets[0].rms:.2f} in units of the assumed 5 % "
          f"error; local law {best.local.datasets[0].rms:.2f})")
    print(f"A and alpha free, rough walls:      {line(two)}; rms {two.datasets[0].rms:.2f}")
    print(f"A-alpha correlation (rough walls): {out['correlation']:.3f}")
    if variants:
        _verdict(out, line)
    wrote = f"wrote {', '.join(files)} to {out_dir}/; " if files else ""
    print(f"\n{wrote}{time.perf_counter() - start:.1f} s in all")
    return out


def _verdict(out: dict, line) -> None:
    """Print the variants and what the profile determines (the scan's ranges, the variants' numbers)."""
    fits, best_hd, two = out["scan"], out["best_hd"], out["two"]
    flux, slow, noslip = out["flux"], out["slow"], out["noslip"]
    best = fits[best_hd]
    hds = list(fits)
    print(f"A and alpha free, zero-flux bottom: {line(flux)}; rms {flux.datasets[0].rms:.2f}")
    print(f"bins below 0.005 U excluded ({slow.datasets[0].summary['excluded_rows']} rows): {line(slow)}; "
          f"rms {slow.datasets[0].rms:.2f}")
    print(f"boundary speed prescribed = U (no slip): {line(noslip)}; rms {noslip.datasets[0].rms:.2f}")
    rel = [fits[h].parameters["A"].relative_stderr for h in hds]
    rms = [fits[h].datasets[0].rms for h in hds]
    amp = [fits[h].parameters["A"].value for h in hds]
    local_rms = [fits[h].local.datasets[0].rms for h in hds]
    local_mu = [fits[h].local.parameters["mu_s"].value for h in hds]
    near = [h for h, r in zip(hds, rms) if r <= 1.1 * min(rms)]
    near_a = [fits[h].parameters["A"].value for h in near]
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
    alpha: with alpha free, rough walls give A and alpha undetermined (correlation {out['correlation']:.3f}).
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


if __name__ == "__main__":
    main()
