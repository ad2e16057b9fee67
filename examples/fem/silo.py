"""2D silo draining through an orifice: flow rate against the orifice width, Beverloo's law, stagnant zones.

A flat-bottomed silo of width W = 30 d and height H = 30 d, fed through its top (the weight of the grains
above it, P_top = 2 rho G d, presses there) and draining through a central orifice of width D in its rough
floor. ``ngflow.fem.Silo`` solves the steady flow with inertia on the half silo (symmetry line x = 0):

    (u . grad) u = div(-P I + 2 (P/g) D(u)) - e_y,   div u = 0,   mu = gamma_dot / g,
    nonlocal:  xi(mu)**2 lap(g) = g - g_loc(mu, P)        local:  g = g_loc(mu, P)

(lengths in d, P in rho G d, velocity in sqrt(G d); kk2012 disks: mu_s 0.26, b 1.05, A 0.31, alpha 0.6;
walls and floor rough, g = g_loc there; P2/P1 Taylor-Hood, P2 fluidity). The script solves the nonlocal
law for several D, fits the 2D Beverloo law Q = C (D - k)**1.5, and solves the local law beside it. The
local law's solve converges only with the pressure floor delta = 0.1 rho G d of the first stage of the
continuation (``pressure_floor`` of ``ngflow.fem.solve_silo``; at 0.05 its Newton steps fail), so the
comparison of the two laws is made at delta = 0.1, where the nonlocal flow rate is 0.6 % (D = 6) to 5 %
(D = 3) above its delta -> 0 value; the headline fit uses delta = 1e-3.

Writes ``silo.csv`` (D, Q nonlocal at delta 1e-3 and 0.1, Q local at 0.1, stagnant fractions, steps,
seconds) and ``silo.png`` (speed and fluidity of the nonlocal flow at D = 6 mirrored to the whole silo,
and Q(D) with the Beverloo fits).

Run::

    python examples/fem/silo.py --full     # D = 3, 4, 5, 6, 8, 10; the stored table and figure,
                                           # examples/fem/silo/ (~5 min on two busy cores)
    python examples/fem/silo.py            # D = 4, 6, 8 on a coarser mesh (maxh 3, orifice edges 0.5),
                                           # into the current folder (~20 s)

Reference: Beverloo, Leniger & van de Velde, Chem. Eng. Sci. 15, 260 (1961); Kamrin & Koval, PRL 108,
178301 (2012); Staron, Lagree & Popinet, Phys. Fluids 24, 103301 (2012); Dunatunga & Kamrin, JFM 779,
483 (2015).
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent


def run(orifices, maxh, orifice_maxh, out, verbose=False):
    import ngflow
    from ngflow import fem
    from ngflow._threads import single_threaded_blas
    from ngflow.fem.silo import beverloo_fit

    rows, shown = [], None
    with single_threaded_blas():   # the sparse LUs on a shared machine (docs/fem.md, "BLAS threads")
        for d in orifices:
            t0 = time.perf_counter()
            nonlocal_ = ngflow.solve(fem.Silo(orifice=d), maxh=maxh, orifice_maxh=orifice_maxh,
                                     pressure_floor=1e-3)
            seconds = time.perf_counter() - t0
            coarse_floor = [h["flow_rate"] for h in nonlocal_.extra["history"]
                            if h.get("accepted") and h["pressure_floor"] == 0.1][-1]
            local = ngflow.solve(fem.Silo(orifice=d, law="local"), maxh=maxh, orifice_maxh=orifice_maxh,
                                 pressure_floor=0.1)
            row = {"D": d, "Q_nonlocal": nonlocal_.scalars["flow_rate"], "Q_nonlocal_delta0.1": coarse_floor,
                   "Q_local_delta0.1": local.scalars["flow_rate"] if local.success else float("nan"),
                   "stagnant_nonlocal": nonlocal_.scalars["stagnant_fraction"],
                   "stagnant_local": local.scalars["stagnant_fraction"] if local.success else float("nan"),
                   "nonlocal_converged": nonlocal_.success, "local_converged": local.success,
                   "pressure_floor_reached": nonlocal_.pressure_floor, "steps": nonlocal_.extra["steps"],
                   "ndof": nonlocal_.scalars["ndof"], "seconds": seconds}
            rows.append(row)
            print(f"{d:5.1f} {row['Q_nonlocal']:10.4f} {coarse_floor:10.4f} {row['Q_local_delta0.1']:10.4f} "
                  f"{row['stagnant_nonlocal']:8.4f} {row['stagnant_local']:8.4f} {nonlocal_.success!s:>6} "
                  f"{local.success!s:>6} {seconds:7.1f}", flush=True)
            if d == 6.0 or shown is None:
                shown = nonlocal_
    d = np.array([r["D"] for r in rows])
    fits = {}
    for name, key in (("nonlocal", "Q_nonlocal"), ("local (delta 0.1)", "Q_local_delta0.1")):
        q = np.array([r[key] for r in rows])
        ok = np.isfinite(q)   # the orifices where that law's solve converged
        if ok.sum() >= 3:
            fits[name] = beverloo_fit(d[ok], q[ok])
    for name, fit in fits.items():
        print(f"Beverloo fit, {name}: C = {fit['C']:.4f}, k = {fit['k']:.3f}, rms misfit {fit['rms']:.2e}, "
              f"max {fit['max']:.2e}")
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "silo.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    _figure(shown, rows, fits, out / "silo.png")
    return rows, fits


def _figure(res, rows, fits, path):
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure
    from matplotlib.tri import Triangulation

    mesh = res.mesh
    triangles = np.array([[v.nr for v in el.vertices] for el in mesh.Elements()])
    x, y = res.x, res.y
    tri = Triangulation(np.concatenate([x, -x]), np.concatenate([y, y]),
                        np.concatenate([triangles, triangles + len(x)]))
    fig = Figure(figsize=(13, 4.6))
    axes = fig.subplots(1, 3)
    speed = np.concatenate([res.speed, res.speed])
    g = np.concatenate([res.fluidity, res.fluidity])
    for ax, values, label in ((axes[0], speed, r"speed $|u|$ [$\sqrt{Gd}$]"),
                              (axes[1], g, r"fluidity $g$ [$\sqrt{G/d}$]")):
        positive = values[values > 0]
        norm = LogNorm(vmin=max(positive.min(), positive.max() * 1e-4), vmax=positive.max())
        pc = ax.tripcolor(tri, np.maximum(values, norm.vmin), shading="gouraud", norm=norm, cmap="viridis")
        fig.colorbar(pc, ax=ax, shrink=0.8, label=label)
        ax.set_aspect("equal")
        ax.set_xlabel("x [d]")
        ax.set_ylabel("y [d]")
    slow = 0.01 * res.scalars["flow_rate"] / res.case.width
    axes[0].tricontour(tri, speed, levels=[slow], colors="w", linewidths=0.8)
    axes[0].set_title(f"D = {res.case.orifice:g}: stagnant (|u| < 1 % Q/W, white) "
                      f"{100 * res.scalars['stagnant_fraction']:.1f} %", fontsize=9)
    axes[1].set_title("nonlocal fluidity", fontsize=9)
    ax = axes[2]
    d = np.array([r["D"] for r in rows])
    dd = np.linspace(min(d.min(), 2.0), d.max() * 1.05, 200)
    ax.plot(d, [r["Q_nonlocal"] for r in rows], "o", color="C0", label=r"nonlocal ($\delta = 10^{-3}$)")
    ax.plot(d, [r["Q_local_delta0.1"] for r in rows], "s", mfc="none", color="C1", label=r"local ($\delta = 0.1$)")
    ax.plot(d, [r["Q_nonlocal_delta0.1"] for r in rows], "x", color="C0", label=r"nonlocal ($\delta = 0.1$)")
    for (name, fit), colour in zip(fits.items(), ("C0", "C1")):
        ax.plot(dd, fit["C"] * np.maximum(dd - fit["k"], 0.0) ** 1.5, "-", color=colour, lw=0.8,
                label=f"{name}: {fit['C']:.3f} (D - {fit['k']:.2f})$^{{3/2}}$")
    ax.set_xlabel("orifice D [d]")
    ax.set_ylabel(r"flow rate Q [$d\sqrt{Gd}$]")
    ax.legend(fontsize=7)
    ax.set_title("Beverloo: Q = C (D - k d)$^{3/2}$", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="the stored run (D = 3 ... 10, finer mesh)")
    parser.add_argument("--out", type=pathlib.Path, default=None, help="output folder")
    args = parser.parse_args(argv)
    if args.full:
        orifices, maxh, orifice_maxh, out = (3.0, 4.0, 5.0, 6.0, 8.0, 10.0), 2.0, 0.25, HERE / "silo"
    else:
        orifices, maxh, orifice_maxh, out = (4.0, 6.0, 8.0), 3.0, 0.5, pathlib.Path(".")
    if args.out is not None:
        out = args.out
    print("    D  Q_nonlocal Q_nl(d0.1)  Q_local  stag_nl  stag_loc  nl ok? loc ok?  secs")
    return run(orifices, maxh, orifice_maxh, out)


if __name__ == "__main__":
    main()
