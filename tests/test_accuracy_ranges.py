"""Accuracy over the documented ranges, against an independent discretisation (issue 7).

The reference below shares nothing with ngflow's solver: second-order conservative finite differences
(control volumes, half cells at the walls) on a tanh-graded mesh with a node on each yield point, a banded
LU solve (scipy), brentq on log V for a wall-speed drive, the trapezoid rule for the velocity, and the
material law written out here. Two solves (the same map, half the step) are Richardson-extrapolated: the
result is good to ~1e-11 in S (observed: 1e-12 - 5e-11 against 4th-order solves at N = 64000), far below
the 1e-8 asked of ngflow's default mesh.

Ranges checked (the README's guarantee): cell size 2 d - 1e5 d, wall speed 1e-10 - 1e3, planar weights
0 - 1, chute wall friction (1 + 1e-10) mu_s to 1e3 mu_s (weight <= 1), prescribed stress fields. In them
every ``success = True`` result has sorted nodes, finite fields, g >= 0, a monotone speed, and scalars
within 1e-8 of the reference (the excess S - S_y within 2e-7 of it, or 64 ulp of S where S - S_y is
itself at rounding).
"""

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline
from scipy.linalg import solve_banded
from scipy.optimize import brentq

import ngflow

# kk2012 disks, 2D, m = 1 (written out here, not read from ngflow)
MU_S, B, A_NL, ALPHA = 0.26, 1.05, 0.31, 0.6


@dataclass
class Geometry:  # noqa: D101 - documented below
    """A flow for the reference: interval, metric, stress field, wall conditions, kinematics.

    ``excess(x, eps)`` is mu - mu_s at drive level ``eps = S/S_y - 1``, without cancellation; ``mu(x, eps)``.
    """
    a: float
    b: float
    polar: bool
    mu: callable
    excess: callable
    pressure: callable
    bc: tuple          # each "local", "symmetry" or a number
    fixed: str         # "a" or "b": the wall at rest
    drive: str         # "a" or "b": where the drive speed is read
    wall: str          # where the wall stress is read
    cluster: tuple     # (bool, bool): refine the mesh at a / b
    yields: callable   # eps -> positions where mu = mu_s


def annular(radius):
    r0 = radius
    return Geometry(r0, 2 * r0, True,
                    mu=lambda x, e: MU_S * (1 + e) * (r0 / x) ** 2,
                    excess=lambda x, e: MU_S * ((r0 - x) * (r0 + x) / x ** 2 + e * (r0 / x) ** 2),
                    pressure=lambda x: np.ones_like(x), bc=("local", "local"), fixed="b", drive="a", wall="a",
                    cluster=(True, True), yields=lambda e: [r0 * math.sqrt(1 + e)])


def planar(height, weight):
    return Geometry(0.0, height, False,
                    mu=lambda y, e: MU_S * (1 + e) / (1 + weight * y),
                    excess=lambda y, e: MU_S * (e - weight * y) / (1 + weight * y),
                    pressure=lambda y: 1 + weight * y, bc=("local", "local"), fixed="b", drive="a", wall="a",
                    cluster=(True, True), yields=lambda e: [e / weight] if weight > 0 else [])


def chute(width, weight):
    half = width / 2
    mu_wall = weight * half
    return Geometry(0.0, half, False,
                    mu=lambda x, e: weight * x * (1 + e),
                    excess=lambda x, e: weight * x * (1 + e) - MU_S,
                    pressure=lambda x: np.ones_like(x), bc=("symmetry", "local"), fixed="b", drive="a", wall="b",
                    cluster=(False, True), yields=lambda e: [MU_S / (weight * (1 + e))])


