"""Rate independence in annular shear: as the wall speed falls, the flow's shape stops depending on it.

In the nonlocal granular fluidity model (Kamrin & Koval, PRL 108, 178301, 2012), wherever mu < mu_s the
local fluidity vanishes and eq. (5) becomes linear and homogeneous::

    laplacian(g) = g / xi(mu)**2          (g = gamma_dot / mu, no g_loc term)

so any multiple of a solution is a solution: the *scaled* shear rate gamma_dot(r)/gamma_dot(R) is set by the
stress field alone. In the annulus R <= r <= 2R, tau = S (R/r)^2 and P = P_wall; as V -> 0, S -> mu_s
(with rough walls g = g_loc) and mu(r) -> mu_s (R/r)^2, below yield almost everywhere, while the flow
never vanishes (fig. 2b of the paper: the same range of mu, a completely different range of I).

Parameters: R/d = 50, V = 2.5, 0.25, ..., 2.5e-6 (in d sqrt(P_wall/m)), material kk2012-disks
(mu_s = 0.26, b = 1.05, A = 0.31, alpha = 0.6).

Run::

    python examples/annular_shear_rate_independence.py [--png FILE]

It prints, per decade of V: mu at the wall, mu at the outer wall, and how much mu_wall and the shape
ln(gamma_dot/gamma_dot_wall) on R <= r <= 1.8R change from the previous decade; both shrink about tenfold
per decade. With --png it draws gamma_dot/gamma_dot_wall against r for every speed. Under a second.
"""

import argparse

import numpy as np

import ngflow
from ngflow.reproduction.paper import rate_independence

RADIUS = 50.0
SPEEDS = (2.5, 0.25, 0.025, 0.0025, 0.00025, 2.5e-5, 2.5e-6)


def main(argv=None):
    parser = argparse.ArgumentParser(description="rate independence in annular shear")
    parser.add_argument("--png", help="draw gamma_dot/gamma_dot_wall vs r to this PNG file")
    args = parser.parse_args(argv)
    results = [ngflow.solve(ngflow.AnnularShear(radius=RADIUS, wall_speed=v)).raise_for_status() for v in SPEEDS]
    steps = rate_independence(results, radius=RADIUS)["steps"]
    print(f"annular shear, R/d = {RADIUS:g}; mu_s (R/r)^2 at the outer wall is {0.26 / 4:.4f}")
    print(f"{'V':>10} {'mu(R)':>10} {'mu(2R)':>10} {'d mu(R)':>10} {'d shape':>10}")
    for i, res in enumerate(results):
        dmu = f"{steps[i - 1]['mu_wall_change']:10.2e}" if i else " " * 10
        dsh = f"{steps[i - 1]['shape_change']:10.2e}" if i else " " * 10
        print(f"{res.case.wall_speed:10.2g} {res.mu[0]:10.6f} {res.mu[-1]:10.6f} {dmu} {dsh}")
    if args.png:
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        fig = Figure(figsize=(5, 3.6), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        for res in results:
            ratio = res.shear_rate / res.shear_rate[0]
            ax.semilogy(res.x / RADIUS, np.where(ratio > 0, ratio, np.nan), label=f"V = {res.case.wall_speed:g}")
        ax.set_xlabel("r / R")
        ax.set_ylabel(r"$\dot\gamma / \dot\gamma_{wall}$")
        ax.set_ylim(1e-12, 2)
        ax.legend(fontsize=7, frameon=False)
        fig.savefig(args.png, dpi=110)
        print(f"wrote {args.png}")
    return results


if __name__ == "__main__":
    main()
