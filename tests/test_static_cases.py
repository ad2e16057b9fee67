"""Static cases are answers, not errors (issue 7): friction at or below mu_s everywhere gives g = 0, v = 0."""

import numpy as np
import pytest

import ngflow
from ngflow.errors import MESSAGES

MU_S = ngflow.MATERIALS["kk2012-disks"].mu_s

STATIC = [
    ngflow.AnnularShear(radius=50, wall_stress=0.2),
    ngflow.AnnularShear(radius=50, wall_stress=MU_S),            # exactly at yield: g_loc = 0 at the wall
    ngflow.AnnularShear(radius=50, wall_stress=0.0),
    ngflow.PlanarShear(height=40, weight=0.1, wall_stress=0.25),
    ngflow.PlanarShear(height=40, weight=0.0, wall_stress=MU_S),
    ngflow.VerticalChute(width=40, weight=0.01),                  # w W / 2 = 0.2 < mu_s
    ngflow.VerticalChute(width=40, weight=MU_S / 20),             # exactly at the threshold
    ngflow.StressField(a=0.0, b=10.0, mu=0.15),
    ngflow.StressField(a=2.0, b=12.0, mu=lambda x: 0.26 * 2.0 / x, geometry_metric="polar", bc_a=0.0),
]


@pytest.mark.parametrize("case", STATIC, ids=lambda c: f"{c.name}")
@pytest.mark.parametrize("method", ["steady-1d", "local-1d"])
def test_a_static_case_is_the_exact_static_solution(case, method):
    res = ngflow.solve(case, method=method)
    assert res.success and res.status == 6
    assert res.message.startswith(MESSAGES[6]) and "static" in res.message
    for name in ("fluidity", "local_fluidity", "shear_rate", "velocity", "inertial_number"):
        assert np.all(getattr(res, name) == 0.0), name
    # the stress field is still the case's: mu = S * shape, at or below mu_s everywhere
    assert np.all(res.mu <= MU_S)
    np.testing.assert_allclose(res.mu, np.asarray(case.friction_shape(res.x if not case.mirrored else
                                                                      np.abs(res.x))) *
                               (case.wall_stress if getattr(case, "wall_stress", None) is not None else 1.0),
                               rtol=1e-14)
    assert res.raise_for_status() is res
    if case.mirrored:
        assert res.scalars["center_velocity"] == 0.0


def test_just_above_yield_flows_and_tends_to_the_static_answer():
    """Continuity at the threshold: a wall stress 1e-9 above yield flows, with a creep speed that vanishes
    with the excess, so the static answer is the limit, not a jump."""
    speeds = [ngflow.solve(ngflow.AnnularShear(radius=50, wall_stress=MU_S * (1 + e))).velocity[0]
              for e in (1e-3, 1e-6, 1e-9)]
    assert all(v > 0 for v in speeds)
    assert speeds[0] > speeds[1] > speeds[2] and speeds[2] < 1e-4 * speeds[0]


def test_a_wall_imposing_fluidity_below_yield_creeps_it_is_not_static():
    """mu < mu_s everywhere but g = 1 at a wall: the creep solution (g'' = k g), not the static one."""
    res = ngflow.solve(ngflow.StressField(a=0.0, b=10.0, mu=0.15, bc_a=1.0))
    assert res.success and res.status == 1
    kap = np.sqrt(ngflow.inverse_squared_cooperativity_length(0.15, ngflow.MATERIALS["kk2012-disks"]))
    exact = np.sinh(kap * (10.0 - res.x)) / np.sinh(kap * 10.0)   # g(0) = 1, g(10) = g_loc = 0
    np.testing.assert_allclose(res.fluidity, exact, atol=1e-9)
    assert res.velocity[0] > 0.0


@pytest.mark.parametrize("make, words", [
    (lambda: ngflow.AnnularShear(radius=50, wall_stress=-0.1), "wall_stress must be in [0, 10000]"),
    (lambda: ngflow.VerticalChute(width=40, weight=-0.01), "weight must be in (0, 1]"),
    (lambda: ngflow.VerticalChute(width=-40, weight=0.01), "width must be in [1, 100000]"),
    (lambda: ngflow.PlanarShear(height=40, wall_speed=0.0), "wall_speed must be in [1e-12, 10000]"),
])
def test_invalid_inputs_are_still_errors(make, words):
    with pytest.raises(ValueError, match=__import__("re").escape(words)):
        make()
