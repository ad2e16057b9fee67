"""Calibration that survives real DEM data (issue 11): each pitfall of coarse-grained DEM profiles, made in
synthetic data of known parameters, and the fix that recovers them.

Synthetic profiles are solved with A = 0.4, alpha = 0.5 (mu_s = 0.26, b = 1.05, kk2012 form), seeded noise.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings

import numpy as np
import pytest

import ngflow
from ngflow.analysis.calibration import fit, predict_profile
from ngflow.errors import InputError
from ngflow.io.datasets import MuIDataset, ProfileDataset
from ngflow.io.spec import dataset_from_spec

BASE = ngflow.get_material("kk2012-disks")
TRUE = dataclasses.replace(BASE, A=0.4, alpha=0.5)
POINTS = 300
CHUTE = {"width": 40.0, "weight": 0.0175}
QUIET = {"points": POINTS, "progress": False, "local_fit": False}


def model_profile(geometry, params, x, unit="model", material=TRUE, **kw):
    """The model's velocity at ``x`` (dataset unit) for a dataset with the keywords ``kw``."""
    ds = ProfileDataset(name="m", geometry=geometry, parameters=params, x=x, velocity=np.ones_like(x),
                        velocity_unit=unit, **kw)
    v, res, _ = predict_profile(ds, material, points=POINTS)
    assert res.success
    return ds, v


def _write_csv(path, cols):
    lines = [",".join(cols)] + [",".join(repr(float(c)) for c in row) for row in zip(*cols.values())]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


# -- 1. the chute's plug: the velocity deficit from the centre line ------------------------------------------
@pytest.fixture(scope="module")
def chute_deficit_data():
    """A chute profile over v_cen whose deficit 1 - v/v_cen carries 5 % relative noise (a long-time average
    of a plug creeping 1e-4..1e-1 below the centre speed), no uncertainties given."""
    x = np.linspace(-19.5, 19.5, 79)
    ds, v = model_profile("chute", CHUTE, x, "centre")
    noisy = 1.0 - (1.0 - v) * (1.0 + 0.05 * np.random.default_rng(0).standard_normal(v.size))
    return dataclasses.replace(ds, velocity=noisy, included=None, exclusion=(), sigma=None, point_weight=None)


def test_deficit_residual_recovers_A_alpha_from_the_chute_plug_where_log_v_cannot(chute_deficit_data):
    """ln v hardly changes across the plug (v/v_cen within 1e-4..1e-1 of 1), so log-velocity residuals leave A
    and alpha undetermined; the deficit's logarithm weighs each decade of the plug creep alike (Fig. 3c of
    the paper) and recovers both within 5 %."""
    logv = fit(chute_deficit_data, ["A", "alpha"], BASE, **QUIET)
    assert {"A", "alpha"} <= set(logv.undetermined)
    deficit = fit(dataclasses.replace(chute_deficit_data, residual="deficit"), ["A", "alpha"], BASE, **QUIET)
    for name, truth in (("A", 0.4), ("alpha", 0.5)):
        p = deficit.parameters[name]
        assert p.determined and abs(p.value / truth - 1) < 0.05 and abs(p.value - truth) < 4 * p.stderr
        assert p.relative_stderr < 0.06
    assert deficit.datasets[0].summary["residual_form"] == "deficit"
    # the deficit's noise is 5 % of itself: ln(delta + f) scatters by ~0.05 where delta >> f = 1e-3
    assert 0.02 < deficit.datasets[0].rms < 0.06


def test_with_uncertainties_given_the_deficit_and_ln_v_agree():
    """0.3 % noise on v with its uncertainty: the deficit's propagated errors weigh the rows as ln v does (to first
    order), so both give A within 1 % and within 2 standard errors of each other (alpha held)."""
    x = np.linspace(-19.75, 19.75, 80)
    ds, v = model_profile("chute", CHUTE, x, "centre")
    noisy = v * (1 + 0.003 * np.random.default_rng(0).standard_normal(v.size))
    out = {}
    for form in ("log", "deficit"):
        data = dataclasses.replace(ds, velocity=noisy, included=None, exclusion=(), point_weight=None,
                                   sigma=np.full(v.size, 0.003), residual=form)
        out[form] = fit(data, ["A"], BASE, initial={"alpha": 0.5}, **QUIET).parameters["A"]
        assert abs(out[form].value / 0.4 - 1) < 0.01
    assert abs(out["log"].value - out["deficit"].value) < 2 * out["log"].stderr


