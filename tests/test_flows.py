"""The paper's three flows: drives, exact limits, invariants, refinement and bad input."""

import dataclasses
import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

import ngflow

DISKS = ngflow.MATERIALS["kk2012-disks"]


def annular_local_speed(stress, radius, material=DISKS):
    """Local law in the annulus: V = R/(2b) [S - mu_s - mu_s ln(S/mu_s)] while the yield radius is <= 2R."""
    mu_s, b = material.mu_s, material.b
    return radius / (2 * b) * (stress - mu_s - mu_s * math.log(stress / mu_s))


@pytest.mark.parametrize("speed", [1e-8, 1e-6, 1e-3, 0.25, 2.5, 30.0, 1e2])
@pytest.mark.parametrize("make", [
    lambda v: ngflow.AnnularShear(radius=50, wall_speed=v),
    lambda v: ngflow.PlanarShear(height=40, weight=0.08, wall_speed=v),
], ids=["annular", "planar"])
def test_wall_speed_is_matched_to_1e10_over_ten_decades(make, speed):
    res = ngflow.solve(make(speed))
    assert res.success, res.message
    assert res.residual <= 1e-10
    assert abs(res.velocity[0] / speed - 1) <= 1e-10
    assert res.velocity[-1] == 0.0
    assert res.scalars["mu_wall"] > DISKS.mu_s
    if speed <= 1e-6:  # rate-independent end: the wall friction sits at yield
        assert res.scalars["mu_wall"] - DISKS.mu_s < 1e-3


def test_wall_stress_drive_reproduces_the_wall_speed_drive():
    by_speed = ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=2.5))
    by_stress = ngflow.solve(ngflow.AnnularShear(radius=50, wall_stress=by_speed.scalars["wall_shear_stress"]),
                             mesh=by_speed.x)   # the same discrete problem
    assert by_stress.success
    assert by_stress.velocity[0] == pytest.approx(2.5, rel=1e-9)
    np.testing.assert_allclose(by_stress.velocity, by_speed.velocity, rtol=1e-8, atol=1e-14)


def test_uniform_stress_above_yield_is_the_local_simple_shear():
    """Planar shear without gravity: mu = S everywhere, g = g_loc solves the law exactly, so
    gamma_dot = (S - mu_s)/b and V = H (S - mu_s)/b, i.e. S = mu_s + b V / H."""
    res = ngflow.solve(ngflow.PlanarShear(height=40, weight=0.0, wall_speed=2.5))
    assert res.scalars["wall_shear_stress"] == pytest.approx(0.26 + 1.05 * 2.5 / 40, rel=1e-11)
    np.testing.assert_allclose(res.fluidity, res.local_fluidity, rtol=1e-11)
    np.testing.assert_allclose(res.velocity, 2.5 * (1 - res.x / 40), rtol=1e-9, atol=1e-12)


def test_local_limit_small_A_recovers_the_local_profile():
    """As A -> 0 the wall stress tends to the local law's, with an error shrinking like A^1.2."""
    radius, speed = 50.0, 2.5
    s_loc = brentq(lambda s: annular_local_speed(s, radius) - speed, 0.2600001, 1.0)
    amplitudes = np.array([0.03, 0.01, 0.003])
    errors = []
    for amp in amplitudes:
        case = ngflow.AnnularShear(radius=radius, wall_speed=speed, material=dataclasses.replace(DISKS, A=amp))
        res = ngflow.solve(case, points=4000)
        assert res.success
        errors.append(abs(res.scalars["wall_shear_stress"] / s_loc - 1))
        # the profile too: the local velocity v(r) = r int_r^{r*} (S R^2/s^2 - mu_s)/(b s) ds
        r = res.x
        rstar = radius * math.sqrt(s_loc / DISKS.mu_s)
        rr = np.minimum(r, rstar)
        v_loc = r * (s_loc * radius ** 2 * (1 / (2 * rr ** 2) - 1 / (2 * rstar ** 2))
                     - DISKS.mu_s * np.log(rstar / rr)) / DISKS.b
        last_err = np.max(np.abs(res.velocity - v_loc)) / speed
    slope = np.polyfit(np.log(amplitudes), np.log(errors), 1)[0]
    assert errors[-1] < 5e-5
    assert 1.0 < slope < 1.5
    assert last_err < 2e-3


def test_rate_independence_below_yield():
    """In the slow limit mu -> mu_s (R/r)^2 and the whole profile scales with the drive."""
    slow = [ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=v)) for v in (1e-5, 1e-6, 1e-7)]
    shapes = [r.velocity / r.velocity[0] for r in slow]
    d1 = np.max(np.abs(shapes[0] - shapes[1]))
    d2 = np.max(np.abs(shapes[1] - shapes[2]))
    assert d2 < 1e-5 and d2 < 0.2 * d1   # converging linearly in the drive
    np.testing.assert_allclose(slow[-1].mu, DISKS.mu_s * (50 / slow[-1].x) ** 2, rtol=1e-6)


