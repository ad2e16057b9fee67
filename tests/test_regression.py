"""Stored regression values of the paper's flows, known right and not only frozen.

``tests/data/regression.json`` holds, for every flow of Kamrin & Koval (2012), figs. 2-3, at the default mesh:
``mu_wall`` (annular R = 25, 50, 100, 200 at V = 2.5 and R = 50 at V = 0.25 ... 0.00025), ``mu_wall`` and the
wall shear stress (planar H = 40, w_g = 0.04, 0.08, 0.16, V = 2.5), ``center_velocity`` (chute W = 40,
w_g = 0.0175, 0.02, 0.0225) and the velocity at four fixed positions of each. Regenerate it with::

    python tests/regenerate_regression.py

which recomputes every number, solves the same equations independently with ``scipy.integrate.solve_bvp``
(its own law and equations, see its docstring) and refuses to write unless the two agree to 1e-6 (they
agree to 8e-9; the scalars to 3e-10). Here a fresh solve must reproduce the scalars to 1e-9 and each
velocity sample to its stored tolerance (1e-9, or twice its known error where the default mesh is less
accurate than that); the file must be consistent with its own cross-check; the independent solver must
still give its stored numbers; and the README must quote the stored ``mu_wall``.
"""

from __future__ import annotations

import importlib.util
import json
import pathlib
import re

import numpy as np
import pytest

HERE = pathlib.Path(__file__).resolve().parent
DATA = json.loads((HERE / "data" / "regression.json").read_text())
CASES = {c["id"]: c for c in DATA["cases"]}

_spec = importlib.util.spec_from_file_location("regenerate_regression", HERE / "regenerate_regression.py")
regen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(regen)


def test_the_file_says_how_to_regenerate_it_and_covers_every_case():
    assert DATA["regenerate"] == regen.REGENERATE == "python tests/regenerate_regression.py"
    assert regen.REGENERATE in regen.__doc__ and regen.REGENERATE in __doc__
    assert list(CASES) == [cid for cid, *_ in regen.CASES]
    assert DATA["rtol"] == regen.RTOL == 1e-9
    assert DATA["points"] == 2000
    import ngflow

    assert DATA["material"] == ngflow.MATERIALS["kk2012-disks"].to_dict()


@pytest.mark.parametrize("cid", list(CASES))
def test_a_fresh_solve_reproduces_the_stored_numbers(cid):
    case = CASES[cid]
    offsets = next(off for i, *_, off in regen.CASES if i == cid)
    now = regen.ngflow_values(case["geometry"], case["parameters"], offsets)
    for key, stored in case["scalars"].items():
        assert now["scalars"][key] == pytest.approx(stored, rel=DATA["rtol"], abs=0), key
    samples = case["velocity_samples"]
    np.testing.assert_array_equal(regen.sample_positions(case["geometry"], case["parameters"], offsets),
                                  samples["x"])
    rel = np.abs(np.array(now["velocity"]) / np.array(samples["velocity"]) - 1.0)
    assert np.all(rel <= np.array(samples["rtol"])), (rel, samples["rtol"])


def test_every_stored_number_agrees_with_the_independent_solution():
    """The stored cross-check is the file's own: ngflow's numbers against solve_bvp's, to 1e-6 (observed 8e-9),
    the excess friction mu_wall - mu_s included; the sample tolerances are what the measured errors give."""
    worst = 0.0
    for case in DATA["cases"]:
        ind = case["independent"]
        mine = {"scalars": case["scalars"], "velocity": case["velocity_samples"]["velocity"]}
        diff = regen.relative_difference(mine, ind)
        assert diff == pytest.approx(case["relative_difference"], rel=1e-12, abs=1e-300)
        assert diff <= DATA["cross_check"]["required_rtol"] == 1e-6, case["id"]
        assert case["independent_self_difference"] < 1e-9, case["id"]
        err = np.abs(np.array(mine["velocity"]) / np.array(ind["velocity"]) - 1.0)
        np.testing.assert_allclose(case["velocity_samples"]["rtol"], np.maximum(1e-9, 2.0 * err), rtol=1e-12)
        worst = max(worst, diff)
    assert worst == pytest.approx(DATA["cross_check"]["max_relative_difference"], rel=1e-12)


@pytest.mark.parametrize("cid", ["annular-R50-V2.5", "chute-W40-w0.02"])
def test_the_independent_solver_still_gives_its_stored_numbers(cid):
    """solve_bvp rerun here (0.1-0.7 s): its numbers as stored (its own error is ~1e-11), and within 1e-6 of
    a fresh ngflow solve."""
    case = CASES[cid]
    offsets = next(off for i, *_, off in regen.CASES if i == cid)
    at = regen.sample_positions(case["geometry"], case["parameters"], offsets)
    p = case["parameters"]
    if case["geometry"] == "annular":
        scalar, velocity, _, _ = regen.annular_bvp(p["radius"], p["wall_speed"])
        key = "mu_wall"
    else:
        scalar, velocity, _, _ = regen.chute_bvp(p["width"], p["weight"])
        key = "center_velocity"
    assert scalar == pytest.approx(case["independent"]["scalars"][key], rel=1e-10)
    np.testing.assert_allclose(velocity(at), case["independent"]["velocity"], rtol=1e-10)
    now = regen.ngflow_values(case["geometry"], p, offsets)
    assert now["scalars"][key] == pytest.approx(scalar, rel=1e-6)
    np.testing.assert_allclose(now["velocity"], velocity(at), rtol=1e-6)


def test_the_readme_quotes_the_stored_and_the_independent_mu_wall():
    """README: ``res.scalars["mu_wall"]  # True 0.56372958437...`` for AnnularShear(radius=50, wall_speed=2.5);
    every digit shown must be right for ngflow's stored value, a fresh solve and the independent solution."""
    import ngflow

    readme = (HERE.parent / "README.md").read_text()
    match = re.search(r"AnnularShear\(radius=50, wall_speed=2\.5\).*?\n.*?# True (0\.\d+)\.\.\.", readme)
    assert match, "the README's quoted mu_wall was not found"
    digits = match.group(1)
    quoted, unit = float(digits), 10.0 ** -(len(digits) - 2)
    assert len(digits) - 2 >= 8
    stored = CASES["annular-R50-V2.5"]
    fresh = ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=2.5)).scalars["mu_wall"]
    for value in (stored["scalars"]["mu_wall"], stored["independent"]["scalars"]["mu_wall"], fresh):
        assert abs(value - quoted) < unit, (value, digits)
