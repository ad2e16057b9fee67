"""Solvers: they know the interfaces of flow cases and materials, never a particular one."""

from __future__ import annotations

from ..errors import InputError
from .steady import DEFAULT_POINTS, solve_fluidity, solve_steady

__all__ = ["METHODS", "solve", "solve_steady", "solve_fluidity", "DEFAULT_POINTS"]

#: Solution methods by name; any callable ``f(case, **options) -> result`` may be registered.
METHODS = {"steady-1d": solve_steady}


def solve(case, method: str = "steady-1d", **options):
    """Solve ``case`` with a registered method (default the steady 1D solver); see :func:`solve_steady`."""
    if callable(method):
        return method(case, **options)
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    return METHODS[method](case, **options)
