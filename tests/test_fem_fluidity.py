"""Finite-element fluidity fields (ngflow.fem, NGSolve) against the 1D solvers, and their convergence orders.

Each 2D/3D problem below has a 1D solution: its stress field depends on one coordinate and the remaining
boundaries are zero flux, so ``g`` is the 1D profile extended along them. The references are the 1D steady
solver's profiles (fourth order, ~1e-10 at 4000 nodes), interpolated by cubic splines, and every error is
``||g_h - g_1D||_2 / ||g_1D||_2`` by quadrature on the finite-element mesh (``FluidityResult.compare``):

* the annulus ``R <= r <= 2R`` meshed in 2D, ``mu = S (R/r)**2``, ``P = 1`` (``AnnularShear(wall_stress=S)``);
* the same cell as an axisymmetric section ``(r, z)`` and as a 3D shell (top and bottom zero flux);
* a strip across a vertical chute, ``mu = w |x|`` (``VerticalChute``);
* a strip across planar shear with gravity, ``mu = S/(1 + w y)``, ``P = 1 + w y`` (``PlanarShear``).

Orders are the least-squares slopes of log(error) against log(h) over uniform refinements (h halves each
time): P1 ~ 2 and P2 ~ 3 in L2.
"""

from __future__ import annotations

import math
import os
import pickle
import xml.etree.ElementTree as ET

import numpy as np
import pytest

ngsolve = pytest.importorskip("ngsolve", reason="the finite-element solver needs NGSolve (pip install 'ngflow[fem]')")

from scipy.interpolate import CubicSpline  # noqa: E402

import ngflow  # noqa: E402
from ngflow import fem  # noqa: E402
from ngflow import rheology as rh  # noqa: E402
from ngflow.errors import ConvergenceError, InputError  # noqa: E402

R, S = 10.0, 0.4        # annulus: yield at r = R sqrt(S/mu_s) = 12.4, creep beyond
W, WG = 20.0, 0.04      # chute: wall friction WG W/2 = 0.4
H, WP, SP = 20.0, 0.05, 0.5   # planar shear with gravity: mu from 0.5 at the moving wall to 0.25


def _spline(res, half=False):
    x, g = res.x, res.fluidity
    if half:   # the chute's profile is mirrored: keep x >= 0 and evaluate at |x|
        x, g = x[x >= 0], g[x >= 0]
    return CubicSpline(x, g)


@pytest.fixture(scope="module")
def annular_1d():
    """1D polar references, outer wall local (g = g_loc = 0 there) and zero flux."""
    return {outer: _spline(ngflow.solve(ngflow.AnnularShear(radius=R, wall_stress=S, outer_wall=outer),
                                        points=4000))
            for outer in ("local", "zero_flux")}


def _annulus(outer="local", **kw):
    return fem.FluidityProblem(fem.geometry.annulus(R, 2 * R), mu=lambda x, y: S * R * R / (x * x + y * y),
                               boundary={"inner": "local", "outer": outer}, **kw)


def _order(hs, errors):
    return float(np.polyfit(np.log(hs), np.log(errors), 1)[0])


def _radial(spline):
    return lambda x, y: spline(np.hypot(x, y))


# -- the annulus in 2D: agreement and orders --------------------------------------------------------------

def test_annulus_p2_converges_at_third_order_to_the_1d_polar_solution(annular_1d):
    """P2 on the annulus, coarse maxh = 1 refined 1-3 times: L2 order ~3, finest error < 1e-5."""
    ref = _radial(annular_1d["local"])
    errors = []
    for k in (1, 2, 3):
        res = ngflow.solve(_annulus(), order=2, maxh=1.0, refinements=k)
        assert res.success, res.message
        errors.append(res.compare(ref)["relative_l2"])
    order = _order([0.5, 0.25, 0.125], errors)
    assert 2.7 < order < 3.4, (errors, order)
    assert errors[-1] < 1e-5, errors


def test_annulus_p1_converges_at_second_order(annular_1d):
    ref = _radial(annular_1d["zero_flux"])
    errors = [ngflow.solve(_annulus("zero_flux"), order=1, maxh=1.0, refinements=k).compare(ref)["relative_l2"]
              for k in (1, 2, 3)]
    order = _order([0.5, 0.25, 0.125], errors)
    assert 1.85 < order < 2.2, (errors, order)


