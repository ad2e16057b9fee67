"""The silo (issue 9, item 4): ngflow.fem.Silo's steady drainage, and what the first attempt left in the solvers.

The silo tests (below) solve a small silo (W = 12, H = 8, D = 4, 527 dofs, ~3 s) and assert what can fail:
the steady state's mass balance, the flow rate's convergence as the pressure floor is refined, a stagnant
corner, the local law beside the nonlocal one, a failed march reported as such, and the refused inputs.

The first attempt's leftover: a fluidity wall value from a kinked field.

The coupled solve's initial state gives the fluidity solve a pressure held above a floor,
``IfPos(p - floor, p, floor)`` of a grid function ``p``; near a silo's orifice ``p`` is negative, and the
"local" wall value ``g_loc(mu, P)`` is computed from ``P`` projected into H1, whose projection dips below 0
there. ``g_loc ~ sqrt(P)`` was then NaN on the wall and the whole field non-finite (status 3). Both
projected fields are now held at ``>= 0`` (``g_loc(mu, 0) = 0``, the exact value for a vanishing pressure).
"""

from __future__ import annotations

import numpy as np
import pytest

ngsolve = pytest.importorskip("ngsolve", reason="the finite-element solver needs NGSolve (pip install 'ngflow[fem]')")

import ngflow  # noqa: E402
from ngflow import fem  # noqa: E402
from ngflow import rheology as rh  # noqa: E402


def test_a_local_wall_under_a_floored_grid_function_pressure_gives_a_finite_field():
    mesh = ngsolve.Mesh(fem.geometry.rectangle(0.0, 4.0, 0.0, 4.0).GenerateMesh(maxh=1.0))
    q = ngsolve.GridFunction(ngsolve.H1(mesh, order=1))
    q.Set(ngsolve.y - 0.02)                      # negative next to the bottom wall
    pressure = ngsolve.IfPos(q - 1e-3, q, 1e-3)  # held above a floor: a kink inside the bottom elements
    problem = fem.FluidityProblem(mesh, mu=0.6, pressure=pressure, boundary={"bottom": "local"})
    # the projection the wall value is computed from does dip below 0 on the wall (measured -0.02)
    projected = ngsolve.GridFunction(ngsolve.H1(mesh, order=2))
    projected.Set(pressure)
    xs = np.linspace(0.0, 4.0, 41)
    assert min(projected(mesh(x, 0.0)) for x in xs) < 0.0
    res = ngflow.solve(problem, order=2)
    assert res.success and res.status == 1, res.message
    assert np.isfinite(res.fluidity).all()
    # on the wall g = g_loc(mu, max(P_h, 0)) at the vertices; above it the field is positive
    bottom = res.y < 1e-12
    with np.errstate(invalid="ignore"):   # the law's dg_loc/dP = g/(2P) is 0/0 at P = 0 (g_loc itself is 0)
        wall = rh.local_fluidity(np.full(bottom.sum(), 0.6), np.maximum(
            [projected(mesh(x, 0.0)) for x in res.x[bottom]], 0.0), res.problem.material)
    np.testing.assert_allclose(res.fluidity[bottom], wall, atol=1e-9)
    assert res.fluidity[res.y > 1.0].min() > 0.0


# -- a flow driven by its weight alone (driven_wall=None), as a silo is ------------------------------------

W, WG = 20.0, 0.04   # the chute of tests/test_fem_fluidity.py: wall friction WG W/2 = 0.4 > mu_s


def test_gravity_driven_periodic_chute_matches_the_1d_vertical_chute():
    """Rough fixed walls y = -W/2, W/2, periodic in x (the flow direction), gravity WG along +x, mean P 1,
    no driven wall. Exact: u = (v(y), 0), P = 1, the 1D VerticalChute(width=W, weight=WG) profile; the
    Newtonian stress WG |y| is already the exact one, so the initial state is the answer's fluidity.
    Measured (P3, maxh 1, 1 455 dofs): 2 Newton steps, velocity 9.2e-5 of the centre speed, g 1.0e-4
    relative L2, |v_y| 4e-7, P within 1.2e-5 of 1."""
    from scipy.interpolate import CubicSpline

    ref = ngflow.solve(ngflow.VerticalChute(width=W, weight=WG, wall="local"), points=4000)
    problem = fem.FlowProblem(fem.geometry.rectangle(0.0, 2.0, -W / 2, W / 2, periodic=True),
                              walls={"bottom": (0.0, 0.0), "top": (0.0, 0.0)}, driven_wall=None,
                              body_force=(WG, 0.0), fluidity={"bottom": "local", "top": "local"})
    res = ngflow.solve(problem, order=3, maxh=1.0)
    assert res.success, res.message
    assert res.niter <= 4
    assert res.scalars["wall_shear_stress"] is None and res.extra["initial_wall_stress"] is None
    v_1d, g_1d = CubicSpline(ref.x, ref.velocity), CubicSpline(ref.x, ref.fluidity)
    ys = np.linspace(-W / 2 + 1e-3, W / 2 - 1e-3, 201)
    for x in (0.3, 1.4):
        u = res.evaluate(np.column_stack([np.full_like(ys, x), ys]), "velocity")
        assert np.max(np.abs(u[:, 0] - v_1d(ys))) < 1e-3 * ref.scalars["center_velocity"]
        assert np.max(np.abs(u[:, 1])) < 1e-5 * ref.scalars["center_velocity"]
    assert res.compare(lambda x, y: g_1d(y))["relative_l2"] < 1e-3
    np.testing.assert_allclose(res.evaluate(np.array([[0.5, 0.0], [1.5, 9.0]]), "pressure"), 1.0, atol=1e-4)


