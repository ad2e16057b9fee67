"""Benchmark: the clustered mesh of a cold steady solve (``ngflow.numerics.mesh.clustered_mesh``).

    python benchmarks/mesh.py            # a few seconds
    python benchmarks/mesh.py --quick    # fewer repeats

Times (median of repeats) the two meshes of a cold driven annular solve (a = 50, b = 100, 1 d at both
walls): the fine one (N = 2000, a node on the yield point x = 73.62..., graded toward it) and the coarse one
(N = 250, no interior point), each against ``numpy.linspace`` of the same N measured in the same run (a floor:
the fixed cost of returning an array), and prints the cost per node. The machine's load is printed with
them: with other jobs running, medians move by up to ~20%.

Goal (mesh construction was the largest cost of a cold solve): the fine mesh at <= 50 us, from ~105 us, with
the same acceptance of every node (|phi(z) - t| provably below tol times its cell, or the rounding floor).
Measured on the 2-core reference machine, load average ~1 (another job running), medians of 15 rounds of
2000 calls, the same session for both:

====================================  ==============  ==============
mesh (whole ``clustered_mesh`` call)  before          after
====================================  ==============  ==============
fine, N = 2000, one graded point      108-110 us      39-40 us
coarse, N = 250                       16.3-16.6 us    9.0 us
====================================  ==============  ==============

Of the fine mesh's time the C inversion was 97-98 us before, 31 us after (1.35 evaluations of phi and
1.72 of phi' a node before, 1.01 fused evaluations after); the rest is the Python wrapper's fixed cost
(12 -> 9 us).

Session 7: the nodes between anchors come from the C^2 interpolant of the inverse through the anchors,
corrected by one evaluation in each interval's middle (within ~1e-6 of a cell of the exact inverse; anchors
and every node not interpolated still provably within tol), measured against session 6's build in the same
session: fine 32.7 -> 17.3 us, coarse 6.1 -> 4.7 us (5 nodes between its anchors here; with the solver's default
wall clustering, 0.05 d, a coarse mesh holds 2 there, too few to interpolate, and keeps its time).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numpy as np

from ngflow.defaults import YIELD_SPACING
from ngflow.numerics.mesh import clustered_mesh

A, B, WALL = 50.0, 100.0, 1.0
YIELD_POINT = 73.62388724332848
UNIFORM = 0.5 * min(1.0, math.sqrt(1000.0 / (B - A)))


def _fine():
    return clustered_mesh(A, B, 2000, WALL, WALL, uniform_fraction=UNIFORM, interior=(YIELD_POINT,),
                          interior_spacing=YIELD_SPACING, interior_nodes=True)


def _coarse():
    return clustered_mesh(A, B, 250, WALL, WALL, uniform_fraction=UNIFORM)


def _median_us(func, calls, rounds):
    func()
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(calls):
            func()
        times.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args()
    calls, rounds = (200, 7) if args.quick else (1000, 15)
    print(f"load average {os.getloadavg()[0]:.2f} (1 min)")
    for name, func, n in (("fine", _fine, 2000), ("coarse", _coarse, 250)):
        mesh = _median_us(func, calls, rounds)
        floor = _median_us(lambda n=n: np.linspace(A, B, n), calls, rounds)
        print(f"{name:6s} N = {n:4d}: {mesh:7.2f} us ({1e3 * mesh / n:5.1f} ns a node), "
              f"numpy.linspace {floor:5.2f} us, ratio {mesh / floor:6.1f}")


if __name__ == "__main__":
    main()