def test_annulus_zero_flux_outer_wall_matches_its_own_1d_solution(annular_1d):
    """The outer wall's condition is seen: the two 1D solutions differ by far more than the tolerance."""
    res = ngflow.solve(_annulus("zero_flux"), order=2, maxh=1.0, refinements=3)
    assert res.success
    own = res.compare(_radial(annular_1d["zero_flux"]))
    other = res.compare(_radial(annular_1d["local"]))
    assert own["relative_l2"] < 1e-5
    assert other["relative_l2"] > 100 * own["relative_l2"]
    assert res.conditions["outer"].kind == "zero_flux" and res.conditions["inner"].kind == "local"


def test_given_wall_value_matches_the_1d_solution():
    g_wall = 0.02
    ref = _spline(ngflow.solve(ngflow.AnnularShear(radius=R, wall_stress=S, outer_wall=g_wall), points=4000))
    res = ngflow.solve(_annulus(g_wall), order=2, maxh=1.0, refinements=2)
    assert res.compare(_radial(ref))["relative_l2"] < 5e-5
    outer = np.hypot(*res.points.T) > 2 * R - 1e-9
    np.testing.assert_allclose(res.fluidity[outer], g_wall, rtol=1e-12)


# -- strips: chute and planar shear with gravity ---------------------------------------------------------

@pytest.mark.parametrize("wall", ["local", "zero_flux"])
def test_strip_matches_the_vertical_chute(wall):
    """A strip -W/2 <= x <= W/2 (a mesh line on the centre, where mu = w|x| has its kink), ends zero flux."""
    ref = _spline(ngflow.solve(ngflow.VerticalChute(width=W, weight=WG, wall=wall), points=4000), half=True)
    problem = fem.FluidityProblem(fem.geometry.rectangle(-W / 2, W / 2, 0.0, 2.0, cuts=[0.0]),
                                  mu=lambda x, y: WG * ngsolve.IfPos(x, x, -x),
                                  boundary={"left": wall, "right": wall})
    errors = [ngflow.solve(problem, order=2, maxh=1.0, refinements=k).compare(lambda x, y: ref(np.abs(x)))
              ["relative_l2"] for k in (1, 2, 3, 4)]
    assert errors[-1] < 1e-6, errors
    assert 2.8 < _order([0.5, 0.25, 0.125, 0.0625], errors) < 3.3, errors
    # symmetric about the centre line, as the 1D solver assumes
    pts = np.array([[3.0, 1.0], [-3.0, 1.0]])
    a, b = ngflow.solve(problem, order=2, maxh=1.0, refinements=2).evaluate(pts)
    assert abs(a - b) < 1e-6 * abs(a)


@pytest.mark.parametrize("fixed_wall", ["local", "zero_flux"])
def test_strip_matches_planar_shear_with_gravity(fixed_wall):
    ref = _spline(ngflow.solve(ngflow.PlanarShear(height=H, weight=WP, wall_stress=SP, bottom_wall=fixed_wall),
                               points=4000))
    problem = fem.FluidityProblem(
        fem.geometry.rectangle(0.0, 2.0, 0.0, H, names={"bottom": "moving", "top": "fixed"}),
        mu=lambda x, y: SP / (1.0 + WP * y), pressure=lambda x, y: 1.0 + WP * y,
        boundary={"moving": "local", "fixed": fixed_wall})
    p1 = [ngflow.solve(problem, order=1, maxh=1.0, refinements=k).compare(lambda x, y: ref(y))["relative_l2"]
          for k in (2, 3, 4)]
    assert 1.85 < _order([0.25, 0.125, 0.0625], p1) < 2.2, p1
    p2 = ngflow.solve(problem, order=2, maxh=1.0, refinements=3).compare(lambda x, y: ref(y))
    assert p2["relative_l2"] < 1e-6, p2


# -- axisymmetric and 3D: the layer between two cylinders -----------------------------------------------

def test_axisymmetric_layer_between_cylinders_is_the_1d_polar_solution(annular_1d):
    """The meridian section R <= r <= 2R, 0 <= z <= 2 with zero-flux top and bottom: the weight r in the
    integrals is what makes it the polar profile (without it, it is the planar one)."""
    problem = fem.FluidityProblem(fem.geometry.annular_section(R, 2 * R, 2.0), mu=lambda r, z: S * R * R / (r * r),
                                  coordinates="axisymmetric", boundary={"inner": "local", "outer": "zero_flux"})
    ref = lambda r, z: annular_1d["zero_flux"](r)   # noqa: E731
    errors = [ngflow.solve(problem, order=2, maxh=1.0, refinements=k).compare(ref)["relative_l2"]
              for k in (1, 2, 3)]
    assert errors[-1] < 1e-5, errors
    assert 2.7 < _order([0.5, 0.25, 0.125], errors) < 3.4, errors
    planar = ngflow.solve(problem.replace(coordinates="cartesian"), order=2, maxh=1.0, refinements=2)
    assert planar.compare(ref)["relative_l2"] > 100 * errors[1]


