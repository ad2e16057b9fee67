"""Benchmark: start-up and per-solve cost of ngflow's compiled kernels, against baselines from the same run.

    python benchmarks/startup.py            # about a minute
    python benchmarks/startup.py --quick    # fewer repeats

Prints

* ``import ngflow`` in a fresh subprocess (median of several), against a bare interpreter start;
* ``ngflow --help`` (subprocess), against the same;
* the first solve in a fresh process with nothing of ngflow cached (a copy of the package without bytecode,
  as right after ``pip install``), import included;
* the warm driven annular solve ``ngflow.solve(AnnularShear(radius=50, wall_speed=2.5), points=N)`` at
  N = 2000 and 400 (mesh cached, repeated) with the solver's compiled drive iteration (one C call per
  level: the Newton loop, each iterate's friction, the law's generated loops, weights, rows and solves, and
  the local-law start) against the same solve done the NumPy way (the Python reference of that iteration,
  held to the C bit for bit by tests/test_drive_newton.py, on iterates with the law in NumPy and the rows
  by the NumPy/LAPACK path below); and one drive iterate's rows and
  one tridiagonal solve on their own, each against the pure NumPy/LAPACK path
  (``scipy.linalg.lapack.dgttrf``/``dgttrs``, i.e. ``dgtsv`` with the factors kept for the sensitivity
  solve) written below for the same rows; ratios > 1 mean the compiled kernels are faster.

Why C compiled at install time (issue 8). The kernels were numba functions, which cost 0.25-0.4 s at
``import``, 0.2-0.3 s in every process to load their on-disk cache and 3-4 s of compilation in each fresh
environment (CI, every new venv, every user's first solve). The pure NumPy/LAPACK path has no start-up cost
but its fixed per-call overhead made a driven solve ~1.4x slower than numba. A plain C extension (CPython
API and buffer protocol, no NumPy headers) built by setuptools at ``pip install`` costs nothing at import
beyond loading a small shared library, and is faster than numba per call, mostly from the tridiagonal
solve: Thomas's algorithm is one chain of dependent divisions (~10 ns a row here), which the C version
replaces by elimination from both ends at once with division-free continuant pivots (~3.5 ns a row).
Measured on the 2-core reference machine with other jobs running (whole processes; the same solver code,
only the kernels swapped):

===============================================  ==============  ============  =============
kernels                                          numba (before)  C (after)     NumPy/LAPACK
===============================================  ==============  ============  =============
``import ngflow`` (lazy package), whole process  11 ms           11 ms         11 ms
first solve, fresh process, nothing cached       3.5-3.9 s       0.18-0.23 s
first solve, fresh process, caches warm          0.69-0.78 s     0.18-0.22 s
one iterate at N = 2000, with / without slope    45 / 30 us      17.5 / 11 us  116 / 70 us
its tridiagonal solve at N = 2000                20 us           7 us          33 us (dgtsv)
warm driven solve, N = 2000                      0.58 ms         0.50 ms       0.75 ms
warm driven solve, N = 400                       0.40 ms         0.37 ms       0.53 ms
===============================================  ==============  ============  =============

The kernels are now ~40 us of a warm N = 2000 solve; the rest is Python and NumPy in the solver (the drive
iteration, its post-solve self-check) and the material law (``ngflow.rheology``), which they do not touch.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.linalg import lapack

import ngflow
from ngflow import rheology as rh
from ngflow.numerics import _kernels
from ngflow.solvers import steady

CASE = ngflow.AnnularShear(radius=50, wall_speed=2.5)
K = _kernels


# ---------------------------------------------------------------------------------------------------------
# the pure NumPy/LAPACK baseline of one drive iterate: the same rows and eliminations as _ckernels.c

def _end_rows(q, g, bc, dl, d, du, r):
    """The two end rows (Dirichlet, or the zero-flux closure with its third node eliminated)."""
    m = q.size - 1
    lam_a = lam_b = 0.0
    dl[0] = 0.0
    if bc[K.BC_DIRICHLET_A] > 0.5:
        d[0], du[0], r[0] = 1.0, 0.0, bc[K.BC_VALUE_A]
    else:
        wa, wb, wc = bc[K.BC_NEUMANN_A:K.BC_NEUMANN_A + 3]
        c0 = -1.0 - bc[K.BC_H_A] * bc[K.BC_BETA_A] - wa * q[0]
        c1, c2 = 1.0 - wb * q[1], -wc * q[2]
        r0 = -(wa * g[0] + wb * g[1] + wc * g[2])
        lam_a = c2 / du[1]
        d[0], du[0], r[0] = c0 - lam_a * dl[1], c1 - lam_a * d[1], r0 - lam_a * r[1]
    du[m] = 0.0
    if bc[K.BC_DIRICHLET_B] > 0.5:
        d[m], dl[m], r[m] = 1.0, 0.0, bc[K.BC_VALUE_B]
    else:
        wa, wb, wc = bc[K.BC_NEUMANN_B:K.BC_NEUMANN_B + 3]
        c0 = -1.0 + bc[K.BC_H_B] * bc[K.BC_BETA_B] - wa * q[m]
        c1, c2 = 1.0 - wb * q[m - 1], -wc * q[m - 2]
        r0 = -(wa * g[m] + wb * g[m - 1] + wc * g[m - 2])
        lam_b = c2 / dl[m - 1]
        d[m], dl[m], r[m] = c0 - lam_b * du[m - 1], c1 - lam_b * d[m - 1], r0 - lam_b * r[m - 1]
    return lam_a, lam_b


def numpy_iterate(k, dk, gl, dgl, shape, sqrt_j, liouville, wl, wd, wu, dl0, d0, du0, bc, cu, s, derivative):
    """:func:`ngflow.numerics._kernels.iterate` in NumPy, with LAPACK's tridiagonal factor and solves."""
    n = k.size
    q = k - liouville
    g = k * gl * sqrt_j
    dl, d, du, r = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    dl[1:-1] = dl0 - wl * q[:-2]
    d[1:-1] = d0 - wd * q[1:-1]
    du[1:-1] = du0 - wu * q[2:]
    r[1:-1] = -(wl * g[:-2] + wd * g[1:-1] + wu * g[2:])
    lam_a, lam_b = _end_rows(q, g, bc, dl, d, du, r)
    factors = lapack.dgttrf(dl[1:], d, du[:-1])[:5]
    u = lapack.dgttrs(*factors, r)[0]
    speed = s * float(cu @ u)
    if not derivative:
        return u, speed, np.nan
    fs = dk * shape * u - (dk * gl + k * dgl) * shape * sqrt_j
    r[1:-1] = wl * fs[:-2] + wd * fs[1:-1] + wu * fs[2:]
    m = n - 1
    na, nb = K.BC_NEUMANN_A, K.BC_NEUMANN_B
    r[0] = bc[K.BC_DVALUE_A] if bc[K.BC_DIRICHLET_A] > 0.5 else bc[na:na + 3] @ fs[:3] - lam_a * r[1]
    r[m] = (bc[K.BC_DVALUE_B] if bc[K.BC_DIRICHLET_B] > 0.5
            else bc[nb:nb + 3] @ fs[[m, m - 1, m - 2]] - lam_b * r[m - 1])
    us = lapack.dgttrs(*factors, r)[0]
    return u, speed, speed / s + s * float(cu @ us)