def test_chute_is_mirror_symmetric_and_matches_a_full_width_solve():
    case = ngflow.VerticalChute(width=40, weight=0.02)
    res = ngflow.solve(case)
    assert res.success
    assert res.x[0] == -20 and res.x[-1] == 20
    np.testing.assert_array_equal(res.velocity, res.velocity[::-1])
    assert res.velocity[0] == 0.0 and res.scalars["center_velocity"] == pytest.approx(res.velocity.max())
    # an independent full-width solve on a deliberately asymmetric mesh
    x = np.sort(np.concatenate([ngflow.numerics.mesh.clustered_mesh(-20, 20, 6001, 0.05, 0.3), [0.0]]))
    full = ngflow.StressField(a=-20, b=20, mu=lambda x: 0.02 * np.abs(x), geometry_metric="cartesian")
    fres = ngflow.solve(full, mesh=x)
    g_half = np.interp(x, res.x, res.fluidity)
    assert np.max(np.abs(fres.fluidity - g_half)) / res.fluidity.max() < 1e-5
    np.testing.assert_allclose(np.interp(-x, x, fres.fluidity), fres.fluidity, rtol=1e-5, atol=1e-9)


PAPER_CASES = [
    ngflow.AnnularShear(radius=25, wall_speed=2.5),
    ngflow.AnnularShear(radius=200, wall_speed=2.5),
    ngflow.AnnularShear(radius=50, wall_speed=0.00025),
    ngflow.PlanarShear(height=40, weight=0.16, wall_speed=2.5),
    ngflow.VerticalChute(width=40, weight=0.0175),
]


@pytest.mark.parametrize("case", PAPER_CASES, ids=lambda c: f"{c.name}")
def test_default_resolution_gives_scalars_to_1e6(case):
    """The issue asks 1e-6; with the yield-point clustering the default mesh gives 1e-9 (the excess stress
    S - S_y, which keeps its meaning in the slow regime, to 1e-8)."""
    coarse = ngflow.solve(case)
    fine = ngflow.solve(case, points=16000)
    for key in ("mu_wall", "wall_shear_stress", "center_velocity"):
        if coarse.scalars[key] is not None:
            assert coarse.scalars[key] == pytest.approx(fine.scalars[key], rel=1e-9)
    if case.name != "chute":
        s_y = case.yield_stress()
        excess = lambda r: r.scalars["wall_shear_stress"] - s_y   # noqa: E731
        assert excess(coarse) == pytest.approx(excess(fine), rel=1e-8)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["annular", "planar", "chute"]), size=st.floats(5, 200),
       log_speed=st.floats(-8, 2), weight=st.floats(0.0, 0.3), log_a=st.floats(-2.5, 0.0))
def test_fluidity_is_positive_and_velocity_monotone(kind, size, log_speed, weight, log_a):
    material = dataclasses.replace(DISKS, A=10 ** log_a)
    if kind == "annular":
        case = ngflow.AnnularShear(radius=size, wall_speed=10 ** log_speed, material=material)
    elif kind == "planar":
        case = ngflow.PlanarShear(height=size, weight=weight, wall_speed=10 ** log_speed, material=material)
    else:
        case = ngflow.VerticalChute(width=size, weight=max(weight, 1.01 * 2 * DISKS.mu_s / size), material=material)
    res = ngflow.solve(case, points=600)
    assert res.success, res.message
    assert np.all(res.fluidity >= 0.0) and np.all(np.isfinite(res.fluidity))
    half = res.velocity[res.x >= 0] if kind == "chute" else res.velocity
    assert np.all(np.diff(half) <= 0.0) and np.all(half >= 0.0)


