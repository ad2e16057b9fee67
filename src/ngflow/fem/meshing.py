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

__all__ = ["coarse_mesh", "distributed_mesh", "refine", "curve", "check_mesh_options", "on_a_mesh"]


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


def distributed_mesh(geometry, maxh, refinements: int, order: int, ranks) -> ngsolve.Mesh:
    """The mesh of ``geometry`` distributed over the ranks of ``ranks.comm``, refined and curved.

    Rank 0 meshes the coarse domain and distributes it (it keeps no elements; ranks 1 ... n-1 get one part
    each). The refinements are netgen's (``netgen.meshing.Mesh.Refine``, on every rank's part, new boundary
    vertices on the geometry) and the mesh is curved once, at the end. Two things of NGSolve's own path
    fail on a distributed mesh (NGSolve 6.2.2608, measured on the annulus): ``ngsolve.Mesh.Refine`` leaves
    the new vertices on the parts' interfaces unshared (64 402 global dofs instead of 64 084 on 3 ranks, and
    CG diverges), and once the mesh is curved a later ``Refine`` or ``Curve`` never returned on the ranks
    holding elements (the hang).
    The parts also arrive with a placeholder geometry, so each rank sets its own copy of ``geometry``
    (without it neither refinement nor curving reaches the exact boundary: the annulus's area stayed at
    the coarse polygon's). The mesh therefore has no refinement hierarchy (no multigrid) and is not the
    serial path's mesh: on the annulus its P2 error against the 1D solution was 3.6e-5 / 5.1e-6 at 1 / 2
    refinements where the serial path's is 1.5e-4 / 1.8e-5 (docs/fem-mpi.md).
    """
    import netgen.meshing as ngm

    if isinstance(geometry, (ngsolve.Mesh, ngm.Mesh)):
        raise InputError("comm needs the problem's geometry (e.g. ngflow.fem.geometry.annulus(10, 20)), which "
                         "rank 0 meshes and distributes; the problem was given a mesh")
    comm = ranks.comm
    message = None
    if ranks.rank == 0:
        coarse = geometry.GenerateMesh() if maxh is None else geometry.GenerateMesh(maxh=maxh)
        if coarse.GetNrIdentifications():
            message = ("comm does not take periodic sides (the geometry identifies boundaries; NGSolve's "
                       "periodic space is not validated on a distributed mesh here): solve it without comm")
    ranks.raise_first(message)
    if ranks.rank == 0:
        local = coarse.Distribute(comm)
    else:
        local = ngm.Mesh.Receive(comm)
        local.SetGeometry(geometry)
    for _ in range(refinements):
        local.Refine()
    mesh = ngsolve.Mesh(local)
    curve(mesh, order)
    return mesh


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
