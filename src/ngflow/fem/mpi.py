"""The fluidity solve on several MPI ranks: the communicator's reductions and the distributed result.

NGSolve's MPI model (the PyPI wheel is built with it): rank 0 meshes the coarse domain and distributes it
(``netgen.meshing.Mesh.Distribute``); rank 0 then keeps **no elements** and ranks 1 ... n-1 hold one METIS
part each, so ``mpiexec -n 2`` puts the whole mesh on rank 1 and ``-n 3`` is the first run with two parts
(docs/fem-mpi.md). Every scalar the solver and the result report is reduced over the ranks here, so every
rank returns the same numbers; an input refused on one rank is refused on all of them with the same
message (an error on one rank alone would leave the others waiting in a collective call).

mpi4py is imported only when a communicator is given: ``ngflow.fem`` works without it.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from . import _ngsolve_ops  # noqa: F401  (first: NGSolve, or what to install; the law's ops)
import ngsolve

from ..errors import InputError
from .result import FluidityResult, quadrature_difference

__all__ = ["ranks", "Serial", "Ranks", "DistributedFluidityResult", "DISTRIBUTED_PRECONDITIONERS"]

#: what each preconditioner of the serial solve becomes on a distributed mesh: NGSolve's multigrid
#: preconditioner fails there (``std::bad_cast`` in the assembly) and a distributed mesh refined by netgen
#: has no hierarchy anyway; the sparse Cholesky factorisation is local, NGSolve's "masterinverse" gathers
#: the matrix on rank 0 and factorises it there.
DISTRIBUTED_PRECONDITIONERS = {"multigrid": "bddc", "bddc": "bddc", "local": "local", "direct": "masterinverse"}


class Serial:
    """One process: every reduction is the identity."""

    size, rank = 1, 0
    comm = None

    def max(self, value: float) -> float:
        return value

    def min(self, value: float) -> float:
        return value

    def sum(self, value):
        return value

    def raise_first(self, message: str | None) -> None:
        if message is not None:
            raise InputError(message)


class Ranks(Serial):
    """The ranks of an mpi4py communicator; each method is collective (every rank must call it)."""

    def __init__(self, comm):
        from mpi4py import MPI

        self._mpi = MPI
        self.comm = comm
        self.size, self.rank = comm.size, comm.rank

    def max(self, value: float) -> float:
        return self.comm.allreduce(float(value), op=self._mpi.MAX)

    def min(self, value: float) -> float:
        return self.comm.allreduce(float(value), op=self._mpi.MIN)

    def sum(self, value):
        if isinstance(value, np.ndarray):
            out = np.empty_like(value)
            self.comm.Allreduce(np.ascontiguousarray(value), out, op=self._mpi.SUM)
            return out
        return self.comm.allreduce(value, op=self._mpi.SUM)

    def raise_first(self, message: str | None) -> None:
        """Raise ``InputError(message)`` on every rank if any rank has a message (the lowest rank's)."""
        messages = [m for m in self.comm.allgather(message) if m is not None]
        if messages:
            raise InputError(messages[0])


def ranks(comm) -> Serial:
    """:class:`Serial` for ``comm=None``, else :class:`Ranks` of the mpi4py communicator ``comm``."""
    if comm is None:
        return Serial()
    try:
        from mpi4py import MPI
    except ImportError:
        raise InputError("comm needs mpi4py (pip install 'ngflow[mpi]', which brings mpi4py and MPICH's "
                         "mpiexec)") from None
    if not isinstance(comm, MPI.Intracomm):
        raise InputError(f"comm must be an mpi4py intracommunicator (e.g. mpi4py.MPI.COMM_WORLD), got "
                         f"{type(comm).__name__}")
    return Ranks(comm)


_LOCAL_ONLY = ("under MPI each rank holds part of the mesh: {what} are not gathered onto one rank. Use "
               "res.scalars, res.evaluate(points) and res.compare(reference), which are reduced over the ranks, "
               "or solve without comm for vertex arrays and VTU output (docs/fem-mpi.md)")


@dataclasses.dataclass
class DistributedFluidityResult(FluidityResult):
    """A :class:`~ngflow.fem.result.FluidityResult` whose mesh is distributed over MPI ranks.

    ``scalars`` are reduced when the result is made, so any rank may read them alone; ``compare`` and
    ``evaluate`` are collective (call them on every rank) and return the same values on every rank; the grid
    function and the mesh are each rank's part. Vertex arrays, data frames
    and VTU output would need the parts gathered and are refused with an error saying so.
    """

    ranks: Serial = dataclasses.field(default_factory=Serial, repr=False)

    def __post_init__(self):
        # reduced now, on every rank: a lazy reduction read on rank 0 alone (``if rank == 0:
        # print(res.scalars)``) would wait for the other ranks forever
        self.scalars  # noqa: B018

    @functools.cached_property
    def scalars(self) -> dict:
        w = self.problem.radial_weight()
        w = ngsolve.CoefficientFunction(1.0) if w is None else w
        measure = ngsolve.Integrate(w, self.mesh)   # NGSolve sums integrals over the ranks
        vertex_g = self.gridfunction.vec.FV().NumPy()[: self.mesh.nv]
        return {"ndof": int(self.gridfunction.space.ndofglobal),
                "vertices": int(ngsolve.H1(self.mesh, order=1).ndofglobal),
                "elements": int(self.ranks.sum(int(self.mesh.ne))),   # each element lives on one rank
                "max_fluidity": self.ranks.max(np.max(vertex_g) if vertex_g.size else -math.inf),
                "mean_fluidity": float(ngsolve.Integrate(w * self.gridfunction, self.mesh) / measure),
                "measure": float(measure), "ranks": int(self.ranks.size)}

    def evaluate(self, points, field: str = "fluidity") -> np.ndarray:
        """A field at points, shape ``(n, dim)``, on every rank: each rank evaluates the points in its part,
        and a point on the interface of two parts (found by both) gets the mean of their values."""
        cf = self.coefficient(field)
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if pts.ndim != 2 or pts.shape[1] != self.mesh.dim:
            raise InputError(f"points must have shape (n, {self.mesh.dim}), got {np.shape(points)}")
        values = np.zeros((len(pts), cf.dim))
        found = np.zeros(len(pts))
        if self.mesh.ne:
            mips = self.mesh(*pts.T)
            here = np.asarray(mips["nr"]).ravel() >= 0
            if here.any():
                local = np.asarray(cf(self.mesh(*pts[here].T))).reshape(int(here.sum()), cf.dim)
                values[here], found[here] = local, 1.0
        values, found = self.ranks.sum(values), self.ranks.sum(found)
        outside = np.flatnonzero(found == 0)
        if outside.size:
            raise InputError(f"points must lie in the mesh; {outside.size} do not, the first {pts[outside[0]]}")
        values = values / found[:, None]
        return values[:, 0] if cf.dim == 1 else values

    def compare(self, reference, order: int | None = None) -> dict:
        """As :meth:`FluidityResult.compare`, with the quadrature sums reduced over the ranks."""
        degree = 2 * self.order + 2 if order is None else int(order)
        sums = np.zeros(2)
        largest, message = 0.0, None
        if self.mesh.ne:
            try:
                err, ref, weights = quadrature_difference(self.mesh, self.gridfunction, reference, degree,
                                                self.problem.coordinates == "axisymmetric")
            except InputError as exc:   # refused on every rank, or the others would wait in the sum
                message = str(exc)
            else:
                sums[:] = np.sum(weights * err * err), np.sum(weights * ref * ref)
                largest = float(np.max(np.abs(err)))
        self.ranks.raise_first(message)
        sums = self.ranks.sum(sums)
        l2, norm = float(np.sqrt(sums[0])), float(np.sqrt(sums[1]))
        return {"l2": l2, "relative_l2": l2 / norm if norm > 0 else float("inf"),
                "max": self.ranks.max(largest)}

    @functools.cached_property
    def points(self):
        raise NotImplementedError(_LOCAL_ONLY.format(what="vertex coordinates"))

    @functools.cached_property
    def _vertex_values(self):
        raise NotImplementedError(_LOCAL_ONLY.format(what="vertex arrays (and data frames built from them)"))

    def to_vtu(self, path, subdivision: int | None = None) -> None:
        raise NotImplementedError(_LOCAL_ONLY.format(what="VTU files"))


