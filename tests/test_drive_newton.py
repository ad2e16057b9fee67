"""The compiled drive iteration (``_kernels.drive_newton``, ``drive_local_guess``) against a Python
reference written here from its documented steps, each iterate one ``drive_iterate``.

The Newton loop must agree bit for bit (stress, iteration count, status, residual, slope, the kept
solution), on converging cases of every flow and on the exits: the iteration limit, a start far below
yield, a stalled step and a non-finite iterate. The local-law start sums its quadratures in another order
than NumPy's dot, so it is compared to rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import ngflow
from ngflow.numerics import _kernels
from ngflow.solvers import steady


def reference_newton(ev, s_y, log_target, t, rtol, maxiter):
    """The drive iteration's documented steps, in Python, on :meth:`_Evaluator.solve`."""
    lo, hi = -math.inf, math.inf
    best = None
    slope = math.nan
    want_slope = True
    for it in range(1, maxiter + 1):
        eps = math.exp(t)
        s = s_y * (1.0 + eps)
        out = ev.solve(s, derivative=want_slope, eps=eps)
        if out is None:
            return t, None, it, 3, math.inf, math.nan
        u, speed, dspeed = out
        if not (speed > 0.0 and math.isfinite(speed)):
            lo = max(lo, t)
            t = t + 2.0 if hi == math.inf else 0.5 * (t + hi)
            want_slope = True
            continue
        f = math.log(speed) - log_target
        if dspeed is not None:
            slope = dspeed * s_y * eps / speed
        residual = abs(speed / math.exp(log_target) - 1.0)
        best = (t, (u.copy(), speed), residual, slope)
        if residual <= rtol:
            return t, best[1], it, 0, residual, slope
        if f < 0.0:
            lo = max(lo, t)
        else:
            hi = min(hi, t)
        step = -f / slope if slope > 0.0 and math.isfinite(slope) else (2.0 if f < 0 else -2.0)
        want_slope = not (dspeed is not None and 0.5 * f * f < rtol)
        t_new = t + max(-8.0, min(8.0, step))
        if not (lo < t_new < hi):
            t_new = 0.5 * (lo + hi) if math.isfinite(lo) and math.isfinite(hi) else t + (8.0 if f < 0 else -8.0)
            want_slope = True
        if abs(t_new - t) < 1e-15 * max(1.0, abs(t)):
            return best[0], best[1], it, 4, best[2], best[3]
        t = t_new
    if best is None:
        return t, None, maxiter, 2, math.inf, math.nan
    return best[0], best[1], maxiter, 2, best[2], best[3]


def reference_local_guess(ev, s_y, log_target):
    t = math.log(0.3)
    for _ in range(12):
        eps = math.exp(t)
        s = s_y * (1.0 + eps)
        mu, excess = ev.stress(s, eps)
        gl, dgl, _ = ev.local_law(mu, ev.pressure, excess)
        base = float(ev.local_weights @ gl)
        speed, dspeed = s * base, base + s * float(ev.local_weights @ (dgl * ev.shape))
        if not speed > 0.0:
            t += 2.0
            continue
        f = math.log(speed) - log_target
        slope = dspeed * s_y * eps / speed
        if abs(f) < 1e-2 or not slope > 0.0:
            break
        t -= max(-8.0, min(8.0, f / slope))
    return t


CASES = [ngflow.AnnularShear(radius=50, wall_speed=2.5), ngflow.AnnularShear(radius=25, wall_speed=1e-5),
         ngflow.AnnularShear(radius=200, wall_speed=0.025),
         ngflow.PlanarShear(height=40, weight=0.04, wall_speed=2.5),
         ngflow.PlanarShear(height=20, weight=0.0, wall_speed=0.01)]


def evaluator(case, n):
    a, b = case.interval()
    bcs = case.boundary_conditions()
    return steady._Evaluator(case, steady._cached_operator(a, b, n, (1.0, 1.0), case.metric == "polar",
                                                           tuple(bc.is_dirichlet for bc in bcs)))


