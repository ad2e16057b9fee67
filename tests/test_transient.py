"""Transient flows (issue 10): exact checks of the time-dependent solver.

(a) homogeneous start-up at fixed mu > mu_s and P is the logistic g(t) = g_loc / [1 + (g_loc/g0 - 1)
    exp(-(mu - mu_s) t / t0)]; below yield g decays at (mu_s - mu)/t0; the kk2012 form relaxes at 1/t0;
(b) small perturbations of rest grow at sigma_n = [(mu - mu_s) - A^2 d^2 k_n^2] / t0, k_n = (2n - 1) pi / (2H)
    (g = 0 at one wall, zero flux at the other);
(c) a start-up ends on the steady solution of the same form on the same nodes (to 1e-5 in velocity);
(d) the observed temporal order is 2 (BDF2);
(e) cessation: the flow decays once the drive stops; H_stop by bisection on arrest matches the eigenvalue.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import ngflow
from ngflow import rheology as rh
from ngflow.analysis import threshold as th
from ngflow.cases import InclinedLayer
from ngflow.errors import MESSAGES
from ngflow.numerics.quadrature import integral_weights
from ngflow.solvers import transient as tr
from ngflow.solvers.dynamic import case_mesh, solve_dynamic
from ngflow.solvers.steady import solve_steady

BEADS = ngflow.MATERIALS["glass-beads-dynamic"]
#: the disks in the dynamic form (its dg/dt factor never vanishes: cheap start-ups for the interface tests)
DISKS_DYNAMIC = dataclasses.replace(ngflow.MATERIALS["kk2012-disks"], model="dynamic", alpha=0.5, xi_form="hk2013",
                                    name="")


def ramp(t):
    """Wall speed 1 reached smoothly, 1 - exp(-t^2) (an impulsive start sends a stress wave)."""
    return -math.expm1(-t * t)


def layer(material, stress, top="zero_flux", bottom="zero_flux", height=4.0):
    return ngflow.PlanarShear(height=height, wall_stress=stress, material=material, top_wall=top, bottom_wall=bottom)


# --- (a) homogeneous flow ----------------------------------------------------------------------------------

@pytest.mark.parametrize("material, stress, g0, t_end, rtol", [
    (BEADS, 0.5, 1e-4, 120.0, 1e-3),                                  # start-up: the logistic
    (BEADS, 0.3, 1e-3, 30.0, 1e-3),                                   # below yield: exponential decay
    (dataclasses.replace(BEADS, model="kk2012", t0=0.5), 0.5, 1e-4, 6.0, 1e-4),   # kk2012: relaxation at 1/t0
])
def test_homogeneous_flow_follows_the_closed_form(material, stress, g0, t_end, rtol):
    """Uniform stress (stress drive, negligible inertia) between zero-flux walls: g stays uniform and follows
    rheology.homogeneous_fluidity (the logistic / exponential laws) at every saved time."""
    times = np.linspace(0.0, t_end, 9)
    res = tr.solve_transient(layer(material, stress), t_end, points=12, seed=g0, density=1e-6, rtol=1e-6,
                             atol=1e-12, save_times=times)
    assert res.success and res.status == 23 and res.message == MESSAGES[23]
    exact = rh.homogeneous_fluidity(times, g0, stress, 1.0, material)
    np.testing.assert_allclose(res.fluidity, np.broadcast_to(exact[:, None], res.fluidity.shape), rtol=rtol)
    assert np.max(np.ptp(res.fluidity, axis=1) / np.max(res.fluidity, axis=1)) < 1e-5
    if material.model == "dynamic" and stress > material.mu_s:
        # the logistic's saturation: g -> g_loc, and the rate of the early exponential phase is (mu - mu_s)/t0
        assert res.fluidity[-1, 0] == pytest.approx(rh.local_fluidity(stress, 1.0, material), rel=3e-3)
    elif material.model == "dynamic":
        rate = math.log(res.fluidity[-1, 0] / res.fluidity[-3, 0]) / (times[-1] - times[-3])
        assert rate == pytest.approx(-(material.mu_s - stress) / material.t0, rel=2e-3)


# --- (b) linear growth rates ---------------------------------------------------------------------------------

@pytest.mark.parametrize("second", [2, 3])
def test_growth_rates_of_small_perturbations_of_rest(second):
    """g = 0 at the bottom wall (y = H), zero flux at the top: modes sin(k_n (H - y)) grow or decay at sigma_n.
    The start is eps (mode 1 + 0.3 mode n) (g >= 0); each mode's amplitude is projected out at t = 0 and T."""
    height, stress, eps, t_end = 10.0, 0.45, 1e-10, 20.0
    case = layer(BEADS, stress, top="zero_flux", bottom=0.0, height=height)
    x = case_mesh(case, 200, 0.05)
    q = integral_weights(x)
    k = [(2 * n - 1) * math.pi / (2 * height) for n in (1, second)]
    modes = [np.sin(kn * (height - x)) for kn in k]
    start = tr.TransientState(0.0, np.zeros(x.size), eps * (modes[0] + 0.3 * modes[1]), np.full(x.size - 1, stress))
    res = tr.solve_transient(case, t_end, mesh=x, initial=start, rtol=1e-8, atol={"fluidity": 1e-24})
    assert res.success
    for mode, kn in zip(modes, k):
        amplitude = [q @ (g * mode) / (q @ mode ** 2) for g in (res.fluidity[0], res.fluidity[-1])]
        rate = math.log(amplitude[1] / amplitude[0]) / t_end
        sigma = rh.linear_growth_rate(stress, kn, BEADS)
        assert rate == pytest.approx(sigma, rel=2e-5), (kn, rate, sigma)
    assert (rh.linear_growth_rate(stress, k[1], BEADS) < 0) == (second == 3)    # mode 3 decays, mode 2 grows