# ---------------------------------------------------------------------------------------------------------
# measurements

def run(cmd, env=None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def median_run(cmd, repeats, env=None):
    """(median, min) wall time of a subprocess, after one run that warms the page cache."""
    run(cmd, env)
    times = [run(cmd, env) for _ in range(repeats)]
    return statistics.median(times), min(times)


def cli_command():
    script = Path(sys.executable).with_name("ngflow")
    return [str(script), "--help"] if script.exists() else [sys.executable, "-m", "ngflow", "--help"]


FIRST_SOLVE = ("import time; t0 = time.perf_counter(); import ngflow; "
               "r = ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=2.5), points=2000); "
               "assert r.success; print(time.perf_counter() - t0)")


def first_solve(repeats):
    """(in-process import + first solve, whole process) for a copy of the package without any bytecode."""
    source = Path(ngflow.__file__).parent
    inner, outer = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            shutil.copytree(source, Path(tmp) / "ngflow", ignore=shutil.ignore_patterns("__pycache__"))
            env = dict(os.environ, PYTHONPATH=tmp, PYTHONDONTWRITEBYTECODE="1")
            t0 = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", FIRST_SOLVE], check=True, capture_output=True,
                                 text=True, env=env).stdout
            outer.append(time.perf_counter() - t0)
            inner.append(float(out.split()[-1]))
    return statistics.median(inner), statistics.median(outer)