def test_deficit_residual_from_the_file_format_and_refused_without_a_centre_line(tmp_path):
    x = np.linspace(-19.0, 19.0, 20)
    _, v = model_profile("chute", CHUTE, x, "centre")
    f = _write_csv(tmp_path / "c.csv", {"x": x, "v": v})
    ds = dataset_from_spec({"file": f, "geometry": {"type": "chute", **CHUTE},
                            "velocity": {"unit": "centre", "residual": "deficit"}})
    assert ds.residual == "deficit"
    res = fit(ds, [], TRUE, **QUIET)          # exact data: the fit's mesh differs by ~1e-6 in v
    assert res.datasets[0].rms < 1e-3
    with pytest.raises(InputError, match=r"velocity.residual = 'deficit' .* annular has none"):
        dataset_from_spec({"file": _write_csv(tmp_path / "a.csv", {"x": x / 2 + 30.0, "v": v}),
                           "geometry": {"type": "annular", "radius": 20, "wall_speed": 1}, "velocity": {"residual": "deficit"}})
    with pytest.raises(InputError, match=r"velocity.residual must be one of 'log', 'linear', 'deficit'"):
        dataset_from_spec({"file": f, "geometry": {"type": "chute", **CHUTE}, "velocity": {"residual": "lin"}})


# -- 2. wall slip at any wall --------------------------------------------------------------------------------
def test_chute_wall_slip_fitted_prescribed_and_measured():
    """Data with the material sliding at u = 0.02 (model units) along both chute walls: the whole profile is
    lifted by u. Fitting u recovers it and A, alpha; without it the fit is biased; 'measured' takes the
    wall-adjacent bin."""
    x = np.linspace(-19.75, 19.75, 80)
    ds, v = model_profile("chute", CHUTE, x, fixed_wall_velocity=0.02)
    _, v0 = model_profile("chute", CHUTE, x)
    np.testing.assert_allclose(v - v0, 0.02, rtol=1e-12)             # carried rigidly
    noisy = v * (1 + 0.01 * np.random.default_rng(1).standard_normal(v.size))
    data = dataclasses.replace(ds, velocity=noisy, fixed_wall_velocity="fit", included=None, exclusion=(),
                               sigma=np.full(v.size, 0.01), point_weight=None)
    # one chute alone hardly separates A from alpha (correlation -1): alpha is held here
    res = fit(data, ["A"], BASE, initial={"A": 0.3, "alpha": 0.5}, **QUIET)
    u = res.nuisance["m:fixed_wall_velocity"]
    assert u.determined and abs(u.value / 0.02 - 1) < 0.02 and abs(u.value - 0.02) < 4 * u.stderr
    a = res.parameters["A"]
    assert abs(a.value / 0.4 - 1) < 0.05 and abs(a.value - 0.4) < 4 * a.stderr
    assert res.datasets[0].summary["fixed_wall_velocity"] == pytest.approx(u.value)
    noslip = fit(dataclasses.replace(data, fixed_wall_velocity=0.0), ["A"], BASE, initial={"alpha": 0.5},
                 **QUIET)
    assert noslip.datasets[0].rms > 3 * res.datasets[0].rms
    measured = dataclasses.replace(ds, velocity=noisy, fixed_wall_velocity="measured", included=None,
                                   exclusion=(), sigma=None, point_weight=None)
    assert measured.fixed_wall_velocity == noisy[0]                   # the row nearest a wall (x = -19.75)


