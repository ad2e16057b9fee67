"""Issue 7, Python API: one integer check everywhere, text is not a number, and fields are validated where
the solver evaluates them."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import ngflow

CASE = ngflow.AnnularShear(radius=50, wall_speed=2.5)


@pytest.mark.parametrize("points", ["100", None, [100], 3.5, True])
def test_points_must_be_an_integer(points):
    with pytest.raises(ngflow.InputError, match=r"points must be an integer in \[5, 100000\]"):
        ngflow.solve(CASE, points=points)


def test_numpy_integers_are_integers_everywhere():
    ref = ngflow.solve(CASE, points=400, maxiter=60)
    res = ngflow.solve(CASE, points=np.int64(400), maxiter=np.int64(60))
    assert res.success and res.scalars["mu_wall"] == ref.scalars["mu_wall"]
    with pytest.raises(ngflow.InputError, match="maxiter must be an integer >= 1"):
        ngflow.solve(CASE, maxiter=60.0)


@pytest.mark.parametrize("make", [lambda: ngflow.AnnularShear(radius="50", wall_speed=1.0),
                                  lambda: ngflow.PlanarShear(height=40, weight="0.04", wall_speed=1.0),
                                  lambda: ngflow.VerticalChute(width=40, weight=b"0.02")])
def test_text_is_not_a_number(make):
    with pytest.raises(ngflow.InputError, match="must be a real number"):
        make()


def test_scalar_and_list_valued_fields_broadcast():
    ref = ngflow.solve(ngflow.StressField(a=0, b=10, mu=0.3))
    for mu, p in ((lambda x: 0.3, lambda x: 1.0), (lambda x: [0.3] * len(x), 1.0)):
        res = ngflow.solve(ngflow.StressField(a=0, b=10, mu=mu, pressure_field=p))
        assert res.success
        np.testing.assert_allclose(res.velocity, ref.velocity, rtol=1e-14, atol=0)


def test_a_field_of_the_wrong_shape_is_refused_by_name():
    with pytest.raises(ngflow.InputError, match="mu must return one value per position"):
        ngflow.StressField(a=0, b=10, mu=lambda x: [0.3, 0.3])


def test_negative_friction_between_probe_points_is_refused_on_the_solver_nodes():
    """The case probes 257 points; the dip sits between two of them, where the wall-clustered mesh has nodes."""
    x0 = 10.0 / 256 * 1.5

    def mu(x):
        return 0.3 - 0.5 * np.exp(-((np.asarray(x) - x0) / 0.01) ** 2)

    case = ngflow.StressField(a=0, b=10, mu=mu)   # the probe sees no negative value
    with pytest.raises(ngflow.InputError, match="mu must be >= 0 on the whole interval"):
        ngflow.solve(case)


@pytest.mark.parametrize("bad, message", [
    ("pressure", "pressure must be positive on its whole interval"),
    ("nan", "stress field is not finite on its interval"),
    ("inf", "stress field is not finite on its interval")])
def test_a_bad_field_between_probe_points_is_refused_on_the_solver_nodes(bad, message):
    """The solver checks the field on its own nodes (one compiled pass): a pressure that dips to zero, or
    a friction that is NaN or infinite, only next to the wall, where the clustered mesh has nodes."""
    x0 = 10.0 / 256 * 1.5

    def near(x):
        return np.abs(np.asarray(x, dtype=float) - x0) < 0.01

    def mu(x):
        out = np.full(np.shape(x), 0.3)
        if bad != "pressure":
            out[near(x)] = np.nan if bad == "nan" else np.inf
        return out

    def pressure(x):
        return np.where(near(x), 0.0, 1.0) if bad == "pressure" else np.ones(np.shape(x))

    case = ngflow.StressField(a=0, b=10, mu=mu, pressure_field=pressure)
    with pytest.raises(ngflow.InputError, match=message):
        ngflow.solve(case)


def test_constant_stress_field_pickles():
    case = ngflow.StressField(a=0, b=10, mu=0.3, pressure_field=2.0)
    again = pickle.loads(pickle.dumps(case))
    assert ngflow.solve(again).scalars == ngflow.solve(case).scalars


def test_a_grain_scale_in_a_case_is_refused_not_dropped():
    """Cases are in units of the mean grain; a mass of 2 used to be accepted and silently reset to 1."""
    import dataclasses

    heavy = dataclasses.replace(ngflow.MATERIALS["kk2012-disks"], mass=2.0)
    with pytest.raises(ngflow.InputError, match="units of the mean grain.*mass = 2"):
        ngflow.VerticalChute(width=40, weight=0.02, material=heavy)
    big = dataclasses.replace(ngflow.MATERIALS["hk2013-glass-beads"], d=2e-3)
    with pytest.raises(ngflow.InputError, match="d = 0.002"):
        ngflow.AnnularShear(radius=50, wall_speed=1.0, material=big)


def test_a_dynamic_material_is_never_solved_by_the_steady_law():
    """The dynamic form's steady state differs from the paper's form: solve() must route it, and the
    steady solver must refuse it rather than answer with the wrong law."""
    import dataclasses

    from ngflow.solvers import solve_dynamic, solve_steady

    mat = dataclasses.replace(ngflow.MATERIALS["hk2013-glass-beads"], model="dynamic")
    case = ngflow.PlanarShear(height=20, weight=0.04, wall_speed=0.5, material=mat)
    routed = ngflow.solve(case, points=400)
    direct = solve_dynamic(case, points=400)
    assert routed.success and routed.scalars["mu_wall"] == direct.scalars["mu_wall"]
    steady = ngflow.solve(dataclasses.replace(case, material=ngflow.MATERIALS["hk2013-glass-beads"]), points=400)
    assert abs(routed.scalars["mu_wall"] - steady.scalars["mu_wall"]) > 1e-6   # the two laws differ here
    with pytest.raises(ngflow.InputError, match="material.model must be 'kk2012' for the steady solver"):
        solve_steady(case)


def test_a_half_chute_given_as_a_stress_field_reports_its_centre_velocity():
    chute = ngflow.VerticalChute(width=40, weight=0.02)
    half = ngflow.StressField(a=0, b=20, mu=chute.friction_shape, bc_a="symmetry")
    got = ngflow.solve(half).scalars["center_velocity"]
    assert got == pytest.approx(ngflow.solve(chute).scalars["center_velocity"], rel=1e-12)
    assert ngflow.solve(ngflow.StressField(a=0, b=20, mu=0.3)).scalars["center_velocity"] is None
