"""Benchmark: transient start-up and the H_stop curve, each beside a baseline measured in the same run.

1. Start-up to steady state at 400 nodes: annular shear R = 20 of the dynamic form (disks), wall speed ramped
   to 1 (1 - exp(-t^2)), run until every relative rate is below 1e-8, at rtol 1e-4 (the end state is the
   steady state whatever the tolerance: it only sets the path). ngflow's BDF2 (residual form, analytic banded
   Jacobian) against scipy.integrate.solve_ivp(method="BDF") on the same semi-discretisation (lumped dg/dt
   weights, so that the mass is triangular and the system can be written dy/dt = f(t, y); the wall values
   are eliminated), to the same final time and tolerances. Both end states are compared with the steady
   solver on the same nodes. Goal: ngflow <= 2 s.
2. H_stop(theta) at 20 angles (glass beads, g = 0 base, zero-flux surface) by the eigenvalue test
   (analysis.threshold.stopping_height), against the closed form; the baseline is the same Brent iteration on
   the same finite-volume operator with a dense symmetric eigensolver (scipy.linalg.eigvalsh), timed on 4 of
   the angles (it takes seconds per angle) and compared per angle. Goal: <= 5 s.

    python benchmarks/transient.py            # both (about ten seconds, most of it the baselines)
    python benchmarks/transient.py --quick    # fewer angles, a shorter start-up
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np
import scipy.linalg
import scipy.sparse
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import ngflow
from ngflow.analysis import threshold as th
from ngflow.solvers import transient as tr
from ngflow.solvers.dynamic import solve_dynamic

DISKS_DYNAMIC = dataclasses.replace(ngflow.MATERIALS["kk2012-disks"], model="dynamic", alpha=0.5, xi_form="hk2013",
                                    name="kk2012-disks (dynamic form)")


def ramp(t):
    return -math.expm1(-t * t)


def baseline_rhs(problem: tr.TransientProblem):
    """``dy/dt = f(t, y)`` on the differential unknowns of a lumped-mass problem (wall values eliminated).

    The mass is triangular: the elastic rows give d rho/dt, the fluidity rows dg/dt (each diagonal), and the
    momentum rows dv/dt once d rho/dt is known (the damping term); three residual evaluations per call.
    """
    free = ~problem.algebraic
    idx_free = np.nonzero(free)[0]
    iv, ig, ir = problem.iv, problem.ig, problem.ir
    sqrt_j = problem.op.sqrtJ
    base = np.zeros(problem.size)

    def full(t, yd):
        y = base.copy()
        y[idx_free] = yd
        return problem.consistent_walls(t, y)

    def f(t, yd):
        y = full(t, yd)
        ydot = np.zeros(problem.size)
        r0 = problem.residual(t, y, ydot)
        ydot[ir] = -r0[ir] / problem.elastic_mass
        reg, _, _ = ngflow.rheology.fluidity_terms_split(y[ig], problem.fields(y)[4], problem.material)
        mass, _ = problem._mass(reg)
        fr = problem.fluid_rows
        ydot[ig[fr]] = r0[ig[fr]] / (problem.lumped[fr] * mass[fr] * sqrt_j[fr])
        r1 = problem.residual(t, y, ydot)
        moving = ~problem.dirichlet_v
        ydot[iv[moving]] = -r1[iv[moving]] / (problem.density * problem.dual[moving])
        return ydot[idx_free]

    r, c = problem._jacobian_pattern()
    width = problem.lower + problem.upper
    pattern = scipy.sparse.diags([np.ones(problem.size - abs(k)) for k in range(-width, width + 1)],
                                 list(range(-width, width + 1)), format="csr")
    return f, full, idx_free, pattern[idx_free][:, idx_free]


def start_up(points, quick):
    case = ngflow.AnnularShear(radius=20, wall_speed=1.0, material=DISKS_DYNAMIC)
    rtol = 1e-4
    t0 = time.perf_counter()
    res = tr.solve_transient(case, 800.0, points=points, wall_speed=ramp, seed=1e-2, stop_when_steady=1e-8,
                             rtol=rtol, lumped_mass=True)
    t_ng = time.perf_counter() - t0
    steady = solve_dynamic(case, mesh=res.x)
    err_ng = np.max(np.abs(res.velocity[-1] - steady.velocity)) / np.max(steady.velocity)
    t_end = res.scalars["t_final"]
    print(f"start-up, annular R = 20 (dynamic form), {points} nodes, rtol {rtol:g}:")
    print(f"  ngflow BDF2        {t_ng:8.2f} s  {res.scalars['steps']:6d} steps  t_end {t_end:7.1f}  "
          f"|v - v_steady|/max v = {err_ng:.1e}   (goal <= 2 s: {t_ng / 2.0:.2f} of it)")
    if quick:
        t_end = min(t_end, 50.0)
    problem = tr.TransientProblem(case, res.x, wall_speed=ramp, lumped_mass=True)
    f, full, idx_free, sparsity = baseline_rhs(problem)
    y0 = tr._initial(problem, "rest", 1e-2)
    t0 = time.perf_counter()
    sol = solve_ivp(f, (0.0, t_end), y0[idx_free], method="BDF", rtol=rtol, atol=1e-8, jac_sparsity=sparsity)
    t_ivp = time.perf_counter() - t0
    y_end = full(t_end, sol.y[:, -1])
    v_ivp = y_end[problem.iv]
    ref = res.velocity[-1] if not quick else tr.solve_transient(case, t_end, mesh=res.x, wall_speed=ramp, seed=1e-2,
                                                                 rtol=rtol, lumped_mass=True).velocity[-1]
    err_ivp = np.max(np.abs(v_ivp - (steady.velocity if not quick else ref))) / np.max(steady.velocity)
    print(f"  solve_ivp BDF      {t_ivp:8.2f} s  {sol.t.size - 1:6d} steps  t_end {t_end:7.1f}  "
          f"|v - v_{'steady' if not quick else 'ngflow'}|/max v = {err_ivp:.1e}   ({sol.message})")
    print(f"  ratio solve_ivp / ngflow: {t_ivp / t_ng:.1f}x" if not quick else
          f"  (quick: solve_ivp to t = {t_end:g} only)")


def lowest_dense(problem, n):
    """The smallest eigenvalue of the same finite-volume operator as threshold._lowest, by a dense solver."""
    x = np.linspace(problem.a, problem.b, n)
    h = x[1] - x[0]
    vol = np.full(n, h)
    vol[[0, -1]] = 0.5 * h
    a2 = problem.length ** 2
    e = problem.excess(x)
    diag = a2 * 2.0 / h * np.ones(n)
    diag[[0, -1]] = a2 / h
    diag = diag - e * vol
    keep = np.ones(n, dtype=bool)
    keep[0] = problem.ends[0] != "zero"
    keep[-1] = problem.ends[1] != "zero"
    idx = np.nonzero(keep)[0]
    k = np.diag(diag[idx] / vol[idx]) + np.diag(-a2 / h / np.sqrt(vol[idx[:-1]] * vol[idx[1:]]), 1)
    k = k + np.triu(k, 1).T
    return scipy.linalg.eigvalsh(k, subset_by_index=[0, 0])[0]


def h_stop_dense(angle, points):
    mat = ngflow.MATERIALS["glass-beads-dynamic"]
    excess = math.tan(math.radians(angle)) - mat.mu_s

    def lam(height):
        problem = th.EigenProblem(0.0, height, lambda x: np.full(np.shape(x), excess), mat.A, False, ("zero", "flux"))
        return (4.0 * lowest_dense(problem, 2 * points - 1) - lowest_dense(problem, points)) / 3.0

    lo, hi = 1e-3 * mat.A, mat.A
    while lam(hi) >= 0:
        lo, hi = hi, 2 * hi
    return brentq(lam, lo, hi, xtol=1e-300, rtol=1e-12)


def h_stop_curve(n_angles, points, n_dense=4):
    angles = np.linspace(21.5, 35.0, n_angles)
    t0 = time.perf_counter()
    curve = th.threshold_curve("incline", angles, points=points)
    t_ng = time.perf_counter() - t0
    subset = angles[:: max(1, n_angles // n_dense)][:n_dense]
    t0 = time.perf_counter()
    dense = np.array([h_stop_dense(a, points) for a in subset])
    t_dense = (time.perf_counter() - t0) / subset.size
    formula = np.array([th.stopping_height_formula(a) for a in subset])
    dev = np.max(np.abs(curve.critical / curve.formula - 1))
    dev_dense = np.max(np.abs(dense / formula - 1))
    print(f"H_stop curve, {n_angles} angles in [21.5, 35] deg, {points} + {2 * points - 1} nodes (Richardson):")
    print(f"  ngflow (eigh_tridiagonal)  {t_ng:8.3f} s for {n_angles} angles ({t_ng / n_angles * 1e3:.1f} ms each)  "
          f"max |H/H_formula - 1| = {dev:.1e}   (goal <= 5 s: {t_ng / 5.0:.3f} of it)")
    print(f"  dense eigvalsh, same Brent {t_dense:8.3f} s per angle ({subset.size} angles)       "
          f"max |H/H_formula - 1| = {dev_dense:.1e}")
    print(f"  ratio per angle, dense / ngflow: {t_dense / (t_ng / n_angles):.0f}x")
    for a, h, f in list(zip(angles, curve.critical, curve.formula))[:: max(1, n_angles // 5)]:
        print(f"    theta = {a:6.2f} deg: H_stop = {h:.6f} d (formula {f:.6f})")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer angles, the baseline on a shorter run")
    args = ap.parse_args(argv)
    from ngflow._threads import single_threaded_blas

    # everything single-threaded: on the 2-core reference machine BLAS threads only wait on each other at these
    # sizes (the dense baseline took 23 s per angle instead of 0.9 s with other jobs running)
    with single_threaded_blas():
        start_up(400, args.quick)
        h_stop_curve(8 if args.quick else 20, 400, 2 if args.quick else 4)


if __name__ == "__main__":
    main()