def test_a_flow_without_driven_wall_needs_a_load():
    from ngflow.errors import InputError

    problem = fem.FlowProblem(fem.geometry.rectangle(0.0, 2.0, 0.0, 4.0, periodic=True),
                              walls={"bottom": (0.0, 0.0), "top": (0.0, 0.0)}, driven_wall=None)
    with pytest.raises(InputError, match="driven_wall=None needs a body force or a prescribed traction"):
        ngflow.solve(problem, order=2, maxh=1.0)


CHUTE_CASE = """\
kind = "flow"
label = "vertical chute, periodic along the flow"

[geometry]
shape = "rectangle"
x0 = 0.0
x1 = 2.0
y0 = -10.0
y1 = 10.0
periodic = true

[flow]                      # no driven_wall: gravity along +x drives it
body_force = [0.04, 0.0]

[boundary.bottom]
velocity = [0.0, 0.0]
fluidity = "local"
[boundary.top]
velocity = [0.0, 0.0]
fluidity = "local"

[solve]
order = 3
maxh = 1.0
"""


def test_a_case_file_without_driven_wall_runs_the_gravity_driven_chute(tmp_path, capsys):
    import csv
    import json

    from ngflow.cli import main

    case = tmp_path / "chute.toml"
    case.write_text(CHUTE_CASE)
    out = tmp_path / "out"
    code = main(["fem", str(case), "--out", str(out), "--no-plots", "--quiet"])
    stdout = capsys.readouterr().out
    assert code == 0 and "wall_shear_stress = None" in stdout
    summary = json.loads((out / "scalars.json").read_text())
    assert summary["success"] is True and summary["scalars"]["wall_shear_stress"] is None
    ref = ngflow.solve(ngflow.VerticalChute(width=W, weight=WG, wall="local"), points=4000)
    with open(out / "vertices.csv") as fh:
        rows = list(csv.DictReader(fh))
    y = np.array([float(r["y"]) for r in rows])
    vx = np.array([float(r["velocity_x"]) for r in rows])
    v_1d = np.interp(y, ref.x, ref.velocity)
    assert np.max(np.abs(vx - v_1d)) < 1e-3 * ref.scalars["center_velocity"]


# -- the silo draining through an orifice (ngflow.fem.Silo, issue 9 item 4) ----------------------------------

SMALL = dict(orifice=4.0, width=12.0, height=8.0)   # a small silo: W = 12, H = 8, D = 4 (527 dofs at these sizes)
MESH = dict(maxh=1.5, orifice_maxh=0.4)


@pytest.fixture(scope="module")
def small_silo():
    return ngflow.solve(fem.Silo(**SMALL), pressure_floor=0.025, **MESH)


def _floor_history(res):
    """The flow rate at the end of each pressure-floor stage: {delta: Q}."""
    out = {}
    for h in res.extra["history"]:
        if h.get("accepted"):
            out[h["pressure_floor"]] = h["flow_rate"]
    return out


def test_silo_reaches_a_steady_state_that_conserves_mass(small_silo):
    """Steady state of the pseudo-time march; what enters through the top leaves through the orifice (the
    Taylor-Hood velocity is discretely divergence free: int div u = 0 for the constant pressure test function),
    and nothing through the walls."""
    res = small_silo
    assert res.success and res.status == 24, res.message
    s = res.scalars
    assert s["flow_rate"] > 0.0 and s["mass_balance"] < 1e-9, s
    assert res.pressure_floor == 0.025 and res.regularisation == 0.01
    assert np.isfinite(res.speed).all() and np.isfinite(res.fluidity).all()
    # the corner of the floor and the wall is stagnant; the orifice's centre drains fastest
    slow = 0.01 * s["flow_rate"] / SMALL["width"]
    assert res.evaluate(np.array([[5.5, 0.5]]), "speed")[0] < slow
    assert 0.0 < s["stagnant_fraction"] < 0.3
    assert -res.evaluate(np.array([[0.0, 0.0]]), "velocity")[0, 1] > s["orifice_velocity"]


