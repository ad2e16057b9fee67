"""The compiled kernels (ngflow.numerics._ckernels) against independent NumPy computations.

The tridiagonal solve and the drive iterate are checked against dense solves of the same rows assembled
here from the scheme's formulas (the zero-flux closures kept as three-term rows, not eliminated), the
sensitivity output against a finite difference, the quadrature against closed-form integrals, and the
kernels in threads against serial calls.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from ngflow.numerics import _ckernels, _kernels as K
from ngflow.numerics.quadrature import (apply_derivative, cumulative_integral, derivative_diagonals,
                                        integral_weights)

SIZES = [3, 4, 5, 6, 7, 50, 51, 400, 801]


# ---------------------------------------------------------------------------------------------------------
# tridiagonal solve

def random_system(n, rng, scale_rows=0.0):
    """A random diagonally dominant tridiagonal system and its dense matrix; rows optionally scaled by
    10**U(-scale_rows, scale_rows) (the solution is unchanged, the pivots span hundreds of decades)."""
    dl = rng.uniform(-1.0, 1.0, n)
    du = rng.uniform(-1.0, 1.0, n)
    dl[0] = du[-1] = 0.0
    d = (np.abs(dl) + np.abs(du) + rng.uniform(0.05, 2.0, n)) * rng.choice([-1.0, 1.0], n)
    r = rng.normal(size=n)
    dense = np.diag(d) + np.diag(dl[1:], -1) + np.diag(du[:-1], 1)
    if scale_rows:
        s = 10.0 ** rng.uniform(-scale_rows, scale_rows, n)
        dl, d, du, r = dl * s, d * s, du * s, r * s
    return (dl, d, du, r), dense, np.linalg.solve(dense, r if not scale_rows else r / s)


@pytest.mark.parametrize("n", SIZES + [1000])
def test_tridiagonal_solve_matches_dense_solve(n):
    rng = np.random.default_rng(n)
    for _ in range(5 if n < 100 else 2):
        system, dense, ref = random_system(n, rng)
        u = K.solve_tridiagonal(*system)
        np.testing.assert_allclose(u, ref, rtol=1e-12, atol=1e-13 * np.abs(ref).max())
        # and the residual of the rows themselves
        assert np.abs(dense @ u - system[3]).max() <= 1e-13 * np.abs(system[3]).max()


@pytest.mark.parametrize("scale", [100.0, 250.0, 300.0])
def test_tridiagonal_solve_with_pivots_over_hundreds_of_decades(scale):
    """Row scalings of 1e+-250 push the division-free pivot recurrence out of range (its division fallback
    must take over); 1e+-100 exercises its power-of-two rescaling. The solution is that of the unscaled rows."""
    rng = np.random.default_rng(int(scale))
    for n in (5, 64, 501, 1000):
        system, _, ref = random_system(n, rng, scale_rows=scale)
        u = K.solve_tridiagonal(*system)
        np.testing.assert_allclose(u, ref, rtol=1e-11, atol=1e-12 * np.abs(ref).max())


def test_tridiagonal_solve_does_not_touch_its_inputs_and_rejects_bad_shapes():
    rng = np.random.default_rng(0)
    system, _, _ = random_system(20, rng)
    copies = [a.copy() for a in system]
    K.solve_tridiagonal(*system)
    assert all(np.array_equal(a, b) for a, b in zip(system, copies))
    with pytest.raises(ValueError, match="length"):
        K.solve_tridiagonal(system[0][:-1], *system[1:])
    with pytest.raises(ValueError, match="at least 3"):
        K.solve_tridiagonal(*(a[:2] for a in system))
    # non-contiguous and integer inputs are converted, not misread
    strided = [np.repeat(a, 2)[::2] for a in system]
    assert np.array_equal(K.solve_tridiagonal(*strided), K.solve_tridiagonal(*system))
    ints = [np.zeros(5, dtype=np.int64), np.full(5, 2, dtype=np.int64), np.zeros(5, dtype=np.int64),
            np.arange(5)]
    assert np.array_equal(K.solve_tridiagonal(*ints), np.arange(5) / 2.0)


# ---------------------------------------------------------------------------------------------------------
# one drive iterate

def smooth_mesh(n, a=2.0, b=12.0):
    t = np.linspace(0.0, 1.0, n)
    return a + (b - a) * (t + 0.08 * np.sin(np.pi * t))   # non-uniform, strictly increasing


def material(s, shape):
    """Smooth stand-ins for k(mu), g_loc(mu) and their mu-derivatives, at mu = s * shape."""
    mu = s * shape
    k = 0.5 + 3.0 * (mu - 0.3) ** 2
    gl = mu ** 2 + 0.1 * mu
    return k, 6.0 * (mu - 0.3), gl, 2.0 * mu + 0.1


def problem(n, dirichlet, polar, s=0.7, seed=0):
    """Arguments of iterate() for a smooth case; Dirichlet ends take the 'local' value u = sqrt(J) g_loc."""
    rng = np.random.default_rng(seed)
    x = smooth_mesh(n)
    shape = 1.0 / x ** 2 if polar else 0.5 + 0.2 * np.cos(x)
    sqrt_j = np.sqrt(x) if polar else np.ones(n)
    liouville = 0.25 / x ** 2 if polar else np.zeros(n)
    beta = 0.5 / x if polar else np.zeros(n)
    wl, wd, wu, dl0, d0, du0, _ = K.compact_weights(x)
    h = np.diff(x)
    bc = np.zeros(K.BC_SIZE)
    bc[K.BC_DIRICHLET_A], bc[K.BC_DIRICHLET_B] = dirichlet
    bc[K.BC_NEUMANN_A:K.BC_NEUMANN_A + 3] = rng.uniform(0.1, 1.0, 3) * h[0] ** 2
    bc[K.BC_NEUMANN_B:K.BC_NEUMANN_B + 3] = rng.uniform(0.1, 1.0, 3) * h[-1] ** 2
    bc[K.BC_H_A], bc[K.BC_H_B] = h[0], h[-1]
    bc[K.BC_BETA_A], bc[K.BC_BETA_B] = beta[0], beta[-1]
    cu = rng.uniform(0.5, 1.5, n) * np.gradient(x)

    def args(s, derivative=True):
        k, dk, gl, dgl = material(s, shape)
        b = bc.copy()
        for value, dvalue, i in ((K.BC_VALUE_A, K.BC_DVALUE_A, 0), (K.BC_VALUE_B, K.BC_DVALUE_B, -1)):
            b[value] = sqrt_j[i] * gl[i]
            b[dvalue] = sqrt_j[i] * dgl[i] * shape[i]
        return [k, dk, gl, dgl, shape, sqrt_j, liouville, wl, wd, wu, dl0, d0, du0, b, cu, s, derivative]

    return args


def dense_iterate(k, dk, gl, dgl, shape, sqrt_j, liouville, wl, wd, wu, dl0, d0, du0, bc, cu, s, derivative):
    """The same rows as a dense matrix, the zero-flux closures as three-term rows, solved by LAPACK."""
    n = k.size
    m = n - 1
    q, g = k - liouville, k * gl * sqrt_j
    fs_weights = np.zeros((n, n))   # rows of W, the map from nodal sources to right-hand sides
    a = np.zeros((n, n))
    for i in range(1, m):
        j = i - 1
        a[i, i - 1:i + 2] = [dl0[j], d0[j], du0[j]]
        fs_weights[i, i - 1:i + 2] = [wl[j], wd[j], wu[j]]
    for end, row, cols, sign in (("a", 0, [0, 1, 2], -1.0), ("b", m, [m, m - 1, m - 2], 1.0)):
        if bc[K.BC_DIRICHLET_A if end == "a" else K.BC_DIRICHLET_B] > 0.5:
            continue
        w0 = K.BC_NEUMANN_A if end == "a" else K.BC_NEUMANN_B
        hb = bc[K.BC_H_A] * bc[K.BC_BETA_A] if end == "a" else bc[K.BC_H_B] * bc[K.BC_BETA_B]
        a[row, cols[0]] = -1.0 + sign * hb
        a[row, cols[1]] = 1.0
        fs_weights[row, cols] = bc[w0:w0 + 3]
    matrix = a - fs_weights * q[None, :]
    rhs = -(fs_weights @ g)
    for flag, value, row in ((K.BC_DIRICHLET_A, K.BC_VALUE_A, 0), (K.BC_DIRICHLET_B, K.BC_VALUE_B, m)):
        if bc[flag] > 0.5:
            matrix[row] = 0.0
            matrix[row, row] = 1.0
            rhs[row] = bc[value]
    u = np.linalg.solve(matrix, rhs)
    speed = s * cu @ u
    fs = dk * shape * u - (dk * gl + k * dgl) * shape * sqrt_j
    rhs_s = fs_weights @ fs
    for flag, dvalue, row in ((K.BC_DIRICHLET_A, K.BC_DVALUE_A, 0), (K.BC_DIRICHLET_B, K.BC_DVALUE_B, m)):
        if bc[flag] > 0.5:
            rhs_s[row] = bc[dvalue]
    us = np.linalg.solve(matrix, rhs_s)
    return u, speed, cu @ u + s * cu @ us


ENDS = [(True, True), (True, False), (False, True), (False, False)]


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("dirichlet", ENDS)
@pytest.mark.parametrize("polar", [False, True])
def test_iterate_matches_dense_solve_of_the_same_rows(n, dirichlet, polar):
    args = problem(n, dirichlet, polar, seed=n)(0.7)
    u, speed, dspeed = K.iterate(*args)
    u_ref, speed_ref, dspeed_ref = dense_iterate(*args)
    np.testing.assert_allclose(u, u_ref, rtol=1e-10, atol=1e-12 * np.abs(u_ref).max())
    assert speed == pytest.approx(speed_ref, rel=1e-11)
    assert dspeed == pytest.approx(dspeed_ref, rel=1e-10)
    # without the sensitivity: the same u and speed, and no slope
    u2, speed2, dspeed2 = K.iterate(*args[:-1], False)
    assert np.array_equal(u, u2) and speed == speed2 and np.isnan(dspeed2)


@pytest.mark.parametrize("dirichlet", ENDS)
@pytest.mark.parametrize("polar", [False, True])
def test_iterate_sensitivity_matches_finite_difference(dirichlet, polar):
    args = problem(801, dirichlet, polar)
    s, h = 0.7, 1e-5
    _, _, slope = K.iterate(*args(s))
    plus, minus = K.iterate(*args(s + h, False))[1], K.iterate(*args(s - h, False))[1]
    assert slope == pytest.approx((plus - minus) / (2 * h), rel=1e-7)


def test_iterate_converts_strided_arrays_and_checks_lengths():
    args = problem(60, (True, False), True)(0.7)
    ref = K.iterate(*args)
    strided = [np.repeat(a, 2)[::2] if isinstance(a, np.ndarray) else a for a in args]
    assert not strided[0].flags.c_contiguous
    got = K.iterate(*strided)
    assert np.array_equal(got[0], ref[0]) and got[1:] == ref[1:]
    listed = [a.tolist() if isinstance(a, np.ndarray) else a for a in args]
    assert np.array_equal(K.iterate(*listed)[0], ref[0])
    bad = list(args)
    bad[7] = bad[7][:-1]   # wl one short
    with pytest.raises(ValueError, match="wl has length"):
        K.iterate(*bad)
    bad = list(args)
    bad[13] = bad[13][:-1]
    with pytest.raises(ValueError, match="bc has length"):
        K.iterate(*bad)


def test_boundary_layout_constants():
    names = ["BC_DIRICHLET_A", "BC_DIRICHLET_B", "BC_VALUE_A", "BC_VALUE_B", "BC_DVALUE_A", "BC_DVALUE_B",
             "BC_NEUMANN_A", "BC_NEUMANN_B", "BC_H_A", "BC_H_B", "BC_BETA_A", "BC_BETA_B"]
    slots = [getattr(K, name) for name in names]
    slots += [K.BC_NEUMANN_A + 1, K.BC_NEUMANN_A + 2, K.BC_NEUMANN_B + 1, K.BC_NEUMANN_B + 2]
    assert sorted(slots) == list(range(K.BC_SIZE))


# ---------------------------------------------------------------------------------------------------------
# mesh weights and quadrature

def test_compact_weights_are_exact_for_quartics_on_any_mesh():
    rng = np.random.default_rng(5)
    x = np.cumsum(rng.uniform(0.2, 1.0, 40))
    wl, wd, wu, dl0, d0, du0, guard = K.compact_weights(x)
    hm, hp = np.diff(x)[:-1], np.diff(x)[1:]
    np.testing.assert_array_equal(dl0, 1 / hm)
    np.testing.assert_array_equal(du0, 1 / hp)
    assert guard == np.max(np.maximum(wu * hp, wl * hm))
    for p in range(5):
        u, upp = x ** p, p * (p - 1) * x ** max(p - 2, 0)
        lhs = dl0 * u[:-2] + d0 * u[1:-1] + du0 * u[2:]
        rhs = wl * upp[:-2] + wd * upp[1:-1] + wu * upp[2:]
        np.testing.assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-9 * np.abs(u).max())


def graded_mesh(n, a=0.0, b=2.0):
    t = np.linspace(0.0, 1.0, n)
    return a + (b - a) * t ** 2 * (3 - 2 * t) * 0.6 + (b - a) * 0.4 * t   # smooth, clustered at both ends


def test_derivative_weights_are_exact_for_quadratics_and_second_order():
    x = graded_mesh(30)
    diag = derivative_diagonals(x)
    np.testing.assert_allclose(apply_derivative(diag, 3 * x ** 2 - x + 2), 6 * x - 1, rtol=1e-11, atol=1e-11)
    errors = []
    for n in (101, 201):
        x = graded_mesh(n)
        errors.append(np.abs(apply_derivative(derivative_diagonals(x), np.sin(3 * x)) - 3 * np.cos(3 * x)).max())
    assert 1.8 < np.log2(errors[0] / errors[1]) < 2.3


@pytest.mark.parametrize("f, F", [(np.exp, np.exp), (lambda x: np.cos(3 * x), lambda x: np.sin(3 * x) / 3),
                                  (lambda x: 1 / (1 + x), lambda x: np.log1p(x))])
def test_quadrature_matches_closed_form_to_fourth_order(f, F):
    errors = []
    for n in (41, 81, 161):
        x = graded_mesh(n)
        forward = cumulative_integral(x, f(x))
        backward = cumulative_integral(x, f(x), from_end=True)
        assert forward[0] == 0.0 and backward[-1] == 0.0
        exact = F(x) - F(x[0])
        err = max(np.abs(forward - exact).max(), np.abs(backward - (exact[-1] - exact)).max())
        assert integral_weights(x) @ f(x) == pytest.approx(forward[-1], rel=1e-13)
        errors.append(err)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.6) & (orders < 4.4)), orders


def test_positive_cumulative_integral_is_monotone_on_an_underresolved_spike():
    x = np.linspace(0.0, 1.0, 25)
    f = np.exp(-((x - 0.5) / 0.01) ** 2)   # far narrower than the cells
    assert np.all(np.diff(cumulative_integral(x, f, positive=True)) >= 0.0)
    assert np.any(np.diff(cumulative_integral(x, f)) < 0.0)   # what the flag prevents


def test_quadrature_rejects_too_few_nodes():
    with pytest.raises(ValueError, match="at least 3"):
        derivative_diagonals([0.0, 1.0])


# ---------------------------------------------------------------------------------------------------------
# threads

def test_kernels_in_threads_match_serial_results():
    cases = [problem(n, ends, polar, seed=n)(0.5 + 0.1 * j)
             for j, (n, ends, polar) in enumerate([(301, (True, True), True), (2000, (True, False), True),
                                                    (401, (False, True), False), (999, (False, False), True)])]
    serial = [K.iterate(*c) for c in cases]
    x = graded_mesh(3001)
    f = np.sin(7 * x) + 2.0
    quad = cumulative_integral(x, f, from_end=True)

    def work(i):
        for _ in range(60):
            u, speed, dspeed = K.iterate(*cases[i % len(cases)])
            ref = serial[i % len(cases)]
            if not (np.array_equal(u, ref[0]) and speed == ref[1] and dspeed == ref[2]):
                return False
            if not np.array_equal(cumulative_integral(x, f, from_end=True), quad):
                return False
        return True

    with ThreadPoolExecutor(max_workers=4) as pool:
        assert all(pool.map(work, range(8)))


def test_tridiagonal_solve_releases_the_gil():
    """While the main thread is inside a long solve, another thread runs Python code. With a switch interval
    of minutes the main thread is never preempted, so the other thread can run only where the main thread
    releases the GIL: during the compiled call, or nowhere if it held the GIL."""
    n = 1_000_000
    rng = np.random.default_rng(1)
    off = rng.uniform(-1.0, 1.0, (2, n))
    system = (off[0], 2.5 + rng.uniform(0.0, 1.0, n), off[1], rng.normal(size=n))
    out = np.empty(n)
    done = threading.Event()
    counter = [0]

    def spin():
        while not done.is_set():
            counter[0] += 1
            time.sleep(2e-4)   # sleeping releases the GIL, so the main thread gets it back after its call

    interval = sys.getswitchinterval()
    sys.setswitchinterval(60.0)
    spinner = threading.Thread(target=spin)
    try:
        spinner.start()
        counts = []
        for _ in range(3):
            before = counter[0]
            _ckernels.solve_tridiagonal(*system, out)
            counts.append(counter[0] - before)
    finally:
        done.set()
        spinner.join()
        sys.setswitchinterval(interval)
    assert max(counts) > 0, counts


def _row_residual_reference(k, gl, sj, c, u, wl, wd, wu, dl0, du0, floor):
    """The self-check's interior rows written out in NumPy (the kernel's definition)."""
    q = k - c
    f = q * u - k * gl * sj
    fa = np.abs(q * u) + np.abs(k * gl * sj)
    lhs = dl0 * (u[:-2] - u[1:-1]) + du0 * (u[2:] - u[1:-1])
    res = np.abs(lhs - (wl * f[:-2] + wd * f[1:-1] + wu * f[2:]))
    scale = (dl0 * np.abs(u[:-2]) + du0 * np.abs(u[2:]) + (dl0 + du0) * np.abs(u[1:-1])
             + np.abs(wl) * fa[:-2] + np.abs(wd) * fa[1:-1] + np.abs(wu) * fa[2:])
    return float(np.max(res / (scale + floor)))


@pytest.mark.parametrize("n", [3, 4, 57, 2000])
def test_row_residual_matches_its_numpy_definition_and_sees_a_wrong_solution(n):
    rng = np.random.default_rng(n)
    x = np.cumsum(rng.uniform(0.5, 1.5, n))
    wl, wd, wu, dl0, d0, du0, _ = K.compact_weights(x)
    k, gl, sj, c = rng.uniform(0.0, 2.0, n), rng.uniform(0.0, 1.0, n), rng.uniform(1.0, 2.0, n), \
        rng.uniform(0.0, 0.1, n)
    u = rng.uniform(0.5, 1.5, n)
    args = (k, gl, sj, c, u, wl, wd, wu, dl0, du0, 1e-280)
    assert K.row_residual(*args) == pytest.approx(_row_residual_reference(*args), rel=1e-12)
    # the exact solution of the rows (one tridiagonal solve) leaves rounding only; one node moved is seen
    q = k - c
    dl = dl0 - wl * q[:-2]
    d = d0 - wd * q[1:-1]
    du = du0 - wu * q[2:]
    big = k * gl * sj
    r = -(wl * big[:-2] + wd * big[1:-1] + wu * big[2:])
    full_dl, full_d, full_du, full_r = np.zeros(n), np.ones(n), np.zeros(n), u.copy()
    full_dl[1:-1], full_d[1:-1], full_du[1:-1], full_r[1:-1] = dl, d, du, r
    exact = K.solve_tridiagonal(full_dl, full_d, full_du, full_r)
    good = (k, gl, sj, c, exact, wl, wd, wu, dl0, du0, 1e-280)
    assert K.row_residual(*good) < 1e-13
    if n > 3:
        bad = exact.copy()
        bad[n // 2] *= 1.0 + 1e-6
        assert K.row_residual(k, gl, sj, c, bad, wl, wd, wu, dl0, du0, 1e-280) > 1e-8
    nan = u.copy()
    nan[n // 2] = np.nan
    assert np.isnan(K.row_residual(k, gl, sj, c, nan, wl, wd, wu, dl0, du0, 1e-280))


def test_first_nonfinite_names_the_first_bad_array():
    """The self-check's one-call finiteness test: index of the first array with a NaN or an infinity."""
    from ngflow.numerics._kernels import first_nonfinite

    good = np.full(101, 1e308)                      # finite, though its sum overflows
    good[::3] = -1e-300
    assert first_nonfinite(good, good) == -1
    assert first_nonfinite() == -1
    for bad_value in (np.nan, np.inf, -np.inf):
        bad = good.copy()
        bad[57] = bad_value
        assert first_nonfinite(good, bad, bad) == 1
        assert first_nonfinite(bad[1::2], good) == 0    # a strided view (holding index 57) is converted
        assert first_nonfinite(bad[::2], good) == -1    # ... and read as the view, not as its base


