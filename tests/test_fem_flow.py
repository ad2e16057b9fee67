"""The coupled steady flow (velocity, pressure, fluidity; ngflow.fem.flow) against the 1D annular solution.

The annular cell R <= r <= 2R, inner wall moving at V (no slip), outer wall fixed, mean pressure 1: its
exact solution is the 1D one, ``ngflow.solve(AnnularShear(radius=R, wall_speed=V))`` (P = 1 uniform, the
stress tau = S (R/r)**2, azimuthal velocity). The finite-element wall stress is the driven wall's reaction
(the momentum residual tested with a lifting of the wall velocity), compared with the 1D ``S``.
"""

from __future__ import annotations

import numpy as np
import pytest

ngsolve = pytest.importorskip("ngsolve", reason="the finite-element solver needs NGSolve (pip install 'ngflow[fem]')")

from scipy.interpolate import CubicSpline  # noqa: E402

import ngflow  # noqa: E402
from ngflow import fem  # noqa: E402
from ngflow.errors import InputError  # noqa: E402

R = 10.0


def _cell(speed, inner="local", outer="zero_flux", **kw):
    x, y = ngsolve.x, ngsolve.y
    r = ngsolve.sqrt(x * x + y * y)
    return fem.FlowProblem(fem.geometry.annulus(R, 2 * R), walls={"inner": (-speed * y / r, speed * x / r),
                                                                  "outer": (0.0, 0.0)},
                           driven_wall="inner", fluidity={"inner": inner, "outer": outer}, **kw)


@pytest.mark.parametrize("speed, maxh", [(0.25, 1.5), (0.05, 1.0)])   # measured 4.9e-5 and 4.0e-4 in S
def test_annular_cell_wall_stress_velocity_and_fluidity_match_1d(speed, maxh):
    ref = ngflow.solve(ngflow.AnnularShear(radius=R, wall_speed=speed, outer_wall="zero_flux"), points=4000)
    res = ngflow.solve(_cell(speed), order=3, maxh=maxh)
    assert res.success, res.message
    assert res.niter <= 5   # Newton from the initial state: 2-3 steps measured
    s_1d = ref.scalars["wall_shear_stress"]
    assert abs(res.scalars["wall_shear_stress"] - s_1d) < 1e-3 * s_1d, (res.scalars, s_1d)
    assert abs(res.scalars["mean_pressure"] - 1.0) < 1e-12
    # the fields: g and |u| against the 1D profiles, P uniform
    g_1d, v_1d = CubicSpline(ref.x, ref.fluidity), CubicSpline(ref.x, ref.velocity)
    assert res.compare(lambda x, y: g_1d(np.hypot(x, y)))["relative_l2"] < 2e-3
    pts = np.array([[11.0, 0.0], [0.0, -13.0], [-12.0, 9.0], [17.0, 8.0]])
    speed_fe = np.hypot(*res.evaluate(pts, "velocity").T)
    np.testing.assert_allclose(speed_fe, v_1d(np.hypot(*pts.T)), rtol=5e-3)
    np.testing.assert_allclose(res.evaluate(pts, "pressure"), 1.0, atol=5e-3)


def test_zero_flux_walls_and_p2_elements():
    speed = 0.25
    ref = ngflow.solve(ngflow.AnnularShear(radius=R, wall_speed=speed, inner_wall="zero_flux",
                                           outer_wall="zero_flux"), points=4000)
    res = ngflow.solve(_cell(speed, inner="zero_flux"), order=2, maxh=2.0, refinements=1)
    assert res.success
    s_1d = ref.scalars["wall_shear_stress"]
    assert abs(res.scalars["wall_shear_stress"] - s_1d) < 1e-3 * s_1d   # measured 4.4e-4


def test_newton_iteration_limit_is_a_failed_result():
    res = ngflow.solve(_cell(0.25), order=2, maxh=3.0, maxiter=1, tol=1e-14)
    assert not res.success and res.status == 32 and "iteration limit" in res.message


def test_flow_result_exports(tmp_path):
    res = ngflow.solve(_cell(0.25), order=2, maxh=3.0)
    df = res.to_dataframe()
    assert list(df.columns) == ["vertex", "x", "y", "velocity_x", "velocity_y", "pressure", "fluidity", "mu",
                                "shear_rate"]
    inner = np.hypot(df.x, df.y) < R + 1e-9
    np.testing.assert_allclose(np.hypot(df.velocity_x, df.velocity_y)[inner], 0.25, rtol=1e-4)   # the P3 projection of V e_theta
    res.to_vtu(tmp_path / "cell.vtu")
    assert (tmp_path / "cell.vtu").stat().st_size > 0 and len(list(tmp_path.iterdir())) == 1


@pytest.mark.parametrize("change, match", [
    ({"driven_wall": "middle"}, "driven_wall must be one of the walls"),
    ({"driven_wall": "outer", "walls": {"outer": (0.0, 0.0), "inner": (0.0, 0.0)}}, "must move"),
    ({"pressure": 0.0}, "pressure must be > 0"),
    ({"walls": {"inner": (1.0, 0.0), "outer": (0.0, 0.0), "top": (0.0, 0.0)}}, "walls must name every boundary"),
    ({"walls": {"inner": "fast", "outer": (0.0, 0.0)}}, r"walls\['inner'\] must be a velocity"),
    ({"fluidity": {"inner": "sticky"}}, r"fluidity\['inner'\] must be"),
])
def test_bad_flow_problems_are_refused(change, match):
    base = dict(geometry=fem.geometry.annulus(R, 2 * R), walls={"inner": (1.0, 0.0), "outer": (0.0, 0.0)},
                driven_wall="inner")
    with pytest.raises(InputError, match=match):
        ngflow.solve(fem.FlowProblem(**{**base, **change}), maxh=3.0)


@pytest.mark.parametrize("options, match", [
    ({"order": 1}, "order must be an integer in"),
    ({"regularisation": 0.1}, "regularisation must be in"),
    ({"refinements": 9}, "refinements must be an integer in"),
    ({"maxiter": 0}, "maxiter must be an integer >= 1"),
])
def test_bad_flow_options_are_refused(options, match):
    with pytest.raises(InputError, match=match):
        ngflow.solve(_cell(0.25), **{"maxh": 3.0, **options})
