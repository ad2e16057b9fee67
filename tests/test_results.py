"""Result objects: exports agree with the arrays, writes are atomic, failures are explicit."""

import numpy as np
import pytest

import ngflow
from ngflow.errors import MESSAGES
from ngflow.io.atomic import write_atomic


@pytest.fixture(scope="module")
def result():
    return ngflow.solve(ngflow.AnnularShear(radius=25, wall_speed=2.5), points=400)


def test_fields_are_consistent(result):
    np.testing.assert_allclose(result.shear_rate, result.mu * result.fluidity, rtol=1e-15)
    np.testing.assert_allclose(result.inertial_number, result.shear_rate / np.sqrt(result.pressure), rtol=1e-15)
    assert result.niter >= 1 and result.status == 0 and result.message == MESSAGES[0]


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