def test_fixed_wall_slip_in_the_annulus_is_a_rigid_rotation_and_planar_slip_is_a_shift():
    """Slip u at the fixed outer wall r = 2R: the material there moves at u, the driven one at the boundary
    velocity, and the model shears the difference (v = v_sheared + u r / 2R)."""
    R, x = 20.0, np.linspace(20.0, 40.0, 41)
    params = {"radius": R, "wall_speed": 1.0}
    _, v = model_profile("annular", params, x, boundary_velocity=0.9, fixed_wall_velocity=0.05)
    assert v[0] == pytest.approx(0.9, rel=1e-6) and v[-1] == pytest.approx(0.05, rel=1e-9)
    _, sheared = model_profile("annular", {"radius": R, "wall_speed": 0.9 - 0.05 / 2}, x)
    np.testing.assert_allclose(v, sheared + 0.05 * x / (2 * R), rtol=1e-9)
    _, vp = model_profile("planar", {"height": 20.0, "weight": 0.02, "wall_speed": 1.0}, np.linspace(0, 20, 11),
                          fixed_wall_velocity=0.1)
    assert vp[0] == pytest.approx(1.0, rel=1e-6) and vp[-1] == pytest.approx(0.1, rel=1e-12)
    with pytest.raises(InputError, match=r"fixed wall's slip \(1.2\) reaches the boundary velocity"):
        model_profile("planar", {"height": 20.0, "weight": 0.02, "wall_speed": 1.0}, np.linspace(0, 20, 11),
                      fixed_wall_velocity=1.2)


def test_measured_boundary_velocity_with_an_uncertainty_is_a_prior(tmp_path):
    """Driven-wall slip measured from the wall-adjacent bin, with its uncertainty: the boundary velocity is
    fitted, pulled to the data (true 0.8 V_wall) against a prior residual (u - u_bin) / error."""
    x = np.linspace(25.0, 45.0, 41)
    params = {"radius": 25.0, "wall_speed": 0.025}
    _, v = model_profile("annular", params, x, "wall", boundary_velocity=0.8)
    v = v * (1 + 0.01 * np.random.default_rng(2).standard_normal(v.size))
    v[0] = 0.83                                             # the wall bin, 3 % high
    f = _write_csv(tmp_path / "a.csv", {"x": x, "v": v})
    spec = {"file": f, "geometry": {"type": "annular", **params}, "velocity": {
        "unit": "wall", "boundary_velocity": "measured", "boundary_velocity_error": 0.05,
        "relative_error": 0.01}, "exclude": {"driven_wall": 0.5}}
    ds = dataset_from_spec(spec)
    assert ds.boundary_velocity == 0.83 and ds.fits_boundary_velocity
    res = fit(ds, ["A", "alpha"], BASE, **QUIET)
    bv = res.nuisance["a:boundary_velocity"]
    assert abs(bv.value - 0.8) < 0.01 and bv.stderr < 0.05
    assert res.rows == int(np.count_nonzero(ds.included)) + 1        # the prior's row
    tight = fit(dataclasses.replace(ds, boundary_velocity_error=1e-4), ["A", "alpha"], BASE, **QUIET)
    assert tight.nuisance["a:boundary_velocity"].value == pytest.approx(0.83, abs=1e-3)
    with pytest.raises(InputError, match=r"boundary_velocity_error is the uncertainty of a given or measured"):
        dataset_from_spec({**spec, "velocity": {"unit": "wall", "boundary_velocity": "fit",
                                                "boundary_velocity_error": 0.05}})


# -- 3. the grain scale of polydisperse grains ----------------------------------------------------------------
def test_non_unit_grain_scale_refused_and_mu_I_units(tmp_path):
    x = np.linspace(-19.0, 19.0, 20)
    ds, v = model_profile("chute", CHUTE, x)
    with pytest.raises(InputError, match=r"material.mass = 2: a fit works in model units per mean grain"):
        fit(dataclasses.replace(ds, velocity=v), ["A"], dataclasses.replace(BASE, mass=2.0), **QUIET)
    # dimensional mu-I rows: I = gamma_dot d sqrt(rho_s / P) with the mean diameter (3D)
    rate, p = np.array([10.0, 40.0, 90.0]), np.array([100.0, 400.0, 900.0])
    f = _write_csv(tmp_path / "m.csv", {"gdot": rate, "P": p, "mu": [0.3, 0.35, 0.4]})
    mui = dataset_from_spec({"kind": "mu_I", "file": f, "dimension": 3,
                             "columns": {"shear_rate": "gdot", "pressure": "P"},
                             "units": {"grain_diameter": "1 mm", "density": "2500 kg/m^3"}})
    np.testing.assert_allclose(mui.inertial_number, rate * 1e-3 * np.sqrt(2500.0 / p), rtol=1e-14)
    assert mui.conversion.dimension == 3 and any("mean" in s for s in mui.conversion.steps)
    mui2 = dataset_from_spec({"kind": "mu_I", "file": f, "dimension": 2,
                              "columns": {"shear_rate": "gdot", "pressure": "P"},
                              "units": {"grain_diameter": "1 mm", "grain_mass": "4 mg"}})
    np.testing.assert_allclose(mui2.inertial_number, rate * np.sqrt(4e-6 / p), rtol=1e-14)
    with pytest.raises(InputError, match=r"units.grain_mass \(mean mass of a disk\) is required for 2D"):
        dataset_from_spec({"kind": "mu_I", "file": f, "dimension": 2, "columns": {"shear_rate": "gdot",
                           "pressure": "P"}, "units": {"grain_diameter": "1 mm"}})
    with pytest.raises(InputError, match=r"columns.shear_rate and columns.pressure are dimensional"):
        dataset_from_spec({"kind": "mu_I", "file": f, "columns": {"shear_rate": "gdot", "pressure": "P"}})


