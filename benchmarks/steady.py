"""Benchmark: the steady 1D solver against scipy.integrate.solve_bvp at matched accuracy.

For each case: ngflow's time per solve at N = 2000 nodes (the median of a block of 40 solves; "cold" clears
the mesh cache before every solve, "warm" reuses it as sweeps and fits do), its relative error in the drive stress S (or
the centre velocity of the chute) against an N = 32000 reference, and the time of solve_bvp (the general
collocation BVP solver a user would otherwise reach for) on the same equations, with its tolerance tightened
until its error is no worse than ngflow's (floored at 1e-9). The compared error is that of the excess
stress S - S_y, which keeps its meaning in the slow regime where S itself tends to S_y. Ratios are measured in the same run.

A second table compares like with like ("matched N"): ngflow's number of nodes is chosen the way solve_bvp's
tolerance is, by a scan against the same N = 32000 reference. N is the smallest of the ladder 200 ... 4000
whose error is <= 1e-9 (the floor solve_bvp gets) and stays so at every larger ladder N up to 2000 (the error
is not monotone in N once it nears round-off); ngflow is timed there, cold and warm, and solve_bvp at the
loosest tolerance whose error is <= max(1e-9, ngflow's error at that N). Both then reach <= 1e-9, and neither
is held to the other's accuracy. ngflow's error at the chosen N is <= 1e-9, so solve_bvp's target there is 1e-9,
the same as in the first table whenever ngflow's N = 2000 error is below 1e-9 too (every case here, ~1e-11):
the two tables then share one solve_bvp search and timing.

Timing: after an untimed setup (references, errors, the chosen N and tolerances), 7 rounds (3 with
``--quick``) each time one block of every ngflow configuration of every case and one solve_bvp run at each of
its tolerances, and every figure is the fastest of its rounds: other jobs only ever add time, and the bursts
of other work on this machine last seconds, so samples spread over the whole run are not all caught in one
(five blocks back to back had been, making one case 2x slower in one run and not in the next).

    python benchmarks/steady.py            # all cases (about 8 s on the 2-core machine)
    python benchmarks/steady.py --quick    # fewer repeats

Goals (issue 2): driven annular solve at N = 2000 under 0.5 ms; >= 30x faster than solve_bvp over figure 2's
annular cases. Goals (issue 12): the driven annular solve at N = 2000 in <= 0.2 ms warm and <= 0.3 ms cold;
>= 100x solve_bvp at matched accuracy and >= 30x solve_bvp at its tol = 1e-6 (whatever its error then), on
every figure-2 case, warm and cold. The matched tolerance is the loosest of 1e-4 ... 1e-10 whose error is no
worse than ngflow's, floored at 1e-9 (solve_bvp reaches ngflow's ~1e-11 on none of the cases): the
comparison at "matched accuracy" lets solve_bvp be up to 100x less accurate; the "matched N" table does not.
The issue-12 goals are stated for N = 2000; the matched-N summary lines print the same 100x threshold for comparison.

The run holds BLAS to one thread (``ngflow._threads.single_threaded_blas``; ``--blas-threads N`` to choose):
solve_bvp's small LAPACK calls gain nothing from a second thread (21.8 against 22.8 ms on R = 50, V = 2.5),
and after them OpenBLAS's idle worker spins on the second core for a while, which slowed the solves timed
next by up to 1.5x (0.45 against 0.31 ms cold) on the 2-core machine.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from scipy.integrate import solve_bvp

import ngflow
from ngflow import rheology as rh
from ngflow.solvers import steady

MAT = ngflow.MATERIALS["kk2012-disks"]
FIG2 = [("annular R=25 V=2.5", ngflow.AnnularShear(radius=25, wall_speed=2.5)),
        ("annular R=50 V=2.5", ngflow.AnnularShear(radius=50, wall_speed=2.5)),
        ("annular R=100 V=2.5", ngflow.AnnularShear(radius=100, wall_speed=2.5)),
        ("annular R=200 V=2.5", ngflow.AnnularShear(radius=200, wall_speed=2.5)),
        ("annular R=50 V=0.25", ngflow.AnnularShear(radius=50, wall_speed=0.25)),
        ("annular R=50 V=0.025", ngflow.AnnularShear(radius=50, wall_speed=0.025)),
        ("annular R=50 V=0.0025", ngflow.AnnularShear(radius=50, wall_speed=0.0025)),
        ("annular R=50 V=0.00025", ngflow.AnnularShear(radius=50, wall_speed=0.00025))]
OTHERS = [("planar H=40 wg=0.04 V=2.5", ngflow.PlanarShear(height=40, weight=0.04, wall_speed=2.5)),
          ("chute W=40 wg=0.02", ngflow.VerticalChute(width=40, weight=0.02))]
TOLERANCES = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)  # solve_bvp's, loosest first
ERROR_FLOOR = 1e-9  # the accuracy solve_bvp is held to at most, and ngflow's target in the matched-N table
LADDER = (200, 250, 300, 400, 500, 600, 800, 1000, 1200, 1600, 2000, 3000, 4000)  # ngflow's N, smallest first


def scalar(res):
    """The compared quantity: the chute's centre velocity, else the excess drive stress S - S_y
    (relative errors in S itself would look tiny in the slow regime, where S -> S_y)."""
    if res.case.name == "chute":
        return res.scalars["center_velocity"]
    return res.scalars["wall_shear_stress"] - res.case.yield_stress()


def time_block(case, repeats, cold, points=2000):
    """The median seconds per solve of one block of ``repeats`` solves at ``points`` nodes ("cold" clears the
    mesh cache before each), and the last result."""
    times = []
    for _ in range(max(1, repeats)):
        if cold:
            steady._cached_operator.cache_clear()
        t0 = time.perf_counter()
        res = ngflow.solve(case, points=points)
        times.append(time.perf_counter() - t0)
    assert res.success, res.message
    return statistics.median(times), res


def bvp_problem(case):
    """The same model as a first-order system for solve_bvp: y = (g, J g', w), unknown S for driven flows."""
    a, b = case.interval()
    polar = case.metric == "polar"
    driven = case.drive().kind == "speed"

    def coeffs(x, s):
        mu = s * case.friction_shape(x)
        p = case.pressure(x)
        return mu, rh.inverse_squared_cooperativity_length(mu, MAT), rh.local_fluidity(mu, p, MAT)

    def fun(x, y, p=()):
        s = p[0] if driven else 1.0
        mu, k, gl = coeffs(x, s)
        jac = x if polar else 1.0
        # w is omega (annular, v = r omega) or v: w' = -gamma_dot / r or -gamma_dot
        return np.vstack([y[1] / jac, jac * k * (y[0] - gl), -mu * y[0] / jac])

    def bc(ya, yb, p=()):
        s = p[0] if driven else 1.0
        gla = coeffs(np.array([a]), s)[2][0]
        glb = coeffs(np.array([b]), s)[2][0]
        rows = [yb[0] - glb, yb[2]]
        if case.name == "chute":
            rows.insert(0, ya[1])
        else:
            rows.insert(0, ya[0] - gla)
        if driven:
            target = case.wall_speed / (a if polar else 1.0)
            rows.append(ya[2] - target)
        return np.array(rows)

    # a crude start, as a user would give: g decaying from the wall value, linear velocity
    x = np.linspace(a, b, 200)
    s0 = 1.5 * MAT.mu_s / float(np.max(case.friction_shape(x))) if driven else 1.0
    g0 = np.maximum(coeffs(x, s0)[2], 1e-3 * np.exp(-(x - a) / 2.0))
    speed = case.wall_speed / (a if polar else 1.0) if driven else 0.5
    y0 = np.vstack([g0, np.zeros_like(x), speed * (b - x) / (b - a)])
    return fun, bc, x, y0, ([s0] if driven else None)


def solve_with_bvp(case, tol):
    fun, bc, x, y0, p0 = bvp_problem(case)
    t0 = time.perf_counter()
    kw = dict(tol=tol, max_nodes=200000)
    sol = solve_bvp(fun, bc, x, y0, p=p0, **kw) if p0 is not None else solve_bvp(fun, bc, x, y0, **kw)
    elapsed = time.perf_counter() - t0
    if case.drive().kind == "speed":
        value = sol.p[0] - case.yield_stress()
    else:
        value = sol.sol(0.0)[2]
    return elapsed, value, sol


def bvp_at_accuracy(case, ref, need):
    """solve_bvp at the loosest of ``TOLERANCES`` whose relative error against ``ref`` is <= ``need``:
    (tol, error, nodes), or None if none reaches it."""
    for tol in TOLERANCES:
        _, value, sol = solve_with_bvp(case, tol)
        bvp_err = abs(value / ref - 1) if sol.success else math.inf
        if sol.success and bvp_err <= need:
            return tol, bvp_err, sol.x.size
    return None


def smallest_robust_points(errors, target, up_to=2000):
    """The smallest N of ``errors`` ({N: relative error}) whose error and that of every larger N up to
    ``up_to`` are <= ``target`` (beyond ``up_to``, N's own error alone), or None."""
    for n in sorted(errors):
        if all(errors[m] <= target for m in errors if n <= m <= max(n, up_to)):
            return n
    return None


def matched_points(case, ref):
    """ngflow's N chosen as solve_bvp's tolerance is: ``smallest_robust_points`` over ``LADDER`` at
    ``ERROR_FLOOR``; returns (N or None, {N: error})."""
    errors = {n: abs(scalar(ngflow.solve(case, points=n)) / ref - 1) for n in LADDER}
    return smallest_robust_points(errors, ERROR_FLOOR), errors


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--blas-threads", type=int, default=None,
                    help="leave BLAS at N threads instead of one (the default: see the module's docstring)")
    args = ap.parse_args(argv)
    from ngflow._threads import single_threaded_blas

    with single_threaded_blas() if args.blas_threads is None else _blas_threads(args.blas_threads):
        run(args)


