"""The mu-I locus and xi inference from velocity profiles (ngflow.analysis.locus).

Manufactured profiles with a known cooperativity length, the model's own profiles with and without 2 %
multiplicative noise, the smoothing rules, the exports and every rejected input.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import k0

import ngflow
from ngflow import rheology as rh
from ngflow.analysis.locus import LOCUS_FIELDS, fit_log_profile, infer_locus, locus_from_result

MAT = ngflow.MATERIALS["kk2012-disks"]


@pytest.fixture(autouse=True)
def _single_threaded_blas(request):
    """ngflow leaves BLAS threads to its caller; the caller here (these tests) wants the small eigen-solves
    single-threaded, several times faster on a loaded machine. The tests of that very behaviour set their own."""
    if "blas" in request.node.name:
        yield
        return
    from ngflow._threads import single_threaded_blas

    with single_threaded_blas():
        yield


def _xi2(mu):
    return rh.cooperativity_length(mu, MAT) ** 2


def _graded(a, b, n, power=1.6):
    """A non-uniform grid on [a, b] (spacing grows by a factor of about 10 across it)."""
    u = np.linspace(0.0, 1.0, n)
    return a + (b - a) * u ** power


# -- manufactured solutions -------------------------------------------------------------------------------

def test_exponential_creep_below_yield_cartesian():
    """Constant mu = 0.2 < mu_s, g = exp(-x/xi0)/(mu xi0), v = exp(-x/xi0): g'' = g/xi0**2 and g_loc = 0,
    so xi**2 = xi0**2 exactly and gamma_dot = -v' = exp(-x/xi0)/xi0."""
    mu0 = 0.2
    xi0 = float(rh.cooperativity_length(mu0, MAT))
    x = _graded(0.0, 30.0, 800)
    v = np.exp(-x / xi0)
    loc = infer_locus(x, v, mu=np.full_like(x, mu0), pressure=1.0, wall_trim=0.0)
    inner = (loc.x > 2.0) & (loc.x < 28.0)
    assert np.max(np.abs(loc.xi_squared[inner] / xi0 ** 2 - 1.0)) < 1e-4
    assert np.all(loc.informative[inner])
    np.testing.assert_allclose(loc.shear_rate, np.exp(-loc.x / xi0) / xi0, rtol=1e-5)
    np.testing.assert_allclose(loc.inertial_number, loc.shear_rate, rtol=1e-12)   # P = m = 1
    assert np.all(loc.local_fluidity == 0.0)
    # order of the samples does not matter
    perm = np.random.default_rng(0).permutation(x.size)
    shuffled = infer_locus(x[perm], v[perm], mu=np.full_like(x, mu0), wall_trim=0.0)
    np.testing.assert_allclose(shuffled.xi_squared, loc.xi_squared, rtol=1e-9)


def test_nonlocal_correction_above_yield_cartesian():
    """Constant mu = 0.4 > mu_s: g = g_loc + C exp(-x/xi0) solves g'' = (g - g_loc)/xi0**2; with
    v = mu (g_loc (L - x) + C xi0 exp(-x/xi0)), -v' = mu g, so the inferred xi**2 must be xi0**2."""
    mu0, L, c = 0.4, 25.0, 2.0
    xi0 = float(rh.cooperativity_length(mu0, MAT))
    gl = float(rh.local_fluidity(mu0, 1.0, MAT))
    x = _graded(0.0, L - 5.0, 700)
    v = mu0 * (gl * (L - x) + c * gl * xi0 * np.exp(-x / xi0))
    loc = infer_locus(x, v, mu=np.full_like(x, mu0), wall_trim=0.0)
    inner = (loc.x > 1.0) & (loc.x < 8.0)      # where g - g_loc is still > 1e-3 of g
    np.testing.assert_allclose(loc.local_fluidity, gl, rtol=1e-12)
    assert np.max(np.abs(loc.xi_squared[inner] / xi0 ** 2 - 1.0)) < 1e-4


