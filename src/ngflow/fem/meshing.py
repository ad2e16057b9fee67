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

__all__ = ["coarse_mesh", "refine", "curve", "check_mesh_options", "on_a_mesh"]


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


def coarse_mesh(geometry, maxh, refinements: int = 0) -> tuple[ngsolve.Mesh, bool]:
    """The mesh to solve on, and whether the solver owns it (may refine and curve it).

    A geometry is meshed with ``maxh``. A given ``ngsolve.Mesh`` is used as it is, curvature included, when it
    is not to be refined (so that grid functions on it, e.g. a stress field computed there, stay valid);
    a mesh to be refined, or a ``netgen.meshing.Mesh``, is copied: the caller's mesh is never changed.
    """
    if isinstance(geometry, ngsolve.Mesh):
        if refinements == 0:
            return geometry, False
        return ngsolve.Mesh(geometry.ngmesh.Copy()), True
    if isinstance(geometry, netgen.meshing.Mesh):
        return ngsolve.Mesh(geometry.Copy()), True
    ngmesh = geometry.GenerateMesh() if maxh is None else geometry.GenerateMesh(maxh=maxh)
    return ngsolve.Mesh(ngmesh), True


def on_a_mesh(cf) -> bool:
    """True if the coefficient function contains a grid function (it then lives on that grid function's
    mesh and means nothing on another one, nor after a refinement)."""
    return "gridfunction" in str(cf).lower()


def curve(mesh: ngsolve.Mesh, order: int) -> None:
    """Curve the elements at the geometry's boundaries to ``order`` (nothing for ``order = 1``)."""
    if order > 1:
        mesh.Curve(order)


def refine(mesh: ngsolve.Mesh, order: int) -> None:
    """One uniform refinement (on the geometry) and, for ``order >= 2``, curving again."""
    mesh.Refine()
    curve(mesh, order)