def test_blend_weights_match_their_numpy_definition():
    """The M-matrix blend (compiled) against the formula written here in NumPy, on a mesh too coarse
    for a short xi (so that rows blend), and untouched where the cheap test passes."""
    from ngflow.numerics.compact import M_MATRIX_LIMIT, SteadyOperator

    x = np.linspace(1.0, 2.0, 41) ** 1.5
    op = SteadyOperator(x, True, (True, True))
    k = np.linspace(0.0, 4e3, x.size)
    wl, wd, wu, count = op.weights(k)
    q = k - op.liouville
    load = np.maximum(op.wl * q[:-2] * op.hm, op.wu * q[2:] * op.hp)
    theta = np.minimum(1.0, M_MATRIX_LIMIT / np.maximum(load, 1e-300))
    second = 0.5 * (op.hp + op.hm)
    assert count == np.count_nonzero(theta < 1.0) > 5
    np.testing.assert_array_equal(wl, theta * op.wl)
    np.testing.assert_array_equal(wd, theta * op.wd + (1.0 - theta) * second)
    np.testing.assert_array_equal(wu, theta * op.wu)
    small = op.weights(np.full(x.size, 1e-3))
    assert small[3] == 0 and small[0] is op.wl


def test_drive_iterate_is_the_pipeline_of_its_parts():
    """The one-call drive iterate gives, bit for bit, the friction, the law, the weights and the
    tridiagonal iterate evaluated one by one (the solver's former path)."""
    import ngflow
    from ngflow.numerics import _kernels
    from ngflow.solvers import steady

    case = ngflow.AnnularShear(radius=30.0, wall_speed=0.7)
    ev = steady._Evaluator(case, steady._cached_operator(30.0, 60.0, 300, (0.01, 0.01), True, (True, True)))
    s = 0.27
    eps = s / case.yield_stress() - 1.0
    u, speed, dspeed = ev.solve(s, True, eps)
    mu, excess = ev.stress(s, eps)
    k, dk, gl, dgl = ev.law(mu, ev.pressure, excess)
    wl, wd, wu, _ = ev.op.weights(k)
    bc = ev.op.bc_template.copy()
    (bc[_kernels.BC_VALUE_A], bc[_kernels.BC_VALUE_B]), (bc[_kernels.BC_DVALUE_A], bc[_kernels.BC_DVALUE_B]) = \
        ev._bc_values(gl, dgl)
    op = ev.op
    u2, speed2, dspeed2 = _kernels.iterate(k, dk, gl, dgl, ev.shape, op.sqrtJ, op.liouville, wl, wd, wu,
                                           op.dl0, op.d0, op.du0, bc, ev.cu, s, True)
    np.testing.assert_array_equal(u, u2)
    assert (speed, dspeed) == (speed2, dspeed2)
    np.testing.assert_array_equal(ev.last_rows[2][0], k)


