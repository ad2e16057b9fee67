"""The matched-N choice of benchmarks/steady.py: the smallest N whose error stays within target up to N = 2000."""

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "bench_steady", Path(__file__).resolve().parents[1] / "benchmarks" / "steady.py")
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)


@pytest.mark.parametrize("errors, expected", [
    ({200: 2e-9, 400: 5e-10, 800: 1e-11, 2000: 1e-11}, 400),          # monotone
    ({200: 5e-10, 400: 2e-9, 800: 1e-11, 2000: 1e-11}, 800),          # a dip at 200, not kept
    ({200: 5e-10, 400: 5e-10, 2000: 2e-9, 4000: 1e-11}, 4000),         # only beyond 2000
    ({200: 5e-10, 2000: 1e-11, 4000: 2e-9}, 200),                      # beyond 2000 does not count
    ({200: 2e-9, 2000: 2e-9, 4000: 2e-9}, None),                       # never
    ({200: 1e-9, 2000: 1e-9}, 200),                                    # the target itself is met
])
def test_smallest_robust_points(errors, expected):
    assert bench.smallest_robust_points(errors, 1e-9) == expected