def test_bessel_creep_below_yield_polar():
    """Polar metric, constant mu = 0.15: g = K0(r/xi0) solves g'' + g'/r = g/xi0**2. With
    v(r) = r int_r^inf mu K0(s/xi0)/s ds, gamma_dot = -r d(v/r)/dr = mu g; xi**2 must be xi0**2."""
    mu0 = 0.15
    xi0 = float(rh.cooperativity_length(mu0, MAT))
    r = _graded(20.0, 40.0, 300)
    v = np.array([ri * quad(lambda s: mu0 * k0(s / xi0) / s, ri, np.inf, epsabs=0, epsrel=1e-13)[0] for ri in r])
    loc = infer_locus(r, v, mu=np.full_like(r, mu0), metric="polar", wall_trim=0.0)
    inner = (loc.x > 21.0) & (loc.x < 39.0)
    np.testing.assert_allclose(loc.shear_rate[inner], mu0 * k0(loc.x[inner] / xi0), rtol=1e-5)
    assert np.max(np.abs(loc.xi_squared[inner] / xi0 ** 2 - 1.0)) < 1e-4
    # the Cartesian formula on the same data is wrong by the curvature terms: the metric matters
    flat = infer_locus(r, v, mu=np.full_like(r, mu0), metric="cartesian", wall_trim=0.0)
    assert np.max(np.abs(flat.xi_squared[inner] / xi0 ** 2 - 1.0)) > 0.05


def test_cubic_is_in_the_null_space_of_the_penalty():
    """The penalty integral (s'''')**2 vanishes on cubics: any smoothing reproduces a cubic exactly."""
    x = _graded(-3.0, 7.0, 200)
    y = 0.3 - 1.2 * x + 0.05 * x ** 2 - 0.004 * x ** 3
    fit = fit_log_profile(x, y, smoothing=1e8)
    np.testing.assert_allclose(fit(x), y, atol=1e-8)
    np.testing.assert_allclose(fit(x, 3), -0.024, atol=1e-6)
    assert fit.edf == pytest.approx(4.0, abs=1e-3)


# -- the model's own profiles ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def model_profiles():
    cases = {"annular": ngflow.AnnularShear(radius=50, wall_speed=2.5),
             "planar": ngflow.PlanarShear(height=40, weight=0.04, wall_speed=2.5),
             "chute": ngflow.VerticalChute(width=40, weight=0.0225)}
    return {name: ngflow.solve(case).raise_for_status() for name, case in cases.items()}


@pytest.mark.parametrize("name", ["annular", "planar", "chute"])
def test_round_trip_noise_free(model_profiles, name):
    """xi**2 inferred from a noise-free model profile equals eq. (4) wherever |mu - mu_s| > 0.02, on both
    sides of yield (5 d trimmed at each wall; mu >= 0.05 max mu)."""
    res = model_profiles[name]
    loc = locus_from_result(res)
    far = np.abs(loc.mu - MAT.mu_s) > 0.02
    sel = loc.informative & far
    assert np.max(np.abs(loc.xi_squared[sel] / _xi2(loc.mu[sel]) - 1.0)) < 1e-3
    assert np.count_nonzero(sel) >= 0.9 * np.count_nonzero(far & (loc.mu >= 0.05 * loc.mu.max()))
    assert np.min(loc.mu[sel]) < MAT.mu_s - 0.04 and np.max(loc.mu[sel]) > MAT.mu_s + 0.07


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", ["annular", "planar", "chute"])
def test_xi_recovered_within_ten_percent_with_two_percent_noise(model_profiles, name, seed):
    """v -> v (1 + 0.02 n), n standard normal (seeded): wherever the result flags a point informative and
    |mu - mu_s| > 0.02, xi is within 10 % of eq. (4). In annular shear that region must cover the creeping
    zone 0.16 <= mu <= 0.185 with at least 200 points; planar shear and the chute may give few or none at
    this noise level (see the module docstring), but none that is wrong."""
    res = model_profiles[name]
    rng = np.random.default_rng(seed)
    noisy = res.velocity * (1.0 + 0.02 * rng.standard_normal(res.velocity.size))
    loc = infer_locus(res.x, noisy, mu=res.mu, pressure=res.pressure, metric=res.case.metric)
    assert loc.fit.sigma == pytest.approx(0.02, rel=0.1)         # GCV finds the noise level
    sel = loc.informative & (np.abs(loc.mu - MAT.mu_s) > 0.02)
    err = np.abs(np.sqrt(loc.xi_squared[sel] / _xi2(loc.mu[sel])) - 1.0)
    assert np.all(err <= 0.10), f"max error {err.max():.3f}"
    if name == "annular":
        assert np.count_nonzero(sel) >= 200
        assert np.min(loc.mu[sel]) <= 0.16 and np.max(loc.mu[sel]) >= 0.185


