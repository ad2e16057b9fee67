"""Flow down an inclined plane (issue 10): the case, the free surface P -> 0, H_stop, the Bagnold limit.

Exact anchors (Kamrin & Henann, Soft Matter 2015; /work/shared/reference/nonlocal-codes-and-anchors.md):
with g = 0 at the base and zero flux at the surface the dynamic form rests for H < H_stop =
(pi/2) A d / sqrt(tan(theta) - mu_s) (glass beads: 5.07 d at 22 deg, 2.60 d at 25 deg, 1.71 d at 30 deg) and
flows above it; thick layers tend to the Bagnold profile u ~ H^1.5 - (H - z)^1.5.
"""

from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest

import ngflow
from ngflow.cases import GEOMETRIES, InclinedLayer
from ngflow.cli import main
from ngflow.errors import MESSAGES
from ngflow.solvers.dynamic import solve_dynamic

BEADS = ngflow.MATERIALS["glass-beads-dynamic"]


def h_stop(angle):
    return 0.5 * math.pi * BEADS.A / math.sqrt(math.tan(math.radians(angle)) - BEADS.mu_s)


def test_the_published_stopping_heights():
    assert [round(h_stop(a), 2) for a in (22, 25, 30)] == [5.07, 2.60, 1.71]


def test_the_case_carries_its_facts():
    case = InclinedLayer(thickness=10, angle=25)
    assert GEOMETRIES["incline"] is InclinedLayer and case.solver == "dynamic-1d"
    assert case.material is BEADS
    assert case.boundary_conditions() == (ngflow.FluidityBC("value", 0.0), ngflow.FluidityBC("zero_flux"))
    z = np.array([0.0, 4.0, 10.0])
    np.testing.assert_allclose(case.friction_shape(z), math.tan(math.radians(25)))
    np.testing.assert_allclose(case.pressure(z), math.cos(math.radians(25)) * (10.0 - z))
    assert case.kinematics.fixed_end == "a" and case.drive_end == "b" and case.wall_end == "a"
    np.testing.assert_allclose(InclinedLayer.model_position([1.0, 3.0], "surface", {"thickness": 10}), [9.0, 7.0])
    assert pickle.loads(pickle.dumps(case)) == case


@pytest.mark.parametrize("kwargs, words", [
    ({"thickness": 0.5, "angle": 25}, r"thickness must be in \[1, 100000\]"),
    ({"thickness": 10, "angle": 20}, r"angle must exceed atan\(mu_s\) = 20.9"),
    ({"thickness": 10, "angle": 90}, r"angle must be in \(0, 90\)"),
    ({"thickness": 10, "angle": "25"}, "angle must be a real number"),
    ({"thickness": 10, "angle": 25, "surface": "sticky"}, "boundary condition kind must be one of"),
])
def test_bad_parameters_are_refused_by_name(kwargs, words):
    with pytest.raises(ValueError, match=words):
        InclinedLayer(**kwargs)


@pytest.mark.parametrize("material, order_low", [("hk2013-glass-beads", 3.8), ("glass-beads-dynamic", 3.8)])
def test_free_surface_keeps_fourth_order(material, order_low):
    """P = 0 at the surface: t_i is infinite there (the dynamic g^2 coefficient ~ P^-1/2, kk2012's
    g_loc ~ P^1/2); integrating the factor exactly keeps the surface velocity fourth order in N."""
    case = InclinedLayer(thickness=20, angle=25, material=material)
    ref = solve_dynamic(case, points=3200).scalars["drive_velocity"]
    errors = [abs(solve_dynamic(case, points=n).scalars["drive_velocity"] - ref) for n in (50, 100, 200)]
    order = -np.polyfit(np.log([50, 100, 200]), np.log(errors), 1)[0]
    assert order > order_low, (order, errors)
    assert errors[-1] < 5e-7 * ref


