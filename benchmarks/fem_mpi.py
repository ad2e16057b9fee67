"""Benchmark: the 1e6-dof fluidity solve of benchmarks/fem.py on MPI ranks, against one process, in one run.

The problem is that of ``benchmarks/fem.py``: the annulus R <= r <= 2R (R = 10 d), mu = S (R/r)**2,
S = 0.4, P = 1 (kk2012 disks), g = g_loc on the inner wall, zero flux on the outer one; exact solution
the 1D polar profile, against which every line reports the relative L2 error. P2 on a coarse mesh
(maxh = 1) refined 4 times: 1 016 272 dofs. Each line is a fresh process (or set of ranks):

- ``serial``: ``ngflow.solve`` without ``comm`` (NGSolve's refinement, multigrid CG: benchmarks/fem.py's
  measured line), and the same with ``preconditioner="bddc"`` (the preconditioner of the MPI runs);
- ``mpi N``: ``mpiexec -n N`` with ``comm=MPI.COMM_WORLD`` (rank 0 meshes and distributes, netgen refines
  the parts, BDDC CG; docs/fem-mpi.md). NGSolve's rank 0 keeps no elements, so ``-n 2`` solves on one
  process (rank 1) and ``-n 3`` is the first run with two parts, three processes on this 2-core machine.

Times are wall-clock seconds of the ``ngflow.solve`` call (the slowest rank), with its phases (mesh:
meshing on rank 0 and distribution; refine: netgen's refinements and curving; assemble; solve). The load
average is printed before each line: the machine is shared, and busy cores slow MPI runs most (MPICH's
ranks poll while they wait).

    python benchmarks/fem_mpi.py                    # serial (2), mpi 1, 2, 3; 2-4 minutes on the shared machine
    python benchmarks/fem_mpi.py --ranks 2 --refinements 3     # one MPI line at 254 824 dofs
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time

HERE = os.path.abspath(__file__)
R, S = 10.0, 0.4


def worker(refinements: int, use_mpi: bool, preconditioner: str) -> None:
    """Solve once (on every rank under mpiexec) and print one JSON line from rank 0."""
    import numpy as np
    from scipy.interpolate import CubicSpline

    import ngflow
    from ngflow import fem

    comm = None
    if use_mpi:
        from mpi4py import MPI

        comm = MPI.COMM_WORLD
    res1d = ngflow.solve(ngflow.AnnularShear(radius=R, wall_stress=S, outer_wall="zero_flux"), points=4000)
    spline = CubicSpline(res1d.x, res1d.fluidity)
    problem = fem.FluidityProblem(fem.geometry.annulus(R, 2 * R), mu=lambda x, y: S * R * R / (x * x + y * y),
                                  boundary={"inner": "local", "outer": "zero_flux"})
    if comm is not None:
        comm.Barrier()
    t0 = time.perf_counter()
    res = ngflow.solve(problem, order=2, maxh=1.0, refinements=refinements, preconditioner=preconditioner,
                       comm=comm)
    elapsed = time.perf_counter() - t0
    if comm is not None:
        from mpi4py import MPI

        elapsed = comm.allreduce(elapsed, op=MPI.MAX)
    error = res.compare(lambda x, y: spline(np.hypot(x, y)))["relative_l2"]
    line = {"success": res.success, "ndof": res.scalars["ndof"], "niter": res.niter, "time": elapsed,
            "error": error, "preconditioner": res.extra["preconditioner"], "timings": res.extra["timings"],
            "ranks": 1 if comm is None else comm.size}
    if comm is None or comm.rank == 0:
        print("RESULT " + json.dumps(line), flush=True)


def launch(label: str, refinements: int, ranks: int | None, preconditioner: str = "multigrid") -> float | None:
    cmd = [sys.executable, HERE, "--worker", "--refinements", str(refinements), "--preconditioner", preconditioner]
    if ranks is not None:
        mpiexec = shutil.which("mpiexec", path=os.pathsep.join([os.path.dirname(sys.executable),
                                                                os.environ.get("PATH", "")]))
        if mpiexec is None:
            raise SystemExit("no mpiexec: pip install 'ngflow[mpi]'")
        cmd = [mpiexec, "-n", str(ranks), *cmd, "--mpi"]
    load = os.getloadavg()[0]
    out = subprocess.run(cmd, check=False, capture_output=True, text=True,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    lines = [s for s in out.stdout.splitlines() if s.startswith("RESULT ")]
    if out.returncode != 0 or not lines:
        print(f"{label}: failed\n{out.stderr[-2000:]}", flush=True)
        return None
    r = json.loads(lines[0][len("RESULT "):])
    t = r["timings"]
    split = " ".join(f"{k} {t.get(k, 0.0):5.2f}" for k in ("mesh", "refine", "assemble", "solve"))
    print(f"{label:<22} {load:5.1f} {r['ndof']:>9d} {r['preconditioner']:>10} {r['niter']:>5d} {r['time']:8.2f}"
          f"   {r['error']:9.2e}   [{split}]", flush=True)
    return r["time"]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--refinements", type=int, default=4, help="of the coarse mesh (4: 1 016 272 dofs)")
    parser.add_argument("--ranks", type=int, nargs="*", default=[1, 2, 3], help="MPI runs to make")
    parser.add_argument("--no-serial", action="store_true", help="skip the serial line")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--mpi", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--preconditioner", default="multigrid", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        worker(args.refinements, args.mpi, args.preconditioner)
        return
    print(f"annulus P2, maxh 1, {args.refinements} refinements; {os.cpu_count()} cores")
    print(f"{'run':<22} {'load':>5} {'dofs':>9} {'precond':>10} {'iter':>5} {'time [s]':>8}   {'rel. L2':>9}"
          f"   [phases, s]")
    times = {}
    if not args.no_serial:
        times["serial"] = launch("serial, multigrid", args.refinements, None)
        times["serial bddc"] = launch("serial, bddc", args.refinements, None, "bddc")
    for n in args.ranks:
        times[n] = launch(f"mpiexec -n {n}", args.refinements, n)
    print()
    base = times.get(1)
    for n in args.ranks:
        if base and times.get(n) and n != 1:
            print(f"mpiexec -n {n} / -n 1: {times[n] / base:.2f}x the time")
    for name in ("serial", "serial bddc"):
        if times.get(name) and base:
            print(f"mpiexec -n 1 / {name}: {base / times[name]:.2f}x the time")


if __name__ == "__main__":
    main()