def test_3d_shell_between_cylinders_is_the_1d_polar_solution():
    r_in = 5.0
    ref = _spline(ngflow.solve(ngflow.AnnularShear(radius=r_in, wall_stress=S), points=4000))
    problem = fem.FluidityProblem(fem.geometry.cylindrical_shell(r_in, 2 * r_in, 1.0),
                                  mu=lambda x, y, z: S * r_in ** 2 / (x * x + y * y),
                                  boundary={"inner": "local", "outer": "local"})
    results = [ngflow.solve(problem, order=2, maxh=1.0, refinements=k) for k in (0, 1)]
    errors = [res.compare(lambda x, y, z: ref(np.hypot(x, y)))["relative_l2"] for res in results]
    assert errors[1] < 3e-4 and errors[0] / errors[1] > 3.0, errors   # measured 6.2e-4 -> 1.6e-4
    assert results[1].mesh.dim == 3 and results[1].coordinate_names == ("x", "y", "z")


# -- the law on coefficient functions, the solver's options and its status -------------------------------

def test_the_law_evaluates_on_coefficient_functions_as_on_arrays():
    mesh = ngsolve.Mesh(fem.geometry.rectangle(0.0, 1.0, 0.0, 1.0).GenerateMesh(maxh=0.2))
    for preset in sorted(rh.MATERIALS):
        mat = rh.MATERIALS[preset]
        mu_cf = 0.05 + 0.9 * ngsolve.x
        p_cf = 0.5 + ngsolve.y
        k_cf = rh.inverse_squared_cooperativity_length(mu_cf, mat)
        g_cf = rh.local_fluidity(mu_cf, p_cf, mat)
        assert isinstance(k_cf, ngsolve.CoefficientFunction) and isinstance(g_cf, ngsolve.CoefficientFunction)
        xs = np.linspace(0.0, 1.0, 23)
        ys = np.linspace(0.1, 0.9, 23)
        pts = mesh(xs, ys)
        mu = 0.05 + 0.9 * xs
        np.testing.assert_allclose(k_cf(pts).ravel(), rh.inverse_squared_cooperativity_length(mu, mat),
                                   rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(g_cf(pts).ravel(), rh.local_fluidity(mu, 0.5 + ys, mat), rtol=1e-13,
                                   atol=1e-15)


@pytest.mark.parametrize("preconditioner", ["multigrid", "bddc", "local", "direct"])
def test_every_preconditioner_gives_the_same_field(preconditioner):
    base = ngflow.solve(_annulus(), order=2, maxh=2.0, refinements=1, preconditioner="direct")
    res = ngflow.solve(_annulus(), order=2, maxh=2.0, refinements=1, preconditioner=preconditioner, tol=1e-12,
                       maxiter=2000)
    assert res.success and res.residual < 1e-9
    np.testing.assert_allclose(res.fluidity, base.fluidity, rtol=0, atol=1e-9 * base.fluidity.max())
    if preconditioner == "multigrid":
        assert res.niter < 30   # mesh-independent: ~12 at every level measured


def test_iteration_limit_is_a_failed_result_with_a_message_not_nan():
    res = ngflow.solve(_annulus(), order=2, maxh=2.0, refinements=1, preconditioner="local", tol=1e-12,
                       maxiter=3)
    assert not res.success and res.status == 30
    assert "iteration limit" in res.message
    assert np.all(np.isfinite(res.fluidity)) and res.niter == 3
    with pytest.raises(ConvergenceError, match="iteration limit"):
        res.raise_for_status()


def test_a_static_field_is_an_answer_as_in_1d():
    """Friction below mu_s everywhere and no wall imposing a fluidity: g = 0 exactly, success, status 6 (issue 7:
    static cases are answers, consistently for every case type)."""
    problem = fem.FluidityProblem(fem.geometry.annulus(R, 2 * R), mu=0.1, boundary={"inner": "local"})
    res = ngflow.solve(problem, order=1, maxh=3.0)
    assert res.success and res.status == 6 and "static" in res.message
    assert np.all(res.fluidity == 0.0)


def test_result_exports_fields_with_units_and_scalars(tmp_path):
    pytest.importorskip("xarray")
    res = ngflow.solve(_annulus(), order=2, maxh=2.0, refinements=1)
    assert len(res.mesh.ngmesh.Coordinates()) == res.mesh.nv
    ds = res.to_xarray()
    assert ds["fluidity"].attrs["units"] == "1/t_i" and ds["x"].attrs["units"] == "d"
    assert ds.sizes["vertex"] == res.scalars["vertices"]
    np.testing.assert_allclose(ds["shear_rate"].values, ds["mu"].values * ds["fluidity"].values)
    # g_loc at the inner wall, 1/xi^2 from the law at the vertices
    inner = np.hypot(res.x, res.y) < R + 1e-9
    np.testing.assert_allclose(res.fluidity[inner], res.local_fluidity[inner], rtol=1e-5)   # curved P2 wall
    mu = S * R * R / (res.x ** 2 + res.y ** 2)
    np.testing.assert_allclose(res.inverse_xi_squared, rh.inverse_squared_cooperativity_length(mu, res.problem.material),
                               rtol=1e-12)
    assert res.scalars["ndof"] > res.scalars["vertices"]   # P2
    assert math.isclose(res.scalars["measure"], math.pi * 3 * R * R, rel_tol=1e-6)
    assert set(res.extra["timings"]) >= {"mesh", "assemble", "solve"}


def test_problem_and_result_pickle_when_the_fields_are_coefficient_functions():
    x, y = ngsolve.x, ngsolve.y
    problem = fem.FluidityProblem(fem.geometry.annulus(R, 2 * R), mu=S * R * R / (x * x + y * y),
                                  boundary={"inner": "local"})
    res = ngflow.solve(pickle.loads(pickle.dumps(problem)), order=2, maxh=2.0)
    back = pickle.loads(pickle.dumps(res))
    np.testing.assert_array_equal(back.fluidity, res.fluidity)
    np.testing.assert_allclose(back.evaluate([[15.0, 0.0]]), res.evaluate([[15.0, 0.0]]), rtol=1e-14)


def test_to_vtu_writes_the_fields_whole(tmp_path):
    res = ngflow.solve(_annulus(), order=1, maxh=2.0)
    path = tmp_path / "annulus.vtu"
    res.to_vtu(path)
    assert sorted(os.listdir(tmp_path)) == ["annulus.vtu"]   # no temporary folder left
    data = path.read_bytes()
    header = data[:data.index(b"<AppendedData")].decode()   # the arrays follow as raw binary
    piece = ET.fromstring(header + "</VTKFile>").find("UnstructuredGrid/Piece")
    assert int(piece.get("NumberOfCells")) == res.mesh.ne
    names = {a.get("Name") for a in piece.iter("DataArray")}
    assert {"fluidity", "local_fluidity", "mu", "pressure", "inverse_xi_squared", "shear_rate"} <= names
    with pytest.raises(FileNotFoundError, match="nowhere"):
        res.to_vtu(tmp_path / "nowhere" / "a.vtu")


def test_a_given_mesh_is_copied_when_refined_never_refined_in_place():
    mesh = ngsolve.Mesh(fem.geometry.annulus(R, 2 * R).GenerateMesh(maxh=3.0))
    nv = mesh.nv
    res = ngflow.solve(fem.FluidityProblem(mesh, mu=lambda x, y: S * R * R / (x * x + y * y),
                                           boundary={"inner": "local"}), order=1, refinements=1)
    assert res.success and mesh.nv == nv and res.mesh.nv > nv
    r = np.hypot(res.x, res.y)
    assert r.min() > R - 1e-9 and r.max() < 2 * R + 1e-9   # new boundary vertices lie on the circles
    assert res.conditions["outer"].kind == "zero_flux"       # the default for unlisted boundaries


def test_a_stress_field_given_as_grid_functions_on_the_mesh(annular_1d):
    """mu = |grad psi| with psi = -S R^2/r in P3 on the given mesh: the solve uses that mesh itself (a copy
    would not carry psi), and the wall's g_loc sees the full gradient (a boundary element alone has only its
    tangential part, which is zero here)."""
    mesh = ngsolve.Mesh(fem.geometry.annulus(R, 2 * R).GenerateMesh(maxh=1.0))
    mesh.Curve(3)
    psi = ngsolve.GridFunction(ngsolve.H1(mesh, order=3))
    psi.Set(-S * R * R / ngsolve.sqrt(ngsolve.x ** 2 + ngsolve.y ** 2))
    mu = ngsolve.Norm(ngsolve.grad(psi))
    problem = fem.FluidityProblem(mesh, mu=mu, boundary={"inner": "local", "outer": "zero_flux"})
    res = ngflow.solve(problem, order=2)
    assert res.mesh is mesh
    # measured 3.7e-4 (2.7e-4 with the exact mu on this mesh; 0.71 when the wall saw only the boundary gradient)
    assert res.compare(_radial(annular_1d["zero_flux"]))["relative_l2"] < 1e-3
    with pytest.raises(InputError, match="mu contains a grid function"):
        ngflow.solve(problem, order=2, refinements=1)
    with pytest.raises(InputError, match="mu contains a grid function"):
        ngflow.solve(problem.replace(geometry=fem.geometry.annulus(R, 2 * R)), maxh=2.0)


# -- bad input is refused by name -------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, match", [
    ({"geometry": "annulus"}, "geometry must be a netgen geometry"),
    ({"boundary": {"inner": "rough"}}, r"boundary\['inner'\] must be"),
    ({"boundary": {"inner": -1.0}}, r"boundary\['inner'\] must be .*>= 0"),
    ({"boundary": ["inner"]}, "boundary must be a dict"),
    ({"coordinates": "polar"}, "coordinates must be one of"),
    ({"mu": "0.4"}, "mu must be a real number"),
    ({"pressure": None}, "pressure must be a real number"),
    ({"material": "sand"}, "material must be"),
    ({"default_boundary": True}, "default_boundary must be"),
])
def test_bad_problem_is_refused(kwargs, match):
    base = dict(geometry=fem.geometry.annulus(R, 2 * R), mu=0.4)
    with pytest.raises(InputError, match=match):
        fem.FluidityProblem(**{**base, **kwargs})