def test_error_bars_are_honest(model_profiles):
    """Over the creeping zone of the noisy annular profile, the stated standard error of xi**2 covers
    the actual error at about the normal rate: at least 60 % within 1 sigma, all within 4 sigma."""
    res = model_profiles["annular"]
    rng = np.random.default_rng(7)
    noisy = res.velocity * (1.0 + 0.02 * rng.standard_normal(res.velocity.size))
    loc = infer_locus(res.x, noisy, mu=res.mu, pressure=res.pressure, metric="polar")
    zone = (loc.mu < MAT.mu_s - 0.02) & loc.informative
    z = np.abs(loc.xi_squared[zone] - _xi2(loc.mu[zone])) / loc.xi_squared_stderr[zone]
    assert np.mean(z <= 1.0) >= 0.6
    assert np.max(z) <= 4.0


def test_case_stress_field_equals_arrays(model_profiles):
    """A speed-driven case plus its wall stress gives the same stress field, hence the same locus."""
    res = model_profiles["planar"]
    by_arrays = locus_from_result(res)
    by_case = infer_locus(res.x, res.velocity, case=res.case, wall_stress=res.scalars["wall_shear_stress"])
    np.testing.assert_allclose(by_case.mu, by_arrays.mu, rtol=1e-12)
    np.testing.assert_allclose(by_case.xi_squared, by_arrays.xi_squared, rtol=1e-9)
    chute = model_profiles["chute"]      # prescribed stress: no wall stress needed
    np.testing.assert_allclose(infer_locus(chute.x, chute.velocity, case=chute.case).mu,
                               locus_from_result(chute).mu, rtol=1e-12)


def test_noise_rule_matches_the_given_level(model_profiles):
    """smoothing=("noise", sigma) picks lam so that RSS = (n - edf) sigma**2."""
    res = model_profiles["annular"]
    rng = np.random.default_rng(3)
    y = np.log(res.velocity[res.velocity > 1e-9]) + 0.03 * rng.standard_normal(np.count_nonzero(res.velocity > 1e-9))
    x = res.x[res.velocity > 1e-9]
    fit = fit_log_profile(x, y, smoothing=("noise", 0.03))
    resid = y - fit(x)
    assert fit.rule == "noise"
    assert resid @ resid == pytest.approx((x.size - fit.edf) * 0.03 ** 2, rel=1e-3)


def test_exports(model_profiles, tmp_path):
    """to_dataframe has the documented columns; to_csv writes '#' headers with units, then the same numbers."""
    loc = locus_from_result(model_profiles["annular"])
    df = loc.to_dataframe()
    assert list(df.columns) == list(LOCUS_FIELDS)
    assert len(df) == loc.x.size
    path = tmp_path / "locus.csv"
    loc.to_csv(path)
    lines = path.read_text().splitlines()
    header = [ln for ln in lines if ln.startswith("#")]
    assert any("xi_squared [d^2]" in ln and "inertial_number [-]" in ln for ln in header)
    table = np.loadtxt(path, delimiter=",", comments="#", skiprows=len(header) + 1)
    np.testing.assert_allclose(table[:, list(LOCUS_FIELDS).index("xi_squared")], loc.xi_squared, rtol=1e-15)
    assert table.shape == (loc.x.size, len(LOCUS_FIELDS))


# -- bad input ------------------------------------------------------------------------------------------------

_X = np.linspace(1.0, 30.0, 100)
_V = np.exp(-_X / 3.0)
_MU = np.full(100, 0.2)


