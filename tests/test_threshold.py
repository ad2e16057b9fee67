"""Flow thresholds from the smallest eigenvalue of the dynamic form linearised about rest (issue 10).

Exact checks: uniform friction (inclined layer, planar cell without gravity) has lambda_1 = A^2 k_1^2 - (mu - mu_s)
with k_1 = pi/(2H) (one g = 0 end), pi/H (two) or 0 (none); an annulus at mu = mu_s has lambda_1 = A^2 k^2 with
k the first root of J0(k R1) Y0(k R2) = J0(k R2) Y0(k R1). The eigenvalue threshold must also be where the
nonlinear steady solver's flowing branch starts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import j0, y0

import ngflow
from ngflow.analysis import threshold as th
from ngflow.solvers.dynamic import solve_dynamic

BEADS = ngflow.MATERIALS["glass-beads-dynamic"]


@pytest.mark.parametrize("angle, published", [(22, 5.07), (25, 2.60), (30, 1.71)])
def test_stopping_height_by_eigenvalue_is_the_formula(angle, published):
    h = th.stopping_height(angle)
    assert h == pytest.approx(th.stopping_height_formula(angle), rel=1e-9)
    assert round(h, 2) == published


@pytest.mark.parametrize("base, surface, factor", [(0.0, 0.0, math.pi), ("zero_flux", 0.0, math.pi / 2),
                                                   ("zero_flux", "zero_flux", 0.0)])
def test_stopping_height_for_other_wall_conditions(base, surface, factor):
    expected = factor * BEADS.A / math.sqrt(math.tan(math.radians(25)) - BEADS.mu_s)
    assert th.stopping_height(25, base=base, surface=surface) == pytest.approx(expected, rel=1e-9, abs=0)
    assert th.stopping_height_formula(25, base=base, surface=surface) == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize("top, bottom, c", [(0.0, 0.0, math.pi), (0.0, "zero_flux", math.pi / 2),
                                            ("zero_flux", "zero_flux", 0.0)])
@pytest.mark.parametrize("height", [4.0, 40.0])
def test_planar_threshold_without_gravity(top, bottom, c, height):
    s_c = th.critical_wall_friction(height, material=BEADS, top_wall=top, bottom_wall=bottom)
    assert s_c == pytest.approx(BEADS.mu_s + (c * BEADS.A / height) ** 2, rel=1e-10)


def test_richardson_pair_is_fourth_order_and_the_single_mesh_second():
    """g = 0 at x = 0, zero flux at H: lambda_1 = A^2 (pi/2H)^2 - e."""
    exact = 0.3 ** 2 * (math.pi / 20.0) ** 2 - 0.02
    problem = th.EigenProblem(0.0, 10.0, lambda x: np.full(np.shape(x), 0.02), 0.3, False, ("zero", "flux"))
    plain = [abs(th._lowest(problem, n) - exact) for n in (41, 81, 161)]
    extrapolated = [abs(th.smallest_eigenvalue(problem, n) - exact) for n in (21, 41, 81)]
    assert np.log2(plain[0] / plain[1]) == pytest.approx(2.0, abs=0.05)
    assert np.log2(extrapolated[0] / extrapolated[1]) > 3.8
    assert extrapolated[-1] < 1e-12


def test_polar_eigenvalue_is_the_bessel_root():
    r1, r2, length = 10.0, 20.0, 0.5

    def cross(k):
        return j0(k * r1) * y0(k * r2) - j0(k * r2) * y0(k * r1)

    k = brentq(cross, 0.5 * math.pi / (r2 - r1), 1.5 * math.pi / (r2 - r1))
    problem = th.EigenProblem(r1, r2, lambda x: np.zeros(np.shape(x)), length, True, ("zero", "zero"))
    assert th.smallest_eigenvalue(problem, 400) == pytest.approx(length ** 2 * k ** 2, rel=1e-9)


def test_growth_rate_is_minus_lambda_over_t0():
    case = ngflow.PlanarShear(height=10, wall_stress=0.45, material=BEADS, top_wall=0.0, bottom_wall="zero_flux")
    sigma = (0.45 - BEADS.mu_s - BEADS.A ** 2 * (math.pi / 20) ** 2) / 2.0
    assert th.growth_rate(case, t0=2.0) == pytest.approx(sigma, rel=1e-9)


@pytest.mark.parametrize("wall", [0.0, "zero_flux"])
def test_chute_threshold_is_where_the_steady_flowing_branch_starts(wall):
    w_c = th.critical_weight(20, BEADS, wall)
    assert w_c * 10 > BEADS.mu_s          # the wall friction at onset exceeds mu_s: a size effect
    below = solve_dynamic(ngflow.VerticalChute(width=20, weight=0.99 * w_c, material=BEADS, wall=wall), points=300)
    above = solve_dynamic(ngflow.VerticalChute(width=20, weight=1.01 * w_c, material=BEADS, wall=wall), points=300)
    assert below.status == 20 and above.status == 22 and above.scalars["center_velocity"] > 1e-3


def test_planar_threshold_with_gravity_is_where_the_flowing_branch_starts():
    s_c = th.critical_wall_friction(10, weight=0.05, material=BEADS)
    assert s_c > th.critical_wall_friction(10, weight=0.0, material=BEADS)   # gravity raises the threshold
    for factor, status in ((0.99, 20), (1.01, 22)):
        res = solve_dynamic(ngflow.PlanarShear(height=10, weight=0.05, wall_stress=factor * s_c, material=BEADS,
                                               top_wall=0.0, bottom_wall=0.0), points=300)
        assert res.status == (status if status == 20 else 0)


def test_threshold_against_cell_size_tends_to_yield():
    curve = th.threshold_curve("chute", [5.0, 20.0, 80.0, 320.0], material=BEADS)
    mu_wall = curve.critical * curve.values / 2.0
    assert np.all(np.diff(mu_wall) < 0) and mu_wall[-1] - BEADS.mu_s < 0.1 * (mu_wall[0] - BEADS.mu_s)
    planar = th.threshold_curve("planar", [5.0, 10.0, 20.0], material=BEADS)
    np.testing.assert_allclose(planar.critical, planar.formula, rtol=1e-10)
    ds = th.threshold_curve("incline", [22.0, 25.0, 30.0]).to_xarray()
    assert ds["H_stop"].attrs["units"] == "d" and ds["angle"].attrs["units"] == "degree"
    np.testing.assert_allclose(ds["H_stop"].values, ds["H_stop_formula"].values, rtol=1e-9)
    assert list(planar.to_dataframe().columns) == ["height", "critical_wall_friction",
                                                    "critical_wall_friction_formula"]


@pytest.mark.parametrize("call, words", [
    (lambda: th.smallest_eigenvalue(ngflow.AnnularShear(radius=10, wall_stress=0.5)),
     "needs g = 0 or zero-flux walls; a 'local' wall"),
    (lambda: th.smallest_eigenvalue(ngflow.AnnularShear(radius=10, wall_speed=1.0, inner_wall=0.0,
                                                        outer_wall=0.0)), "give the case a wall_stress"),
    (lambda: th.stopping_height(20.0), r"angle must exceed atan\(mu_s\)"),
    (lambda: th.stopping_height(25.0, base=0.1), r"\(g = 0.1\) drives flow"),
    (lambda: th.threshold_curve("silo", [1.0]), "geometry must be one of"),
    (lambda: th.threshold_curve("incline", []), "values must be a non-empty"),
    (lambda: th.smallest_eigenvalue(ngflow.PlanarShear(height=5, wall_stress=0.5, top_wall=0.0, bottom_wall=0.0),
                                    points=2), r"points must be an integer in \[5"),
])
def test_bad_requests_are_refused_by_name(call, words):
    with pytest.raises(ValueError, match=words):
        call()


# --- the command line -------------------------------------------------------------------------------------

def test_cli_threshold_incline_prints_and_writes_the_table(capsys, tmp_path):
    import xarray as xr

    from ngflow.cli import main

    csv, nc = tmp_path / "hstop.csv", tmp_path / "hstop.nc"
    code = main(["threshold", "incline", "--angles", "22", "25", "30", "--csv", str(csv), "--netcdf", str(nc)])
    out = capsys.readouterr().out
    assert code == 0 and "H_stop" in out and "closed form" in out
    rows = np.genfromtxt([row for row in csv.read_text().splitlines() if not row.startswith("#")], delimiter=",",
                         names=True)
    np.testing.assert_allclose(rows["H_stop"], [th.stopping_height(a) for a in (22, 25, 30)], rtol=1e-12)
    with xr.open_dataset(nc, engine="scipy") as ds:
        np.testing.assert_allclose(ds["H_stop"].values, rows["H_stop"], rtol=1e-15)
        assert ds.attrs["geometry"] == "incline"


def test_cli_threshold_chute_and_planar(capsys):
    from ngflow.cli import main

    assert main(["threshold", "chute", "--widths", "20", "--wall", "zero-flux"]) == 0
    assert f"{th.critical_weight(20, BEADS, 'zero_flux'):.12g}" in capsys.readouterr().out
    assert main(["threshold", "planar", "--heights", "10", "--weight", "0.05", "--top-wall", "zero-flux"]) == 0
    out = capsys.readouterr().out
    assert f"{th.critical_wall_friction(10, 0.05, BEADS, 'zero_flux', 0.0):.12g}" in out


@pytest.mark.parametrize("argv, words", [
    (["threshold", "incline", "--angles", "10"], "angle must exceed atan(mu_s)"),
    (["threshold", "incline", "--angles", "25", "--points", "3"], "points must be an integer in [5, 100000]"),
    (["threshold", "chute", "--widths", "20", "--wall", "local"], "invalid choice"),
    (["threshold", "planar", "--heights", "10", "--material", "sand"], "material must be a Material or one of"),
])
def test_cli_threshold_bad_input_is_one_line_and_status_2(capsys, argv, words):
    from ngflow.cli import main

    try:
        code = main(argv)
    except SystemExit as exc:        # argparse's own refusals
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and words in err and err.count("\n") == 1
