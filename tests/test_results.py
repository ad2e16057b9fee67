"""Result objects: exports agree with the arrays, writes are atomic, failures are explicit."""

import numpy as np
import pytest

import ngflow
from ngflow.errors import MESSAGES
from ngflow.io.atomic import write_atomic


@pytest.fixture(scope="module")
def result():
    return ngflow.solve(ngflow.AnnularShear(radius=25, wall_speed=2.5), points=400)


def test_fields_obey_the_momentum_balance_the_kinematics_and_the_law(result):
    """Checked against physics, each by an independent route (the paper's constants written out here):

    * torque balance in the annulus, d(r**2 tau)/dr = 0: ``mu = mu_wall (R/r)**2`` with ``P = P_wall``;
    * kinematics: ``v(r) = r int_r^{2R} gamma_dot / s ds`` by scipy's cumulative Simpson rule on the nodes
      (observed 2.5e-7 where v > 1e-8 V), and ``v(R) = V``;
    * eq. (3): ``g_loc = (mu - mu_s)_+ / (b mu) sqrt(P)``; eqs. (1) + (3): above yield the inertial number
      is ``I = (mu - mu_s)/b * g/g_loc`` (the local law scaled by the nonlocal enhancement);
    * eq. (5): ``(1/r)(r g')' = (g - g_loc)/xi**2`` with the Laplacian from a quintic interpolating spline of
      the nodal fluidity, away from the walls and from the yield point where g'' jumps (observed 2.4e-6).
    """
    mu_s, b, amp, alpha = 0.26, 1.05, 0.31, 0.6
    r, radius, speed = result.x, 25.0, 2.5
    assert result.niter >= 1 and result.status == 0 and result.message == MESSAGES[0]
    np.testing.assert_allclose(result.mu, result.scalars["mu_wall"] * (radius / r) ** 2, rtol=1e-14)
    np.testing.assert_array_equal(result.pressure, 1.0)
    from scipy.integrate import cumulative_simpson

    tail = cumulative_simpson((result.shear_rate / r)[::-1], x=-r[::-1], initial=0.0)[::-1]
    moving = result.velocity > 1e-8 * speed
    np.testing.assert_allclose(result.velocity[moving], (r * tail)[moving], rtol=5e-6)
    assert result.velocity[0] == pytest.approx(speed, rel=1e-10) and result.velocity[-1] == 0.0
    excess = result.mu - mu_s
    g_loc = np.maximum(excess, 0.0) / (b * result.mu) * np.sqrt(result.pressure)
    np.testing.assert_allclose(result.local_fluidity, g_loc, rtol=1e-13, atol=1e-15)   # mu - mu_s rounding
    above = excess > 0.01
    np.testing.assert_allclose(result.inertial_number[above],
                               excess[above] / b * result.fluidity[above] / g_loc[above], rtol=1e-9)
    from scipy.interpolate import make_interp_spline

    spline = make_interp_spline(r, result.fluidity, k=5)
    laplacian = spline(r, 2) + spline(r, 1) / r
    inv_xi2 = (np.abs(excess) / np.where(excess < 0.0, 2.0, 1.0)) ** (2 * alpha) / amp ** 2
    r_yield = radius * np.sqrt(result.scalars["mu_wall"] / mu_s)
    away = (np.abs(r - r_yield) > 1.0) & (r > radius + 0.5) & (r < 2 * radius - 0.5)
    assert np.count_nonzero(away) > 200
    np.testing.assert_allclose(laplacian[away], (inv_xi2 * (result.fluidity - g_loc))[away], rtol=1e-5)


def test_dataframe_and_xarray_exports(result):
    df = result.to_dataframe()
    np.testing.assert_array_equal(df["velocity"].to_numpy(), result.velocity)
    ds = result.to_xarray()
    np.testing.assert_array_equal(ds["mu"].values, result.mu)
    assert ds.attrs["mu_wall"] == result.scalars["mu_wall"]


