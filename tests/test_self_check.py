"""The steady solver's self-check: every property it tests fails it when broken, and a true solution passes.

Each solve ends in ``_self_check`` (finite nodes and fields, g >= 0, the discrete equations, the velocity's
wall values and monotonicity, the drive speed); a solve that fails it is reported with status 7. Here the
accepted state of real solves is captured and then broken one property at a time.
"""

from __future__ import annotations

import numpy as np
import pytest

import ngflow
from ngflow.solvers import steady

CASES = {
    "annular": ngflow.AnnularShear(radius=40.0, wall_speed=0.3),
    "planar": ngflow.PlanarShear(height=40.0, weight=0.04, wall_speed=2.5),
    "chute": ngflow.VerticalChute(width=40.0, weight=0.02),
}


def _captured(case, monkeypatch):
    seen = {}
    original = steady._self_check

    def spy(*args):
        seen["args"] = args
        return original(*args)

    monkeypatch.setattr(steady, "_self_check", spy)
    result = ngflow.solve(case, points=400)
    assert result.success and result.status in (0, 1)
    return seen["args"]


def _with(args, **changes):
    case, ev, s, eps, u, fields, speed, status = args
    fields = {k: v.copy() for k, v in fields.items()}
    u = u.copy()
    for name, change in changes.items():
        if name == "u":
            u = change(u)
        elif name == "speed":
            speed = change(speed)
        else:
            fields[name] = change(fields[name])
    return steady._self_check(case, ev, s, eps, u, fields, speed, status)


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_true_solution_passes_and_each_broken_property_fails(name, monkeypatch):
    args = _captured(CASES[name], monkeypatch)
    assert _with(args) is None

    def at(i, value):
        def change(a):
            a[i] = value
            return a
        return change

    mid = args[4].size // 2
    assert "not finite" in _with(args, u=at(mid, np.nan))
    assert "inertial number is not finite" in _with(args, inertial_number=at(3, np.inf))
    assert "negative" in _with(args, fluidity=at(mid, -1e-3))
    # one node's u moved by 1e-6 relative: the discrete equations there no longer hold
    assert "discrete equations" in _with(args, u=lambda u: u * np.where(np.arange(u.size) == mid, 1 + 1e-6, 1.0))
    v = args[5]["velocity"]
    fixed = -1 if args[0].kinematics.fixed_end == "b" else 0
    assert "fixed wall" in _with(args, velocity=at(fixed, 1e-9 * np.max(np.abs(v))))
    bump = np.zeros_like(v)
    bump[mid] = 0.2 * np.max(np.abs(v))   # a bump in the middle: no longer monotone
    assert "monotone" in _with(args, velocity=lambda w: w + bump)
    assert "differs from the solved one" in _with(args, speed=lambda sp: sp * (1 + 1e-6))
