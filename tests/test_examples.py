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
