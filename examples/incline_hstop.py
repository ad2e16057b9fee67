"""Flow down an incline in the dynamic form: the stopping height H_stop(theta), three ways, and the Bagnold limit.

Equations (Henann & Kamrin, PRL 2014; Kamrin & Henann, Soft Matter 2015). A layer 0 <= z <= H on a plane
inclined at theta has mu = tan(theta) and P = rho g cos(theta) (H - z); the fluidity obeys

    t0 dg/dt = A^2 d^2 g'' - (mu_s - mu) g - b sqrt(rho_s d^2 / P) mu g^2,     g(0) = 0,  g'(H) = 0,

and the velocity u' = mu g. g = 0 is always a solution; it loses stability when the smallest eigenvalue of
-A^2 d^2 g'' - (tan(theta) - mu_s) g crosses zero, i.e. for H > H_stop = (pi/2) A d / sqrt(tan(theta) - mu_s).
Printed here: H_stop from that eigenvalue (analysis.threshold.stopping_height), from the closed form, and at
25 degrees by bisection on arrest in transient runs of the full solver (momentum, elasticity, fluidity); then
the steady surface velocity against H at 25 degrees: zero below H_stop, growing from zero above it, and tending
to the local law's Bagnold profile u ~ H^1.5 - (H - z)^1.5 (the deficit falls like 1/H); and Pouliquen's flow
rule, the Froude number u_mean / sqrt(g H) against H / H_stop at three angles (packing fraction 0.6), beside
its thick-layer Bagnold value: the ratio depends on H / H_stop alone, so with the linear local law the rule
does not collapse onto one line Fr = beta H / H_stop (a saturating mu(I) law would be needed).

Parameters: glass beads, mu_s = 0.3819, b = 0.9377, A = 0.48 (preset "glass-beads-dynamic"); lengths in d,
stresses in rho g d, velocities in d / t_i at that stress.

Run:  python examples/incline_hstop.py [--plot FLOW_RULE.png]     (a few seconds)

Reference: K. Kamrin and D. L. Henann, "Nonlocal modeling of granular flows down inclines", Soft Matter 11,
179 (2015); expected H_stop: 5.07 d at 22 deg, 2.60 d at 25 deg, 1.71 d at 30 deg.
"""

from __future__ import annotations

import ngflow
from ngflow.analysis import threshold as th
from ngflow.cases import InclinedLayer


def main(plot=None):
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

    ratios = [0.9, 1.2, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0, 40.0]
    rules = {angle: th.flow_rule(angle, ratios) for angle in angles}
    print("\nflow rule (Fr = u_mean / sqrt(g H), packing fraction 0.6):  H/H_stop   " +
          "   ".join(f"Fr at {a:g} deg" for a in angles) + "   Fr / Fr_Bagnold")
    for k, ratio in enumerate(ratios):
        cells = "   ".join(f"{rules[a]['froude'][k]:13.5g}" for a in angles)
        bag = rules[angles[0]]["bagnold_froude"][k]
        print(f"{'':58s}{ratio:8.2f}   {cells}   {rules[angles[0]]['froude'][k] / bag:13.4f}")
    if plot:
        from ngflow.io.atomic import write_atomic
        from ngflow.plotting.dynamics import plot_flow_rule, png

        write_atomic(plot, png(plot_flow_rule(rules).figure))
        print(f"flow rule drawn to {plot}")
    return h_eig, h_run, rules


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="H_stop and the flow rule of inclined layers")
    parser.add_argument("--plot", metavar="FILE", help="draw the flow rule as PNG to FILE")
    main(parser.parse_args().plot)