# -- 4. a signed friction column --------------------------------------------------------------------------------
def test_signed_mu_column_is_taken_in_magnitude_with_a_warning(tmp_path):
    """tau_xy / sigma_xx changes sign across the chute's centre line: the model's mu is |tau| / P."""
    x = np.linspace(-19.0, 19.0, 39)
    signed = CHUTE["weight"] * x
    _, v = model_profile("chute", CHUTE, x)
    f = _write_csv(tmp_path / "s.csv", {"x": x, "v": v, "txy": signed})
    spec = {"file": f, "geometry": {"type": "chute", **CHUTE}, "columns": {"mu": "txy"},
            "stress": {"source": "measured"}}
    with pytest.warns(UserWarning, match=r"column 'txy' \(mu\) has 19 negative values: .* mu is \|tau\| / P"):
        ds = dataset_from_spec(spec)
    np.testing.assert_array_equal(ds.mu, np.abs(signed))
    res = fit(ds, [], TRUE, **QUIET)
    assert res.success and res.datasets[0].rms < 1e-3
    # item 5: the StressField solve reports no centre speed; the fit reads it from the profile
    ideal = ngflow.solve(ngflow.VerticalChute(width=40.0, weight=0.0175, material=TRUE))
    assert res.datasets[0].summary["center_velocity"] == pytest.approx(ideal.scalars["center_velocity"],
                                                                        rel=1e-3)


# -- 5. silent semantics ----------------------------------------------------------------------------------------
def test_chute_walls_driven_refused_and_min_velocity_warns_min_deficit_drops_the_plug(tmp_path):
    x = np.linspace(-19.5, 19.5, 40)
    _, v = model_profile("chute", CHUTE, x)
    f = _write_csv(tmp_path / "c.csv", {"x": x, "v": v})
    geo = {"type": "chute", **CHUTE}
    with pytest.raises(InputError, match=r"walls.driven does not apply to chute: it has no driving wall"):
        dataset_from_spec({"file": f, "geometry": geo, "walls": {"driven": "zero_flux"}})
    with pytest.warns(UserWarning, match=r"exclude.min_velocity on a chute drops the slow rows next to its walls"):
        slow = dataset_from_spec({"file": f, "geometry": geo, "exclude": {"min_velocity": 0.1}})
    dropped = ~slow.included
    assert np.all(np.abs(x[dropped]) > 15.0)                          # next to the walls, not the plug
    plug = dataset_from_spec({"file": f, "geometry": geo, "exclude": {"min_deficit": 1e-3}})
    left = ~plug.included
    assert np.any(left) and np.all(np.abs(x[left]) < 10.0)            # the plug's centre
    assert set(plug.exclusion) - {""} == {"deficit 1 - v/v_max below exclude.min_deficit"}
    fixed = dataset_from_spec({"file": f, "geometry": geo, "walls": {"fixed": "zero_flux"}})
    assert fixed.case(TRUE).wall.kind == "zero_flux"
    with pytest.raises(InputError, match=r"walls.driven \(bc\[0\] = 'zero_flux'\) does not apply to chute"):
        ProfileDataset(name="c", geometry="chute", parameters=CHUTE, x=x, velocity=v, bc=("zero_flux", "local"))