@pytest.mark.parametrize("polar", [False, True])
def test_steady_operator_arrays_are_the_separate_kernels(polar):
    """The operator's one-call mesh arrays equal the separate kernels' and the metric formulas, bit for bit."""
    from ngflow.numerics import _kernels
    from ngflow.numerics.compact import SteadyOperator
    from ngflow.numerics.quadrature import derivative_diagonals, integral_weights

    x = 3.0 + np.cumsum(np.random.default_rng(5).uniform(0.01, 0.2, 300))
    op = SteadyOperator(x, polar, (True, False))
    wl, wd, wu, dl0, d0, du0, guard = _kernels.compact_weights(x)
    for got, ref in zip((op.wl, op.wd, op.wu, op.dl0, op.d0, op.du0, op.hm, op.hp),
                        (wl, wd, wu, dl0, d0, du0, np.diff(x)[:-1], np.diff(x)[1:])):
        np.testing.assert_array_equal(got, ref)
    assert op.guard == guard and op.nodes_increasing
    diag = derivative_diagonals(x)
    for got, ref in zip(op.deriv, diag):
        np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(op.quad, integral_weights(x, diag))
    sj = np.sqrt(x) if polar else np.ones_like(x)
    np.testing.assert_array_equal(op.sqrtJ, sj)
    np.testing.assert_array_equal(op.liouville, 0.25 / (x * x) if polar else np.zeros_like(x))
    np.testing.assert_array_equal(op.beta, 0.5 / x if polar else np.zeros_like(x))
    np.testing.assert_array_equal(op.phi, 1.0 / sj)
    # the zero-flux closures (exact to degree 4) and the boundary template, against their formulas
    for weights, h1, h2 in ((op.neu_left, x[1] - x[0], x[2] - x[1]), (op.neu_right, x[-1] - x[-2], x[-2] - x[-3])):
        h1, h2 = float(h1), float(h2)
        c = -h1 ** 4 / (12.0 * (h1 + h2) * h2)
        b = h1 * h1 / 6.0 + h1 ** 3 / (12.0 * h2)
        assert weights == (0.5 * h1 * h1 - b - c, b, c)
        z = np.array([0.0, h1, h1 + h2])     # u = z**4 at the end: u_1 - u_0 - h1 u'_0 = sum w u''
        assert h1 ** 4 == pytest.approx(sum(w * 12.0 * zi ** 2 for w, zi in zip(weights, z)), rel=1e-13)
    bc = op.bc_template
    assert (bc[_kernels.BC_DIRICHLET_A], bc[_kernels.BC_DIRICHLET_B]) == (1.0, 0.0)
    assert tuple(bc[_kernels.BC_NEUMANN_A:_kernels.BC_NEUMANN_A + 3]) == op.neu_left
    assert tuple(bc[_kernels.BC_NEUMANN_B:_kernels.BC_NEUMANN_B + 3]) == op.neu_right
    assert (bc[_kernels.BC_H_A], bc[_kernels.BC_H_B]) == (x[1] - x[0], x[-1] - x[-2])
    assert (bc[_kernels.BC_BETA_A], bc[_kernels.BC_BETA_B]) == (op.beta[0], op.beta[-1])
    assert bc[_kernels.BC_VALUE_A] == bc[_kernels.BC_DVALUE_B] == 0.0
    backwards = SteadyOperator(x[::-1].copy(), polar, (True, False))
    assert not backwards.nodes_increasing and np.all(np.isnan(backwards.wl))


