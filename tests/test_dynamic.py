"""The dynamic form of the fluidity law and the steady solver of either form (issue 10).

Laws: analytic derivatives against finite differences, the closed-form homogeneous solutions against their
ODE, evaluation on arithmetic-only coefficient objects. Solver: manufactured solutions of the nonlinear steady
equation (fourth order, Cartesian and polar), agreement with the steady kk2012 solver where the equations are
the same, and where the two model forms coincide and differ.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ngflow
from ngflow import rheology as rh
from ngflow.cases import StressField
from ngflow.errors import MESSAGES
from ngflow.rheology import _ops
from ngflow.solvers.dynamic import solve_dynamic
from ngflow.solvers.steady import solve_steady

BEADS = ngflow.MATERIALS["glass-beads-dynamic"]
DISKS = ngflow.MATERIALS["kk2012-disks"]
#: the disks with the dynamic form's cooperativity length (alpha = 1/2, no factor below yield)
DISKS_HALF = dataclasses.replace(DISKS, alpha=0.5, xi_form="hk2013", name="")
DISKS_DYNAMIC = dataclasses.replace(DISKS_HALF, model="dynamic")


# --- the material ---------------------------------------------------------------------------------------

def test_new_fields_default_to_the_steady_law_and_stay_out_of_old_records():
    assert (DISKS.t0, DISKS.model) == (1.0, "kk2012")
    assert "t0" not in DISKS.to_dict() and "model" not in DISKS.to_dict()
    assert BEADS.model == "dynamic" and BEADS.to_dict()["model"] == "dynamic"
    for mat in (DISKS, BEADS, dataclasses.replace(BEADS, t0=0.25)):
        assert rh.Material(**mat.to_dict()) == mat


@pytest.mark.parametrize("field, value, words", [
    ("t0", 0.0, "t0 must be > 0"), ("t0", -1.0, "t0 must be > 0"), ("t0", float("nan"), "t0 must be a finite"),
    ("model", "hk2014", "model must be one of 'kk2012', 'dynamic'"),
])
def test_bad_dynamic_parameters_name_the_parameter(field, value, words):
    with pytest.raises(ValueError, match=words):
        dataclasses.replace(DISKS, **{field: value})


# --- the laws ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("mat", [BEADS, DISKS, DISKS_DYNAMIC, dataclasses.replace(DISKS, t0=0.3)])
def test_fluidity_terms_derivatives_match_finite_differences(mat):
    """d r/d g and d r/d mu (signed mu, both signs; away from mu = mu_s where 1/xi^2 has a kink)."""
    g = np.array([0.0, 1e-3, 0.05, 0.2, 0.4, 0.1])
    mu = np.array([0.5, -0.45, 0.31, 0.2, -0.6, 0.9])
    p = np.array([1.0, 0.3, 2.0, 0.7, 1.5, 0.05])
    t = rh.fluidity_terms(g, mu, p, mat)
    h = 1e-6
    up, dn = rh.fluidity_terms(g + h, mu, p, mat), rh.fluidity_terms(g - h, mu, p, mat)
    np.testing.assert_allclose(t.dsource_dg, (up.source - dn.source) / (2 * h), rtol=1e-7, atol=1e-9)
    up, dn = rh.fluidity_terms(g, mu + h, p, mat), rh.fluidity_terms(g, mu - h, p, mat)
    np.testing.assert_allclose(t.dsource_dmu, (up.source - dn.source) / (2 * h), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(t.dmass_dmu, (up.mass - dn.mass) / (2 * h), rtol=1e-6, atol=1e-9)


def test_the_dynamic_terms_are_the_published_equation():
    """lap g = m dg/dt + r  <=>  t0 dg/dt = A^2 d^2 lap g - (mu_s - mu) g - b sqrt(rho_s d^2/P) mu g^2."""
    mat = dataclasses.replace(BEADS, d=2.0, density=3.0, t0=0.7)
    g, mu, p, lap = 0.13, 0.47, 2.5, -0.021
    t = rh.fluidity_terms(g, mu, p, mat)
    dgdt = (lap - t.source) / t.mass
    expected = ((mat.A * mat.d) ** 2 * lap - (mat.mu_s - mu) * g
                - mat.b * np.sqrt(mat.density * mat.d ** 2 / p) * mu * g * g) / mat.t0
    assert dgdt == pytest.approx(expected, rel=1e-14)
    assert rh.dynamic_fluidity_rate(g, lap, mu, p, mat) == pytest.approx(expected, rel=1e-14)
    # 2D disks: sqrt(m/P) in place of d sqrt(rho_s/P)
    disks = dataclasses.replace(DISKS_DYNAMIC, mass=2.0)
    assert rh.g_squared_coefficient(mu, p, disks) == pytest.approx(disks.b * mu * np.sqrt(2.0 / p), rel=1e-14)


def test_homogeneous_steady_state_of_both_forms_is_g_loc():
    mu, p = np.array([0.3, 0.45, 0.8]), np.array([1.0, 0.2, 3.0])
    for mat in (BEADS, dataclasses.replace(BEADS, model="kk2012")):
        gl = rh.local_fluidity(mu, p, mat)
        np.testing.assert_allclose(rh.fluidity_terms(gl, mu, p, mat).source, 0.0, atol=1e-15)


@pytest.mark.parametrize("mat", [BEADS, dataclasses.replace(BEADS, model="kk2012", t0=0.4)])
@pytest.mark.parametrize("mu", [0.55, 0.3, BEADS.mu_s])
def test_homogeneous_solution_satisfies_its_ode(mat, mu):
    """m dg/dt + r(g) = 0 (lap g = 0) along homogeneous_fluidity, by centred differences in time."""
    t = np.linspace(0.1, 30.0, 50)
    g0, p, h = 1e-3, 0.8, 1e-5
    g = rh.homogeneous_fluidity(t, g0, mu, p, mat)
    dgdt = (rh.homogeneous_fluidity(t + h, g0, mu, p, mat) - rh.homogeneous_fluidity(t - h, g0, mu, p, mat)) / (2 * h)
    terms = rh.fluidity_terms(g, mu, p, mat)
    scale = np.max(np.abs(terms.mass * dgdt)) + 1e-300
    np.testing.assert_allclose(terms.mass * dgdt + terms.source, 0.0, atol=1e-7 * scale)
    assert rh.homogeneous_fluidity(0.0, g0, mu, p, mat) == pytest.approx(g0, rel=1e-15)


def test_homogeneous_start_up_is_the_logistic_and_sub_yield_decay_is_exponential():
    mu, p, g0 = 0.5, 1.0, 1e-4
    t = np.array([0.0, 5.0, 40.0, 400.0])
    gl = rh.local_fluidity(mu, p, BEADS)
    logistic = gl / (1.0 + (gl / g0 - 1.0) * np.exp(-(mu - BEADS.mu_s) * t / BEADS.t0))
    np.testing.assert_allclose(rh.homogeneous_fluidity(t, g0, mu, p, BEADS), logistic, rtol=1e-13)
    tiny = rh.homogeneous_fluidity(t, 1e-12, 0.3, p, BEADS)
    np.testing.assert_allclose(tiny, 1e-12 * np.exp(-(BEADS.mu_s - 0.3) * t), rtol=1e-9)


def test_linear_growth_rates():
    k = np.array([0.0, 0.5, 2.0])
    np.testing.assert_allclose(rh.linear_growth_rate(0.5, k, BEADS), (0.5 - BEADS.mu_s) - BEADS.A ** 2 * k ** 2)
    kk = dataclasses.replace(BEADS, model="kk2012", t0=2.0)
    xi2 = rh.cooperativity_length(0.5, kk) ** 2
    np.testing.assert_allclose(rh.linear_growth_rate(0.5, k, kk), -(1.0 + xi2 * k ** 2) / 2.0)


def test_dynamic_laws_use_only_the_registered_operations(monkeypatch):
    from test_rheology_ops import COEF_OPS, Coef

    monkeypatch.setattr(_ops, "_REGISTRY", [(lambda x: isinstance(x, Coef), COEF_OPS)])
    g = np.array([0.0, 0.02, 0.3])
    mu = np.array([0.5, -0.2, BEADS.mu_s])
    p = np.array([1.0, 0.4, 2.0])
    for mat in (BEADS, DISKS):
        ref = rh.fluidity_terms(g, mu, p, mat)
        got = rh.fluidity_terms(Coef(g), Coef(mu), Coef(p), mat)
        for r, c in zip(ref, got):
            assert isinstance(c, Coef)
            np.testing.assert_array_equal(c.v, r)
    got = rh.dynamic_fluidity_rate(Coef(g), Coef(-g), Coef(mu), Coef(p), BEADS)
    np.testing.assert_array_equal(got.v, rh.dynamic_fluidity_rate(g, -g, mu, p, BEADS))


# --- the steady solver of either form ------------------------------------------------------------------------

def _manufactured(polar: bool):
    """g* = 0.05 + 0.02 cos(pi s), s = (x - a)/(b - a); mu(x) chosen so that g* solves the dynamic steady
    equation A^2 lap g* = (mu_s - mu) g* + b t_i mu g*^2 at P = 1: mu = (mu_s g* - A^2 lap g*)/(g*(1 - b g*))."""
    a, b = (5.0, 15.0) if polar else (0.0, 10.0)
    k = np.pi / (b - a)

    def gstar(x):
        return 0.05 + 0.02 * np.cos(k * (x - a))

    def mu(x):
        g = gstar(x)
        lap = -0.02 * k * k * np.cos(k * (x - a)) + (-0.02 * k * np.sin(k * (x - a)) / x if polar else 0.0)
        return (BEADS.mu_s * g - BEADS.A ** 2 * lap) / (g * (1.0 - BEADS.b * g))

    case = StressField(a=a, b=b, mu=mu, geometry_metric="polar" if polar else "cartesian", bc_a="zero_flux",
                       bc_b=0.03 if polar else "zero_flux", material=BEADS)
    return case, gstar


@pytest.mark.parametrize("polar", [False, True])
def test_manufactured_nonlinear_solution_converges_at_fourth_order(polar):
    case, gstar = _manufactured(polar)
    errors = []
    for n in (25, 50, 100, 200):
        res = solve_dynamic(case, points=n)
        assert res.success and res.status == 22, res.message
        errors.append(np.max(np.abs(res.fluidity - gstar(res.x))))
    order = -np.polyfit(np.log([25, 50, 100, 200]), np.log(errors), 1)[0]
    assert 3.8 < order < 4.3, (order, errors)
    assert errors[-1] < 5e-11


@pytest.mark.parametrize("case", [ngflow.AnnularShear(radius=50, wall_speed=2.5),
                                  ngflow.AnnularShear(radius=25, wall_speed=0.025),
                                  ngflow.PlanarShear(height=40, weight=0.04, wall_speed=2.5),
                                  ngflow.VerticalChute(width=40, weight=0.02)], ids=lambda c: c.name)
def test_kk2012_material_gives_the_steady_solver_answer(case):
    """Same rows, same mesh: the Newton solver reproduces solve_steady (eq. 5) to its tolerance."""
    ref = solve_steady(case)
    x = ref.x[ref.x >= 0.0] if case.mirrored else ref.x
    res = solve_dynamic(case, mesh=x)
    assert res.success, res.message
    assert res.scalars["mu_wall"] == pytest.approx(ref.scalars["mu_wall"], rel=1e-10)
    np.testing.assert_allclose(res.velocity, ref.velocity, rtol=1e-8, atol=1e-12 * np.max(ref.velocity))


def test_both_forms_coincide_for_homogeneous_flow():
    """Uniform mu and P between rough walls (g = g_loc at both): g = g_loc everywhere in both forms."""
    for mat in (DISKS_HALF, DISKS_DYNAMIC):
        res = solve_dynamic(ngflow.PlanarShear(height=20, wall_stress=0.45, material=mat), points=200)
        gl = rh.local_fluidity(0.45, 1.0, mat)
        np.testing.assert_allclose(res.fluidity, gl, rtol=1e-12)


def test_both_forms_agree_to_first_order_and_differ_at_second():
    """Annular shear, same xi (alpha = 1/2, no sub-yield factor): the forms' wall frictions differ by
    O((g - g_loc)^2). In slow flow (g small everywhere, the rate-independent regime) they agree to ~1e-8;
    in fast flow, where the fluidity near the wall departs from g_loc by ~10 %, by ~1e-3."""
    diffs = {}
    for speed in (2.5, 2.5e-5):
        kk = solve_dynamic(ngflow.AnnularShear(radius=50, wall_speed=speed, material=DISKS_HALF), points=800)
        dy = solve_dynamic(ngflow.AnnularShear(radius=50, wall_speed=speed, material=DISKS_DYNAMIC), points=800)
        assert kk.success and dy.success
        diffs[speed] = abs(dy.scalars["mu_wall"] / kk.scalars["mu_wall"] - 1.0)
    assert 1e-4 < diffs[2.5] < 1e-2
    assert diffs[2.5e-5] < 1e-7


def test_zero_flux_walls_make_the_dynamic_form_size_dependent_and_kk2012_not():
    """Planar shear at uniform mu > mu_s, g = 0 at both walls: the dynamic form rests below
    H_c = pi A / sqrt(mu - mu_s) (status 20, an exact answer) and flows above it; kk2012 flows at any H."""
    mu = 0.40
    h_c = np.pi * DISKS.A / np.sqrt(mu - DISKS.mu_s)
    for height, flows in ((0.9 * h_c, False), (1.2 * h_c, True)):
        dy = solve_dynamic(ngflow.PlanarShear(height=height, wall_stress=mu, material=DISKS_DYNAMIC,
                                              top_wall=0.0, bottom_wall=0.0), points=200)
        kk = solve_dynamic(ngflow.PlanarShear(height=height, wall_stress=mu, material=DISKS_HALF,
                                              top_wall=0.0, bottom_wall=0.0), points=200)
        assert dy.success and kk.success
        assert (dy.status == 20) == (not flows) and (np.max(dy.fluidity) > 0) == flows
        assert dy.message == MESSAGES[20] or flows
        assert np.max(kk.fluidity) > 1e-3


def test_speed_drive_with_a_threshold_is_matched_on_the_flowing_branch():
    """g = 0 walls: V(S) = 0 up to the threshold stress; a wall speed is still met (flowing branch)."""
    case = ngflow.PlanarShear(height=10, wall_speed=0.05, material=DISKS_DYNAMIC, top_wall=0.0, bottom_wall=0.0)
    res = solve_dynamic(case, points=200)
    assert res.success and res.status == 0, res.message
    mu_c = DISKS.mu_s + DISKS.A ** 2 * (np.pi / 10) ** 2
    assert res.scalars["mu_wall"] > mu_c
    assert res.scalars["drive_velocity"] == pytest.approx(0.05, rel=1e-9)


def test_continuation_from_a_neighbouring_solution_takes_fewer_iterations():
    base = ngflow.PlanarShear(height=10, wall_stress=0.42, material=DISKS_DYNAMIC, top_wall=0.0, bottom_wall=0.0)
    first = solve_dynamic(base, points=300)
    nxt = dataclasses.replace(base, wall_stress=0.425)
    cold = solve_dynamic(nxt, points=300)
    warm = solve_dynamic(nxt, points=300, initial=first)
    assert warm.success and cold.success
    assert warm.niter < cold.niter
    np.testing.assert_allclose(warm.fluidity, cold.fluidity, rtol=1e-9, atol=1e-13)


def test_bad_options_are_refused_by_name():
    case = ngflow.AnnularShear(radius=20, wall_speed=1.0, material=DISKS_DYNAMIC)
    with pytest.raises(ValueError, match="rtol must be in"):
        solve_dynamic(case, rtol=0.5)
    with pytest.raises(ValueError, match=r"points must be an integer in \[5, 200000\]"):
        solve_dynamic(case, points=3)
    with pytest.raises(ValueError, match="mesh must span"):
        solve_dynamic(case, mesh=np.linspace(20, 30, 50))
    with pytest.raises(ValueError, match="initial must be"):
        solve_dynamic(case, points=50, initial=np.ones(3))
    with pytest.raises(ValueError, match="case must be a FlowCase"):
        solve_dynamic("annular")


def test_registered_and_dispatched():
    assert ngflow.METHODS["dynamic-1d"] is solve_dynamic
    res = ngflow.solve(ngflow.AnnularShear(radius=20, wall_speed=1.0, material=DISKS_DYNAMIC), method="dynamic-1d",
                       points=200)
    assert res.success


@pytest.mark.parametrize("mat", [BEADS, DISKS, DISKS_DYNAMIC])
def test_the_pressure_split_reassembles_the_source(mat):
    """r(g, mu, P) = r_0 + (P/P_1)^q r_1 for every term and derivative (q = -1/2 dynamic, +1/2 kk2012)."""
    g = np.array([0.0, 0.02, 0.3, 0.1])
    mu = np.array([0.5, -0.2, 0.7, -0.45])
    p = np.array([1.0, 0.4, 2.0, 1e-3])
    full = rh.fluidity_terms(g, mu, p, mat)
    reg, sing, q = rh.fluidity_terms_split(g, mu, mat)
    assert q == (-0.5 if mat.model == "dynamic" else 0.5)
    for name in ("source", "dsource_dg", "dsource_dmu"):
        np.testing.assert_allclose(getattr(reg, name) + p ** q * getattr(sing, name), getattr(full, name),
                                   rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(reg.mass, full.mass, rtol=1e-15)
