"""Meshes for the field solves: a private coarse mesh from a geometry or a given mesh, refined uniformly.

Large meshes are made by meshing coarse and refining (``mesh.Refine()``: each triangle into four, each
tetrahedron into eight, new boundary vertices on the exact geometry), which also gives the multigrid
preconditioner its hierarchy; ``order >= 2`` meshes are curved to the geometry after every refinement so
that the boundary is as accurate as the elements.
"""

from __future__ import annotations

from . import _ngsolve_ops  # noqa: F401  (first: NGSolve, or what to install; the law's ops)
import netgen.meshing
import ngsolve

from ..errors import InputError, check_int, check_real

__all__ = ["coarse_mesh", "refine", "curve", "check_mesh_options"]


def check_mesh_options(geometry, maxh, refinements, order):
    """Validated ``(maxh, refinements, order)``; ``maxh`` applies to a geometry only."""
    order = check_int("order", order, low=1, high=6)
    refinements = check_int("refinements", refinements, low=0, high=12)
    if maxh is not None:
        if isinstance(geometry, (ngsolve.Mesh, netgen.meshing.Mesh)):
            raise InputError("maxh applies to a geometry; the problem was given a mesh (refine it with "
                             "refinements= instead)")
        maxh = check_real("maxh", maxh, low=0.0)
    return maxh, refinements, order


def coarse_mesh(geometry, maxh) -> ngsolve.Mesh:
    """A new ``ngsolve.Mesh``: ``geometry`` meshed with ``maxh``, or a copy of a given mesh (the solver
    refines and curves its own copy, never the caller's mesh)."""
    if isinstance(geometry, ngsolve.Mesh):
        return ngsolve.Mesh(geometry.ngmesh.Copy())
    if isinstance(geometry, netgen.meshing.Mesh):
        return ngsolve.Mesh(geometry.Copy())
    ngmesh = geometry.GenerateMesh() if maxh is None else geometry.GenerateMesh(maxh=maxh)
    return ngsolve.Mesh(ngmesh)


def curve(mesh: ngsolve.Mesh, order: int) -> None:
    """Curve the elements at the geometry's boundaries to ``order`` (nothing for ``order = 1``)."""
    if order > 1:
        mesh.Curve(order)


def refine(mesh: ngsolve.Mesh, order: int) -> None:
    """One uniform refinement (on the geometry) and, for ``order >= 2``, curving again."""
    mesh.Refine()
    curve(mesh, order)
