"""The symmetry-line condition of the coupled flow (``ngflow.fem.FlowBC(symmetry=True)``, issue 9 item 3).

A mirror line of the flow has zero normal velocity, zero tangential traction and zero fluidity flux. A flow
symmetric about a line, solved whole and as the half on one side of the line with that condition, must give
the same fields; both must be the 1D solution where there is one. The gravity-driven vertical chute between
rough walls ``y = +-W/2`` (``tests/test_fem_silo.py``) is symmetric about ``y = 0``: the half ``0 <= y <= W/2``
with the symmetry line at ``y = 0`` (normal along y). The same chute along y, open at both ends
(``0 <= x <= W/2``, rough wall ``x = W/2``, the top and bottom loaded with ``P = 1`` and free to pass the
flow), checks a symmetry line ``x = 0`` (normal along x): its exact solution is the 1D ``VerticalChute`` too.
"""

from __future__ import annotations

import numpy as np
import pytest

ngsolve = pytest.importorskip("ngsolve", reason="the finite-element solver needs NGSolve (pip install 'ngflow[fem]')")

from scipy.interpolate import CubicSpline  # noqa: E402

import ngflow  # noqa: E402
from ngflow import fem  # noqa: E402
from ngflow.errors import InputError  # noqa: E402

W, WG = 20.0, 0.04   # wall friction WG W/2 = 0.4 > mu_s: a flowing chute


@pytest.fixture(scope="module")
def reference():
    return ngflow.solve(ngflow.VerticalChute(width=W, weight=WG, wall="local"), points=4000)


def _chute(y0):
    """The periodic chute (flow along +x) on y0 <= y <= W/2: the whole one (y0 = -W/2) or its upper half
    (y0 = 0, symmetry line at the bottom)."""
    half = y0 == 0.0
    walls = {"bottom": fem.FlowBC(symmetry=True) if half else (0.0, 0.0), "top": (0.0, 0.0)}
    fluidity = {"top": "local"} if half else {"bottom": "local", "top": "local"}
    return fem.FlowProblem(fem.geometry.rectangle(0.0, 2.0, y0, W / 2, periodic=True), walls=walls,
                           driven_wall=None, body_force=(WG, 0.0), fluidity=fluidity)


def test_half_chute_with_a_symmetry_line_matches_the_whole_chute_and_1d(reference):
    """Measured (P3, maxh 1): whole 1 455 dofs, half 725; 2 Newton steps each; the half's velocity within
    1.6e-6 of the whole's (relative to the centre speed), its fluidity within 4.8e-6 of max g, both within
    9.3e-5 of the 1D profile; the normal velocity on and near the symmetry line below 1.5e-6."""
    whole = ngflow.solve(_chute(-W / 2), order=3, maxh=1.0)
    half = ngflow.solve(_chute(0.0), order=3, maxh=1.0)
    assert whole.success and half.success, (whole.message, half.message)
    assert half.scalars["ndof"] < 0.6 * whole.scalars["ndof"]
    centre = reference.scalars["center_velocity"]
    v_1d = CubicSpline(reference.x, reference.velocity)
    ys = np.linspace(0.0, W / 2 - 1e-3, 101)
    for x in (0.3, 1.4):
        points = np.column_stack([np.full_like(ys, x), ys])
        u_half, u_whole = half.evaluate(points, "velocity"), whole.evaluate(points, "velocity")
        assert np.max(np.abs(u_half[:, 0] - u_whole[:, 0])) < 1e-5 * centre
        assert np.max(np.abs(u_half[:, 0] - v_1d(ys))) < 2e-4 * centre
        assert np.max(np.abs(u_half[:, 1])) < 1e-5 * centre
        g_gap = half.evaluate(points, "fluidity") - whole.evaluate(points, "fluidity")
        assert np.max(np.abs(g_gap)) < 2e-5 * reference.fluidity.max()
    # the free tangential velocity on the line is the centre speed: the line is not a wall
    assert abs(half.evaluate(np.array([[1.0, 0.0]]), "velocity")[0, 0] - centre) < 2e-4 * centre


def test_open_chute_halved_at_a_vertical_symmetry_line_matches_1d(reference):
    """Gravity along -y, rough wall x = W/2, symmetry line x = 0, top and bottom pressed with P = 1 and free
    to let the material through (tangential velocity 0): the fully developed flow u = (0, -v(x)), P = 1 is
    exact. Measured (P3, maxh 1, height 4, 1 460 dofs): 2 Newton steps, |u_y + v_1D| within 2.2e-5 of the
    centre speed, |u_x| 5.5e-7, P within 5.2e-6 of 1."""
    open_end = fem.FlowBC(velocity=(0.0, None), pressure=1.0)
    problem = fem.FlowProblem(fem.geometry.rectangle(0.0, W / 2, 0.0, 4.0),
                              walls={"left": fem.FlowBC.symmetry_line(), "right": (0.0, 0.0),
                                     "bottom": open_end, "top": open_end},
                              driven_wall=None, body_force=(0.0, -WG), fluidity={"right": "local"})
    res = ngflow.solve(problem, order=3, maxh=1.0)
    assert res.success, res.message
    centre = reference.scalars["center_velocity"]
    xs = np.linspace(0.0, W / 2 - 1e-3, 101)
    points = np.column_stack([xs, np.full_like(xs, 2.0)])
    u = res.evaluate(points, "velocity")
    assert np.max(np.abs(u[:, 1] + CubicSpline(reference.x, reference.velocity)(xs))) < 2e-4 * centre
    assert np.max(np.abs(u[:, 0])) < 1e-5 * centre
    np.testing.assert_allclose(res.evaluate(points, "pressure"), 1.0, atol=1e-4)


