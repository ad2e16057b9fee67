"""Benchmark: computing every model curve of Kamrin & Koval (2012), figures 2 and 3 (no plotting).

Times :func:`ngflow.reproduction.paper.compute_paper` (14 nonlocal solves at N = 2000 nodes, the local law, and the
three xi inversions of fig. 3d) over several repeats and prints the median and its ratio to the goal of
issue 3 (all curves of both figures well under 1 s). Also the two parts alone: the 14 solves, and the
three profile inversions of :func:`ngflow.analysis.locus.locus_from_result`.

    python benchmarks/paper.py                    # 7 repeats, BLAS threads as the environment sets them
    python benchmarks/paper.py --blas-threads 1   # single-threaded BLAS

The matrices of the xi inversion are at most 245 x 245; on a loaded machine a multi-threaded BLAS can
spend far longer waiting for its threads than computing (measured on a shared 2-core machine: median
~140 ms single-threaded, 0.25-4 s with OpenBLAS's default threads while other jobs ran).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

GOAL_SECONDS = 1.0


def _cases(ngflow, paper):
    return ([ngflow.AnnularShear(radius=r, wall_speed=paper.ANNULAR_SPEED) for r in paper.ANNULAR_RADII]
            + [ngflow.AnnularShear(radius=paper.RATE_RADIUS, wall_speed=v) for v in paper.ANNULAR_SPEEDS]
            + [ngflow.PlanarShear(height=paper.PLANAR_HEIGHT, weight=w, wall_speed=paper.PLANAR_SPEED)
               for w in paper.PLANAR_WEIGHTS]
            + [ngflow.VerticalChute(width=paper.CHUTE_WIDTH, weight=w) for w in paper.CHUTE_WEIGHTS])


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats (default 7)")
    parser.add_argument("--blas-threads", type=int, default=None,
                        help="set OPENBLAS/OMP/MKL thread counts before numpy loads (default: leave them)")
    args = parser.parse_args(argv)
    if args.blas_threads is not None:
        if "numpy" in sys.modules:
            parser.error("--blas-threads must be set before numpy is imported")
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)
    import ngflow
    import contextlib

    from ngflow import single_threaded_blas
    from ngflow.reproduction import paper
    from ngflow.analysis.locus import locus_from_result

    paper.compute_paper()                       # warm-up: imports, mesh cache
    cases = _cases(ngflow, paper)
    results = [ngflow.solve(c) for c in cases]
    wanted = [("annular", "radius", 50.0), ("planar", "weight", 0.04), ("chute", "weight", 0.0225)]
    inverted = [next(r for r in results if r.case.name == name and getattr(r.case, attr) == value
                     and getattr(r.case, "wall_speed", 2.5) == 2.5) for name, attr, value in wanted]
    rows = [("all curves (compute_paper)", lambda: paper.compute_paper()),
            ("all curves + local law (--with-local)", lambda: paper.compute_paper(with_local=True)),
            (f"the {len(cases)} nonlocal solves alone", lambda: [ngflow.solve(c) for c in cases]),
            ("the 3 xi inversions of fig. 3d alone", lambda: [locus_from_result(r) for r in inverted])]
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    print(f"ngflow paper benchmark: median of {args.repeats} repeats (goal: all curves < {GOAL_SECONDS:g} s; "
          f"BLAS threads: {threads}; {os.cpu_count()} CPUs)")
    # as `ngflow paper` does: single-threaded BLAS for the small eigen-solves, unless threads were asked for
    for name, fn in rows:
        with single_threaded_blas() if args.blas_threads is None else contextlib.nullcontext():
            med, best = _median_time(fn, args.repeats)
        print(f"  {name:<42s} median {med * 1e3:8.1f} ms   best {best * 1e3:8.1f} ms   "
              f"{med / GOAL_SECONDS:6.3f} x goal")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