def test_silo_flow_rate_converges_as_the_pressure_floor_is_refined(small_silo):
    """The law's pressure floor P_+ = (P + sqrt(P**2 + delta**2))/2 (the orifice is at P = 0, where g_loc ~
    sqrt(P) is singular): halving delta from 0.1 to 0.05 to 0.025 changes Q by less each time (measured
    5.2963, 5.2743, 5.2583: steps 4.2e-3 and 3.0e-3 relative, ratio 0.73), the last by under 0.5 %."""
    q = _floor_history(small_silo)
    assert sorted(q) == [0.025, 0.05, 0.1]
    first, second = abs(q[0.05] - q[0.1]), abs(q[0.025] - q[0.05])
    assert second < 0.85 * first
    assert second < 5e-3 * q[0.025]
    np.testing.assert_allclose(small_silo.scalars["flow_rate"], 5.258305, rtol=1e-4)   # regression (this mesh)


def test_the_nonlocal_silo_drains_slower_and_creeps_where_the_local_law_is_stagnant(small_silo):
    """The same silo with the local law (g = g_loc pointwise, no cooperativity) at the same pressure floor 0.1
    (where its solve converges): the nonlocal flow rate is lower (measured 5.2963 against 5.9037, ratio
    0.897; on the 30 d silo of examples/fem/silo.py 0.94 at D = 4 to 0.97 at D = 10) and its stagnant zones
    smaller, the nonlocal material creeping there (stagnant fractions 0.041 against 0.090)."""
    local = ngflow.solve(fem.Silo(**SMALL, law="local"), pressure_floor=0.1, **MESH)
    assert local.success, local.message
    q_nonlocal = _floor_history(small_silo)[0.1]
    ratio = q_nonlocal / local.scalars["flow_rate"]
    assert 0.85 < ratio < 0.95, ratio
    assert small_silo.scalars["stagnant_fraction"] < 0.6 * local.scalars["stagnant_fraction"]


def test_a_silo_march_cut_short_is_a_failed_result_with_finite_fields():
    res = ngflow.solve(fem.Silo(**SMALL), max_steps=2, **MESH)
    assert not res.success and res.status == 26 and "step limit" in res.message
    assert np.isfinite(res.speed).all() and np.isnan(res.pressure_floor)


@pytest.mark.parametrize("change, match", [
    ({"orifice": 1.0}, r"orifice must be in \[2, 6\]"),
    ({"orifice": 7.0}, r"orifice must be in \[2, 6\]"),
    ({"width": 5.0}, r"width must be in \[10, 200\]"),
    ({"top_pressure": 0.0}, r"top_pressure must be in \[0.5, 100\]"),
    ({"law": "plastic"}, "law must be one of"),
    ({"wall_fluidity": "sticky"}, "wall_fluidity must be one of"),
    ({"material": "hk2013-glass-beads"}, "material must be a 2D material"),
])
def test_bad_silos_are_refused(change, match):
    from ngflow.errors import InputError

    with pytest.raises(InputError, match=match):
        fem.Silo(**{**SMALL, **change})


@pytest.mark.parametrize("options, match", [
    ({"order": 4}, "order must be an integer in"),
    ({"pressure_floor": 0.5}, r"pressure_floor must be in \[0.0001, 0.1\]"),
    ({"regularisation": 1e-4}, r"regularisation must be in \[0.001, 0.1\]"),
    ({"orifice_maxh": 3.0}, r"orifice_maxh must be in \(0, 1.5\]"),
    ({"max_steps": 0}, "max_steps must be an integer >= 1"),
    ({"quadrature_bonus": 21}, "quadrature_bonus must be an integer in"),
    ({"whole": "yes"}, "whole must be"),
])
def test_bad_silo_options_are_refused(options, match):
    from ngflow.errors import InputError

    with pytest.raises(InputError, match=match):
        ngflow.solve(fem.Silo(**SMALL), **{**MESH, **options})


def test_the_silo_example_runs_and_its_flow_rates_follow_beverloo(monkeypatch, tmp_path, capsys):
    """examples/fem/silo.py in its short run (D = 4, 6, 8, maxh 3, orifice edges 0.5; ~20 s): every solve
    converges, both laws fit Q = C (D - k)**1.5 to better than 2 % (measured rms 0.63 % and 0.51 %, C 1.41
    and 1.44, k 1.44 and 1.31), the nonlocal law drains slower than the local one at every D, and the table
    and the figure are written."""
    import pathlib
    import runpy
    import sys

    script = pathlib.Path(__file__).resolve().parent.parent / "examples" / "fem" / "silo.py"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(script)])
    rows, fits = runpy.run_path(str(script), run_name="silo_example")["main"]([])
    assert all(r["nonlocal_converged"] and r["local_converged"] for r in rows)
    assert set(fits) == {"nonlocal", "local (delta 0.1)"}
    assert all(f["rms"] < 0.02 and 1.0 < f["C"] < 2.0 and 0.5 < f["k"] < 2.5 for f in fits.values()), fits
    assert all(r["Q_nonlocal_delta0.1"] < r["Q_local_delta0.1"] for r in rows)
    assert (tmp_path / "silo.csv").exists() and (tmp_path / "silo.png").stat().st_size > 0
