"""Adding a flow is one file: a new module in ``ngflow/cases/`` registers itself and ``ngflow solve`` offers it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import ngflow.cases

NEW_CASE = textwrap.dedent('''
    """A test flow: planar shear without gravity under another name."""

    from dataclasses import dataclass
    from typing import ClassVar

    from .planar import PlanarShear
    from .base import register_geometry


    @register_geometry
    @dataclass(frozen=True)
    class TwinShear(PlanarShear):
        name: ClassVar[str] = "twin"
        summary: ClassVar[str] = "planar shear again (test)"
''')


def test_a_new_case_module_is_registered_and_offered_by_the_cli(tmp_path):
    """On a copy of the installed package (compiled kernels included), so the checkout is never touched."""
    import shutil

    package = os.path.dirname(os.path.dirname(ngflow.cases.__file__))
    copy = tmp_path / "ngflow"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "cases" / "twin_test_case.py").write_text(NEW_CASE)
    code = ("import ngflow.cases, ngflow.cli, sys; assert ngflow.cases.__file__.startswith(sys.argv[1]); "
            "assert 'twin' in ngflow.cases.GEOMETRIES; "
            "sys.exit(ngflow.cli.main(['solve', 'twin', '--height', '10', '--wall-speed', '1', '--points', '100',"
            " '--json']))")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, timeout=120,
                         env=env)
    assert out.returncode == 0, out.stderr
    assert '"geometry": "twin"' in out.stdout
