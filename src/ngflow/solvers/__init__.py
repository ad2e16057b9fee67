"""Solvers: they know the interfaces of flow cases and materials, never a particular one.

:func:`solve` dispatches on the case: each case class names its default method in ``solver`` (the steady
1D cases say ``"steady-1d"``; transient and field cases will name theirs), and ``method=`` overrides it.
"""

from __future__ import annotations

import importlib

from ..defaults import POINTS as DEFAULT_POINTS
from ..errors import InputError
from ..numerics.compact import solve_fluidity
from .local import solve_local
from .steady import solve_steady
from ..fem.methods import FEM_METHODS   # entries that import NGSolve only when called (issue 9)

__all__ = ["METHODS", "solve", "solve_steady", "solve_local", "solve_fluidity", "DEFAULT_POINTS"]

#: Solution methods by name; any callable ``f(case, **options) -> result`` may be registered.
#: ``"steady-1d"`` is the nonlocal model; ``"local-1d"`` the local mu(I) law alone, for comparison.
METHODS = {"steady-1d": solve_steady, "local-1d": solve_local}
METHODS.update(FEM_METHODS)   # finite elements on 2D/3D meshes, ngflow.fem (optional NGSolve)


class _Registry(dict):
    """Methods by name; an entry given as ``"module:function"`` is imported on first look-up (the dynamic and
    transient solvers need scipy.linalg, whose import would double the cost of a first steady solve in a
    fresh process)."""

    def __getitem__(self, name):
        value = super().__getitem__(name)
        if isinstance(value, str):
            module, attr = value.split(":")
            value = getattr(importlib.import_module(module, __name__), attr)
            self[name] = value
        return value


METHODS = _Registry(METHODS)
METHODS["dynamic-1d"] = ".dynamic:solve_dynamic"   # steady states of either model form (issue 10)
METHODS["transient-1d"] = ".transient:solve_transient"   # solve(case, method="transient-1d", t_end=...)


_ON_FIRST_USE = {"solve_dynamic": "dynamic-1d", "solve_transient": "transient-1d"}


def __getattr__(name: str):
    if name in _ON_FIRST_USE:
        return METHODS[_ON_FIRST_USE[name]]   # imported by the registry on first look-up
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def solve(case, method=None, **options):
    """Solve ``case`` with its default method (``case.solver``) or the registered ``method`` (a name or a
    callable); options go to the method (see :func:`solve_steady`)."""
    if callable(method):
        return method(case, **options)
    if method is None:
        method = getattr(case, "solver", None)
        if method == "steady-1d" and getattr(case.material, "model", None) == "dynamic":
            method = "dynamic-1d"   # the dynamic form's steady states: nonlinear in g, solved by Newton
        if method is None:
            raise InputError(f"case must be a FlowCase (e.g. ngflow.AnnularShear) or name its solver, got "
                             f"{type(case).__name__}")
    try:
        function = METHODS[method]   # (the registry imports a deferred entry on its first look-up)
    except KeyError:
        raise InputError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}") from None
    return function(case, **options)