def test_the_compiled_drive_iterate_refuses_malformed_calls():
    import ngflow
    from ngflow.numerics import _kernels
    from ngflow.solvers import steady

    case = ngflow.AnnularShear(radius=30.0, wall_speed=0.7)
    ev = steady._Evaluator(case, steady._cached_operator(30.0, 60.0, 300, (0.01, 0.01), True, (True, True)))
    n = ev.op.x.size
    good = (np.empty((6, n)), np.empty((3, n - 2)), np.empty(n))
    with pytest.raises(TypeError, match="DRIVE_"):
        _kernels.drive_iterate(list(ev.level), 0.3, None, True, *good)
    with pytest.raises(ValueError, match="fields must be"):
        _kernels.drive_iterate(ev.level, 0.3, None, True, np.empty((5, n)), *good[1:])
    with pytest.raises(ValueError, match="weights must be"):
        _kernels.drive_iterate(ev.level, 0.3, None, True, good[0], np.empty((3, n)), good[2])
    with pytest.raises(ValueError, match="length"):
        _kernels.drive_iterate(ev.level, 0.3, None, True, good[0], good[1], np.empty(n + 1))


@pytest.mark.parametrize("from_end", [False, True])
def test_steady_profile_is_its_formulas(from_end):
    """g = phi u, gdot = mu g and v = factor * cumulative_integral(weight gdot, positive) in one call, bit for
    bit the separate NumPy operations and the quadrature kernel (a negative integrand exercises the
    trapezoid fallback of positive cells)."""
    rng = np.random.default_rng(11)
    n = 301
    x = 2.0 + np.cumsum(rng.uniform(0.01, 0.2, n))
    u, phi, mu, weight, factor = (rng.normal(size=n) for _ in range(5))
    diag = derivative_diagonals(x)
    g, gdot, v = K.steady_profile(x, u, phi, mu, weight, factor, diag, from_end)
    np.testing.assert_array_equal(g, phi * u)
    np.testing.assert_array_equal(gdot, mu * (phi * u))
    ref = factor * cumulative_integral(x, weight * gdot, diag, from_end=from_end, positive=True)
    np.testing.assert_array_equal(v, ref)