# --- (c) start-up to the steady state ----------------------------------------------------------------------

def test_annular_start_up_ends_on_the_steady_solution():
    """kk2012 disks, wall speed ramped to 1: the end state is solve_steady's on the same nodes."""
    case = ngflow.AnnularShear(radius=20, wall_speed=1.0)
    res = tr.solve_transient(case, 600.0, points=120, wall_speed=ramp, stop_when_steady=1e-9, rtol=1e-5)
    assert res.success and res.status == 24, res.message
    ref = solve_steady(case, mesh=res.x)
    assert np.max(np.abs(res.velocity[-1] - ref.velocity)) < 1e-5 * ref.velocity.max()
    assert res.series["wall_shear_stress"][-1] == pytest.approx(ref.scalars["wall_shear_stress"], rel=1e-6)
    assert res.series["drive_velocity"][-1] == 1.0


def test_planar_start_up_with_gravity_ends_on_the_steady_solution():
    """kk2012 disks, planar shear with gravity (P grows with depth), wall speed ramped to 1."""
    case = ngflow.PlanarShear(height=20, weight=0.05, wall_speed=1.0)
    res = tr.solve_transient(case, 2000.0, points=100, wall_speed=ramp, stop_when_steady=1e-9, rtol=1e-5)
    assert res.success and res.status == 24, res.message
    ref = solve_steady(case, mesh=res.x)
    assert np.max(np.abs(res.velocity[-1] - ref.velocity)) < 1e-5 * ref.velocity.max()
    np.testing.assert_allclose(res.pressure[-1], 1.0 + 0.05 * res.x, rtol=1e-14)


def test_chute_switched_on_from_rest_ends_on_the_steady_solution():
    """kk2012 disks, gravity on at t = 0 on a chute at rest: the centre velocity is the steady solver's."""
    case = ngflow.VerticalChute(width=20, weight=0.05)
    res = tr.solve_transient(case, 400.0, points=100, stop_when_steady=1e-9, rtol=1e-5)
    assert res.success, res.message
    ref = solve_steady(case, mesh=res.x[res.x >= 0.0])
    np.testing.assert_allclose(res.velocity[-1], ref.velocity, atol=1e-5 * ref.velocity.max())
    np.testing.assert_allclose(res.velocity[-1], res.velocity[-1][::-1], rtol=1e-14)      # mirrored
    assert res.series["drive_velocity"][-1] == pytest.approx(ref.scalars["center_velocity"], rel=1e-5)


def test_incline_starts_from_a_seed_and_ends_on_the_dynamic_steady_state():
    """Dynamic glass beads above H_stop, a fluidity seed at rest: flow starts and settles on solve_dynamic's
    state on the same nodes (the free surface, where P = 0, included)."""
    case = InclinedLayer(thickness=8, angle=25)
    res = tr.solve_transient(case, 2000.0, points=100, seed=1e-3, stop_when_steady=1e-9, rtol=1e-5)
    assert res.success, res.message
    ref = solve_dynamic(case, mesh=res.x)
    assert np.max(np.abs(res.velocity[-1] - ref.velocity)) < 1e-5 * ref.velocity.max()
    assert np.all(res.fluidity >= 0.0)


# --- (d) temporal order ---------------------------------------------------------------------------------------

