"""Every example script runs to completion (each is a user's first contact with a feature)."""

import os
import pathlib
import subprocess
import sys

import pytest

#: examples whose output a dedicated test checks in detail (tests/test_paper.py); run there, not twice
CHECKED_ELSEWHERE = {"paper_figures.py", "annular_shear_rate_independence.py"}
EXAMPLES = sorted(p for p in (pathlib.Path(__file__).parent.parent / "examples").glob("*.py")
                  if p.name not in CHECKED_ELSEWHERE)


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_dem_like_example_recovers_the_parameters_only_when_dem_artefacts_are_handled():
    """Slip fitted, biased wall stresses and wall bins excluded, relative errors given: A and alpha within
    10 %; the naive description (no slip, every bin) misses A by more than 50 %."""
    import runpy

    module = runpy.run_path(str(pathlib.Path(__file__).parent.parent / "examples"
                                / "calibrate_dem_like_annular_profile.py"))
    (a_good, alpha_good), (a_bad, _) = module["main"]()
    assert abs(a_good / 0.40 - 1) < 0.10 and abs(alpha_good / 0.50 - 1) < 0.10
    assert abs(a_bad / 0.40 - 1) > 0.5