def _piece(lo, hi, cells, end_lo, end_hi, delta=0.3):
    """cells + 1 tanh-graded nodes on [lo, hi], refined next to the ends flagged."""
    s = np.linspace(0.0, 1.0, cells + 1)
    L = hi - lo
    if not (end_lo or end_hi):
        m = s
    elif end_lo and end_hi:
        beta = math.log1p(L / delta)    # -> 0 (uniform) continuously for short pieces
        m = 0.5 * (1 + np.tanh(beta * (s - 0.5)) / math.tanh(beta / 2))
    elif end_hi:
        beta = 0.5 * math.log1p(2 * L / delta)
        m = np.tanh(beta * s) / math.tanh(beta)
    else:
        beta = 0.5 * math.log1p(2 * L / delta)
        m = 1 - np.tanh(beta * (1 - s)) / math.tanh(beta)
    x = lo + L * m
    x[0], x[-1] = lo, hi
    return x


def ref_mesh(geo, cells, eps):
    """Graded nodes with a node on each yield point (where k = 1/xi^2 is not smooth), refined there and at
    the clustered walls; the pieces share the cells equally, so halving the step keeps the map."""
    pts = [y for y in geo.yields(eps) if geo.a + 1e-3 < y < geo.b - 1e-3]
    edges = [geo.a] + sorted(pts) + [geo.b]
    pieces = len(edges) - 1
    per = cells // pieces
    parts = []
    for j in range(pieces):
        parts.append(_piece(edges[j], edges[j + 1], per if j < pieces - 1 else cells - per * (pieces - 1),
                            geo.cluster[0] if j == 0 else True, geo.cluster[1] if j == pieces - 1 else True))
    return np.concatenate([parts[0]] + [p[1:] for p in parts[1:]])


def law(mu, excess, p):
    c = np.where(excess < 0, 2.0, 1.0)
    k = (np.abs(excess) / c) ** (2 * ALPHA) / A_NL ** 2
    gloc = np.maximum(excess, 0.0) * np.sqrt(p) / (B * np.where(excess > 0, mu, 1.0))
    return k, gloc


def fd_fluidity(geo, x, eps):
    """Second-order conservative differences for (1/J)(J g')' = k (g - g_loc)."""
    n = x.size
    mu, ex, p = geo.mu(x, eps), geo.excess(x, eps), geo.pressure(x)
    k, gloc = law(mu, ex, p)
    h = np.diff(x)
    jf = 0.5 * (x[1:] + x[:-1]) if geo.polar else np.ones(n - 1)       # J at the faces
    flux = jf / h
    # control volumes: int J over [x_{i-1/2}, x_{i+1/2}] (half cells at the ends)
    xf = np.concatenate([[x[0]], 0.5 * (x[1:] + x[:-1]), [x[-1]]])
    vol = 0.5 * (xf[1:] ** 2 - xf[:-1] ** 2) if geo.polar else np.diff(xf)
    ab = np.zeros((3, n))
    rhs = -k * gloc * vol
    diag = -k * vol
    diag[:-1] -= flux
    diag[1:] -= flux
    ab[0, 1:] = flux        # upper
    ab[2, :-1] = flux       # lower
    ab[1] = diag
    for i, bc in ((0, geo.bc[0]), (n - 1, geo.bc[1])):
        if bc == "symmetry" or bc == "zero_flux":
            continue    # the half cell with no flux through the wall
        value = gloc[i] if bc == "local" else float(bc)
        ab[1, i] = 1.0
        if i == 0:
            ab[0, 1] = 0.0
        else:
            ab[2, n - 2] = 0.0
        rhs[i] = value
    g = solve_banded((1, 1), ab, rhs)
    return g, mu, p


def fd_velocity(geo, x, g, mu):
    """v = factor(x) int_x^{x_fixed} weight mu g (trapezoid), summed from the fixed wall."""
    f = mu * g / x if geo.polar else mu * g
    cells = 0.5 * np.diff(x) * (f[1:] + f[:-1])
    if geo.fixed == "b":
        cum = np.concatenate([np.cumsum(cells[::-1])[::-1], [0.0]])
    else:
        cum = np.concatenate([[0.0], np.cumsum(cells)])
    return (x if geo.polar else 1.0) * cum


