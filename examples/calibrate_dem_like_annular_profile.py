"""Calibrate A and alpha from a DEM-like coarse-grained annular profile: slip, biased wall bins, noisy creep.

What DEM coarse-graining gives, and how the data format handles each (docs/data-format.md):

* wall slip: the material next to the driving wall moves slower than the wall. The model's boundary value is
  that material's speed (Kamrin & Koval 2012), so ``velocity.boundary_velocity = "fit"`` fits it;
* biased stresses in the bins touching a wall: the measured mu(r), P(r) columns replace the ideal formula
  (``stress.source = "measured"``) with those bins left out (``stress.exclude_walls``);
* creep tails whose noise is relative and whose steadiness is poorest: residuals are in ln v, each row carries
  its relative error (``columns.velocity_relative_error``), and creep below 1e-4 V_wall is excluded
  (``exclude.min_velocity``); the velocity bins at the walls are excluded too (``exclude.walls``).

Equations: annular shear R <= r <= 2R, tau = S (R/r)^2, P = P_wall; xi^2 lap(g) = g - g_loc(mu, P),
g = g_loc at the walls, gamma_dot = mu g = -r d(v/r)/dr, v(2R) = 0, v(R) = the boundary velocity.

The synthetic "DEM" profile is made with the model itself (A = 0.40, alpha = 0.50, mu_s = 0.26, b = 1.05; R = 50 d,
V_wall = 2.5 with the adjacent material at 0.85 V_wall), coarse-grained into 1 d bins, with 3 % noise on v
(15 % where v < 1e-3 V), 1 % noise on the measured stresses and +10 % bias on mu in the two bins at each wall.
The careful fit recovers A and alpha; a naive one (no slip, biased stresses used, every bin, one noise level)
does not.

Run:  python examples/calibrate_dem_like_annular_profile.py
Reference: K. Kamrin & G. Koval, PRL 108, 178301 (2012).
"""

from __future__ import annotations

import dataclasses
import os
import tempfile

import numpy as np

import ngflow

TRUTH = dataclasses.replace(ngflow.MATERIALS["kk2012-disks"], A=0.40, alpha=0.50, name="truth")
R, V_WALL, SLIP = 50.0, 2.5, 0.85

SIDECAR = """\
file = "{csv}"
name = "{name}"

[geometry]
type = "annular"
radius = 50
wall_speed = 2.5

[columns]
position = "r"
velocity = "v"
velocity_relative_error = "rel_err"
mu = "mu"
pressure = "P"

[velocity]
unit = "model"
boundary_velocity = {boundary}

[stress]
source = "{stress}"
exclude_walls = {stress_walls}

[exclude]
walls = {walls}
min_velocity = {min_velocity}
"""


def make_dem_like_profile(folder: str, seed: int = 3) -> str:
    """Write the synthetic coarse-grained profile as CSV; return its path."""
    rng = np.random.default_rng(seed)
    res = ngflow.solve(ngflow.AnnularShear(radius=R, wall_speed=SLIP * V_WALL, material=TRUTH), points=4000)
    bins = np.arange(R + 0.5, 2 * R, 1.0)                       # 1 d coarse-graining bins
    v = np.interp(bins, res.x, res.velocity)
    rel = np.where(v < 1e-3 * V_WALL, 0.15, 0.03)                # creep: least steady, noisiest
    v_meas = v * np.exp(rel * rng.standard_normal(v.size))
    mu_meas = np.interp(bins, res.x, res.mu) * (1 + 0.01 * rng.standard_normal(v.size))
    near_wall = (bins - R < 2.0) | (2 * R - bins < 2.0)
    mu_meas[near_wall] *= 1.10                                   # wall bins: biased stresses
    p_meas = 1.0 + 0.01 * rng.standard_normal(v.size)
    path = os.path.join(folder, "dem_like.csv")
    with open(path, "w") as fh:
        fh.write("# synthetic DEM-like annular profile made by examples/calibrate_dem_like_annular_profile.py\n")
        fh.write("r,v,rel_err,mu,P\n")
        for row in zip(bins, v_meas, rel, mu_meas, p_meas):
            fh.write(",".join(f"{value:.10g}" for value in row) + "\n")
    return path


def dataset(folder, name, **choices):
    toml = os.path.join(folder, f"{name}.toml")
    with open(toml, "w") as fh:
        fh.write(SIDECAR.format(csv="dem_like.csv", name=name, **choices))
    return ngflow.read_dataset(toml)


def report(label, result):
    a, alpha = result.parameters["A"], result.parameters["alpha"]
    slip = next(iter(result.nuisance.values()), None)
    slip_text = f", boundary speed {slip.value:.3f} +- {slip.stderr:.3f} (true {SLIP * V_WALL:.3f})" if slip else ""
    print(f"{label:9s} A = {a.value:.3f} +- {a.stderr:.3f} ({a.value / TRUTH.A - 1:+.1%}), alpha = {alpha.value:.3f} "
          f"+- {alpha.stderr:.3f} ({alpha.value / TRUTH.alpha - 1:+.1%}){slip_text}; rms {result.datasets[0].rms:.2f}")
    return a.value, alpha.value


def main():
    with tempfile.TemporaryDirectory() as folder:
        make_dem_like_profile(folder)
        careful = dataset(folder, "careful", boundary='"fit"', stress="measured", stress_walls=2.0, walls=1.0,
                          min_velocity=1e-4 * V_WALL)
        naive = dataset(folder, "naive", boundary='"wall"', stress="measured", stress_walls=0.0, walls=0.0,
                        min_velocity=0.0)
        options = dict(points=800, progress=False, local_fit=False)
        print(f"truth     A = {TRUTH.A:.3f}, alpha = {TRUTH.alpha:.3f}, boundary speed {SLIP * V_WALL:.3f}")
        good = report("careful", ngflow.fit(careful, ["A", "alpha"], "kk2012-disks", **options))
        bad = report("naive", ngflow.fit(naive, ["A", "alpha"], "kk2012-disks", **options))
        print(f"the careful description left {int(np.count_nonzero(~careful.included))} of {careful.x.size} "
              "velocity bins out of the fit (walls, slow creep)")
    return good, bad


if __name__ == "__main__":
    main()