@pytest.mark.parametrize("from_end", [False, True])
@pytest.mark.parametrize("material", ["kk2012-disks", "hk2013-glass-beads"])
def test_steady_fields_are_the_profile_and_the_law(from_end, material):
    """A result's block of fields in one call, bit for bit mu and g_loc as given, steady_profile on the
    operator's phi and derivative weights, and rheology.inertial_number of its shear rate (2D and 3D)."""
    import ngflow
    from ngflow import rheology as rh
    from ngflow.numerics.compact import SteadyOperator

    mat = ngflow.MATERIALS[material]
    rng = np.random.default_rng(13)
    n = 301
    x = 2.0 + np.cumsum(rng.uniform(0.01, 0.2, n))
    op = SteadyOperator(x, True, (True, True))
    u, mu, gl, weight, factor = (rng.normal(size=n) for _ in range(5))
    pressure = rng.uniform(0.5, 2.0, n)
    law = K.CompiledLaw("inertial", mat)
    out = K.steady_fields(x, op.data, u, mu, gl, pressure, weight, factor, from_end, law, np.empty((K.FIELD_ROWS, n)))
    g, gdot, v = K.steady_profile(x, u, op.phi, mu, weight, factor, op.deriv, from_end)
    with np.errstate(invalid="ignore"):
        inertial = rh.inertial_number(gdot, pressure, mat)
    for row, ref in ((K.FIELD_MU, mu), (K.FIELD_LOCAL_FLUIDITY, gl), (K.FIELD_FLUIDITY, g), (K.FIELD_SHEAR_RATE, gdot),
                     (K.FIELD_VELOCITY, v), (K.FIELD_INERTIAL, inertial)):
        np.testing.assert_array_equal(out[row], ref)
    with pytest.raises(ValueError, match="inertial"):
        K.steady_fields(x, op.data, u, mu, gl, pressure, weight, factor, from_end, K.CompiledLaw("local", mat),
                        out)
    with pytest.raises(ValueError, match="out"):
        K.steady_fields(x, op.data, u, mu, gl, pressure, weight, factor, from_end, law, out[:-1])