@pytest.mark.parametrize("options, match", [
    ({"order": 0}, "order must be an integer in"),
    ({"order": 2.0}, "order must be an integer"),
    ({"refinements": -1}, "refinements must be an integer in"),
    ({"maxh": 0.0}, "maxh must be > 0"),
    ({"preconditioner": "amg"}, "preconditioner must be one of"),
    ({"tol": 0.0}, "tol must be in"),
    ({"maxiter": 0}, "maxiter must be an integer >= 1"),
    ({"threads": "yes"}, "threads must be true or false"),
    ({"quadrature_bonus": -2}, "quadrature_bonus must be an integer in"),
])
def test_bad_solve_options_are_refused(options, match):
    with pytest.raises(InputError, match=match):
        ngflow.solve(_annulus(), **{"maxh": 3.0, **options})


def test_bad_fields_and_names_are_refused_at_solve_time():
    geo = fem.geometry.annulus(R, 2 * R)
    with pytest.raises(InputError, match=r"boundary names \['innr'\] are not boundaries.*'inner'"):
        ngflow.solve(fem.FluidityProblem(geo, mu=0.4, boundary={"innr": "local"}), maxh=3.0)
    with pytest.raises(InputError, match="pressure must be finite and > 0 on the domain"):
        ngflow.solve(fem.FluidityProblem(geo, mu=0.4, pressure=lambda x, y: x), maxh=3.0)
    with pytest.raises(InputError, match=r"mu\(x, y\) must return an NGSolve coefficient function"):
        ngflow.solve(fem.FluidityProblem(geo, mu=lambda x, y: "steep"), maxh=3.0)
    with pytest.raises(InputError, match="mu is called with the coordinate functions"):
        ngflow.solve(fem.FluidityProblem(geo, mu=lambda r: r), maxh=3.0)
    with pytest.raises(InputError, match="fluidity is undetermined"):
        ngflow.solve(fem.FluidityProblem(geo, mu=rh.MATERIALS["kk2012-disks"].mu_s), maxh=3.0)
    with pytest.raises(InputError, match="axisymmetric mesh must lie at r = x >= 0"):
        ngflow.solve(fem.FluidityProblem(fem.geometry.rectangle(-1.0, 1.0, 0.0, 1.0), mu=0.4,
                                         coordinates="axisymmetric"), maxh=0.5)
    with pytest.raises(InputError, match="maxh applies to a geometry"):
        mesh = ngsolve.Mesh(geo.GenerateMesh(maxh=3.0))
        ngflow.solve(fem.FluidityProblem(mesh, mu=0.4), maxh=1.0)
    res = ngflow.solve(_annulus(), order=1, maxh=3.0)
    with pytest.raises(InputError, match="points must lie in the mesh"):
        res.evaluate([[0.0, 0.0]])
    with pytest.raises(InputError, match="reference must return one value per point"):
        res.compare(lambda x, y: 1.0)
