"""Flow down an incline in the dynamic form: the stopping height H_stop(theta), three ways, and the Bagnold limit.

Equations (Henann & Kamrin, PRL 2014; Kamrin & Henann, Soft Matter 2015). A layer 0 <= z <= H on a plane
inclined at theta has mu = tan(theta) and P = rho g cos(theta) (H - z); the fluidity obeys

    t0 dg/dt = A^2 d^2 g'' - (mu_s - mu) g - b sqrt(rho_s d^2 / P) mu g^2,     g(0) = 0,  g'(H) = 0,

and the velocity u' = mu g. g = 0 is always a solution; it loses stability when the smallest eigenvalue of
-A^2 d^2 g'' - (tan(theta) - mu_s) g crosses zero, i.e. for H > H_stop = (pi/2) A d / sqrt(tan(theta) - mu_s).
Printed here: H_stop from that eigenvalue (analysis.threshold.stopping_height), from the closed form, and at
25 degrees by bisection on arrest in transient runs of the full solver (momentum, elasticity, fluidity); then
the steady surface velocity against H at 25 degrees: zero below H_stop, growing from zero above it, and tending
to the local law's Bagnold profile u ~ H^1.5 - (H - z)^1.5 (the deficit falls like 1/H).

Parameters: glass beads, mu_s = 0.3819, b = 0.9377, A = 0.48 (preset "glass-beads-dynamic"); lengths in d,
stresses in rho g d, velocities in d / t_i at that stress.

Run:  python examples/incline_hstop.py          (a few seconds)

Reference: K. Kamrin and D. L. Henann, "Nonlocal modeling of granular flows down inclines", Soft Matter 11,
179 (2015); expected H_stop: 5.07 d at 22 deg, 2.60 d at 25 deg, 1.71 d at 30 deg.
"""

from __future__ import annotations

import ngflow
from ngflow.analysis import threshold as th
from ngflow.cases import InclinedLayer


def main():
    angles = [22.0, 25.0, 30.0]
    print("H_stop (d)      eigenvalue     closed form")
    for angle in angles:
        print(f"  {angle:4.1f} deg   {th.stopping_height(angle):12.6f}   {th.stopping_height_formula(angle):12.6f}")
    h_eig = th.stopping_height(25.0)
    h_run = th.stopping_height_by_arrest(25.0, bracket=(0.9 * h_eig, 1.1 * h_eig), tol=2e-3)
    print(f"  25.0 deg by bisection on arrest in transient runs: {h_run:.4f} d "
          f"(eigenvalue {h_eig:.4f} d, difference {h_run / h_eig - 1:+.1e})")

    print("\nsteady flow at 25 deg:  H/H_stop   surface velocity   u_surface / u_Bagnold   status")
    for ratio in (0.9, 1.05, 1.5, 3.0, 10.0, 40.0):
        case = InclinedLayer(thickness=ratio * h_eig, angle=25.0)
        res = ngflow.solve(case, points=600)
        u = res.scalars["drive_velocity"]
        bagnold = float(case.bagnold_velocity(case.thickness))
        print(f"                        {ratio:8.2f}   {u:16.6g}   {u / bagnold:21.4f}   "
              f"{'rest' if res.status == 20 else 'flowing'}")
    return h_eig, h_run


if __name__ == "__main__":
    main()