@pytest.mark.parametrize("polar", [False, True])
def test_level_arrays_are_their_formulas_and_check_the_field(polar):
    """An evaluator's S-independent arrays in one pass, bit for bit the NumPy formulas (the speed weights
    those of the kinematics, ``Kinematics.speed_weights``, on the operator's quadrature), and the
    stress-field codes: 1 a NaN or infinity in the friction or the pressure, 2 a pressure not positive, 3 a
    negative friction (NaN first, then the pressure, then the sign)."""
    from ngflow.cases.base import Kinematics
    from ngflow.numerics.compact import SteadyOperator

    rng = np.random.default_rng(3)
    n = 257
    x = 3.0 + np.cumsum(rng.uniform(0.01, 0.2, n))
    op = SteadyOperator(x, polar, (True, True))
    kin = Kinematics(fixed_end="b", polar=polar)
    shape, pressure = rng.uniform(0.1, 2.0, n), rng.uniform(0.5, 2.0, n)
    weight, factor = kin.weight(op.x), kin.factor(op.x)
    out = np.empty((K.LEVEL_ROWS, n))
    for drive_end in ("a", "b"):
        sw = kin.speed_weights(op.x, op.quad, drive_end, weight, factor)
        scale = kin.speed_scale(factor, drive_end)
        for m_max in (1.7, 0.0, np.inf):
            with np.errstate(divide="ignore", invalid="ignore"):
                refs = {K.LEVEL_SPEED_WEIGHTS: sw, K.LEVEL_CU: sw * op.phi * shape, K.LEVEL_LOCAL_WEIGHTS: sw * shape,
                        K.LEVEL_SHAPE_REL: shape / m_max, K.LEVEL_SHAPE_DEV: (shape - m_max) / m_max}
            assert K.level_arrays(shape, pressure, weight, scale, op.data, m_max, out) == 0
            for row, ref in refs.items():
                np.testing.assert_array_equal(out[row], ref)
    changes = [
        ([("shape", 7, np.nan)], 1),
        ([("pressure", 9, np.inf)], 1),
        ([("pressure", 3, 0.0)], 2),
        ([("pressure", 3, -1.0)], 2),
        ([("shape", 5, -1e-300)], 3),
        ([("shape", 5, -1.0), ("pressure", 8, 0.0)], 2),
        ([("shape", 5, -1.0), ("shape", 6, np.nan)], 1),
    ]
    for change, code in changes:
        arrays = {"shape": shape.copy(), "pressure": pressure.copy()}
        for name, i, value in change:
            arrays[name][i] = value
        assert K.level_arrays(arrays["shape"], arrays["pressure"], weight, 1.0, op.data, 1.7, out) == code
    with pytest.raises(ValueError, match="operator"):
        K.level_arrays(shape, pressure, weight, 1.0, op.data[:-1], 1.7, out)
    with pytest.raises(ValueError, match="arrays"):
        K.level_arrays(shape, pressure, weight, 1.0, op.data, 1.7, out[:-1])


