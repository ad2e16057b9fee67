"""Figures 2 and 3 of Kamrin & Koval (2012) from the nonlocal granular fluidity model, in one script.

The model (Kamrin & Koval, PRL 108, 178301, 2012)::

    g = gamma_dot / mu,       g_loc = H(mu - mu_s) (mu - mu_s) / (b mu t_i),   t_i = sqrt(m / P)   (eq. 3)
    xi = A d ((1 + H(mu_s - mu)) / |mu - mu_s|)**alpha                                          (eq. 4)
    laplacian(g) = (g - g_loc) / xi**2                                                          (eq. 5)

with mu_s = 0.26, b = 1.05, A = 0.31, alpha = 0.6 (2D disks), rough walls g = g_loc, in the stress fields
of annular shear (tau ~ 1/r^2, R/d = 25 ... 200, V = 0.00025 ... 2.5), planar shear with gravity
(H = 40 d, w_g = 0.04, 0.08, 0.16) and the vertical chute (W = 40 d, w_g = 0.0175, 0.02, 0.0225).
Figure 3(d) inverts the model's own profiles for xi^2 = (g - g_loc)/laplacian(g) and compares with eq. (4).

Run::

    python examples/paper_figures.py [OUT_DIR]        # default ./paper-figures-example

It writes fig2a.png ... fig3d.png, the CSV of each panel, summary.json and report.md (the same files as
``ngflow paper --with-local``, without the overview page), and prints the checks. About 3 s.
"""

import sys

from ngflow import single_threaded_blas
from ngflow.reproduction.paper import compute_paper
from ngflow.io.atomic import write_folder
from ngflow.plotting.figures import render_paper_figures


def main(out="paper-figures-example"):
    with single_threaded_blas():   # small eigen-solves: BLAS threads would only wait
        data = compute_paper(with_local=True)
    files = data.text_files()
    files.update(render_paper_figures(data, dpi=100, overview=False))
    write_folder(out, files, replace=True)   # whole: the old folder stays until the new one is complete
    print(f"computed all curves in {data.seconds:.3f} s; wrote {len(files)} files to {out}/")
    for row in data.summary["checks"]["rate_independence"]["steps"]:
        print(f"  V {row['from']:g} -> {row['to']:g}: mu_wall changes by {row['mu_wall_change']:.2e}, "
              f"shape of gdot/gdot_wall by {row['shape_change']:.2e}")
    for row in data.summary["checks"]["xi_round_trip"]:
        print(f"  fig3d {row['case']}: xi^2 within {row['max_relative_error']:.1e} of eq. (4) "
              f"for mu in [{row['mu_min']:.3f}, {row['mu_max']:.3f}]")


if __name__ == "__main__":
    main(*sys.argv[1:2])