_CAPTURE: list | None = None


def numpy_solve(self, s, derivative, eps=None):
    """The steady evaluator's drive iterate the NumPy way (the baseline of the compiled one-call iterate):
    the friction and the law in NumPy (``rheology.nonlocal_coefficients``), the weights, the ends' values,
    then the rows and their solve by :func:`numpy_iterate` (NumPy/LAPACK)."""
    op = self.op
    mu = s * self.shape
    excess = mu - self.material.mu_s if eps is None else self.material.mu_s * (self.shape_dev + eps * self.shape_rel)
    k, dk, gl, dgl = rh.nonlocal_coefficients(mu, self.pressure, self.material, excess)
    wl, wd, wu, self.blended = op.weights(k)
    bc = op.bc_template.copy()
    (bc[K.BC_VALUE_A], bc[K.BC_VALUE_B]), (bc[K.BC_DVALUE_A], bc[K.BC_DVALUE_B]) = self._bc_values(gl, dgl)
    args = (k, dk, gl, dgl, self.shape, op.sqrtJ, op.liouville, wl, wd, wu, op.dl0, op.d0, op.du0, bc, self.cu,
            s, derivative)
    if _CAPTURE is not None:
        _CAPTURE.append(args)
    u, speed, dspeed = numpy_iterate(*args)
    if not (math.isfinite(speed) and np.all(np.isfinite(u))):
        return None
    self.last_rows = (s, eps, np.array([k, dk, gl, dgl, mu, excess]), (wl, wd, wu))
    return u, speed, (dspeed if derivative else None)


def _reference():
    """The Python reference of the compiled drive iteration, which tests/test_drive_newton.py holds the C
    to bit for bit (the Newton loop on ``_Evaluator.solve`` and the local-law start), loaded from there."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "tests" / "test_drive_newton.py"
    spec = importlib.util.spec_from_file_location("_drive_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_REF = _reference()
#: The solver's pieces the NumPy baseline replaces: its drive iterate, the Newton loop around it and the
#: local-law start (in C, one call per level) by the Python reference on the NumPy iterate.
_SWAPS = {"numpy": {"_newton": _REF.reference_newton, "_local_law_guess": _REF.reference_local_guess}}


class _Swapped:
    """The steady solver with the NumPy baseline's pieces swapped in (``name == "numpy"``) or as it is."""

    def __init__(self, name):
        self.name = name

    def __enter__(self):
        self.saved = {k: getattr(steady, k) for k in _SWAPS["numpy"]}, steady._Evaluator.solve
        if self.name == "numpy":
            for k, v in _SWAPS["numpy"].items():
                setattr(steady, k, v)
            steady._Evaluator.solve = numpy_solve

    def __exit__(self, *exc):
        functions, method = self.saved
        for k, v in functions.items():
            setattr(steady, k, v)
        steady._Evaluator.solve = method