@pytest.mark.parametrize("angle", [22, 25, 30])
def test_the_layer_rests_below_h_stop_and_flows_above(angle):
    below = ngflow.solve(InclinedLayer(thickness=0.98 * h_stop(angle), angle=angle), points=400)
    above = ngflow.solve(InclinedLayer(thickness=1.02 * h_stop(angle), angle=angle), points=400)
    assert below.success and below.status == 20 and below.message == MESSAGES[20]
    assert np.all(below.velocity == 0.0) and np.all(below.fluidity == 0.0)
    assert above.success and above.status == 22 and above.scalars["drive_velocity"] > 0.0


def test_the_flowing_branch_grows_continuously_from_h_stop():
    """A supercritical onset: the surface velocity vanishes linearly in H - H_stop (the g^2 term saturates the
    growing mode), so doubling the excess height doubles it to within 10 %."""
    speeds = [ngflow.solve(InclinedLayer(thickness=(1 + eps) * h_stop(25), angle=25), points=400)
              .scalars["drive_velocity"] for eps in (0.01, 0.02)]
    assert 1.8 < speeds[1] / speeds[0] < 2.2, speeds


def test_kk2012_form_has_no_stopping_height():
    """The paper's law with the same beads flows below H_stop: g = 0 is not a solution when g_loc > 0."""
    res = ngflow.solve(InclinedLayer(thickness=0.5 * h_stop(22) + 1, angle=22, material="hk2013-glass-beads"),
                       points=400)
    assert res.success and res.scalars["drive_velocity"] > 1e-3


def test_thick_layers_tend_to_the_bagnold_profile():
    """u/u_Bagnold at the surface -> 1 like 1/H (boundary layers of width ~xi at base and surface); the shape
    u(z)/u(H) -> 1 - (1 - z/H)^1.5."""
    deficits = []
    for height in (40.0, 160.0):
        case = InclinedLayer(thickness=height, angle=22)
        res = ngflow.solve(case, points=800)
        deficits.append(1.0 - res.scalars["drive_velocity"] / float(case.bagnold_velocity(height)))
        shape = res.velocity / res.velocity[-1]
        bagnold = 1.0 - (1.0 - res.x / height) ** 1.5
        assert np.max(np.abs(shape - bagnold)) < (0.12 if height == 40 else 0.04)
    assert 3.5 < deficits[0] / deficits[1] < 4.5, deficits
    assert deficits[1] < 0.05


def test_bagnold_velocity_is_the_local_law():
    """kk2012 form with A -> 0 (no nonlocality) and g = g_loc walls is the local law: the Bagnold profile."""
    import dataclasses

    local = dataclasses.replace(ngflow.MATERIALS["hk2013-glass-beads"], A=1e-4, name="")
    case = InclinedLayer(thickness=30, angle=24, material=local, base="local", surface="local")
    res = ngflow.solve(case, points=2000)
    np.testing.assert_allclose(res.velocity, case.bagnold_velocity(res.x), rtol=2e-3, atol=1e-6)


def test_flux_is_the_integral_of_the_velocity():
    res = ngflow.solve(InclinedLayer(thickness=12, angle=26), points=2000)
    assert res.scalars["flux"] == pytest.approx(np.trapezoid(res.velocity, res.x), rel=1e-6)
    assert res.scalars["drive_velocity"] == res.velocity[-1]


def test_cli_solves_an_incline(capsys, tmp_path):
    out = tmp_path / "incline.csv"
    code = main(["solve", "incline", "--thickness", "10", "--angle", "25", "--material", "glass-beads-dynamic",
                 "--points", "300", "--csv", str(out)])
    assert code == 0 and out.exists()
    assert "incline" in capsys.readouterr().out
    code = main(["solve", "incline", "--thickness", "2", "--angle", "25", "--material", "glass-beads-dynamic",
                 "--points", "300", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["success"] and data["message"] == MESSAGES[20]
    code = main(["solve", "incline", "--thickness", "10", "--angle", "12"])
    assert code == 2 and "angle must exceed atan(mu_s)" in capsys.readouterr().err
