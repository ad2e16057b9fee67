"""The shared result face: steady and time-dependent results export through one path."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pytest

import ngflow
from ngflow.results.base import FieldResult


@dataclass
class _Transient(FieldResult):
    """A minimal time-dependent result: g(t, x) = exp(-t) sin(pi x)."""

    case: Any
    x: np.ndarray
    time: np.ndarray
    fluidity: np.ndarray
    scalars: dict
    success: bool = True
    status: int = 0
    message: str = "ok"

    FIELDS: ClassVar[dict] = {"x": "d", "fluidity": "1/t_i"}


def test_time_axis_gives_two_dimensional_fields():
    pytest.importorskip("xarray")
    x = np.linspace(0.0, 1.0, 11)
    t = np.array([0.0, 0.5, 1.0])
    g = np.exp(-t)[:, None] * np.sin(np.pi * x)[None, :]
    res = _Transient(case=ngflow.PlanarShear(height=1.0, wall_speed=1.0), x=x, time=t, fluidity=g,
                     scalars={"decay": 1.0})
    ds = res.to_xarray()
    assert ds["fluidity"].dims == ("time", "x")
    np.testing.assert_array_equal(ds["fluidity"].sel(time=0.5).values, g[1])
    assert ds["fluidity"].attrs["units"] == "1/t_i" and ds.attrs["decay"] == 1.0
    df = res.to_dataframe()
    assert len(df) == t.size * x.size
    row = df[(df.time == 1.0) & np.isclose(df.x, 0.5)]
    assert row.fluidity.item() == pytest.approx(np.exp(-1.0))


def test_steady_result_round_trips_through_xarray_and_pandas():
    pytest.importorskip("xarray")
    res = ngflow.solve(ngflow.AnnularShear(radius=20, wall_speed=1.0), points=300)
    ds = res.to_xarray()
    assert ds["velocity"].dims == ("x",) and ds.attrs["status"] == res.status
    np.testing.assert_array_equal(ds["velocity"].values, res.velocity)
    np.testing.assert_array_equal(res.to_dataframe()["mu"].to_numpy(), res.mu)
    assert ds["velocity"].attrs["units"].startswith("d/t_i")


def test_solve_dispatches_on_the_case():
    case = ngflow.PlanarShear(height=10.0, wall_speed=1.0)
    assert ngflow.solve(case, points=200).scalars["mu_wall"] == \
        ngflow.solve(case, method="steady-1d", points=200).scalars["mu_wall"]
    with pytest.raises(ngflow.InputError, match="case must be a FlowCase"):
        ngflow.solve(object())
    with pytest.raises(ngflow.InputError, match="method must be one of"):
        ngflow.solve(case, method="nope")