def test_csv_round_trip_is_exact(result, tmp_path):
    path = tmp_path / "r.csv"
    result.to_csv(path)
    data = np.genfromtxt([l for l in path.read_text().splitlines() if not l.startswith("#")], delimiter=",", names=True)
    for name in ngflow.results.PROFILE_FIELDS:
        np.testing.assert_array_equal(data[name], getattr(result, name))


def test_write_atomic_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old")
    with pytest.raises(TypeError):
        write_atomic(target, object())  # not text: fails mid-write
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_csv_onto_a_folder_names_the_folder_and_leaves_nothing(result, tmp_path):
    (tmp_path / "existing").mkdir()
    with pytest.raises(IsADirectoryError) as exc:
        result.to_csv(tmp_path / "existing")
    assert exc.value.filename == str(tmp_path / "existing")
    assert [p.name for p in tmp_path.iterdir()] == ["existing"] and not any((tmp_path / "existing").iterdir())


def test_csv_of_a_failed_solve_says_so_in_its_header(tmp_path):
    res = ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=2.5), maxiter=1, points=200)
    path = tmp_path / "failed.csv"
    res.to_csv(path)
    assert path.read_text().splitlines()[2] == f"# success: False; {res.message}"


def test_non_convergence_is_reported_not_hidden():
    res = ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=2.5), maxiter=1, points=400)
    assert not res.success and res.status == 2 and "no convergence" in res.message
    with pytest.raises(ngflow.ConvergenceError):
        res.raise_for_status()


def test_plot_draws_the_velocity_profile_on_log_axes(result):
    ax = result.plot()
    line = ax.get_lines()[0]
    np.testing.assert_array_equal(line.get_xdata(), result.x[result.velocity > 0])
    np.testing.assert_array_equal(line.get_ydata(), result.velocity[result.velocity > 0])
    assert ax.get_yscale() == "log" and ax.get_xlabel() == "r/d"
    import matplotlib.pyplot as plt

    plt.close(ax.figure)


def test_xarray_and_dataframe_carry_every_field_scalar_and_unit_unchanged(result):
    """Both exports hold the same numbers as the result, bit for bit, for every documented field; xarray's
    coordinate is x, each variable carries its unit, and the scalars and status are attributes; a round
    trip xarray -> DataFrame gives the columns back."""
    fields = ngflow.results.PROFILE_FIELDS
    df = result.to_dataframe()
    assert list(df.columns) == list(fields) and len(df) == result.x.size
    for name in fields:
        np.testing.assert_array_equal(df[name].to_numpy(), getattr(result, name))
    ds = result.to_xarray()
    np.testing.assert_array_equal(ds["x"].values, result.x)
    assert sorted(ds.data_vars) == sorted(set(fields) - {"x"})
    for name in fields:
        np.testing.assert_array_equal(ds[name].values, getattr(result, name))
        assert ds[name].attrs["units"] == fields[name]
    assert ds.attrs["mu_wall"] == result.scalars["mu_wall"]
    assert ds.attrs["wall_shear_stress"] == result.scalars["wall_shear_stress"]
    assert np.isnan(ds.attrs["center_velocity"]) and result.scalars["center_velocity"] is None
    assert ds.attrs["success"] == 1 and ds.attrs["geometry"] == "annular"
    back = ds.to_dataframe().reset_index()
    for name in fields:
        np.testing.assert_array_equal(back[name].to_numpy(), getattr(result, name))


def test_json_round_trip_gives_the_same_numbers(result):
    """``to_json`` writes shortest-repr floats: parsed back, every profile value and scalar is unchanged."""
    import json

    doc = json.loads(result.to_json())
    for name in ngflow.results.PROFILE_FIELDS:
        np.testing.assert_array_equal(np.array(doc["profile"][name], dtype=float), getattr(result, name))
    assert doc["scalars"]["mu_wall"] == result.scalars["mu_wall"] and doc["scalars"]["center_velocity"] is None
    assert doc["parameters"] == {"radius": 25.0, "wall_speed": 2.5, "wall_stress": None, "inner_wall": "local",
                                 "outer_wall": "local"}
    assert doc["residual"] == result.residual and doc["success"] is True