def test_a_symmetry_line_refuses_a_velocity_a_dirichlet_fluidity_and_an_inclined_line():
    with pytest.raises(InputError, match="a symmetry line takes no velocity, pressure or traction"):
        fem.FlowBC(velocity=(0.0, None), symmetry=True)
    with pytest.raises(InputError, match="symmetry must be True or False"):
        fem.FlowBC(symmetry="yes")
    problem = _chute(0.0).replace(fluidity={"top": "local", "bottom": "local"})
    with pytest.raises(InputError, match=r"fluidity\['bottom'\]: 'bottom' is a symmetry line"):
        ngflow.solve(problem, order=2, maxh=2.0)
    annulus = fem.FlowProblem(fem.geometry.annulus(5.0, 10.0), walls={"inner": fem.FlowBC(symmetry=True),
                                                                     "outer": (0.0, 0.0)},
                              driven_wall=None, body_force=(0.0, -0.1))
    with pytest.raises(InputError, match=r"walls\['inner'\]: a symmetry line must be straight and parallel"):
        ngflow.solve(annulus, order=2, maxh=3.0)


def test_the_half_silo_on_its_symmetry_line_matches_the_whole_silo_on_the_mirrored_mesh():
    """A flow with inertia, stagnant zones and a free outlet (ngflow.fem.Silo, W = 12, H = 8, D = 4): the
    half silo with the symmetry line x = 0 against the whole silo on the half mesh and its mirror image (the
    whole discrete problem is symmetric but for the quadrature rules, which are not: hence the raised
    quadrature bonus). Measured (527 / 1 008 dofs): flow rates 1.4e-5 apart, velocities within 1.0e-4 of the
    largest speed, the whole silo's velocity mirror symmetric to 1.4e-4, fluidity within 1.7e-4 of max g; the
    same stagnant fraction. With the default bonus 7e-4, 1e-3 and 9e-4."""
    options = dict(maxh=1.5, orifice_maxh=0.4, pressure_floor=0.025, quadrature_bonus=12)
    case = fem.Silo(orifice=4.0, width=12.0, height=8.0)
    half = ngflow.solve(case, **options)
    whole = ngflow.solve(case, whole=True, **options)
    assert half.success and whole.success, (half.message, whole.message)
    assert whole.scalars["ndof"] > 1.8 * half.scalars["ndof"]
    q_half, q_whole = half.scalars["flow_rate"], whole.scalars["flow_rate"]
    assert abs(q_half - q_whole) < 1e-4 * q_whole
    assert abs(half.scalars["stagnant_fraction"] - whole.scalars["stagnant_fraction"]) < 1e-3
    points = np.array([[x, y] for x in np.linspace(0.05, 5.9, 12) for y in np.linspace(0.05, 7.9, 12)])
    u_half, u_whole = half.evaluate(points, "velocity"), whole.evaluate(points, "velocity")
    u_image = whole.evaluate(points * [-1.0, 1.0], "velocity")
    scale = np.abs(u_half).max()
    assert np.abs(u_half - u_whole).max() < 5e-4 * scale
    assert np.abs(u_image[:, 0] + u_whole[:, 0]).max() < 5e-4 * scale
    assert np.abs(u_image[:, 1] - u_whole[:, 1]).max() < 5e-4 * scale
    g_gap = half.evaluate(points, "fluidity") - whole.evaluate(points, "fluidity")
    assert np.abs(g_gap).max() < 1e-3 * half.fluidity.max()


HALF_CHUTE_CASE = f"""
kind = "flow"
label = "half chute"

[geometry]
shape = "rectangle"
x0 = 0.0
x1 = 2.0
y0 = 0.0
y1 = {W / 2}
periodic = true

[flow]
body_force = [{WG}, 0.0]

[boundary.bottom]
symmetry = true

[boundary.top]
velocity = [0.0, 0.0]
fluidity = "local"

[solve]
order = 3
maxh = 1.0
"""


def test_a_case_file_symmetry_table_is_the_symmetry_line(tmp_path):
    """``symmetry = true`` in a [boundary.NAME] table of a flow case is FlowBC(symmetry=True): the case file's
    half chute gives the API's half chute (to rounding); anything else in that table is refused by name."""
    from ngflow.fem.case_file import load_case

    path = tmp_path / "half.toml"
    path.write_text(HALF_CHUTE_CASE)
    case = load_case(str(path))
    assert case.problem.walls["bottom"] == fem.FlowBC(symmetry=True)
    from_file = ngflow.solve(case.problem, **case.options)
    direct = ngflow.solve(_chute(0.0), order=3, maxh=1.0)
    assert from_file.success and from_file.scalars.keys() == direct.scalars.keys()
    for key, value in direct.scalars.items():
        assert from_file.scalars[key] == (None if value is None else pytest.approx(value, rel=1e-12)), key
    path.write_text(HALF_CHUTE_CASE.replace("symmetry = true", "symmetry = true\nvelocity = [0.0, 0.0]"))
    with pytest.raises(InputError, match=r"boundary.bottom.symmetry must be true, alone in its table"):
        load_case(str(path))
