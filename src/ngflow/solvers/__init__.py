"""Solvers: they know the interfaces of flow cases and materials, never a particular one."""

from __future__ import annotations

from ..errors import InputError
from .local import solve_local
from .steady import DEFAULT_POINTS, solve_fluidity, solve_steady

__all__ = ["METHODS", "solve", "solve_steady", "solve_local", "solve_fluidity", "DEFAULT_POINTS"]

#: Solution methods by name; any callable ``f(case, **options) -> result`` may be registered.
#: ``"steady-1d"`` is the nonlocal model; ``"local-1d"`` the local mu(I) law alone, for comparison.
METHODS = {"steady-1d": solve_steady, "local-1d": solve_local}


def solve(case, method: str = "steady-1d", **options):
    """Solve ``case`` with a registered method (default the steady 1D solver); see :func:`solve_steady`."""
    if callable(method):
        return method(case, **options)
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    return METHODS[method](case, **options)
