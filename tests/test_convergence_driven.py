"""Issue 8 item 3: the driven solve's error falls steadily with N, with no jump where the coarse level starts.

The error is that of S - S_y (the excess drive stress, which keeps its meaning in the slow regime) against
the independent Richardson-extrapolated finite-difference reference of ``test_accuracy_ranges`` (good to
~1e-11 of S - S_y here). Before the fix the yield-point clustering existed only for N >= 1600: the error was
2.9e-8 at N = 1599 and 3.3e-11 at N = 1600.

Observed (relative error of S - S_y, N = 200, 400, ..., 6400):
annular R = 50, V = 1:            4.6e-9 3.3e-9 6.3e-10 1.6e-10 2.2e-11 (reference floor)
planar H = 40, w = 0.16, V = 2.5: 3.5e-8 2.8e-9 3.6e-10 2.2e-10 1.8e-11 (floor)
planar H = 100, w = 0.04, V = 0.01: 1.8e-6 1.2e-7 7.2e-9 7.3e-10 1.4e-10 6e-11 (floor)
The observed order from N = 200 to the floor is 1.9 - 2.7, not the scheme's 4: the yield point, where
1/xi^2 ~ |mu - mu_s|^1.2 is not smooth, limits it (it is clustered, but not on a node).
"""

import math

import numpy as np
import pytest

import ngflow
from test_accuracy_ranges import MU_S, annular, planar, richardson

#: Below this relative error the reference's own error (~1e-11 of S, so more of a small S - S_y) and rounding
#: take over.
FLOOR = 5e-11
LEVELS = [200, 400, 800, 1600, 3200, 6400, 12800, 25600, 32000]

CASES = [
    (ngflow.AnnularShear(radius=50, wall_speed=1.0), lambda: annular(50.0), 1.0, FLOOR),
    (ngflow.PlanarShear(height=40, weight=0.16, wall_speed=2.5), lambda: planar(40.0, 0.16), 2.5, FLOOR),
    # S - S_y = 3e-3 here: observed reference floor 6e-11 - 9e-11
    (ngflow.PlanarShear(height=100, weight=0.04, wall_speed=0.01), lambda: planar(100.0, 0.04), 0.01, 1.5e-10),
]


def excess_error(case, ref, points):
    s = ngflow.solve(case, points=points).scalars["wall_shear_stress"]
    return abs(s - ref["stress"]) / (ref["stress"] - MU_S)


@pytest.mark.parametrize("case, geometry, speed, floor", CASES, ids=["annular", "planar-gravity", "planar-slow"])
def test_driven_error_falls_at_every_doubling_to_the_floor(case, geometry, speed, floor):
    ref = richardson(geometry(), 16000, speed=speed)
    errors = np.array([excess_error(case, ref, n) for n in LEVELS])
    above = np.nonzero(errors > floor)[0]
    assert above.size >= 3 and above[-1] == above.size - 1, errors   # the large errors come first
    # every doubling above the floor reduces the error; none rebounds once there
    assert np.all(np.diff(errors[: above.size + 1]) < 0.0), errors
    assert np.all(errors[above.size:] < 3 * floor), errors
    # the observed order, from N = 200 to the first level at the floor
    k = above.size
    order = math.log(errors[0] / errors[k]) / math.log(LEVELS[k] / LEVELS[0])
    assert order >= 1.8, (order, errors)


def test_no_jump_where_the_coarse_level_size_changes():
    """N = 1599 and 1600 used to differ by 1000x (yield clustering switched on at 1600); now both have it."""
    case = ngflow.AnnularShear(radius=50, wall_speed=1.0)
    ref = richardson(annular(50.0), 16000, speed=1.0)
    e1599, e1600, e1200 = (excess_error(case, ref, n) for n in (1599, 1600, 1200))
    assert e1599 < 5e-10 and e1600 < 5e-10 and e1200 < 1e-9
    assert max(e1599, e1600) / max(min(e1599, e1600), FLOOR) < 10.0