def test_temporal_order_is_two_on_the_logistic():
    case = layer(BEADS, 0.5)
    exact = rh.homogeneous_fluidity(40.0, 1e-3, 0.5, 1.0, BEADS)
    errors = [abs(tr.solve_transient(case, 40.0, points=8, seed=1e-3, density=1e-6, fixed_step=h).fluidity[-1, 0]
                  - exact) for h in (0.8, 0.4, 0.2)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 2.0) < 0.15), orders


def test_temporal_order_is_two_on_a_coupled_start_up():
    """Annular start-up of the dynamic form (momentum, elasticity and fluidity coupled), fixed steps against a
    run 16x finer."""
    case = ngflow.AnnularShear(radius=10, wall_speed=1.0, material=DISKS_DYNAMIC)
    kwargs = dict(points=30, wall_speed=ramp, shear_modulus=1e3, seed=1e-2)
    ref = tr.solve_transient(case, 2.0, fixed_step=0.02 / 16, **kwargs).velocity[-1]
    errors = [np.max(np.abs(tr.solve_transient(case, 2.0, fixed_step=h, **kwargs).velocity[-1] - ref))
              for h in (0.04, 0.02)]
    assert 1.85 < math.log2(errors[0] / errors[1]) < 2.3, errors


# --- (e) cessation and arrest ---------------------------------------------------------------------------------

def test_cessation_when_the_wall_stops():
    """Steady annular flow of the dynamic form; the wall stops at t = 2: the material stops (v -> 0) and g -> 0."""
    case = ngflow.AnnularShear(radius=10, wall_speed=0.5, material=DISKS_DYNAMIC)
    res = tr.solve_transient(case, 300.0, points=60, initial="steady", wall_speed=tr.StepChange(0.5, 0.0, at=2.0),
                             save_times=[0.0, 1.9, 10.0, 100.0, 300.0])
    assert res.success, res.message
    v_max = np.max(np.abs(res.velocity), axis=1)
    g_max = np.max(res.fluidity, axis=1)
    assert v_max[1] == pytest.approx(0.5) and res.series["drive_velocity"][2] == 0.0
    assert v_max[-1] < 1e-6 * v_max[0]
    assert np.all(np.diff(g_max[1:]) < 0.0) and g_max[-1] < 1e-4 * g_max[0]


def test_chute_stops_when_gravity_is_switched_off():
    case = ngflow.VerticalChute(width=20, weight=0.05)
    res = tr.solve_transient(case, 200.0, points=60, initial="steady", body_force=tr.StepChange(1.0, 0.0, at=1.0),
                             save_times=[0.0, 200.0])
    assert res.success
    assert np.max(np.abs(res.velocity[-1])) < 1e-6 * np.max(res.velocity[0])


def test_stopping_height_by_arrest_matches_the_eigenvalue():
    """Bisection on arrest in transient runs (full solver, P = 0 surface) against the eigenvalue H_stop."""
    h_eig = th.stopping_height(25.0)
    h_run = th.stopping_height_by_arrest(25.0, bracket=(0.95 * h_eig, 1.05 * h_eig), tol=2e-3)
    assert h_run == pytest.approx(h_eig, rel=3e-3)


# --- the interface -----------------------------------------------------------------------------------------------

def test_result_exports_fields_series_and_units(tmp_path):
    import xarray as xr

    case = ngflow.AnnularShear(radius=10, wall_speed=1.0, material=DISKS_DYNAMIC)
    res = tr.solve_transient(case, 2.0, points=20, wall_speed=ramp, save_every=0.5, seed=1e-2)
    np.testing.assert_allclose(res.time, [0.0, 0.5, 1.0, 1.5, 2.0])
    ds = res.to_xarray()
    assert ds["velocity"].dims == ("time", "x") and ds["velocity"].shape == (5, 20)
    assert ds["fluidity"].attrs["units"] == "1/t_i" and ds["wall_shear_stress"].dims == ("time",)
    path = tmp_path / "run.nc"
    res.to_netcdf(path)
    back = xr.open_dataset(path, engine="scipy")
    np.testing.assert_allclose(back["shear_stress"].values, res.shear_stress)
    back.close()
    res.to_csv(tmp_path / "run.csv")
    lines = (tmp_path / "run.csv").read_text().splitlines()
    assert lines[0].startswith("# ngflow transient run: annular") and lines[4].startswith("time,x,velocity")
    assert len(lines) == 5 + 5 * 20
    assert res.to_dataframe().shape[0] == 100
    assert res.final()["velocity"][0] == ramp(2.0)