def agree(ev, s_y, log_target, t0, rtol, maxiter):
    ref = reference_newton(ev, s_y, log_target, t0, rtol, maxiter)
    got = steady._newton(ev, s_y, log_target, t0, rtol, maxiter)
    t, sol, it, status, residual, slope = got
    assert (t, it, status) == (ref[0], ref[2], ref[3])
    assert residual == ref[4] or (math.isinf(residual) and math.isinf(ref[4]))
    assert slope == ref[5] or (math.isnan(slope) and math.isnan(ref[5]))
    assert (sol is None) == (ref[1] is None)
    if sol is not None:
        np.testing.assert_array_equal(sol[0], ref[1][0])
        assert sol[1] == ref[1][1]
        # the kept fields are the returned iterate's own: its friction at its stress
        s = s_y * (1.0 + math.exp(t))
        np.testing.assert_array_equal(ev.last_rows[2][4], ev.stress(s, math.exp(t))[0])
    return got


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c.name}")
@pytest.mark.parametrize("n", [250, 2000])
def test_compiled_newton_is_the_documented_iteration(case, n):
    ev = evaluator(case, n)
    s_y, log_target = case.yield_stress(), math.log(case.drive().value)
    t0 = steady._local_law_guess(ev, s_y, log_target)
    assert t0 == pytest.approx(reference_local_guess(ev, s_y, log_target), rel=1e-10, abs=1e-10)
    got = agree(ev, s_y, log_target, t0, 1e-10, 60)
    assert got[3] == 0 and got[4] <= 1e-10
    # the exits: the iteration limit, a start far below yield (V = 0 there), far above, a tolerance of 0
    # (a stall or the limit, unless an iterate's speed rounds to the target exactly)
    assert agree(ev, s_y, log_target, t0, 1e-10, 1)[3] in (0, 2)
    below = agree(ev, s_y, log_target, -60.0, 1e-10, 60)
    assert below[3] == 0
    assert agree(ev, s_y, log_target, 12.0, 1e-10, 3)[2] == 3
    exact = agree(ev, s_y, log_target, t0, 0.0, 60)   # met only by a speed equal to the target to the bit
    assert exact[3] in (2, 4) or (exact[3] == 0 and exact[4] == 0.0)


def test_compiled_newton_reports_a_non_finite_iterate():
    case = CASES[0]
    ev = evaluator(case, 300)
    level = list(ev.level)
    pressure = ev.pressure.copy()
    pressure[100] = np.nan
    level[_kernels.DRIVE["DRIVE_PRESSURE"]] = pressure
    ev.level = tuple(level)
    t, sol, it, status, residual, slope = steady._newton(ev, case.yield_stress(), math.log(2.5), -1.0, 1e-10, 60)
    assert (sol, it, status, residual) == (None, 1, 3, math.inf) and math.isnan(slope) and t == -1.0


def test_compiled_newton_refuses_malformed_calls():
    ev = evaluator(CASES[0], 300)
    n = ev.op.x.size
    good = ((np.empty((6, n)),) * 2, (np.empty((3, n - 2)),) * 2, (np.empty(n),) * 2)
    with pytest.raises(ValueError, match="maxiter"):
        _kernels.drive_newton(ev.level, 0.26, 0.0, -1.0, 1e-10, 0, *good)
    with pytest.raises(ValueError, match="fields must be"):
        _kernels.drive_newton(ev.level, 0.26, 0.0, -1.0, 1e-10, 5, (np.empty((5, n)),) * 2, *good[1:])
    with pytest.raises(ValueError, match="u must be"):
        _kernels.drive_newton(ev.level, 0.26, 0.0, -1.0, 1e-10, 5, *good[:2], (np.empty(n + 1),) * 2)
    with pytest.raises(TypeError, match="DRIVE_"):
        _kernels.drive_local_guess(list(ev.level), 0.26, 0.0)