@pytest.mark.parametrize("fixed_at_b", [True, False])
def test_profile_check_codes(fixed_at_b):
    """The self-check's sign and shape pass: 0 for a fluidity >= 0 and a speed v / factor falling to 0 at
    the fixed wall; 1 a negative g (first), 2 a fixed wall that moves, 3 a speed that rises towards it or
    is NaN."""
    n = 50
    w = np.linspace(1.0, 0.0, n) if fixed_at_b else np.linspace(0.0, 1.0, n)   # angular speed
    factor = np.linspace(2.0, 4.0, n)
    g = np.full(n, 0.5)
    assert K.profile_check(g, w * factor, factor, fixed_at_b) == 0
    assert K.profile_check(g, w * 0.0, factor, fixed_at_b) == 0                # at rest: still monotone
    bad_g = g.copy()
    bad_g[10] = -1e-300
    assert K.profile_check(bad_g, -w * factor, factor, fixed_at_b) == 1
    moving = w + 1e-3
    assert K.profile_check(g, moving * factor, factor, fixed_at_b) == 2
    for value in (np.nan, 2.0):        # a NaN, or a bump above the driven wall's speed
        bumped = w.copy()
        bumped[n // 2] = value
        assert K.profile_check(g, bumped * factor, factor, fixed_at_b) == 3
    assert K.profile_check(g, w * factor, factor, not fixed_at_b) == 2          # the other end is not at rest


def test_first_nonfinite_reads_every_bit_pattern_at_every_position():
    """The finiteness test reads the exponent field: every NaN payload and sign, both infinities, and none of
    the largest, smallest, subnormal or signed-zero finite values, at each position of short and long
    arrays (the vector loop's body and its remainder)."""
    from ngflow.numerics._kernels import first_nonfinite

    finite = [np.finfo(float).max, -np.finfo(float).max, np.finfo(float).tiny, 5e-324, -5e-324, 0.0, -0.0, 1.0]
    bits = np.array([0x7FF0000000000001, 0xFFF8000000000000, 0x7FFFFFFFFFFFFFFF, 0xFFFFFFFFFFFFFFFF],
                    dtype=np.uint64)
    not_finite = [np.inf, -np.inf, *bits.view(np.float64)]
    for n in (1, 2, 3, 5, 17):
        for i in range(n):
            for value in finite:
                a = np.ones(n)
                a[i] = value
                assert first_nonfinite(np.ones(4), a) == -1, (n, i, value)
            for value in not_finite:
                a = np.ones(n)
                a[i] = value
                assert first_nonfinite(np.ones(4), a) == 1, (n, i, value)


@pytest.mark.parametrize("ends", [(0.7, 1.3), (None, 1.3), (0.7, None), (None, None)])
def test_steady_check_is_the_kernels_it_fuses(ends):
    """The self-check's one call gives first_nonfinite, profile_check and the row residual (the interior
    rows, and |u_end - value| / (|value| + floor) at each Dirichlet end given) exactly, each found whatever
    the others find, and NaN in any row gives NaN."""
    from ngflow.numerics.compact import SteadyOperator

    rng = np.random.default_rng(17)
    n = 257
    x = 5.0 + np.cumsum(rng.uniform(0.5, 1.5, n))
    op = SteadyOperator(x, True, (True, True))      # sqrt(J), the Liouville term, dl0 and du0: the operator's
    sj, c, dl0, du0 = op.sqrtJ, op.liouville, op.dl0, op.du0
    wl, wd, wu = (rng.uniform(0.1, 1.0, n - 2) for _ in range(3))   # (as blended by an iterate: any)
    k, gl = rng.uniform(0.0, 2.0, n), rng.uniform(0.0, 1.0, n)
    u, g, factor = rng.uniform(0.5, 1.5, n), rng.uniform(0.0, 1.0, n), rng.uniform(1.0, 2.0, n)
    v = factor * np.linspace(1.0, 0.0, n)
    floor = 1e-280

    def reference(arrays, u, g, v):
        rows = [K.row_residual(k, gl, sj, c, u, wl, wd, wu, dl0, du0, floor)]
        rows += [abs(float(u[i]) - e) / (abs(e) + floor) for e, i in zip(ends, (0, -1)) if e is not None]
        worst = math.nan if any(r != r for r in rows) else max(rows)
        return K.first_nonfinite(*arrays), K.profile_check(g, v, factor, True), worst

    def check(arrays, u, g, v):
        got = K.steady_check(arrays, u, g, v, factor, True, k, gl, op.data, np.array((wl, wd, wu)), floor, *ends)
        ref = reference(arrays, u, g, v)
        assert got[:2] == ref[:2]
        assert got[2] == ref[2] or (math.isnan(got[2]) and math.isnan(ref[2]))
        return got

    assert check((u, g, v), u, g, v)[:2] == (-1, 0)
    # no weights given: the operator's own rows
    own = [K.steady_check((u, g, v), u, g, v, factor, True, k, gl, op.data, w, floor, *ends)
           for w in (None, np.array((op.wl, op.wd, op.wu)))]
    assert own[0] == own[1] and own[0][2] != check((u, g, v), u, g, v)[2]
    far = u.copy()
    far[0], far[-1] = 50.0, -50.0          # the end rows dominate where they are checked
    worst = check((far, g, v), far, g, v)[2]
    assert (worst > 10.0) == (ends != (None, None))
    bad_g = g.copy()
    bad_g[9] = -1.0
    nan = u.copy()
    nan[100] = np.nan
    assert check((u, v, bad_g), u, bad_g, v)[:2] == (-1, 1)
    bumped = v.copy()
    bumped[50] += factor[50]
    got = check((u, g, nan), nan, g, bumped)   # not finite, not monotone, NaN rows: each seen
    assert got[0] == 2 and got[1] == 3 and math.isnan(got[2])
    strided = np.repeat(u, 2)[::2]          # any float vector is converted
    assert check((strided,), strided, g, v)[:2] == (-1, 0)