def _blas_threads(n):
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=n, user_api="blas")


class Fastest:
    """The fastest of the times given for each key (other jobs on the machine only ever add time)."""

    def __init__(self):
        self.best = {}

    def add(self, key, seconds):
        self.best[key] = min(seconds, self.best.get(key, math.inf))

    def __getitem__(self, key):
        return self.best[key]


def run(args):
    repeats = 8 if args.quick else 40
    rounds = 3 if args.quick else 7
    labels = FIG2 + OTHERS
    # the setup, untimed: references, errors, ngflow's matched N, solve_bvp's tolerances
    setup = {}
    for label, case in labels:
        ref = scalar(ngflow.solve(case, points=32000))
        err = abs(scalar(ngflow.solve(case, points=2000)) / ref - 1)
        points, errors = matched_points(case, ref)
        need = max(ERROR_FLOOR, err)
        found = bvp_at_accuracy(case, ref, need)
        n_need = None if points is None else max(ERROR_FLOOR, errors[points])
        # the same target as the first table's (both are the floor when ngflow is below it): one search serves both
        n_found = found if n_need == need else (None if points is None else bvp_at_accuracy(case, ref, n_need))
        err6 = solve_with_bvp(case, 1e-6)
        err6 = abs(err6[1] / ref - 1) if err6[2].success else math.inf
        setup[label] = (ref, err, points, errors, found, n_need, n_found, err6)
    # the timing, in rounds: every case's blocks (ngflow cold and warm at N = 2000 and at its matched N) and
    # solve_bvp runs (at its matched tolerances and at 1e-6) once a round, each kept at its fastest, so that a
    # burst of other work on the machine (seconds long here) cannot fall on all of one case's samples
    best = Fastest()
    for _ in range(rounds):
        for label, case in labels:
            _, _, points, _, found, _, n_found, _ = setup[label]
            for cold in (True, False):
                best.add((label, 2000, cold), time_block(case, repeats, cold)[0])
                if points is not None:
                    best.add((label, points, cold), time_block(case, repeats, cold, points)[0])
            for tol in sorted({t[0] for t in (found, n_found) if t is not None} | {1e-6}):
                best.add((label, "bvp", tol), solve_with_bvp(case, tol)[0])
    print(f"{'case':28s} {'cold ms':>8s} {'warm ms':>8s} {'err':>9s} | {'bvp tol':>8s} {'bvp ms':>9s} "
          f"{'bvp err':>9s} {'nodes':>6s} | {'cold x':>7s} {'warm x':>7s} | {'1e-6 ms':>8s} {'1e-6 err':>9s} "
          f"{'cold x':>7s} {'warm x':>7s}")
    ratios, warm_ratios, loose, warm_loose, n_ratios, n_warm_ratios = {}, {}, {}, {}, {}, {}
    n_rows = []
    for label, case in labels:
        ref, err, points, errors, found, n_need, n_found, err6 = setup[label]
        cold, warm = best[(label, 2000, True)], best[(label, 2000, False)]
        if points is None:
            n_rows.append(f"{label:28s} ngflow did not reach {ERROR_FLOOR:.0e} on N = {LADDER[0]} ... {LADDER[-1]}")
        else:
            n_cold, n_warm = best[(label, points, True)], best[(label, points, False)]
            row = f"{label:28s} {points:5d} {errors[points]:9.1e} {n_cold * 1e3:8.3f} {n_warm * 1e3:8.3f} | "
            if n_found is None:
                n_rows.append(row + f"solve_bvp did not reach {n_need:.0e}")
            else:
                n_tol, n_bvp_err, _ = n_found
                n_t_bvp = best[(label, "bvp", n_tol)]
                n_ratios[label], n_warm_ratios[label] = n_t_bvp / n_cold, n_t_bvp / n_warm
                n_rows.append(row + f"{n_tol:8.0e} {n_t_bvp * 1e3:9.2f} {n_bvp_err:9.1e} | "
                              f"{n_t_bvp / n_cold:6.1f}x {n_t_bvp / n_warm:6.1f}x")
        if found is None:
            print(f"{label:28s} {cold * 1e3:8.3f} {warm * 1e3:8.3f} {err:9.1e} | solve_bvp did not reach "
                  f"{max(ERROR_FLOOR, err):.0e}")
            continue
        tol, bvp_err, nodes = found
        t_bvp = best[(label, "bvp", tol)]
        ratios[label], warm_ratios[label] = t_bvp / cold, t_bvp / warm
        # solve_bvp at tol = 1e-6, whatever its error: the tolerance a user would typically leave it at
        t6 = best[(label, "bvp", 1e-6)]
        loose[label], warm_loose[label] = t6 / cold, t6 / warm
        print(f"{label:28s} {cold * 1e3:8.3f} {warm * 1e3:8.3f} {err:9.1e} | {tol:8.0e} {t_bvp * 1e3:9.2f} "
              f"{bvp_err:9.1e} {nodes:6d} | {t_bvp / cold:6.1f}x {t_bvp / warm:6.1f}x | {t6 * 1e3:8.2f} "
              f"{err6:9.1e} {t6 / cold:6.1f}x {t6 / warm:6.1f}x")
    print(f"\nmatched N: ngflow's N the smallest of {LADDER[0]} ... {LADDER[-1]} with error <= {ERROR_FLOOR:.0e} "
          f"there and at every larger N up to 2000")
    print(f"{'case':28s} {'N':>5s} {'err':>9s} {'cold ms':>8s} {'warm ms':>8s} | {'bvp tol':>8s} {'bvp ms':>9s} "
          f"{'bvp err':>9s} | {'cold x':>7s} {'warm x':>7s}")
    for row in n_rows:
        print(row)
    gmean = lambda values: math.exp(statistics.fmean(map(math.log, values)))  # noqa: E731
    issue12 = "goal issue 12: "
    for name, table, what, goal, source in (("cold", ratios, "matched accuracy", 100, issue12),
                                            ("warm", warm_ratios, "matched accuracy", 100, issue12),
                                            ("cold", loose, "solve_bvp at tol = 1e-6", 30, issue12),
                                            ("warm", warm_loose, "solve_bvp at tol = 1e-6", 30, issue12),
                                            # issue 12 states its goals at N = 2000: the same threshold, for comparison
                                            ("cold", n_ratios, "matched accuracy at matched N", 100, "goal "),
                                            ("warm", n_warm_ratios, "matched accuracy at matched N", 100, "goal ")):
        fig2 = [table[label] for label, _ in FIG2 if label in table]
        if fig2:
            print(f"figure 2 annular cases, {what}, solve_bvp / ngflow ({name} mesh cache): min "
                  f"{min(fig2):.1f}x, geometric mean {gmean(fig2):.1f}x ({source}>= {goal}x on every case: "
                  f"{'met' if min(fig2) >= goal else 'not met'})")
    label = FIG2[1][0]
    cold, warm = best[(label, 2000, True)], best[(label, 2000, False)]
    print(f"driven annular R=50 V=2.5 at N=2000: {cold * 1e3:.3f} ms cold, {warm * 1e3:.3f} ms warm "
          f"(goals issue 12: <= 0.3 ms cold, <= 0.2 ms warm: ratios {cold / 3e-4:.2f}, {warm / 2e-4:.2f})")


if __name__ == "__main__":
    main()