def test_mu_I_without_errors_warns_and_rms_is_reported_by_kind():
    x = np.linspace(-19.0, 19.0, 20)
    ds, v = model_profile("chute", CHUTE, x)
    ds = dataclasses.replace(ds, velocity=v)
    i = np.linspace(0.01, 0.3, 10)
    mui = MuIDataset("mu-I", i, TRUE.mu_s + TRUE.b * i + 0.01)
    with pytest.warns(UserWarning, match=r"dataset mu-I: mu-I rows without columns.mu_error get sigma = 1"):
        res = fit([ds, mui], [], TRUE, **QUIET)
    kinds = res.rms_by_kind()
    assert kinds["mu_I"] == pytest.approx(0.01, rel=1e-9) and kinds["profile"] < 1e-4
    assert res.to_dict()["rms_by_kind"]["mu_I"] == pytest.approx(0.01, rel=1e-9)
    assert "velocity profiles" in res.summary() and "mu-I (standardised) 0.01" in res.summary()


def test_no_log_of_excluded_rows_with_v_le_0_and_a_floor_independent_local_rms():
    """An annulus whose outer rows the local law leaves static: its floored rms moves with velocity_floor,
    the rms of ln v over the rows it has flowing and the count of static rows do not."""
    x = np.linspace(25.5, 49.5, 40)
    ds, v = model_profile("annular", {"radius": 25.0, "wall_speed": 1.0}, x, "wall")
    v = v.copy()
    v[-1] = -1e-9                                                     # noisy creep through zero, left out
    inc = v > 0
    data = dataclasses.replace(ds, velocity=v, included=inc, exclusion=tuple("" if k else "v <= 0" for k in inc))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = fit(data, [], TRUE, points=POINTS, progress=False, local_fit=True, local_parameters=[])
    rms = {}
    for floor in (1e-3, 1e-6):
        r = fit(data, [], TRUE, points=POINTS, progress=False, local_fit=True, local_parameters=[],
                velocity_floor=floor).local.datasets[0]
        rms[floor] = (r.rms, r.summary["rms_log_flowing"], r.summary["static_rows"])
    assert rms[1e-6][0] > 1.5 * rms[1e-3][0]                          # the floored rms moves with the floor
    assert rms[1e-6][1] == pytest.approx(rms[1e-3][1], rel=1e-12) and rms[1e-6][2] == rms[1e-3][2] > 5
    assert "rows static in the model" in res.local.summary()


def test_plot_legend_names_fixed_parameters():
    from ngflow.plotting.calibration import _param_label

    x = np.linspace(-19.0, 19.0, 20)
    ds, v = model_profile("chute", CHUTE, x)
    res = fit(dataclasses.replace(ds, velocity=v), ["A"], TRUE, **QUIET)
    label = _param_label("nonlocal fit", res)
    assert "A=0.4" in label and "alpha=0.5 fixed" in label and "mu_s=0.26 fixed" in label


# -- 6. tension between datasets ------------------------------------------------------------------------------------
def test_a_dataset_in_tension_is_flagged_in_the_report():
    """Four annular profiles of one material with 2 % uncertainties, one of them scattered by 6 % (a DEM run
    averaged too briefly): fitted jointly, its chi2 per dof is ~9 and it is flagged; the others are not, and
    their chi2 per dof is ~1."""
    out = []
    for k, (noise, R) in enumerate(((0.02, 25.0), (0.02, 30.0), (0.02, 40.0), (0.06, 20.0))):
        params = {"radius": R, "wall_speed": 1.0}
        xr = np.linspace(R + 0.5, 1.8 * R, 30)
        ds, v = model_profile("annular", params, xr, "wall")
        v = v * (1 + noise * np.random.default_rng(10 + k).standard_normal(v.size))
        out.append(dataclasses.replace(ds, name=f"R{R:g}", velocity=v, sigma=np.full(v.size, 0.02)))
    res = fit(out, ["A", "alpha"], BASE, **QUIET)
    report = json.loads(res.to_json())
    assert report["tension"]["in_tension"] == ["R20"]
    t = {d["name"]: d["tension"] for d in report["datasets"]}
    assert t["R20"]["chi2_per_dof"] > 4 and t["R20"]["z"] > 3
    for name in ("R25", "R30", "R40"):
        assert t[name]["z"] < 3 and 0.4 < t[name]["chi2_per_dof"] < 1.8
    assert "R20: 30 rows" in res.summary() and "IN TENSION (> 3 sigma)" in res.summary()
    assert res.summary().count("IN TENSION") == 1
    consistent = fit(out[:3], ["A", "alpha"], BASE, **QUIET)
    assert consistent.tension()["in_tension"] == []


