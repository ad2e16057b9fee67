"""The finite-element methods of :data:`ngflow.solvers.METHODS`; each imports NGSolve on its first call.

This module imports nothing heavy, so ``ngflow.solvers`` can register the methods without loading NGSolve
(``import ngflow; ngflow.solve(ngflow.AnnularShear(...))`` never does).
"""

from __future__ import annotations

__all__ = ["FEM_METHODS", "fem_fluidity"]


def fem_fluidity(problem, **options):
    """:func:`ngflow.fem.fluidity.solve_fluidity_fem` (the fluidity field of a given stress field)."""
    from .fluidity import solve_fluidity_fem

    return solve_fluidity_fem(problem, **options)


#: method name -> entry point, merged into :data:`ngflow.solvers.METHODS`
FEM_METHODS = {"fem-fluidity": fem_fluidity}
