"""Benchmark: the finite-element fluidity solve at ~1e6 degrees of freedom, against baselines in the same run.

The problem is the annulus R <= r <= 2R (R = 10 d) meshed in 2D with mu = S (R/r)**2, P = 1, S = 0.4
(kk2012 disks), g = g_loc on the inner wall and zero flux on the outer one; its exact solution is the 1D
polar profile (``ngflow.solve(AnnularShear(wall_stress=S, outer_wall="zero_flux"))``), so every line also
reports the error against it.

The measured method: P2 elements on a coarse mesh (maxh = 1) refined uniformly 4 times (1 016 272 dofs),
conjugate gradients preconditioned by geometric multigrid over the refinements. Baselines at a quarter of
the size (3 refinements, 254 824 dofs), where they still run in seconds: the same multigrid solve, a sparse
Cholesky factorisation (NGSolve's "sparsecholesky"), and CG preconditioned by Jacobi (the "local"
preconditioner). Times are wall-clock seconds of ``ngflow.solve`` (meshing, refinement, assembly and solve;
the per-phase split is printed too). With ``--threads`` the large solve is repeated inside NGSolve's
TaskManager (2 threads here); the load average is printed because busy cores slow threaded runs most.

    python benchmarks/fem.py              # about a minute
    python benchmarks/fem.py --direct-large   # also factorise the 1e6-dof system (memory ~ 2 GB)

Goal (issue 9): ~1e6 dofs in <= 10 s on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.interpolate import CubicSpline

import ngflow
from ngflow import fem

R, S = 10.0, 0.4


def problem():
    return fem.FluidityProblem(fem.geometry.annulus(R, 2 * R), mu=lambda x, y: S * R * R / (x * x + y * y),
                               boundary={"inner": "local", "outer": "zero_flux"})


def reference():
    res = ngflow.solve(ngflow.AnnularShear(radius=R, wall_stress=S, outer_wall="zero_flux"), points=4000)
    spline = CubicSpline(res.x, res.fluidity)
    return lambda x, y: spline(np.hypot(x, y))


def run(label, ref, **options):
    t0 = time.perf_counter()
    res = ngflow.solve(problem(), order=2, maxh=1.0, **options)
    elapsed = time.perf_counter() - t0
    if not res.success:
        raise SystemExit(f"{label}: {res.message}")
    err = res.compare(ref)["relative_l2"]
    t = res.extra["timings"]
    split = " ".join(f"{k} {t.get(k, 0.0):5.2f}" for k in ("mesh", "refine", "assemble", "solve"))
    print(f"{label:<34} {res.scalars['ndof']:>9d} {res.niter:>6d} {elapsed:8.2f}   {err:9.2e}   [{split}]",
          flush=True)
    return elapsed


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", action="store_true", help="repeat the large solve with NGSolve threads")
    parser.add_argument("--direct-large", action="store_true", help="also factorise the 1e6-dof system")
    args = parser.parse_args(argv)

    ref = reference()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'method':<34} {'dofs':>9} {'iter':>6} {'time [s]':>8}   {'rel. L2':>9}   [phases, s]")
    run("warm-up (small)", ref, refinements=1)
    mg_small = run("multigrid CG, 3 refinements", ref, refinements=3, preconditioner="multigrid")
    direct_small = run("sparse Cholesky, 3 refinements", ref, refinements=3, preconditioner="direct")
    jacobi_small = run("Jacobi CG, 3 refinements", ref, refinements=3, preconditioner="local", maxiter=20000)
    mg_large = run("multigrid CG, 4 refinements", ref, refinements=4, preconditioner="multigrid")
    if args.threads:
        threaded = run("multigrid CG, 4 refinements, threads", ref, refinements=4, threads=True)
    if args.direct_large:
        direct_large = run("sparse Cholesky, 4 refinements", ref, refinements=4, preconditioner="direct")

    print()
    print(f"at 254 824 dofs: sparse Cholesky / multigrid = {direct_small / mg_small:.1f}x, "
          f"Jacobi CG / multigrid = {jacobi_small / mg_small:.1f}x")
    print(f"1e6 dofs / 2.5e5 dofs with multigrid: {mg_large / mg_small:.1f}x the time for 4x the dofs")
    if args.threads:
        print(f"threads: {mg_large / threaded:.2f}x faster than serial")
    if args.direct_large:
        print(f"at 1 016 272 dofs: sparse Cholesky / multigrid = {direct_large / mg_large:.1f}x")
    print(f"goal: 1e6 dofs <= 10 s: {'met' if mg_large <= 10.0 else 'not met'} ({mg_large:.2f} s)")


if __name__ == "__main__":
    main()