# -- 7. model forms, fitted with the same machinery ---------------------------------------------------------------
@pytest.mark.parametrize("form", ["kk2012", "hk2013", "split", "dynamic"])
def test_each_form_against_the_exact_creep_below_yield(form):
    """Constant mu = 0.2 < mu_s on [0, 10], g(0) = g0, zero flux at 10: below yield g_loc = 0 and every form
    reduces to xi**2 g'' = g, so g = g0 cosh((10 - x)/xi) / cosh(10/xi) with xi of the form: A (2/e)**alpha
    (kk2012), A / e**alpha (hk2013), A_below / e**alpha (split), A / sqrt(e) (dynamic, whose b t_i mu g**2
    term is 1e-9 of the linear one at g0 = 1e-9), e = mu_s - mu."""
    from ngflow.analysis.calibration import form_material

    mat = form_material(dataclasses.replace(TRUE, A_below=None), form)
    e = mat.mu_s - 0.2
    amplitude = mat.A_below if form == "split" else mat.A
    xi = {"kk2012": amplitude * (2 / e) ** mat.alpha, "hk2013": amplitude / e ** mat.alpha,
          "split": amplitude / e ** mat.alpha, "dynamic": amplitude / math.sqrt(e)}[form]
    assert form != "split" or mat.A_below == pytest.approx(0.4 * 2 ** 0.5)
    case = ngflow.StressField(a=0.0, b=10.0, mu=0.2, bc_a=1e-9, bc_b="zero_flux", material=mat)
    res = ngflow.solve(case, method="dynamic-1d" if form == "dynamic" else None, points=400)
    exact = 1e-9 * np.cosh((10.0 - res.x) / xi) / np.cosh(10.0 / xi)
    np.testing.assert_allclose(res.fluidity, exact, rtol=2e-8)
    lengths = ngflow.rheology.cooperativity_length(np.array([0.2]), mat)
    if form != "dynamic":
        assert lengths[0] == pytest.approx(xi, rel=1e-14)


def test_split_form_validated_and_its_amplitudes_fitted_apart():
    """Profiles made with A = 0.4 above yield and A_below = 0.9 below (alpha = 0.5): the split form recovers
    both amplitudes; A_below without the form is refused."""
    with pytest.raises(InputError, match=r'xi_form = "split" needs A_below'):
        dataclasses.replace(BASE, xi_form="split")
    with pytest.raises(InputError, match=r'A_below applies to xi_form = "split" only'):
        dataclasses.replace(BASE, A_below=0.5)
    split = dataclasses.replace(TRUE, xi_form="split", A_below=0.9)
    data = _four_datasets(split)
    res = fit(data, ["A", "alpha", "A_below"], dataclasses.replace(BASE, xi_form="split", A_below=0.5), **QUIET)
    for name, truth in (("A", 0.4), ("alpha", 0.5), ("A_below", 0.9)):
        p = res.parameters[name]
        assert p.determined and abs(p.value / truth - 1) < 0.05 and abs(p.value - truth) < 4 * p.stderr
    with pytest.raises(InputError, match=r'A_below belongs to xi_form = "split"'):
        fit(data, ["A_below"], BASE, **QUIET)


def test_dynamic_form_steady_states_fitted():
    """Profiles of the dynamic form (A = 0.5): its steady states come from solve_dynamic and A is recovered."""
    dyn = dataclasses.replace(TRUE, model="dynamic", A=0.5)
    res = fit(_four_datasets(dyn), ["A"], dataclasses.replace(BASE, model="dynamic"), **QUIET)
    p = res.parameters["A"]
    assert res.success and abs(p.value / 0.5 - 1) < 0.02 and abs(p.value - 0.5) < 4 * p.stderr