def fd_solve(geo, cells, eps=None, speed=None):
    """Solve at drive level eps (= S/S_y - 1), or find eps matching the drive speed (brentq on log V)."""
    idrive = 0 if geo.drive == "a" else -1
    iwall = 0 if geo.wall == "a" else -1

    def at(e):
        x = ref_mesh(geo, cells, e)
        g, mu, p = fd_fluidity(geo, x, e)
        v = fd_velocity(geo, x, g, mu)
        return x, g, mu, p, v

    if speed is not None:
        target = math.log(speed)

        def f(t):
            v = at(math.exp(t))[4][idrive]
            return (math.log(v) if v > 0 else -1e3) - target
        lo, hi = -60.0, 2.0
        while f(hi) < 0:
            hi += 2.0
        t = brentq(f, lo, hi, xtol=1e-14, rtol=1e-15)
        eps = math.exp(t)
    x, g, mu, p, v = at(eps)
    return dict(x=x, g=g, v=v, eps=eps, mu_wall=mu[iwall], stress=mu[iwall] * p[iwall], speed=v[idrive])


def richardson(geo, cells, **kw):
    """Two second-order solves (cells and 2 cells: the same map, half the step) extrapolated."""
    c, f = fd_solve(geo, cells, **kw), fd_solve(geo, 2 * cells, **kw)
    out = {k: (4 * f[k] - c[k]) / 3 for k in ("eps", "mu_wall", "stress", "speed")}
    out["fine"], out["coarse"] = f, c
    return out


def ref_stress_field(a, b, mu_func, polar=False):
    """A prescribed field mu(x) (eps unused: the field is given) with local walls, fixed at b."""
    def yields(_e):
        xs = np.linspace(a, b, 2049)
        f = mu_func(xs) - MU_S
        return [brentq(lambda z: mu_func(np.array([z]))[0] - MU_S, xs[i], xs[i + 1])
                for i in np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)[0]]
    return Geometry(a, b, polar, mu=lambda x, e: mu_func(x), excess=lambda x, e: mu_func(x) - MU_S,
                    pressure=lambda x: np.ones_like(x), bc=("local", "local"), fixed="b", drive="a", wall="a",
                    cluster=(True, True), yields=yields)


# ---------------------------------------------------------------------------------------------------------
# the checks every successful result must pass