def test_observers_limits_and_registration():
    case = ngflow.AnnularShear(radius=10, wall_speed=1.0, material=DISKS_DYNAMIC)
    seen = []
    res = tr.solve_transient(case, 2.0, points=20, wall_speed=ramp,
                             observers=[tr.Progress(lambda t, s: seen.append(t))])
    assert seen and seen[0] > 0.0 and isinstance(res, ngflow.results.transient.TransientResult)
    stop = tr.solve_transient(case, 2.0, points=20, wall_speed=ramp, observers=[lambda p, t, h, a, b: t > 0.5])
    assert stop.success and stop.status == 27 and 0.5 < stop.scalars["t_final"] < 2.0
    short = tr.solve_transient(case, 2.0, points=20, wall_speed=ramp, max_steps=3)
    assert not short.success and short.status == 26 and short.message == MESSAGES[26]
    assert ngflow.METHODS["transient-1d"] is tr.solve_transient
    assert ngflow.solve(case, method="transient-1d", t_end=0.5, points=20, wall_speed=ramp).success


@pytest.mark.parametrize("kwargs, words", [
    (dict(t_end=-1.0), "t_end must be > 0"),
    (dict(t_end=1.0, initial="moving"), "initial must be 'rest', 'steady'"),
    (dict(t_end=1.0, seed=-1.0), "seed must be >= 0"),
    (dict(t_end=1.0, body_force=False), "body_force applies to cases driven by gravity"),
    (dict(t_end=1.0, wall_speed=1.0, wall_stress=0.5), "at most one of wall_speed and wall_stress"),
    (dict(t_end=1.0, density=0.0), "density must be > 0"),
    (dict(t_end=1.0, atol={"speed": 1.0}), "atol keys must be among"),
    (dict(t_end=1.0, save_times=[0.5, 3.0]), r"save_times must be finite times in \[0, t_end"),
    (dict(t_end=1.0, mesh=np.linspace(0, 1, 10)), "mesh must span"),
])
def test_bad_inputs_are_refused_by_name(kwargs, words):
    with pytest.raises(ValueError, match=words):
        tr.solve_transient(ngflow.AnnularShear(radius=10, wall_speed=1.0), points=20, **kwargs)


def test_wall_drives_are_refused_on_gravity_cases_and_unbalanced_fields():
    with pytest.raises(ValueError, match="use body_force"):
        tr.solve_transient(ngflow.VerticalChute(width=20, weight=0.05), 1.0, points=20, wall_speed=1.0)
    field = ngflow.StressField(a=0.0, b=10.0, mu=lambda x: 0.3 + 0.01 * x, wall_speed=1.0)
    with pytest.raises(ValueError, match="stress field in equilibrium without a body force"):
        tr.solve_transient(field, 1.0, points=20)


# --- the command line ------------------------------------------------------------------------------------------

def test_cli_transient_runs_writes_and_stops(capsys, tmp_path):
    import xarray as xr

    from ngflow.cli import main

    nc, csv = tmp_path / "run.nc", tmp_path / "run.csv"
    code = main(["transient", "annular", "--radius", "10", "--wall-speed", "1", "--material", "kk2012-disks",
                 "--t-end", "20", "--ramp", "1", "--stop-at", "10", "--points", "30", "--save-every", "5",
                 "--netcdf", str(nc), "--csv", str(csv)])
    out = capsys.readouterr().out
    assert code == 0 and "integrated to the final time" in out and str(nc) in out
    with xr.open_dataset(nc, engine="scipy") as ds:
        np.testing.assert_allclose(ds["time"].values, [0, 5, 10, 15, 20])
        assert ds["drive_velocity"].values[1] == pytest.approx(1.0, rel=1e-10)
        assert ds["drive_velocity"].values[-1] == 0.0
    assert csv.read_text().startswith("# ngflow transient run: annular")
    code = main(["transient", "incline", "--thickness", "6", "--angle", "25", "--t-end", "5", "--seed", "1e-3",
                 "--points", "30"])
    assert code == 0 and "model dynamic" in capsys.readouterr().out


def test_cli_transient_bad_input_is_one_line_and_status_2(capsys):
    from ngflow.cli import main

    assert main(["transient", "annular", "--radius", "10", "--wall-speed", "1", "--t-end", "-1"]) == 2
    err = capsys.readouterr().err
    assert "t_end must be > 0" in err and err.count("\n") == 1
    with pytest.raises(SystemExit):
        main(["transient", "chute", "--width", "20", "--weight", "0.05", "--t-end", "1", "--ramp", "1"])
    assert "unrecognized arguments: --ramp" in capsys.readouterr().err
