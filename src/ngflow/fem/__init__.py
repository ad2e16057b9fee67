"""Finite elements for the nonlocal fluidity model on 2D, axisymmetric and 3D domains (NGSolve).

An optional part of ngflow: ``pip install 'ngflow[fem]'`` brings NGSolve and its mesher (the PyPI package
``netgen-mesher``; the package named ``netgen`` is unrelated). The core never imports NGSolve:
:func:`ngflow.solve` reaches this subpackage through :mod:`ngflow.fem.methods`, whose entries import it on
their first call, and the names below are loaded on first use (PEP 562), as in ``ngflow`` itself.

>>> import ngflow, ngflow.fem as fem
>>> problem = fem.FluidityProblem(fem.geometry.annulus(10, 20), mu=lambda x, y: 0.4 * 100 / (x*x + y*y),
...                               boundary={"inner": "local", "outer": "zero_flux"})
>>> res = ngflow.solve(problem, order=2, maxh=1.0, refinements=2)   # doctest: +SKIP
>>> res.success, res.scalars["ndof"]                                # doctest: +SKIP

Loading any of them registers NGSolve's elementwise operations with :mod:`ngflow.rheology._ops`, so that
the laws of :mod:`ngflow.rheology` evaluate on coefficient functions (docs/fem.md).
"""

from __future__ import annotations

from .._lazy import lazy_namespace

#: public name -> the module (relative to this package) that defines it
_EXPORTS = {
    **dict.fromkeys(("FluidityProblem", "COORDINATES"), ".problem"),
    **dict.fromkeys(("solve_fluidity_fem", "PRECONDITIONERS", "MESSAGES"), ".fluidity"),
    **dict.fromkeys(("FluidityResult", "FIELD_UNITS"), ".result"),
    **dict.fromkeys(("FlowProblem", "FlowBC", "NewtonStep", "FlowResult", "solve_flow_fem", "FLOW_MESSAGES"),
                    ".flow"),
    **dict.fromkeys(("SplitBottom", "SplitBottomResult", "solve_split_bottom"), ".split_bottom"),
    **dict.fromkeys(("Silo", "SiloResult", "solve_silo", "beverloo_fit"), ".silo"),
    "DistributedFluidityResult": ".mpi",
}
_SUBMODULES = ("geometry", "meshing", "problem", "fluidity", "result", "flow", "methods", "export", "case_file",
               "plots", "split_bottom", "silo", "mpi")

__all__ = [*_EXPORTS, "geometry"]


__getattr__, __dir__ = lazy_namespace(__name__, _EXPORTS, _SUBMODULES)