@pytest.mark.parametrize("make, words", [
    (lambda: ngflow.AnnularShear(radius=0, wall_speed=1), "radius must be in [1, 100000]"),
    (lambda: ngflow.AnnularShear(radius=-5, wall_speed=1), "radius must be in [1, 100000]"),
    (lambda: ngflow.AnnularShear(radius=1e300, wall_speed=1), "radius must be in [1, 100000]"),
    (lambda: ngflow.AnnularShear(radius=1e-300, wall_speed=1), "radius must be in [1, 100000]"),
    (lambda: ngflow.AnnularShear(radius=float("nan"), wall_speed=1), "radius must be a finite"),
    (lambda: ngflow.AnnularShear(radius=50), "exactly one of wall_speed"),
    (lambda: ngflow.AnnularShear(radius=50, wall_speed=1, wall_stress=0.5), "exactly one of wall_speed"),
    (lambda: ngflow.AnnularShear(radius=50, wall_speed=0), "wall_speed must be in [1e-12, 10000]"),
    (lambda: ngflow.AnnularShear(radius=50, wall_speed=-1), "wall_speed must be in [1e-12, 10000]"),
    (lambda: ngflow.AnnularShear(radius=50, wall_stress=-0.2), "wall_stress must be in [0, 10000]"),
    (lambda: ngflow.AnnularShear(radius=50, wall_speed=1, material="sand"), "material must be"),
    (lambda: ngflow.PlanarShear(height=0, weight=0.1, wall_speed=1), "height must be in [1, 100000]"),
    (lambda: ngflow.PlanarShear(height=1e300, weight=0.1, wall_speed=1), "height must be in [1, 100000]"),
    (lambda: ngflow.PlanarShear(height=40, weight=-0.1, wall_speed=1), "weight must be in [0, 1]"),
    (lambda: ngflow.PlanarShear(height=40, weight=float("inf"), wall_speed=1), "weight must be a finite"),
    (lambda: ngflow.VerticalChute(width=0, weight=0.02), "width must be in [1, 100000]"),
    (lambda: ngflow.VerticalChute(width=1e300, weight=0.02), "width must be in [1, 100000]"),
    (lambda: ngflow.VerticalChute(width=40, weight=0.0), "weight must be in (0, 1]"),
    (lambda: ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=1), wall_spacing=1e-300),
     "wall_spacing must be in [0.0001, 10]"),
    (lambda: ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=1), points=10 ** 6),
     "points must be an integer in [5, 100000]"),
    (lambda: ngflow.AnnularShear(radius=50, wall_speed=1, inner_wall="rough"), "boundary condition kind"),
    (lambda: ngflow.AnnularShear(radius=50, wall_speed=1, inner_wall=-1.0), "boundary fluidity value"),
    (lambda: ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=1), points=3), "points must be an integer in"),
    (lambda: ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=1), rtol=0), "rtol must be in"),
    (lambda: ngflow.solve("annular"), "case must be a FlowCase"),
    (lambda: ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=1), method="fem"), "method must be one of"),
    (lambda: ngflow.StressField(a=0, b=1, mu=0.3, geometry_metric="polar"), "polar interval needs a > 0"),
    (lambda: ngflow.StressField(a=0, b=1, mu=lambda x: x - 1), "mu must be finite and >= 0"),
])
def test_bad_input_is_refused_with_a_named_range(make, words):
    with pytest.raises(ValueError, match=re.escape(words)):
        make()


def test_fluidity_boundary_conditions_are_honoured():
    zf = ngflow.solve(ngflow.PlanarShear(height=40, weight=0.04, wall_speed=2.5, bottom_wall="zero_flux"))
    g = zf.fluidity
    slope_end = (g[-1] - g[-2]) / (zf.x[-1] - zf.x[-2])
    slope_mid = np.max(np.abs(np.diff(g) / np.diff(zf.x)))
    assert abs(slope_end) < 1e-3 * slope_mid
    fixed = ngflow.solve(ngflow.PlanarShear(height=40, weight=0.04, wall_speed=2.5, top_wall=0.2))
    assert fixed.fluidity[0] == pytest.approx(0.2, rel=1e-14)


def test_drive_speed_derivative_matches_finite_difference():
    """dV/dS from the sensitivity equation equals a centred difference of the discrete V(S)."""
    from ngflow.solvers import steady

    case = ngflow.AnnularShear(radius=50, wall_speed=1.0)
    op = steady._cached_operator(50.0, 100.0, 400, (0.05, 0.05), True, (True, True))
    ev = steady._Evaluator(case, op)
    s, h = 0.45, 1e-6
    _, v, dv = ev.solve(s, derivative=True)
    fd = (ev.solve(s + h, derivative=False)[1] - ev.solve(s - h, derivative=False)[1]) / (2 * h)
    assert dv == pytest.approx(fd, rel=1e-7)


@pytest.mark.parametrize("points", [400, 2000])
def test_warm_start_does_not_change_the_discrete_problem(points):
    """Fits difference results: a warm start may save iterations, never move the mesh or the answer."""
    case = ngflow.AnnularShear(radius=50, wall_speed=2.5)
    cold = ngflow.solve(case, points=points)
    warm = ngflow.solve(case, points=points, initial_stress=1.001 * cold.scalars["wall_shear_stress"])
    np.testing.assert_array_equal(warm.x, cold.x)
    # the same discrete problem: answers agree to the drive tolerance (1e-10 in V)
    assert warm.scalars["wall_shear_stress"] == pytest.approx(cold.scalars["wall_shear_stress"], rel=1e-10)


def test_creep_tail_keeps_relative_precision():
    """Far from the moving wall v is many decades below V: summed from the fixed wall it stays positive
    wherever material shears, and agrees with an independent quadrature of gamma_dot / r there."""
    res = ngflow.solve(ngflow.AnnularShear(radius=200, wall_speed=2.5))
    inner = res.x < 399.0
    assert np.all(res.velocity[inner] > 0.0)
    assert res.velocity[inner].min() < 1e-30 * res.velocity[0]   # the tail spans tens of decades
    # v(r) = r int_r^{2R} gamma_dot/s ds: compare on the outer part with scipy's cumulative Simpson
    from scipy.integrate import cumulative_simpson

    f = (res.shear_rate / res.x)[::-1]
    tail = cumulative_simpson(f, x=-res.x[::-1], initial=0.0)[::-1]   # int_r^{2R}, summed from 2R
    sel = (res.x > 300) & (res.x < 399.0)
    np.testing.assert_allclose(res.velocity[sel], (res.x * tail)[sel], rtol=1e-4)
