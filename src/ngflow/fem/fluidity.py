"""Finite elements for the fluidity field of a given stress field (NGSolve, H1 Lagrange elements).

Equation (Kamrin & Koval 2012, eq. 5) on a domain Omega, for given ``mu(x)`` and ``P(x)``::

    lap(g) = k (g - g_loc),     k = 1/xi(mu)**2 (finite, zero at mu = mu_s),   g_loc = g_loc(mu, P)

Weak form, with ``w = 1`` (planar 2D, 3D) or ``w = r`` (axisymmetric, on the meridian plane)::

    find g in H1, g = g_D on the Dirichlet walls:   int w (grad g . grad v + k g v) = int w k g_loc v

for every test function ``v`` vanishing on those walls; ``g_D = g_loc`` on a ``"local"`` wall or a given
value, and zero flux (``dg/dn = 0``) is the natural condition elsewhere. The bilinear form is symmetric
and positive definite (``k >= 0``, and ``k > 0`` or a Dirichlet wall somewhere), so the system is solved by
conjugate gradients, preconditioned by geometric multigrid over the uniform refinements of a coarse mesh
(default), BDDC, Jacobi ("local"), or by a sparse Cholesky factorisation ("direct").

Periodic sides (a geometry whose sides are identified, ``ngflow.fem.geometry.rectangle(..., periodic=True)``)
take no condition: the space is NGSolve's ``Periodic`` H1, whose dofs on one side of each pair are those of
the other. Two quirks of that space are handled here: it has no prolongation, so the multigrid
preconditioner cannot be built on it (BDDC is used instead, and the result's ``extra["preconditioner"]``
says so), and its vector keeps unused entries for the identified side's vertices, which are filled with
their partners' values after the solve (the result reads vertex values from the vector).

On MPI ranks (``comm=``) the mesh is made and distributed by :func:`ngflow.fem.meshing.distributed_mesh`,
the preconditioner is one that works across the parts (BDDC for multigrid), and every number the status is
decided on is reduced over the ranks by :mod:`ngflow.fem.mpi` (docs/fem-mpi.md).
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import time

import numpy as np

from . import _ngsolve_ops  # noqa: F401  (first: NGSolve, or what to install; the law's ops)
import ngsolve
from ngsolve import BND, dx, grad
from ngsolve.krylovspace import CGSolver

from .. import errors
from .. import rheology as rh
from ..errors import InputError, check_bool, check_choice, check_int, check_real
from .geometry import periodic_boundaries
from .meshing import check_mesh_options, coarse_mesh, curve, distributed_mesh, on_a_mesh, refine
from .mpi import DISTRIBUTED_PRECONDITIONERS, DistributedFluidityResult, ranks as _ranks
from .problem import FluidityProblem, dirichlet_pattern
from .result import FluidityResult

__all__ = ["solve_fluidity_fem", "PRECONDITIONERS", "MESSAGES"]

log = logging.getLogger(__name__)

#: Preconditioners of the conjugate-gradient solve ("direct": one sparse Cholesky solve, no iteration).
PRECONDITIONERS = ("multigrid", "bddc", "local", "direct")

#: Statuses of a field solve, from the one table :data:`ngflow.errors.MESSAGES`: 1 solved, 3 non-finite,
#: 6 static (the exact g = 0: no friction above mu_s and no wall imposing a fluidity; an answer, as in 1D),
#: 30 the linear iteration's limit (which the 1D solvers, a direct tridiagonal solve, do not have).
MESSAGES = {code: errors.MESSAGES[code] for code in (1, 3, 6, 30)}
#: Statuses that are answers (``success = True``).
ANSWERS = (1, 6)


def law_coefficients(mu, pressure, material):
    """``(1/xi**2, g_loc)`` as compiled coefficient functions, from the one law of :mod:`ngflow.rheology`."""
    k = rh.inverse_squared_cooperativity_length(mu, material)
    g_loc = rh.local_fluidity(mu, pressure, material)
    return k.Compile(), g_loc.Compile()


def solve_fluidity_fem(problem: FluidityProblem, *, order: int = 2, maxh: float | None = None,
                       refinements: int = 0, preconditioner: str = "multigrid", tol: float = 1e-10,
                       maxiter: int = 500, quadrature_bonus: int | None = None,
                       threads: bool = False, comm=None) -> FluidityResult:
    """Solve ``lap(g) = k (g - g_loc)`` on the problem's domain with Lagrange finite elements.

    ``int w (grad g . grad v + k g v) dx = int w k g_loc v dx`` for all ``v`` in H1 vanishing on the
    Dirichlet walls, ``w = 1`` (Cartesian) or ``r`` (axisymmetric); see the module docstring.

    Parameters
    ----------
    problem : FluidityProblem
        Domain, stress field, material and fluidity conditions.
    order : int
        Polynomial order of the H1 elements, 1 to 6 (1: P1, error O(h**2) in L2; 2: P2, O(h**3)).
    maxh : float, optional
        Largest element size of the coarse mesh (> 0, grain diameters) when the problem gives a geometry.
    refinements : int
        Uniform refinements of the coarse mesh, 0 to 12 (each halves h; the multigrid levels).
    preconditioner : {"multigrid", "bddc", "local", "direct"}
        For the conjugate-gradient solve; ``"direct"`` factorises the matrix instead. On a mesh with periodic
        sides ``"multigrid"`` becomes ``"bddc"`` (NGSolve's periodic space has no prolongation; recorded in
        ``extra["preconditioner"]``).
    tol : float
        Relative reduction of the preconditioned residual that ends the iteration, in (0, 1e-2].
    maxiter : int
        Iteration limit of the conjugate-gradient solve (>= 1).
    quadrature_bonus : int, optional
        Degrees added to the quadrature rule of the terms with ``k`` and ``g_loc`` (0 to 20; default
        ``2 * order``). They are not polynomials and not smooth where ``mu`` crosses ``mu_s``
        (``k ~ |mu - mu_s|**(2 alpha)``, ``g_loc ~ max(mu - mu_s, 0)``): with the plain rule the P2 error
        on the chute converged at order ~2.5 instead of 3, with 4 extra degrees at 3.0.
    threads : bool
        Assemble and solve inside an NGSolve ``TaskManager`` (entered and left by this call; as many threads
        as ``ngsolve.SetNumThreads`` gives, all cores by default). Off by default: NGSolve's workers spin
        while they wait, and on a machine whose cores are busy with other work a threaded solve was measured
        2-18 times slower than a serial one (docs/fem.md); on idle cores it was 1.7 times faster at 1e6 dofs.
    comm : mpi4py.MPI.Intracomm, optional
        Solve on the ranks of this communicator (run under ``mpiexec``; every rank calls this function with
        the same problem and options). Rank 0 meshes the geometry (a mesh is refused) and distributes it;
        netgen refines every rank's part and curves it once; ``"multigrid"`` becomes ``"bddc"`` and
        ``"direct"`` NGSolve's ``"masterinverse"`` (``extra["preconditioner"]``); periodic sides are refused.
        The result (:class:`~ngflow.fem.mpi.DistributedFluidityResult`) has the same status, iterations,
        residual and scalars on every rank; see docs/fem-mpi.md. Needs mpi4py (``ngflow[mpi]``).

    Returns
    -------
    FluidityResult or DistributedFluidityResult
        ``g`` on the finest mesh (a grid function and vertex arrays), the law's fields, scalars and status;
        ``success`` is False with a message from :data:`MESSAGES` if the iteration stopped above ``tol`` or
        the solution is not finite (the fields are returned as they are, never silently NaN).

    References
    ----------
    Kamrin & Koval, Phys. Rev. Lett. 108, 178301 (2012), eq. (5).
    """
    if not isinstance(problem, FluidityProblem):
        raise InputError(f"problem must be an ngflow.fem.FluidityProblem, got {type(problem).__name__}")
    maxh, refinements, order = check_mesh_options(problem.geometry, maxh, refinements, order)
    check_choice("preconditioner", preconditioner, PRECONDITIONERS)
    tol = check_real("tol", tol, low=0.0, high=1e-2, high_open=False)
    maxiter = check_int("maxiter", maxiter, low=1)
    threads = check_bool("threads", threads)
    ranks = _ranks(comm)
    bonus = 2 * order if quadrature_bonus is None else check_int("quadrature_bonus", quadrature_bonus, low=0,
                                                                 high=20)

    timings = {}
    t0 = time.perf_counter()
    levels = refinements   # refinements still to make, which the multigrid levels follow
    if ranks.comm is None:
        mesh, owned = coarse_mesh(problem.geometry, maxh, refinements)
    else:
        tr = time.perf_counter()
        mesh = distributed_mesh(problem.geometry, maxh, refinements, order, ranks)
        owned = True   # the solver's own mesh, already refined and curved
        timings["refine"] = time.perf_counter() - tr   # distribution, netgen's refinements, curving
        preconditioner = DISTRIBUTED_PRECONDITIONERS[preconditioner]
        levels = 0
    dim = mesh.dim
    if problem.coordinates == "axisymmetric":
        _check_meridian(mesh, ranks)
    conditions = problem.conditions_on(mesh)
    periodic = periodic_boundaries(mesh)
    listed = sorted(n for n in problem.boundary if n in periodic)
    if listed:
        raise InputError(f"boundary {listed} are periodic sides of the mesh, which take no condition (the "
                         f"periodic sides are {sorted(periodic)})")
    conditions = {n: bc for n, bc in conditions.items() if n not in periodic}
    if periodic and problem.coordinates == "axisymmetric":
        # the identified sides of rectangle(periodic=True) are x = const, i.e. r = const on a meridian plane
        raise InputError(f"coordinates='axisymmetric' takes no periodic sides (the mesh identifies "
                         f"{sorted(periodic)}, lines of constant r): the radius is not a periodic direction")
    if periodic and preconditioner == "multigrid":
        preconditioner = "bddc"   # a Periodic space has no prolongation ("did not get a prolongation")
    if owned and ranks.comm is None:
        curve(mesh, order)
    mu, pressure = problem.fields(dim)
    for name, cf in (("mu", mu), ("pressure", pressure)):
        if on_a_mesh(cf) and owned:
            remedy = ("solve without comm, giving that ngsolve.Mesh as the problem's geometry with refinements=0"
                      if ranks.comm is not None else
                      "give that ngsolve.Mesh as the problem's geometry and solve with refinements=0")
            raise InputError(f"{name} contains a grid function, which lives on its own mesh: {remedy}")
    _check_fields(mesh, mu, pressure, ranks)
    k, g_loc = law_coefficients(mu, pressure, problem.material)
    weight = problem.radial_weight()
    dirichlet = [n for n, bc in conditions.items() if bc.is_dirichlet]
    if not dirichlet and ngsolve.Integrate(_weighted(weight, k), mesh) <= 0.0:
        raise InputError("the fluidity is undetermined: every boundary is zero flux and 1/xi**2 vanishes on the "
                         "whole domain (mu = mu_s everywhere); give a wall a 'local' or a value condition")
    fes = ngsolve.H1(mesh, order=order, dirichlet=dirichlet_pattern(dirichlet))
    if periodic:
        fes = ngsolve.Periodic(fes)   # keeps a scalar space's Dirichlet flags (not VectorH1's per component)
    g, v = fes.TnT()
    # no factor at all where w = 1, and w on each term apart: NGSolve then keeps grad.grad on its fast path
    # (1.0 * grad.grad was measured twice as slow to assemble)
    stiffness = grad(g) * grad(v) if weight is None else weight * grad(g) * grad(v)
    a = ngsolve.BilinearForm(stiffness * dx + _weighted(weight, k) * g * v * dx(bonus_intorder=bonus),
                             symmetric=True)
    direct = preconditioner in ("direct", "masterinverse")
    pre = None if direct else ngsolve.Preconditioner(a, preconditioner)
    timings["mesh"] = time.perf_counter() - t0 - timings.get("refine", 0.0)
    with ngsolve.TaskManager() if threads else contextlib.nullcontext():
        t0 = time.perf_counter()
        refining = 0.0
        hierarchy = preconditioner == "multigrid"
        if hierarchy or not levels:
            a.Assemble()
        for level in range(levels):
            tr = time.perf_counter()
            refine(mesh, order)
            fes.Update()
            refining += time.perf_counter() - tr
            if hierarchy or level == levels - 1:
                a.Assemble()   # with multigrid every level: each builds that level of the hierarchy
        f = ngsolve.LinearForm(_weighted(weight, k * g_loc) * v * dx(bonus_intorder=bonus)).Assemble()
        timings["assemble"] = time.perf_counter() - t0 - refining
        if levels:
            timings["refine"] = refining

        t0 = time.perf_counter()
        gf = ngsolve.GridFunction(fes, name="fluidity")
        if dirichlet:
            wall_g_loc = _wall_local_fluidity(mesh, order, mu, pressure, problem.material, g_loc)
            walls = {n: (wall_g_loc if conditions[n].kind == "local" else conditions[n].value) for n in dirichlet}
            gf.Set(mesh.BoundaryCF(walls, default=0.0), BND,
                   definedon=mesh.Boundaries(dirichlet_pattern(dirichlet)))
        r = f.vec.CreateVector()
        r.data = f.vec - a.mat * gf.vec
        free = fes.FreeDofs()
        r0 = _free_norm(r, free)
        if direct:
            inverse = "sparsecholesky" if preconditioner == "direct" else preconditioner
            gf.vec.data += a.mat.Inverse(free, inverse=inverse) * r
            niter, converged = 1, True
        else:
            cg = CGSolver(a.mat, pre.mat, tol=tol, maxiter=maxiter)
            gf.vec.data += cg * r
            niter = cg.iterations
            converged = bool(cg.residuals) and (cg.residuals[-1] <= tol * cg.residuals[0] or cg.residuals[0] == 0)
        r.data = f.vec - a.mat * gf.vec
        residual = _free_norm(r, free) / r0 if r0 > 0 else 0.0
        timings["solve"] = time.perf_counter() - t0
    if periodic:
        _fill_identified_vertices(gf)

    values = gf.vec.FV().NumPy()
    # every rank decides on the same numbers, reduced over the ranks (a flag for finiteness: MPI's MAX
    # need not keep a NaN)
    finite = ranks.min(float(math.isfinite(residual) and bool(np.all(np.isfinite(values))))) > 0.0
    largest = ranks.max(values.max() if finite and values.size else -math.inf)
    residual = ranks.max(residual) if finite else residual
    niter, converged = int(ranks.max(niter)), ranks.min(float(converged)) > 0.0
    if not finite:
        status = 3
    elif not converged:
        status = 30
    elif largest <= 0.0:
        status = 6
    else:
        status = 1
    if status != 1:
        log.info("fem fluidity solve: %s", MESSAGES[status])
    result = FluidityResult if ranks.comm is None else functools.partial(DistributedFluidityResult, ranks=ranks)
    return result(problem=problem, mesh=mesh, order=order, gridfunction=gf,
                  coefficients={"mu": mu, "pressure": pressure, "local_fluidity": g_loc, "inverse_xi_squared": k},
                  conditions=conditions, success=status in ANSWERS, status=status, message=MESSAGES[status],
                  niter=int(niter), residual=float(residual),
                  extra={"timings": timings, "preconditioner": preconditioner, "refinements": refinements})


def _wall_local_fluidity(mesh, order, mu, pressure, material, g_loc):
    """``g_loc`` for the walls' Dirichlet data. A field holding grid functions is first projected (on the
    volume) into H1 of the solve's order: on a boundary element a grid function's gradient has no normal
    part, so a friction computed from a velocity gradient would be wrong there (measured: half its value)."""
    if not (on_a_mesh(mu) or on_a_mesh(pressure)):
        return g_loc
    fields = []
    for cf in (mu, pressure):
        if on_a_mesh(cf):
            projected = ngsolve.GridFunction(ngsolve.H1(mesh, order=order))
            projected.Set(cf)
            # the projection of a field with a kink may dip below 0 next to it (a pressure held above a floor
            # near a silo's orifice did), and sqrt(P) of a negative value is NaN: both fields are >= 0
            cf = ngsolve.IfPos(projected, projected, 0.0)
        fields.append(cf)
    return rh.local_fluidity(fields[0], fields[1], material)


def _fill_identified_vertices(gf) -> None:
    """Give each vertex of an identified side the value of its partner in the grid function's vector.

    A ``Periodic`` space numbers an identified vertex by its partner's dof, so the vector entry of the
    vertex's own number is never used (it stays 0) while vertex values are read from the vector by number.
    """
    mesh, space = gf.space.mesh, gf.space
    vec = gf.vec.FV().NumPy()
    for a, b, _ in mesh.ngmesh.GetIdentifications():
        for vertex in (a.nr - 1, b.nr - 1):   # netgen's point numbers count from 1
            dof = space.GetDofNrs(ngsolve.NodeId(ngsolve.VERTEX, vertex))[0]
            if dof != vertex:
                vec[vertex] = vec[dof]


def _weighted(weight, cf):
    return cf if weight is None else weight * cf


def _free_norm(vec, free) -> float:
    """Euclidean norm of ``vec`` over the free (non-Dirichlet) dofs."""
    masked = vec.CreateVector()
    masked.data = ngsolve.Projector(free, True) * vec
    return float(masked.Norm())


def _check_meridian(mesh, ranks) -> None:
    if mesh.dim != 2:
        raise InputError(f"coordinates='axisymmetric' needs a 2D mesh of the meridian plane (x = r, y = z); "
                         f"got a {mesh.dim}D mesh")
    x = mesh.ngmesh.Coordinates()[:, 0]
    r_min = ranks.min(np.min(x) if x.size else math.inf)
    if r_min < 0.0:
        raise InputError(f"an axisymmetric mesh must lie at r = x >= 0; its smallest x is {r_min:g}")


def _check_fields(mesh, mu, pressure, ranks) -> None:
    """``mu >= 0`` and ``P > 0``, finite, at the coarse mesh's vertices (at the refined mesh's, each rank on its
    part, under MPI): a clear error before any assembly, the same on every rank."""
    space = ngsolve.H1(mesh, order=1)
    probe = ngsolve.GridFunction(space)
    for name, cf, ok, rng in (("mu", mu, lambda v: v >= 0.0, ">= 0"), ("pressure", pressure, lambda v: v > 0.0,
                                                                         "> 0")):
        if cf.dim != 1:
            raise InputError(f"{name} must be a scalar field, got a coefficient function with {cf.dim} components")
        probe.Interpolate(cf)
        vals = probe.vec.FV().NumPy()[: mesh.nv]
        bad = ~(np.isfinite(vals) & ok(vals))
        message = None
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            at = tuple(float(c) for c in mesh.ngmesh.Coordinates()[i])
            message = f"{name} must be finite and {rng} on the domain; it is {vals[i]:g} at {at}"
        ranks.raise_first(message)