# -- 8. model selection by prediction ---------------------------------------------------------------------------
def _four_datasets(material, seed=0):
    """Two annuli, a chute and a planar layer with gravity, 2 % noise and its uncertainty."""
    out = []
    specs = [("annular", {"radius": 50.0, "wall_speed": 2.5}, np.linspace(50.5, 95, 40), "wall"),
             ("chute", CHUTE, np.linspace(-19, 19, 40), "model"),
             ("annular", {"radius": 25.0, "wall_speed": 1.0}, np.linspace(25.5, 45, 30), "wall"),
             ("planar", {"height": 30.0, "weight": 0.02, "wall_speed": 1.0}, np.linspace(0.5, 29, 30), "wall")]
    for k, (g, params, x, unit) in enumerate(specs):
        ds, v = model_profile(g, params, x, unit, material=material)
        v = v * (1 + 0.02 * np.random.default_rng(seed + k).standard_normal(v.size))
        out.append(dataclasses.replace(ds, name=f"{g}-{k}", velocity=v, sigma=np.full(v.size, 0.02)))
    return out


@pytest.fixture(scope="module")
def kk_data():
    return _four_datasets(TRUE)


def test_leave_one_dataset_out_ranks_the_true_form_and_its_nesting_first(kk_data):
    """Data of the kk2012 form: kk2012 and split (which nests it, A_below = A 2**alpha) predict each held-out
    dataset at its noise (rms ~0.02 in ln v); hk2013 and the dynamic form predict worse and rank last; BIC,
    which charges split's extra parameter, prefers kk2012."""
    from ngflow.analysis.calibration import cross_validate

    cv = cross_validate(kk_data, ["A", "alpha"], BASE, points=POINTS, progress=False)
    assert set(cv.ranking()[:2]) == {"kk2012", "split"} and set(cv.ranking()[2:]) == {"hk2013", "dynamic"}
    for form in ("kk2012", "split"):
        assert 0.012 < cv.forms[form]["mean_prediction_rms"] < 0.03
    assert cv.forms["hk2013"]["mean_prediction_rms"] > 1.5 * cv.forms["kk2012"]["mean_prediction_rms"]
    assert min(cv.forms, key=lambda f: cv.forms[f]["bic"]) == "kk2012"
    assert cv.forms["split"]["fitted"] == 3 and cv.forms["dynamic"]["fitted"] == 1
    assert len(cv.predictions) == 16 and all(r["success"] for r in cv.predictions)
    d = json.loads(cv.to_json())
    assert d["ranking"] == cv.ranking() and d["forms"]["kk2012"]["rank"] in (1, 2)
    lines = [ln for ln in cv.table_csv().splitlines() if not ln.startswith("#")]
    assert lines[0] == "form,dataset,prediction_rms,rows,aic,bic,rank" and len(lines) == 17
    assert "1. " in cv.summary() and "prediction rms" in cv.summary()


