"""The core never loads NGSolve: the finite elements are an optional extra, reached only when asked for.

Runs without NGSolve installed (the check is on ``sys.modules`` in a fresh interpreter).
"""

from __future__ import annotations

import subprocess
import sys

import ngflow


def _fresh(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_a_1d_solve_loads_neither_ngsolve_nor_netgen():
    code = ("import sys, ngflow\n"
            "res = ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=2.5))\n"
            "import ngflow.fem\n"   # the subpackage itself loads its names lazily
            "assert res.success\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('ngsolve', 'netgen', 'pyngcore')\n"
            "             or m.startswith('ngflow.fem.') and m != 'ngflow.fem.methods'))")
    assert _fresh(code) == "[]"


def test_the_fem_method_is_registered_without_loading_it():
    assert "fem-fluidity" in ngflow.METHODS
    assert callable(ngflow.METHODS["fem-fluidity"])
