"""The discretisation: exact and manufactured solutions, observed orders of convergence, quadrature."""

import numpy as np
import pytest
from scipy.special import iv, kv

import ngflow
from ngflow.numerics.mesh import clustered_mesh
from ngflow.numerics.quadrature import cumulative_integral, integral_weights

DISKS = ngflow.MATERIALS["kk2012-disks"]


def observed_order(ns, errors):
    """Least-squares slope of log(error) against log(1/h), h ~ 1/n."""
    return -np.polyfit(np.log(ns), np.log(errors), 1)[0]


@pytest.mark.parametrize("metric", ["cartesian", "polar"])
def test_constant_friction_below_yield_is_exact_exponentials_or_bessel(metric):
    """Constant mu = 0.15 < mu_s makes g_loc = 0 and k = 1/xi^2 constant, so the law is g'' = k g
    (sinh combinations) on [0, 10] or (1/r)(r g')' = k g (A I0 + B K0) on [5, 15], with g = 1 and 0.3 at the ends."""
    mu0 = 0.15
    kap = np.sqrt(ngflow.inverse_squared_cooperativity_length(mu0, DISKS))
    if metric == "cartesian":
        a, b = 0.0, 10.0
        exact = lambda x: (np.sinh(kap * (b - x)) + 0.3 * np.sinh(kap * x)) / np.sinh(kap * b)
    else:
        a, b = 5.0, 15.0
        m = np.array([[iv(0, kap * a), kv(0, kap * a)], [iv(0, kap * b), kv(0, kap * b)]])
        ca, cb = np.linalg.solve(m, [1.0, 0.3])
        exact = lambda r: ca * iv(0, kap * r) + cb * kv(0, kap * r)
    ns = np.array([20, 40, 80, 160, 320])
    errors = []
    for n in ns:
        case = ngflow.StressField(a=a, b=b, mu=mu0, geometry_metric=metric, bc_a=1.0, bc_b=0.3)
        res = ngflow.solve(case, points=int(n))
        assert res.success
        errors.append(np.max(np.abs(res.fluidity - exact(res.x))))
    assert errors[-1] < 1e-9
    assert observed_order(ns, errors) >= 3.8   # fourth-order scheme (the issue asks >= 1.9)


MANUFACTURED_BCS = [("value", "value"), ("zero_flux", "value"), ("value", "zero_flux"), ("symmetry", "zero_flux")]


@pytest.mark.parametrize("metric", ["cartesian", "polar"])
@pytest.mark.parametrize("bcs", MANUFACTURED_BCS, ids=["-".join(b) for b in MANUFACTURED_BCS])
def test_manufactured_solution_fourth_order(metric, bcs):
    """g_m = 2 + cos(c(x-a)) + 0.3 cos(2c(x-a)), c = pi/(b-a) (g_m' = 0 at both ends), variable
    k = 1 + 0.5 sin x, and target s = g_m - lap(g_m)/k, so that lap(g) = k (g - s) has g = g_m exactly."""
    a, b = (0.0, 4.0) if metric == "cartesian" else (1.0, 5.0)
    c = np.pi / (b - a)
    gm = lambda x: 2 + np.cos(c * (x - a)) + 0.3 * np.cos(2 * c * (x - a))
    g1 = lambda x: -c * np.sin(c * (x - a)) - 0.6 * c * np.sin(2 * c * (x - a))
    g2 = lambda x: -c * c * np.cos(c * (x - a)) - 1.2 * c * c * np.cos(2 * c * (x - a))
    spec = [gm(a) if bcs[0] == "value" else bcs[0], gm(b) if bcs[1] == "value" else bcs[1]]
    ns = np.array([21, 41, 81, 161, 321])
    errors = []
    for n in ns:
        x = clustered_mesh(a, b, int(n), 0.05, 0.05)
        k = 1 + 0.5 * np.sin(x)
        lap = g2(x) + (g1(x) / x if metric == "polar" else 0.0)
        g = ngflow.solve_fluidity(x, k, gm(x) - lap / k, metric, spec)
        errors.append(np.max(np.abs(g - gm(x))))
    assert errors[-1] < 5e-9
    assert observed_order(ns, errors) >= 3.8


def test_manufactured_solution_on_a_uniform_mesh_too():
    x = np.linspace(0.0, 3.0, 61)
    gm = np.exp(-x) * (1 + x)
    lap = np.exp(-x) * (x - 1)
    k = 2.0 + x
    g = ngflow.solve_fluidity(x, k, gm - lap / k, "cartesian", (gm[0], gm[-1]))
    assert np.max(np.abs(g - gm)) < 1e-7


def test_quadrature_is_fourth_order_and_weights_match_cumulative():
    ns = np.array([11, 21, 41, 81, 161])
    errors = []
    for n in ns:
        x = clustered_mesh(1.0, 3.0, int(n), 0.05, 0.2)
        f = np.exp(x) * np.sin(3 * x)
        exact = lambda t: np.exp(t) * (np.sin(3 * t) - 3 * np.cos(3 * t)) / 10
        cum = cumulative_integral(x, f)
        errors.append(np.max(np.abs(cum - (exact(x) - exact(1.0)))))
        assert integral_weights(x) @ f == pytest.approx(cum[-1], rel=1e-13)
    assert observed_order(ns, errors) >= 3.8


def test_mesh_is_clustered_smooth_and_spans_the_interval():
    x = clustered_mesh(50.0, 100.0, 2000, 0.05, 0.05)
    h = np.diff(x)
    assert x[0] == 50.0 and x[-1] == 100.0 and np.all(h > 0)
    assert h[0] < 1e-3 and h.max() > 50 * h[0]
    # image of a uniform grid under a smooth map: the spacing ratio differs from 1 by O(1/n)
    growth = lambda n: np.max(np.abs(np.diff(np.diff(clustered_mesh(50.0, 100.0, n, 0.05, 0.05))))
                              / np.diff(clustered_mesh(50.0, 100.0, n, 0.05, 0.05))[:-1])
    assert growth(2000) < 0.02
    assert growth(4000) == pytest.approx(growth(2000) / 2, rel=0.05)


@pytest.mark.parametrize("bad, words", [
    (dict(x=np.array([0, 1, 1, 2, 3.0])), "strictly increasing"),
    (dict(k=-np.ones(6)), ">= 0"),
    (dict(metric="spherical"), "metric must be"),
])
def test_solve_fluidity_rejects_bad_input(bad, words):
    args = dict(x=np.linspace(0, 1, 6), k=np.ones(6), s=np.ones(6), metric="cartesian")
    args.update(bad)
    with pytest.raises(ValueError, match=words):
        ngflow.solve_fluidity(args["x"], args["k"], args["s"][: len(args["x"])], args["metric"])