def check_properties(res, polar=False, mirrored=False):
    """Sorted finite nodes, finite fields, g >= 0, speed monotone from the driven end to the fixed wall."""
    x = res.x
    assert np.all(np.isfinite(x)) and np.all(np.diff(x) > 0), "nodes not sorted"
    for name in ("velocity", "mu", "pressure", "fluidity", "local_fluidity", "shear_rate"):
        assert np.all(np.isfinite(getattr(res, name))), name
    assert np.all(res.fluidity >= 0.0)
    half = x >= x[len(x) // 2] if mirrored else np.ones(x.size, bool)
    w = res.velocity[half] / (x[half] if polar else 1.0)
    assert np.all(np.diff(w) <= 0.0) and w[-1] == 0.0 and np.all(w >= 0.0)


def ulp(value):
    return float(np.spacing(abs(value)))


def assert_stress_agrees(res, ref, s_y, rel=1e-8, excess_rel=2e-7):
    s, s_ref = res.scalars["wall_shear_stress"], ref["stress"]
    assert abs(s / s_ref - 1.0) <= rel, (s, s_ref)
    # the excess over yield keeps its meaning in the slow regime: to 2e-7, or rounding of S itself
    assert abs(s - s_ref) <= excess_rel * (s_ref - s_y) + 64 * ulp(s_ref), (s - s_y, s_ref - s_y)


SIZES = [2.0, 30.0, 1e3, 1e5]
SPEEDS = [1e-10, 1e-4, 1.0, 1e3]


@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("size", SIZES)
def test_annular_wall_speed_drive_over_the_ranges(size, speed):
    res = ngflow.solve(ngflow.AnnularShear(radius=size, wall_speed=speed))
    assert res.success, res.message
    check_properties(res, polar=True)
    ref = richardson(annular(size), 2000, speed=speed)
    assert_stress_agrees(res, ref, MU_S)
    assert res.velocity[0] == pytest.approx(speed, rel=1e-9)


@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("weight", [0.0, 0.04, 1.0])
def test_planar_wall_speed_drive_over_the_ranges(size, speed, weight):
    res = ngflow.solve(ngflow.PlanarShear(height=size, weight=weight, wall_speed=speed))
    assert res.success, res.message
    check_properties(res)
    ref = richardson(planar(size, weight), 2000, speed=speed)
    assert_stress_agrees(res, ref, MU_S)


@pytest.mark.parametrize("excess", [1e-10, 1e-3, 1.0, 1e3])
@pytest.mark.parametrize("size", SIZES)
def test_chute_over_the_ranges(size, excess):
    """Wall friction w W/2 = mu_s (1 + excess); weights above 10 are refused by name."""
    weight = 2 * MU_S * (1 + excess) / size
    if weight > 1:
        with pytest.raises(ValueError, match=re.escape("weight must be in (0, 1]")):
            ngflow.VerticalChute(width=size, weight=weight)
        return
    res = ngflow.solve(ngflow.VerticalChute(width=size, weight=weight))
    assert res.success, res.message
    check_properties(res, mirrored=True)
    ref = richardson(chute(size, weight), 2000, eps=0.0)
    assert res.scalars["center_velocity"] == pytest.approx(ref["speed"], rel=1e-8)


@pytest.mark.parametrize("size, stress", [(2.0, 0.3), (30.0, 0.2600001), (1e3, 0.5), (1e5, 40.0)])
def test_wall_stress_drive_gives_the_reference_speed_and_profile(size, stress):
    res = ngflow.solve(ngflow.AnnularShear(radius=size, wall_stress=stress))
    assert res.success, res.message
    check_properties(res, polar=True)
    geo = annular(size)
    ref = richardson(geo, 2000, eps=stress / MU_S - 1)
    assert res.velocity[0] == pytest.approx(ref["speed"], rel=1e-8)
    # the whole profile: the fine reference (4th-order-accurate cubic interpolation), to 1e-6 of V
    fine = ref["fine"]
    v_ref = CubicSpline(fine["x"], fine["v"])(res.x)
    assert np.max(np.abs(res.velocity - v_ref)) <= 1e-6 * ref["speed"]


def test_the_reported_long_domain_cases_are_right():
    """The issue's reproductions: velocity[0] was -0.704 (R = 1000), -20.9 (H = 1000, V = 10), R = 2000 raised
    ZeroDivisionError; the wall stress was off by 2.4e-2 (H = 1000, V = 1) and the speed by 0.55 (R = 2000)."""
    for case, geo, speed in [(ngflow.AnnularShear(radius=1000, wall_speed=1), annular(1000.0), 1.0),
                             (ngflow.PlanarShear(height=1000, weight=0.04, wall_speed=10), planar(1000.0, 0.04), 10.0),
                             (ngflow.PlanarShear(height=1000, weight=0.04, wall_speed=1), planar(1000.0, 0.04), 1.0),
                             (ngflow.AnnularShear(radius=2000, wall_speed=100), annular(2000.0), 100.0),
                             (ngflow.AnnularShear(radius=2000, wall_speed=1), annular(2000.0), 1.0)]:
        res = ngflow.solve(case)
        assert res.success, res.message
        check_properties(res, polar=case.metric == "polar")
        assert res.velocity[0] == pytest.approx(speed, rel=1e-9)
        assert_stress_agrees(res, richardson(geo, 2000, speed=speed), MU_S)


def test_stress_field_prescribed_against_the_reference():
    mu = lambda x: 0.45 - 0.3 * (np.asarray(x, float) - 3.0) / 40.0   # noqa: E731 - crosses mu_s at x = 17
    res = ngflow.solve(ngflow.StressField(a=3.0, b=43.0, mu=mu, geometry_metric="polar"))
    assert res.success, res.message
    check_properties(res, polar=True)
    ref = richardson(ref_stress_field(3.0, 43.0, mu, polar=True), 2000, eps=0.0)
    assert res.velocity[0] == pytest.approx(ref["speed"], rel=1e-8)


def test_the_reference_is_second_order_and_extrapolates_to_1e10():
    """The reference's own check: halving the step quarters its error (the property Richardson needs)."""
    geo = annular(50.0)
    errs = []
    best = richardson(geo, 8000, speed=1.0)["eps"]
    for cells in (500, 1000, 2000):
        errs.append(abs(fd_solve(geo, cells, speed=1.0)["eps"] - best))
    assert 3.6 < errs[0] / errs[1] < 4.4 and 3.6 < errs[1] / errs[2] < 4.4
    assert abs(richardson(geo, 1000, speed=1.0)["eps"] / best - 1) < 1e-9


# ---------------------------------------------------------------------------------------------------------
# property-based: every success over the documented ranges is right

@st.composite
def documented_cases(draw):
    kind = draw(st.sampled_from(["annular", "planar", "planar-gravity", "chute", "stress-field"]))
    size = 10 ** draw(st.floats(math.log10(2.0), 5.0))
    speed = 10 ** draw(st.floats(-10.0, 3.0))
    if kind == "annular":
        return ngflow.AnnularShear(radius=size, wall_speed=speed), annular(size), dict(speed=speed)
    if kind == "planar":
        return ngflow.PlanarShear(height=size, wall_speed=speed), planar(size, 0.0), dict(speed=speed)
    if kind == "planar-gravity":
        weight = 10 ** draw(st.floats(-3.0, 0.0))
        return (ngflow.PlanarShear(height=size, weight=weight, wall_speed=speed), planar(size, weight),
                dict(speed=speed))
    if kind == "chute":
        weight = min(1.0, 2 * MU_S * (1 + 10 ** draw(st.floats(-10.0, 3.0))) / size)
        return ngflow.VerticalChute(width=size, weight=weight), chute(size, weight), dict(eps=0.0)
    size = min(size, 2e3)
    top = MU_S * (1 + 10 ** draw(st.floats(-6.0, 1.0)))
    slope = draw(st.floats(0.1, 0.9))
    mu = _Linear(top, slope, size)
    return (ngflow.StressField(a=1.0, b=1.0 + size, mu=mu), ref_stress_field(1.0, 1.0 + size, mu), dict(eps=0.0))


class _Linear:
    """mu falling linearly from ``top`` at a = 1 to ``top (1 - slope)`` at b (picklable, for hypothesis)."""

    def __init__(self, top, slope, size):
        self.top, self.slope, self.size = top, slope, size

    def __call__(self, x):
        return self.top * (1.0 - self.slope * (np.asarray(x, float) - 1.0) / self.size)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(documented_cases())
def test_every_success_in_the_documented_ranges_is_right(drawn):
    case, geo, drive = drawn
    res = ngflow.solve(case)
    if not res.success:
        # allowed, never silent: a reason from the table, and no numbers to misuse
        assert res.status in (2, 3, 4, 7) and res.message.startswith(ngflow.errors.MESSAGES[res.status])
        assert np.all(np.isnan(res.velocity))
        return
    check_properties(res, polar=case.metric == "polar", mirrored=case.mirrored)
    ref = richardson(geo, 2000, **drive)
    if "speed" in drive:
        assert_stress_agrees(res, ref, case.yield_stress())
    elif case.mirrored:
        assert res.scalars["center_velocity"] == pytest.approx(ref["speed"], rel=1e-8)
    else:
        assert res.velocity[0] == pytest.approx(ref["speed"], rel=1e-8)
