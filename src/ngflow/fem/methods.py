"""The finite-element methods of :data:`ngflow.solvers.METHODS`; each imports NGSolve on its first call.

This module imports nothing heavy, so ``ngflow.solvers`` can register the methods without loading NGSolve
(``import ngflow; ngflow.solve(ngflow.AnnularShear(...))`` never does).
"""

from __future__ import annotations

__all__ = ["FEM_METHODS", "fem_fluidity", "fem_flow", "fem_split_bottom", "fem_silo"]


def fem_fluidity(problem, **options):
    """:func:`ngflow.fem.fluidity.solve_fluidity_fem` (the fluidity field of a given stress field)."""
    from .fluidity import solve_fluidity_fem

    return solve_fluidity_fem(problem, **options)


def fem_flow(problem, **options):
    """:func:`ngflow.fem.flow.solve_flow_fem` (the coupled steady flow: velocity, pressure, fluidity)."""
    from .flow import solve_flow_fem

    return solve_flow_fem(problem, **options)


def fem_split_bottom(case, **options):
    """:func:`ngflow.fem.split_bottom.solve_split_bottom` (the axisymmetric split-bottom cell)."""
    from .split_bottom import solve_split_bottom

    return solve_split_bottom(case, **options)


def fem_silo(case, **options):
    """:func:`ngflow.fem.silo.solve_silo` (the 2D silo draining through an orifice, with inertia)."""
    from .silo import solve_silo

    return solve_silo(case, **options)


#: method name -> entry point, merged into :data:`ngflow.solvers.METHODS`
FEM_METHODS = {"fem-fluidity": fem_fluidity, "fem-flow": fem_flow, "fem-split-bottom": fem_split_bottom,
               "fem-silo": fem_silo}