@pytest.mark.parametrize("kwargs, message", [
    (dict(x=_X, velocity=_V[:-1], mu=_MU), "same length"),
    (dict(x=_X[:10], velocity=_V[:10], mu=_MU[:10]), "at least 16"),
    (dict(x=_X, velocity=_V), "give the stress field"),
    (dict(x=_X, velocity=_V, mu=_MU[:50]), "mu must be a scalar or a 1D array"),
    (dict(x=_X, velocity=_V, mu=-_MU), "mu must be >= 0"),
    (dict(x=_X, velocity=_V, mu=_MU, pressure=0.0), "pressure must be > 0"),
    (dict(x=_X, velocity=_V, mu=_MU, metric="spherical"), "metric must be one of"),
    (dict(x=_X - 10.0, velocity=_V, mu=_MU, metric="polar"), "x = r/d > 0"),
    (dict(x=_X, velocity=_V, mu=_MU, max_relative_error=0.0), "max_relative_error must be in (0, 1]"),
    (dict(x=_X, velocity=_V, mu=_MU, velocity_floor=1.5), "velocity_floor must be in [0, 1)"),
    (dict(x=_X, velocity=_V, mu=_MU, wall_trim=-1.0), "wall_trim must be >= 0"),
    (dict(x=_X, velocity=_V, mu=_MU, smoothing="aic"), "smoothing must be one of 'gcv'"),
    (dict(x=_X, velocity=_V, mu=_MU, smoothing=-1.0), "smoothing must be >= 0"),
    (dict(x=_X, velocity=_V, mu=_MU, smoothing=("noise", 0.0)), "smoothing noise sigma must be > 0"),
    (dict(x=_X, velocity=_V, mu=_MU, intervals=2), "intervals must be an integer >= 4"),
    (dict(x=np.r_[_X[:50], _X[:50]], velocity=np.r_[_V[:50], _V[:50]], mu=_MU), "repeated positions"),
    (dict(x=_X, velocity=_V, case="annular"), "case must be a FlowCase"),
    (dict(x=_X, velocity=_V, case=ngflow.AnnularShear(radius=10, wall_speed=1.0)), "give wall_stress"),
    (dict(x=_X, velocity=_V, mu=_MU, case=ngflow.VerticalChute(width=40, weight=0.02)), "not both"),
    (dict(x=_X, velocity=_V, mu=_MU, wall_trim=20.0), "at least 16"),
])
def test_bad_input_names_the_parameter(kwargs, message):
    with pytest.raises(ngflow.InputError) as err:
        infer_locus(**kwargs)
    assert message in str(err.value)


@pytest.mark.parametrize("kwargs, message", [
    (dict(degree=9), "degree must be an integer in [2, 7]"),
    (dict(penalty_order=5), "penalty_order must be an integer in [1, degree - 1]"),
])
def test_bad_spline_options(kwargs, message):
    with pytest.raises(ngflow.InputError) as err:
        fit_log_profile(_X, np.log(_V), **kwargs)
    assert message in str(err.value)


# -- process-wide state ----------------------------------------------------------------------------------------

def _blas_threads():
    from threadpoolctl import threadpool_info

    return sorted((i["filepath"], i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas")


def test_infer_locus_leaves_the_blas_thread_settings_alone(model_profiles, monkeypatch):
    """BLAS thread counts are process-wide: infer_locus must neither change them during its eigen-solves
    (observed from inside scipy.linalg.eigh) nor leave them changed. The caller's setting is made 2 threads
    first, so that a library-imposed limit of 1 would be seen."""
    from threadpoolctl import threadpool_limits

    from ngflow.analysis import locus

    seen = []
    eigh = locus.linalg.eigh

    def watched(*args, **kwargs):
        seen.append(_blas_threads())
        return eigh(*args, **kwargs)

    monkeypatch.setattr(locus.linalg, "eigh", watched)
    res = model_profiles["annular"]
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        if all(n < 2 for _, n in before):
            pytest.skip("this BLAS runs single-threaded only: a limit of 1 could not be observed")
        every = slice(None, None, 5)      # a 400-point profile: the same code path, smaller matrices
        infer_locus(res.x[every], res.velocity[every], mu=res.mu[every], metric="polar")
        after = _blas_threads()
    assert seen and all(s == before for s in seen)
    assert after == before


def test_single_threaded_blas_limits_inside_and_restores_after(model_profiles):
    """The opt-in context manager: one thread inside the block, the caller's settings after it, and the
    same locus as without it where the locus is informative (the thread count changes the rounding, which
    moves the GCV optimum of the flat criterion slightly: observed 1.3e-5 on xi**2 there)."""
    from ngflow._threads import single_threaded_blas

    res = model_profiles["annular"]
    every = slice(None, None, 5)          # a 400-point profile, as above
    args = (res.x[every], res.velocity[every])
    before = _blas_threads()
    with single_threaded_blas():
        inside = _blas_threads()
        loc_1 = infer_locus(*args, mu=res.mu[every], metric="polar")
    assert [n for _, n in inside] == [1] * len(inside) and len(inside) == len(before)
    assert _blas_threads() == before
    loc_n = infer_locus(*args, mu=res.mu[every], metric="polar")
    both = loc_1.informative & loc_n.informative
    assert np.count_nonzero(both) >= 0.99 * np.count_nonzero(loc_1.informative) > 100
    np.testing.assert_allclose(loc_1.xi_squared[both], loc_n.xi_squared[both], rtol=1e-4)