def time_solves(points, repeats, block=20):
    """Seconds per warm solve (the fastest block: other jobs on the machine only ever add time) with the
    compiled drive iteration (one C call per level: the Newton loop and its iterates, each friction,
    generated law, weights, rows, solves) and with the NumPy one (the Python Newton loop on
    :func:`numpy_solve`), measured in alternating blocks so that a change of machine load hits both alike;
    and both results."""
    times = {"C": [], "numpy": []}
    results = {}
    for name in times:   # warm: mesh cache, first-call costs
        with _Swapped(name):
            for _ in range(5):
                ngflow.solve(CASE, points=points)
    for _ in range(max(1, repeats // block)):
        for name in times:
            with _Swapped(name):
                t0 = time.perf_counter()
                for _ in range(block):
                    results[name] = ngflow.solve(CASE, points=points)
                times[name].append((time.perf_counter() - t0) / block)
    return {k: min(v) for k, v in times.items()}, results


def captured_iterates(points):
    """The arguments of the rows' solves of one warm solve (NumPy path), those on the full mesh."""
    global _CAPTURE
    _CAPTURE = []
    try:
        with _Swapped("numpy"):
            ngflow.solve(CASE, points=points)
        calls = [list(c) for c in _CAPTURE]
    finally:
        _CAPTURE = None
    return [c for c in calls if c[0].size == points]


def per_call(fn, repeats):
    """Seconds per call, the fastest of 9 blocks."""
    fn()
    best = []
    for _ in range(9):
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        best.append((time.perf_counter() - t0) / repeats)
    return min(best)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args(argv)
    quick = args.quick
    n_proc = 5 if quick else 9
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, {os.cpu_count()} CPUs; "
          f"ngflow from {Path(ngflow.__file__).parent}")

    print("\nstart-up: whole fresh subprocesses, median (min)")
    bare = median_run([sys.executable, "-c", "pass"], n_proc)
    rows = [("bare interpreter", bare),
            ("python -c 'import numpy'", median_run([sys.executable, "-c", "import numpy"], n_proc)),
            ("python -c 'import ngflow'", median_run([sys.executable, "-c", "import ngflow"], n_proc)),
            ("ngflow --help", median_run(cli_command(), n_proc))]
    for label, (med, low) in rows:
        extra = f"   +{(med - bare[0]) * 1e3:.0f} ms over the bare interpreter" if med is not bare[0] else ""
        print(f"  {label:30s} {med * 1e3:7.1f} ms ({low * 1e3:.1f}){extra}")
    inner, outer = first_solve(3 if quick else 5)
    print(f"  {'first solve, nothing cached':30s} {outer * 1e3:7.1f} ms        "
          f"import + solve inside the process {inner * 1e3:.0f} ms")
    med, low = median_run([sys.executable, "-c", FIRST_SOLVE], n_proc)
    print(f"  {'first solve, bytecode cached':30s} {med * 1e3:7.1f} ms ({low * 1e3:.1f})")

    print("\nwarm driven solve, AnnularShear(radius=50, wall_speed=2.5), per solve (fastest block)")
    for points in (2000, 400):
        t, res = time_solves(points, 200 if quick else 600)
        s_c, s_n = (res[k].scalars["wall_shear_stress"] for k in ("C", "numpy"))
        print(f"  N = {points:4d}   C {t['C'] * 1e3:6.3f} ms   NumPy/LAPACK {t['numpy'] * 1e3:6.3f} ms   "
              f"ratio {t['numpy'] / t['C']:4.2f}x   (S agrees to {abs(s_c / s_n - 1):.0e})")

    print("\none drive iterate and one tridiagonal solve, per call (fastest block)")
    for points in (2000, 400):
        calls = captured_iterates(points)
        with_slope = next(c for c in calls if c[-1])
        for derivative in (True, False):
            c = with_slope[:-1] + [derivative]
            tc = per_call(lambda c=c: K.iterate(*c), 200 if quick else 1000)
            tn = per_call(lambda c=c: numpy_iterate(*c), 100 if quick else 400)
            print(f"  iterate N = {points:4d} {'with' if derivative else 'no  '} slope   C {tc * 1e6:6.1f} us   "
                  f"NumPy/LAPACK {tn * 1e6:6.1f} us   ratio {tn / tc:4.1f}x")
        rng = np.random.default_rng(0)
        dl, du = rng.uniform(0.5, 1.0, (2, points))
        d, r = -(dl + du) * 1.01, rng.normal(size=points)
        tc = per_call(lambda a=(dl, d, du, r): K.solve_tridiagonal(*a), 1000)
        tn = per_call(lambda a=(dl[1:], d, du[:-1], r): lapack.dgtsv(*a), 1000)
        print(f"  tridiagonal N = {points:4d}        C {tc * 1e6:6.1f} us   dgtsv {tn * 1e6:6.1f} us   "
              f"ratio {tn / tc:4.1f}x")


if __name__ == "__main__":
    main()
