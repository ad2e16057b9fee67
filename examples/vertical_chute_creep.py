"""Vertical chute flow: the nonlocal model creeps where the local mu(I) law predicts a rigid plug.

Equations (Kamrin & Koval 2012, eqs. 3-5): in a chute of width W between rough walls, vertical force balance
gives mu(x) = w_g |x| with P = P_wall; the fluidity solves xi(mu)**2 g'' = g - g_loc(mu) with g = g_loc at the
walls, gamma_dot = mu g, and the downward speed v(x) = int_{|x|}^{W/2} gamma_dot. The local law instead gives
gamma_dot = (mu - mu_s)/b for mu > mu_s and zero elsewhere: a plug of width 2 mu_s/w_g in the middle.

Parameters: W = 40 d, w_g = 0.0175, 0.02, 0.0225 (figure 3c of the paper), material kk2012-disks.

Run:  python examples/vertical_chute_creep.py
Reference: K. Kamrin and G. Koval, Phys. Rev. Lett. 108, 178301 (2012), figure 3(c).
"""

import numpy as np

import ngflow


def main():
    mat = ngflow.MATERIALS["kk2012-disks"]
    half = 20.0
    print(f"{'w_g':>7s} {'v_centre':>11s} {'local v_centre':>15s} {'plug half-width':>16s} "
          f"{'gdot in plug':>13s}")
    for weight in (0.0175, 0.02, 0.0225):
        res = ngflow.solve(ngflow.VerticalChute(width=2 * half, weight=weight))
        assert res.success, res.message
        plug = mat.mu_s / weight
        # local law: gdot = (w x - mu_s)/b for x > plug, so v(0) = [w (h^2 - plug^2)/2 - mu_s (h - plug)] / b
        v_local = (weight * (half ** 2 - plug ** 2) / 2 - mat.mu_s * (half - plug)) / mat.b
        creep = np.interp(plug / 2, res.x, res.shear_rate)   # the local law says exactly zero here
        print(f"{weight:7.4f} {res.scalars['center_velocity']:11.5f} {v_local:15.5f} {plug:16.3f} "
              f"{creep:13.3e}")


if __name__ == "__main__":
    main()