def test_cross_validation_from_the_fit_config_and_the_cli(tmp_path, kk_data, capsys):
    from ngflow.analysis.calibration import load_fit_config
    from ngflow.cli import main
    from ngflow.io.spec import write_dataset

    for ds in kk_data[:3]:
        write_dataset(ds, tmp_path / f"{ds.name}.toml")
    body = "\n".join(f'[[dataset]]\npath = "{d.name}.toml"' for d in kk_data[:3])
    cfg = tmp_path / "fit.toml"
    cfg.write_text('parameters = ["A", "alpha"]\ncross_validate = "leave-one-dataset-out"\n'
                   f'forms = ["kk2012", "hk2013"]\n[options]\npoints = {POINTS}\nlocal_fit = false\n' + body)
    loaded = load_fit_config(cfg)
    assert loaded["cross_validate"] == {"method": "leave-one-dataset-out", "forms": ["kk2012", "hk2013"]}
    assert main(["fit", str(cfg), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "cross-validation (leave-one-dataset-out)" in out and "1. kk2012" in out
    report = json.loads((tmp_path / "out" / "cross-validation.json").read_text())
    assert report["ranking"] == ["kk2012", "hk2013"]
    assert (tmp_path / "out" / "cross-validation.csv").exists() and (tmp_path / "out" / "cross-validation.png").exists()
    plain = tmp_path / "plain.toml"
    plain.write_text(f'parameters = ["A", "alpha"]\n[options]\npoints = {POINTS}\nlocal_fit = false\n' + body)
    assert main(["fit", str(plain), "--out", str(tmp_path / "o2"), "--no-progress", "--no-plots",
                 "--cross-validate", "hk2013,kk2012"]) == 0
    assert json.loads((tmp_path / "o2" / "cross-validation.json").read_text())["ranking"] == ["kk2012", "hk2013"]
    capsys.readouterr()
    assert main(["fit", str(plain), "--out", str(tmp_path / "o3"), "--cross-validate", "kk"]) == 2
    assert "--cross-validate form must be one of 'kk2012'" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('cross_validate = "k-fold"\n' + body)
    with pytest.raises(InputError, match=r"cross_validate must be one of 'leave-one-dataset-out'"):
        load_fit_config(bad)
    bad.write_text('forms = ["kk2012", "xx"]\n' + body)
    with pytest.raises(InputError, match=r"forms entry must be one of 'kk2012', 'hk2013', 'split', 'dynamic'"):
        load_fit_config(bad)


# -- 9. the example ----------------------------------------------------------------------------------------------
def test_synthetic_dem_example_prints_recovered_parameters_only_when_the_artefacts_are_described(capsys):
    """examples/calibrate_synthetic_dem.py: the described fit recovers A, alpha within 5 %, the chute's wall slip
    within 5 % and the annulus's boundary velocity within 2 %; the naive one misses A by more than 50 %; what
    it prints are the numbers it returns."""
    import pathlib
    import runpy

    path = pathlib.Path(__file__).resolve().parent.parent / "examples" / "calibrate_synthetic_dem.py"
    (na, _), (ga, gal), u, bv = runpy.run_path(str(path))["main"]()
    assert abs(ga / 0.4 - 1) < 0.05 and abs(gal / 0.5 - 1) < 0.05
    assert abs(u / 0.02 - 1) < 0.05 and abs(bv / 0.85 - 1) < 0.02
    assert abs(na / 0.4 - 1) > 0.5
    out = capsys.readouterr().out
    assert f"naive:     A = {na:.3f}" in out and f"described: A = {ga:.3f}" in out and f"alpha = {gal:.3f}" in out
    assert f"chute wall slip u = {u:.4f}" in out and f"boundary velocity = {bv:.3f} V_wall" in out
    assert "column 'txy_over_sxx' (mu) has 40 negative values" in out


def test_slip_residual_and_errors_round_trip_through_the_file_format(tmp_path):
    """write_dataset writes the new velocity keys; read_dataset reads the same dataset back."""
    from ngflow.io.spec import read_dataset, write_dataset

    x = np.linspace(-19.0, 19.0, 20)
    ds, v = model_profile("chute", CHUTE, x, "centre")
    ds = dataclasses.replace(ds, velocity=v, residual="deficit", fixed_wall_velocity=0.01,
                             fixed_wall_velocity_error=0.002)
    write_dataset(ds, tmp_path / "c.toml")
    back = read_dataset(tmp_path / "c.toml")
    for key in ("residual", "fixed_wall_velocity", "fixed_wall_velocity_error", "boundary_velocity"):
        assert getattr(back, key) == getattr(ds, key), key
    assert back.fits_fixed_wall_velocity and not back.fits_boundary_velocity


def test_fit_config_takes_the_form_keys_and_the_fixed_wall_bounds(tmp_path):
    """A [material] table with xi_form = "split" and A_below, A_below among the parameters, a fixed-wall bound;
    a bad bound key names the allowed ones."""
    from ngflow.analysis.calibration import load_fit_config
    from ngflow.io.spec import write_dataset

    x = np.linspace(-19.0, 19.0, 20)
    ds, v = model_profile("chute", CHUTE, x)
    write_dataset(dataclasses.replace(ds, velocity=v, fixed_wall_velocity="fit"), tmp_path / "c.toml")
    cfg = tmp_path / "f.toml"
    cfg.write_text('parameters = ["A", "A_below"]\n[material]\npreset = "kk2012-disks"\nxi_form = "split"\n'
                   'A_below = 0.6\n[bounds]\nfixed_wall_velocity = [1e-4, 0.5]\n[[dataset]]\npath = "c.toml"\n')
    loaded = load_fit_config(cfg)
    assert loaded["material"].xi_form == "split" and loaded["material"].A_below == 0.6
    assert loaded["bounds"]["fixed_wall_velocity"] == [1e-4, 0.5] and "cross_validate" not in loaded
    assert loaded["datasets"][0].fits_fixed_wall_velocity
    cfg.write_text('[bounds]\nwall_velocity = [0.1, 1]\n[[dataset]]\npath = "c.toml"\n')
    with pytest.raises(InputError, match=r"bounds.* boundary_velocity, fixed_wall_velocity"):
        load_fit_config(cfg)
