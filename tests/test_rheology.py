"""The material laws: published values, exact formulas, analytic derivatives vs finite differences."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ngflow
from ngflow import rheology as rh

DISKS = ngflow.MATERIALS["kk2012-disks"]
BEADS = ngflow.MATERIALS["hk2013-glass-beads"]


def test_presets_hold_the_published_parameters():
    assert (DISKS.mu_s, DISKS.b, DISKS.A, DISKS.alpha, DISKS.dimension) == (0.26, 1.05, 0.31, 0.6, 2)
    assert DISKS.xi_form == "kk2012" and DISKS.subyield_factor == 2.0
    assert (BEADS.mu_s, BEADS.b, BEADS.A, BEADS.alpha, BEADS.dimension) == (0.3819, 0.9377, 0.48, 0.5, 3)
    assert BEADS.xi_form == "hk2013" and BEADS.subyield_factor == 1.0
    assert ngflow.get_material("kk2012-disks") is DISKS


def test_material_is_immutable_and_replace_makes_variants():
    with pytest.raises(dataclasses.FrozenInstanceError):
        DISKS.A = 1.0
    other = dataclasses.replace(DISKS, A=0.4)
    assert other.A == 0.4 and DISKS.A == 0.31


@pytest.mark.parametrize("field, value, words", [
    ("mu_s", 0.0, "mu_s must be > 0"), ("mu_s", -0.1, "mu_s must be > 0"), ("b", 0.0, "b must be > 0"),
    ("A", 0.0, "A must be > 0"), ("A", -1.0, "A must be > 0"), ("alpha", 0.0, "alpha must be > 0"),
    ("mu_s", float("nan"), "mu_s must be a finite number"), ("d", float("inf"), "d must be a finite"),
    ("b", "x", "b must be a real number"), ("dimension", 4, "dimension must be one of 2, 3"),
    ("xi_form", "other", "xi_form must be one of"), ("mass", -1.0, "mass must be > 0"),
])
def test_bad_parameters_name_the_parameter_and_range(field, value, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(")):
        dataclasses.replace(DISKS, **{field: value})


def test_mass_and_density_belong_to_their_dimension():
    with pytest.raises(ValueError, match="density applies to 3D"):
        rh.Material(mu_s=0.3, b=1, A=0.5, alpha=0.5, dimension=2, density=2500.0)
    with pytest.raises(ValueError, match="mass applies to 2D"):
        rh.Material(mu_s=0.3, b=1, A=0.5, alpha=0.5, dimension=3, mass=1.0)


def test_unknown_material_lists_the_presets():
    with pytest.raises(ValueError, match="hk2013-glass-beads, kk2012-disks"):
        ngflow.get_material("sand")


def test_local_law_and_its_inverse():
    mu = np.array([0.1, 0.26, 0.36, 0.785])
    inertial = rh.local_inertial_number(mu, DISKS)
    np.testing.assert_allclose(inertial, [0.0, 0.0, 0.1 / 1.05, 0.525 / 1.05], rtol=1e-15)
    np.testing.assert_allclose(rh.local_friction(inertial[2:], DISKS), mu[2:], rtol=1e-15)


@given(st.floats(0.0, 10.0), st.floats(0.01, 100.0))
@settings(max_examples=50, deadline=None)
def test_local_law_round_trip(inertial, pressure):
    mu = rh.local_friction(inertial, DISKS)
    gloc = rh.local_fluidity(mu, pressure, DISKS)
    # gamma_dot = mu g_loc, I = gamma_dot t_i
    assert rh.inertial_number(mu * gloc, pressure, DISKS) == pytest.approx(inertial, rel=1e-12, abs=1e-15)


def test_local_fluidity_hand_values_2d_and_3d():
    # 2D: g_loc = (mu - mu_s)/(b mu) sqrt(P/m)
    m2 = dataclasses.replace(DISKS, mass=4.0)
    assert rh.local_fluidity(0.52, 9.0, m2) == pytest.approx(0.26 / (1.05 * 0.52) * 1.5, rel=1e-15)
    assert rh.local_fluidity(0.2, 9.0, m2) == 0.0
    # 3D: sqrt(P / (rho_s d^2))
    m3 = dataclasses.replace(BEADS, d=0.002, density=2500.0)
    expect = (0.5 - 0.3819) / (0.9377 * 0.5) * math.sqrt(1600.0 / (2500.0 * 0.002 ** 2))
    assert rh.local_fluidity(0.5, 1600.0, m3) == pytest.approx(expect, rel=1e-14)
    assert rh.inertial_number(10.0, 1600.0, m3) == pytest.approx(10.0 * 0.002 * math.sqrt(2500.0 / 1600.0))


def test_cooperativity_length_forms():
    # kk2012: factor 2 below yield
    assert rh.cooperativity_length(0.16, DISKS) == pytest.approx(0.31 * (2 / 0.1) ** 0.6, rel=1e-14)
    assert rh.cooperativity_length(0.36, DISKS) == pytest.approx(0.31 * (1 / 0.1) ** 0.6, rel=1e-14)
    # hk2013: A d / sqrt|mu - mu_s| on both sides
    m3 = dataclasses.replace(BEADS, d=2.0)
    for mu in (0.2819, 0.4819):
        assert rh.cooperativity_length(mu, m3) == pytest.approx(0.48 * 2.0 / math.sqrt(0.1), rel=1e-13)


def test_inverse_squared_length_is_finite_at_yield():
    mu = np.array([DISKS.mu_s, 0.0, 1.0])
    inv = rh.inverse_squared_cooperativity_length(mu, DISKS)
    assert inv[0] == 0.0 and np.all(np.isfinite(inv))
    assert np.isinf(rh.cooperativity_length(DISKS.mu_s, DISKS))
    np.testing.assert_allclose(inv[1:], 1 / rh.cooperativity_length(mu[1:], DISKS) ** 2, rtol=1e-14)


@pytest.mark.parametrize("material", [DISKS, BEADS], ids=["kk2012", "hk2013"])
def test_analytic_derivatives_match_finite_differences(material):
    mu = np.concatenate([np.linspace(0.02, material.mu_s - 0.01, 7), np.linspace(material.mu_s + 0.01, 1.5, 7)])
    p = np.linspace(0.5, 3.0, mu.size)
    h = 1e-6
    inv, dinv = rh.inverse_squared_cooperativity_length_derivative(mu, material)
    fd = (rh.inverse_squared_cooperativity_length(mu + h, material)
          - rh.inverse_squared_cooperativity_length(mu - h, material)) / (2 * h)
    np.testing.assert_allclose(dinv, fd, rtol=1e-7)
    g, dg_dmu, dg_dp = rh.local_fluidity_derivatives(mu, p, material)
    fd_mu = (rh.local_fluidity(mu + h, p, material) - rh.local_fluidity(mu - h, p, material)) / (2 * h)
    fd_p = (rh.local_fluidity(mu, p + h, material) - rh.local_fluidity(mu, p - h, material)) / (2 * h)
    np.testing.assert_allclose(dg_dmu, fd_mu, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(dg_dp, fd_p, rtol=1e-7, atol=1e-12)


def test_excess_argument_avoids_cancellation_near_yield():
    eps = 1e-12
    mu = DISKS.mu_s * (1 + eps)
    exact = DISKS.mu_s * eps
    g = rh.local_fluidity_derivatives(mu, 1.0, DISKS, excess=exact)[0]
    assert g == pytest.approx(exact / (1.05 * mu), rel=1e-14)
    naive = rh.local_fluidity(mu, 1.0, DISKS)
    assert abs(naive / g - 1) > 1e-6  # the cancellation the argument exists for


def test_laws_broadcast_and_keep_shape():
    mu = np.full((3, 4), 0.4)
    p = np.linspace(1, 2, 4)
    assert rh.local_fluidity(mu, p, DISKS).shape == (3, 4)
    assert rh.inverse_squared_cooperativity_length(mu, DISKS).shape == (3, 4)


@pytest.mark.parametrize("material", [DISKS, BEADS, dataclasses.replace(BEADS, d=0.003, density=2500.0)],
                         ids=["kk2012", "hk2013", "hk2013-dimensional"])
def test_fused_coefficients_equal_the_separate_laws(material):
    mu = np.concatenate([[0.0, material.mu_s], np.linspace(0.01, 2.0, 41)])
    p = np.linspace(0.3, 5.0, mu.size)
    k, dk, g, dg = rh.nonlocal_coefficients(mu, p, material)
    k2, dk2 = rh.inverse_squared_cooperativity_length_derivative(mu, material)
    g2, dg2, _ = rh.local_fluidity_derivatives(mu, p, material)
    for a, b in ((k, k2), (dk, dk2), (g, g2), (dg, dg2)):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=0)
