"""The fully coupled steady flow on a 2D domain: velocity, pressure and fluidity in one Newton solve.

Equations (Kamrin & Koval 2012; the flow rule of Henann & Kamrin 2013), quasi-static, body force
``f = rho G`` (``FlowProblem(body_force=)``, zero by default)::

    div(sigma) + f = 0,   sigma = -P I + 2 (P/g) D(u),   div(u) = 0,
    lap(g) = k(mu) (g - g_loc(mu, P)),   mu = gamma_dot / g,   gamma_dot = sqrt(2 D:D)

(``sigma' = 2 (P/g) D`` is ``gamma_dot = mu g`` with the stress codirectional with the strain rate;
``tau = |sigma'|/sqrt(2) = mu P``). Each boundary is a wall with a given velocity (no slip), or has some
velocity components free with a prescribed traction on them (:class:`FlowBC`: a pressure ``-P n``, a
traction vector, a free surface, a free-slip line), or is a mirror line of the flow
(``FlowBC(symmetry=True)``: ``u . n = 0``, zero shear traction, ``dg/dn = 0``), or is one side of a periodic pair (a geometry whose
sides are identified, e.g. ``ngflow.fem.geometry.rectangle(..., periodic=True)``). When every wall fixes
the normal velocity the equations leave the pressure level free (an annular cell sheared at one speed can
be run at any confinement) and the confining pressure enters as the mean of ``P``; a boundary with a free
normal velocity and a traction fixes the level itself.

Regularisation of ``g -> 0``: the viscosity ``P/g`` and ``mu = gamma_dot/g`` use
``g_eps = (g + sqrt(g**2 + eps**2)) / 2``, a smooth ``max(g, 0)`` (``g_eps = g (1 + O(eps**2/g**2))`` where
``g >> eps``; ``eps/2`` at ``g = 0``; ``~ eps**2 / (4|g|)`` for ``g < 0``, so a negative iterate is met by
a huge viscosity rather than a negative one, whose branch of solutions is spurious). ``gamma_dot`` is
``sqrt(2 D:D + delta**2)`` so that its derivative is finite at rest.

Discretisation: Taylor-Hood elements (velocity order ``p >= 2``, pressure ``p - 1``) and fluidity of order
``p``; Dirichlet fluidity walls by Nitsche's method (their value ``g_loc(mu, P)`` depends on the solution).

Solution: (1) an initial state from the Newtonian flow: the stress shape ``tau_1(x)`` of Stokes flow with
unit viscosity, scaled to a wall stress ``S`` found by a bracketed scalar root search so that the Stokes flow
with viscosity ``P/g_S`` (``g_S`` the fluidity of the stress field ``S tau_1/tau_1,wall``) exerts ``S`` on
the driven wall -- a one-parameter continuation along the drive, exact for the annular cell, where the
stress shape does not depend on the viscosity (without a driven wall, ``driven_wall=None``, the body force
and tractions fix the Newtonian stress itself, and its fluidity is the start); (2) Newton's method on all fields at once, with the
Jacobian from NGSolve's symbolic linearisation, a backtracking line search, and the mean-pressure condition
in place of the one redundant continuity row (a bordered system: one sparse LU, two back-substitutions);
(3) if Newton fails from there, continuation in the regularisation: Newton again from the initial state
with ``eps = 1e-3`` (a stagnant zone then has viscosity at most ~2000 P instead of ~1e8 P), each converged
state starting the next, ``sqrt(10)`` times smaller ``eps`` down to the requested one. In the annular cell
and in periodic planar shear with gravity the direct Newton converges in 2-3 steps (validated against the
1D solutions: tests/test_fem_flow.py, tests/test_fem_periodic.py). Where ``g -> 0`` at a wall (a rough
wall below yield), ``eps`` should exceed the discretisation error of ``g`` there (1e-6 in the periodic
test): below it the viscosity next to the wall follows the error of the discrete fluidity (docs/fem.md). Not yet robust: on a
lid-driven cavity (20 d, lid speed 0.5 sin^2, stagnant corners where g -> 0) the direct Newton fails at
``eps = 1e-8``; the continuation converges at ``eps = 1e-3`` and stalls at ``3e-4``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from . import _ngsolve_ops  # noqa: F401  (first: NGSolve, or what to install; the law's ops)
import ngsolve
from ngsolve import BND, InnerProduct, Sym, Trace, dx, ds, grad

from .. import rheology as rh
from ..cases.base import FluidityBC
from .. import defaults, errors
from ..errors import InputError, check_int, check_real
from ..results.base import FieldResult
from ..rheology import Material, get_material
from .meshing import check_mesh_options, coarse_mesh, curve, refine
from .geometry import periodic_boundaries
from .problem import FluidityProblem, _bc_text, _parse_bc, check_geometry, dirichlet_pattern, parse_conditions
from .result import evaluate_at, l2_difference, vertex_attribute

__all__ = ["FlowProblem", "FlowBC", "FlowResult", "NewtonStep", "solve_flow_fem", "FLOW_MESSAGES"]

log = logging.getLogger(__name__)

#: The largest regularisation of the continuation (g_eps >= 5e-4: viscosity at most ~2000 P).
_EPS_START = 1e-3

#: Statuses of the coupled solve.
FLOW_MESSAGES = {code: errors.MESSAGES[code] for code in (31, 32, 33, 34, 3)}   # the one table


def _is_component(value) -> bool:
    return value is None or isinstance(value, ngsolve.CoefficientFunction) or (
        isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool))


def _check_pair(name, value, allow_none):
    """A 2-tuple of numbers or coefficient functions (``None`` allowed for a free component)."""
    ok = isinstance(value, (tuple, list)) and len(value) == 2 and all(
        _is_component(c) and (allow_none or c is not None) for c in value)
    if ok:
        for c in value:
            if c is not None and not isinstance(c, ngsolve.CoefficientFunction):
                check_real(name, c)
        return tuple(value)
    kind = "numbers, coefficient functions or None (free)" if allow_none else "numbers or coefficient functions"
    raise InputError(f"{name} must be a pair (x, y) of {kind}, or a callable of (x, y) returning one; "
                     f"got {value!r}")


@dataclass(frozen=True)
class FlowBC:
    """The mechanical condition on one boundary of a :class:`FlowProblem`.

    Each Cartesian velocity component is either given (a Dirichlet condition) or free; on the free ones the
    traction ``sigma n = traction - pressure n`` is prescribed (the natural condition of the weak form).

    ======================================================  ==============================================
    ``FlowBC(velocity=(vx, vy))`` (or just ``(vx, vy)``)    a rough wall moving at ``(vx, vy)`` (no slip)
    ``FlowBC(velocity=(V, None), pressure=P)``              a rough wall ``y = const`` sliding at ``V`` and
                                                            pressing with ``P``, free to move normally (a
                                                            confining piston; its height is the answer)
    ``FlowBC()`` or ``FlowBC(pressure=0.0)``                a free surface (zero traction)
    ``FlowBC(velocity=(0.0, None))``                        a free-slip line ``x = const``
    ``FlowBC(symmetry=True)``, ``FlowBC.symmetry_line()``   a mirror line of the flow, parallel to an axis:
                                                            zero normal velocity, zero tangential traction
                                                            and zero fluidity flux (the solver finds its
                                                            normal from the mesh)
    ======================================================  ==============================================

    Parameters
    ----------
    velocity : pair or callable
        ``(vx, vy)``, each a number, a coefficient function or ``None`` (free); or a callable of the
        coordinate functions ``(x, y)`` returning such a pair. The components are Cartesian: a boundary
        with a free normal velocity and a given tangential one must be parallel to an axis.
    pressure : float, optional
        A normal pressure on the free components (traction ``-P n``, ``n`` the outward normal), in P_ref.
    traction : pair, optional
        A traction ``(tx, ty)`` on the free components (numbers or coefficient functions), added to
        ``-P n``.
    symmetry : bool
        A mirror line of the flow (no velocity, pressure or traction with it): ``u . n = 0``,
        ``t . sigma n = 0`` and ``dg/dn = 0``. The line must be straight and parallel to the x or y axis (the
        velocity components are Cartesian); a Dirichlet fluidity condition on it is refused.
    """

    velocity: Any = (None, None)
    pressure: float | None = None
    traction: Any = None
    symmetry: bool = False

    @classmethod
    def symmetry_line(cls) -> "FlowBC":
        """A mirror line of the flow: zero normal velocity, zero tangential traction, zero fluidity flux."""
        return cls(symmetry=True)

    def __post_init__(self):
        if not isinstance(self.symmetry, bool):
            raise InputError(f"symmetry must be True or False, got {self.symmetry!r}")
        if self.symmetry and (self.velocity != (None, None) or self.pressure is not None
                              or self.traction is not None):
            raise InputError("a symmetry line takes no velocity, pressure or traction (FlowBC(symmetry=True) "
                             "alone: zero normal velocity, zero tangential traction)")
        if not callable(self.velocity):
            object.__setattr__(self, "velocity", _check_pair("velocity", self.velocity, allow_none=True))
        if self.pressure is not None:
            object.__setattr__(self, "pressure", check_real("pressure", self.pressure))
        if self.traction is not None:
            object.__setattr__(self, "traction", _check_pair("traction", self.traction, allow_none=False))
        if not callable(self.velocity) and None not in self.velocity and (
                self.pressure is not None or self.traction is not None):
            raise InputError("a pressure or traction acts on free velocity components; this boundary gives both "
                             "components (set the free one to None)")

    def components(self, name: str):
        """``(velocity CF with 0 on the free components, given: (bool, bool), traction CF or None)``."""
        value = self.velocity(ngsolve.x, ngsolve.y) if callable(self.velocity) else self.velocity
        try:
            value = _check_pair(f"walls[{name!r}] velocity", value, allow_none=True)
        except InputError:
            raise InputError(f"walls[{name!r}] must be a velocity (vx, vy) of numbers or coefficient functions, "
                             f"or a callable of (x, y) returning one; got {self.velocity!r}") from None
        for c in value:
            if isinstance(c, ngsolve.CoefficientFunction) and c.dim != 1:
                raise InputError(f"walls[{name!r}] velocity components must be scalar, got {c.dim} components")
        given = tuple(c is not None for c in value)
        velocity = ngsolve.CoefficientFunction(tuple(0.0 if c is None else c for c in value))
        traction = None
        if not all(given):
            n = ngsolve.specialcf.normal(2)
            traction = ngsolve.CoefficientFunction((0.0, 0.0)) if self.traction is None else \
                ngsolve.CoefficientFunction(tuple(self.traction))
            if self.pressure is not None:
                traction = traction - self.pressure * n
        return velocity, given, traction


def _symmetry_components(mesh, name):
    """A mirror line's ``(velocity, given, traction)``: the normal component held at 0, the tangential one
    free with zero traction; the line must be parallel to an axis (its normal is found on the mesh)."""
    region = mesh.Boundaries(dirichlet_pattern([name]))
    n = ngsolve.specialcf.normal(2)
    length = ngsolve.Integrate(ngsolve.CoefficientFunction(1.0), mesh, BND, definedon=region)
    off_axis = [ngsolve.Integrate(ngsolve.IfPos(n[i], n[i], -n[i]), mesh, BND, definedon=region) / length
                for i in (0, 1)]
    if off_axis[1] < 1e-9:      # normal along x: the line x = const
        given = (True, False)
    elif off_axis[0] < 1e-9:    # normal along y: the line y = const
        given = (False, True)
    else:
        raise InputError(f"walls[{name!r}]: a symmetry line must be straight and parallel to the x or y axis "
                         f"(mean |n_x|, |n_y| on it {off_axis[0]:.3g}, {off_axis[1]:.3g})")
    return ngsolve.CoefficientFunction((0.0, 0.0)), given, None   # zero traction: the natural condition


def _parse_wall(name: str, spec) -> FlowBC:
    if isinstance(spec, FlowBC):
        return spec
    if callable(spec) or (isinstance(spec, (tuple, list)) and len(spec) == 2):
        try:
            return FlowBC(velocity=spec if callable(spec) else tuple(spec))
        except InputError:
            pass
    raise InputError(f"walls[{name!r}] must be a velocity (vx, vy) of numbers or coefficient functions, a "
                     f"callable of (x, y) returning one, or an ngflow.fem.FlowBC; got {spec!r}")


@dataclass(frozen=True)
class FlowProblem:
    """Steady flow of a dense granular material on a 2D domain.

    ``div(-P I + 2 (P/g) D(u)) + f = 0``, ``div(u) = 0``, ``lap(g) = k(mu) (g - g_loc(mu, P))`` with
    ``mu = gamma_dot/g``; see :mod:`ngflow.fem.flow`.

    Parameters
    ----------
    geometry : netgen geometry or ngsolve.Mesh
        A 2D domain, lengths in grain diameters (meshed by the solver with ``maxh=``). Sides identified as
        periodic in the geometry (``ngflow.fem.geometry.rectangle(..., periodic=True)``) are periodic.
    walls : dict
        Boundary name -> condition: a wall velocity ``(vx, vy)`` (numbers or coefficient functions, or a
        callable of ``(x, y)`` returning one; 0 for a fixed wall), or a :class:`FlowBC` (free components with
        a pressure or traction). Every boundary of the mesh but the periodic ones must be listed.
    driven_wall : str or None
        The wall whose shear stress is reported: the reaction along its (tangential, nonzero) velocity.
        ``None`` for a flow driven by the body force and the prescribed tractions alone (a chute under
        gravity): the initial state is then the fluidity of the Newtonian stress field, which such loads
        fix whatever the (uniform) viscosity, and no wall stress is reported (the scalars are None).
    pressure : float, optional
        The confining pressure as the mean of ``P`` over the domain (> 0; the unit of stress of the 1D
        cases; default 1) when every boundary fixes the normal velocity. A boundary with a free normal
        velocity and a traction fixes the pressure level itself; ``pressure`` is then refused.
    body_force : pair or callable
        ``f = rho G`` in P_ref/d (``(0, -w)`` for gravity along -y with the 1D cases' normalised weight
        density ``w``); numbers or coefficient functions, or a callable of ``(x, y)``. Default zero.
    material : str or Material
    fluidity : dict
        Boundary name -> fluidity condition, as ``FluidityProblem(boundary=)``; others get
        ``default_fluidity`` (zero flux).
    label : str

    References
    ----------
    Kamrin & Koval, PRL 108, 178301 (2012); Henann & Kamrin, PNAS 110, 6730 (2013).
    """

    geometry: Any
    walls: dict
    driven_wall: str | None
    pressure: float | None = None
    material: Material | str = defaults.MATERIAL
    fluidity: dict = field(default_factory=dict)
    default_fluidity: FluidityBC | str | float = "zero_flux"
    body_force: Any = (0.0, 0.0)
    label: str = ""

    solver: ClassVar[str] = "fem-flow"
    name: ClassVar[str] = "fem-flow"
    coordinates: ClassVar[str] = "cartesian"

    def __post_init__(self):
        set_ = object.__setattr__
        check_geometry(self.geometry)
        if not isinstance(self.walls, dict) or not self.walls:
            raise InputError("walls must be a non-empty dict of boundary name -> wall velocity (vx, vy) or FlowBC")
        if self.driven_wall is not None and self.driven_wall not in self.walls:
            raise InputError(f"driven_wall must be one of the walls {sorted(self.walls)}, got {self.driven_wall!r}")
        set_(self, "walls", {k: _parse_wall(k, v) for k, v in self.walls.items()})
        if self.pressure is not None:
            set_(self, "pressure", check_real("pressure", self.pressure, low=0.0))
        if not callable(self.body_force):
            set_(self, "body_force", _check_pair("body_force", self.body_force, allow_none=False))
        set_(self, "material", get_material(self.material))
        set_(self, "fluidity", parse_conditions("fluidity", self.fluidity))
        set_(self, "default_fluidity", _parse_bc("default_fluidity", self.default_fluidity))

    def parameters(self) -> dict:
        return {"label": self.label, "driven_wall": self.driven_wall, "pressure": self.pressure,
                "fluidity": {k: _bc_text(v) for k, v in self.fluidity.items()},
                "default_fluidity": _bc_text(self.default_fluidity)}

    def radial_weight(self):
        return None

    def replace(self, **changes) -> "FlowProblem":
        return dataclasses.replace(self, **changes)

    def body_force_on(self):
        """The body force as a 2-component coefficient function, or None where it is zero (given as numbers)."""
        value = self.body_force(ngsolve.x, ngsolve.y) if callable(self.body_force) else self.body_force
        value = _check_pair("body_force", value, allow_none=False)
        if all(not isinstance(c, ngsolve.CoefficientFunction) and c == 0.0 for c in value):
            return None
        return ngsolve.CoefficientFunction(tuple(value))

    def conditions_on(self, mesh) -> dict:
        """Boundary name -> ``(velocity, given components, traction or None)`` for every boundary of the mesh
        that is not periodic; every such boundary must be in ``walls``, and no periodic one."""
        periodic = periodic_boundaries(mesh)
        names = [n for n in dict.fromkeys(mesh.GetBoundaries()) if n not in periodic]
        unknown = [k for k in self.walls if k not in names]
        missing = [n for n in names if n not in self.walls]
        if unknown or missing:
            extra = f" (periodic, needing no condition: {sorted(periodic)})" if periodic else ""
            raise InputError(f"walls must name every boundary of the mesh, {names}, once{extra}; unknown "
                             f"{unknown}, missing {missing}")
        return {name: (_symmetry_components(mesh, name) if self.walls[name].symmetry
                       else self.walls[name].components(name)) for name in names}

    def symmetry_lines(self) -> list:
        """The boundaries that are mirror lines of the flow (``FlowBC(symmetry=True)``)."""
        return [name for name, bc in self.walls.items() if bc.symmetry]

    def wall_velocities(self, mesh) -> dict:
        """Boundary name -> velocity coefficient function (0 on free components)."""
        return {n: c[0] for n, c in self.conditions_on(mesh).items()}


@dataclass(frozen=True)
class NewtonStep:
    """What a Newton step reports to ``solve_flow_fem(progress=)``: the step number (counted over all
    stages), the residual relative to the initial state's, the line search's damping and the regularisation
    ``eps`` of the stage."""

    iteration: int
    residual: float
    damping: float
    regularisation: float


def solve_flow_fem(problem: FlowProblem, *, order: int = 2, maxh: float | None = None, refinements: int = 0,
                   tol: float = 1e-10, maxiter: int = 30, regularisation: float = 1e-8,
                   progress=None) -> "FlowResult":
    """Solve the coupled steady flow (velocity, pressure, fluidity) by Newton's method.

    ``div(-P I + 2 (P/g_eps) D(u)) + f = 0``, ``div u = 0``, ``lap(g) = k(mu)(g - g_loc(mu, P))``,
    ``mu = gamma_dot/g_eps``, and ``mean(P) = problem.pressure`` where the walls leave the pressure level
    free; see :mod:`ngflow.fem.flow`.

    Parameters
    ----------
    problem : FlowProblem
    order : int
        Velocity (and fluidity) order ``p``, 2 to 4; pressure order ``p - 1`` (Taylor-Hood).
    maxh, refinements
        Coarse mesh size (geometry only) and uniform refinements (0-8), as for the fluidity solve.
    tol : float
        Newton stops when the residual has fallen by this factor, in (0, 1e-2].
    maxiter : int
        Newton iteration limit (>= 1).
    regularisation : float
        ``eps`` of ``g_eps = (g + sqrt(g**2 + eps**2))/2``, in 1/t_i (> 0, <= 1e-3).
    progress : callable, optional
        Called with a :class:`NewtonStep` after every Newton step (e.g. to print one line per step).

    Returns
    -------
    FlowResult
        Fields, ``scalars["wall_shear_stress"]`` (the driven wall's reaction per length) and
        ``scalars["mu_wall"]`` (divided by the pressure on the driven wall), Newton's iterations and status.
    """
    if not isinstance(problem, FlowProblem):
        raise InputError(f"problem must be an ngflow.fem.FlowProblem, got {type(problem).__name__}")
    order = check_int("order", order, low=2, high=4)
    maxh, refinements, _ = check_mesh_options(problem.geometry, maxh, refinements, order)
    if refinements > 8:
        raise InputError(f"refinements must be an integer in [0, 8] for the coupled solve, got {refinements}")
    tol = check_real("tol", tol, low=0.0, high=1e-2, high_open=False)
    maxiter = check_int("maxiter", maxiter, low=1)
    eps = check_real("regularisation", regularisation, low=0.0, high=1e-3, high_open=False)
    if progress is not None and not callable(progress):
        raise InputError(f"progress must be a callable taking a NewtonStep, got {progress!r}")

    t_start = time.perf_counter()
    mesh, owned = coarse_mesh(problem.geometry, maxh, refinements)
    if mesh.dim != 2:
        raise InputError(f"the coupled flow solve is 2D; got a {mesh.dim}D mesh")
    for _ in range(refinements):
        refine(mesh, order + 1)
    if owned:
        curve(mesh, order + 1)
    conditions = problem.conditions_on(mesh)
    names = list(conditions)
    velocities = {n: c[0] for n, c in conditions.items()}
    tractions = {n: c[2] for n, c in conditions.items() if c[2] is not None}
    fluid_bc = {n: problem.fluidity.get(n, problem.default_fluidity) for n in names}
    for name in problem.symmetry_lines():   # a mirror line has zero fluidity flux, whatever the default
        if name in problem.fluidity and problem.fluidity[name].is_dirichlet:
            raise InputError(f"fluidity[{name!r}]: {name!r} is a symmetry line, where dg/dn = 0; a Dirichlet "
                             f"fluidity condition there is refused ('zero_flux' or 'symmetry', or leave it out)")
        fluid_bc[name] = FluidityBC(kind="symmetry")
    unknown = [k for k in problem.fluidity if k not in names]
    if unknown:
        raise InputError(f"fluidity names {unknown} are not boundaries of the mesh with a condition; those are "
                         f"{names}")
    mat = problem.material
    body = problem.body_force_on()
    n = ngsolve.specialcf.normal(2)

    def on(name):
        return mesh.Boundaries(dirichlet_pattern([name]))

    def pattern(component):
        return dirichlet_pattern([name for name, c in conditions.items() if c[1][component]])

    # the pressure level is fixed by a boundary whose normal velocity is free and carries a traction
    level_free = not any(
        ngsolve.Integrate(ngsolve.IfPos(n[i], n[i], -n[i]), mesh, BND, definedon=on(name)) > 1e-9
        for name, c in conditions.items() for i in (0, 1) if not c[1][i])
    if level_free:
        p_mean = 1.0 if problem.pressure is None else problem.pressure
    elif problem.pressure is not None:
        raise InputError(f"pressure (the mean of P) is for cells whose walls all fix the normal velocity; here "
                         f"the boundaries {sorted(tractions)} set the pressure level (leave pressure unset)")
    else:
        p_mean = None

    def periodic(space):
        return ngsolve.Periodic(space) if mesh.ngmesh.GetNrIdentifications() else space

    plain_velocity = ngsolve.VectorH1(mesh, order=order, dirichletx=pattern(0), dirichlety=pattern(1))
    velocity_space = periodic(plain_velocity)
    # Periodic() keeps the dof numbers but drops the per-component Dirichlet flags (measured: its free dofs
    # are the same with and without dirichletx): the free dofs are those free in both spaces
    velocity_free = [a and b for a, b in zip(velocity_space.FreeDofs(), plain_velocity.FreeDofs())]

    def free_dofs(compound):
        out = ngsolve.BitArray(compound.FreeDofs())
        for i, f in enumerate(velocity_free):
            out[i] = f
        return out

    pressure_space = periodic(ngsolve.H1(mesh, order=order - 1))
    fluidity_space = periodic(ngsolve.H1(mesh, order=order))
    area = ngsolve.Integrate(ngsolve.CoefficientFunction(1.0), mesh)
    wall_cf = mesh.BoundaryCF(velocities, default=ngsolve.CoefficientFunction((0.0, 0.0)))
    walls_region = mesh.Boundaries(dirichlet_pattern(names))
    load_driven = problem.driven_wall is None
    if load_driven:
        if body is None and not tractions:
            raise InputError("driven_wall=None needs a body force or a prescribed traction to drive the flow")
        speed = wall_length = None
    else:
        driven = velocities[problem.driven_wall]
        speed = ngsolve.Integrate(ngsolve.Norm(driven), mesh, BND, definedon=on(problem.driven_wall))
        wall_length = ngsolve.Integrate(ngsolve.CoefficientFunction(1.0), mesh, BND,
                                        definedon=on(problem.driven_wall))
        if not speed > 0.0:
            raise InputError(f"the driven wall {problem.driven_wall!r} must move (its velocity is zero)")
        # a lifting of the driven wall's unit velocity: testing the momentum equation with it gives the reaction
        lift = ngsolve.GridFunction(velocity_space)
        lift.Set(driven / ngsolve.Norm(driven), BND, definedon=on(problem.driven_wall))

    eps_now = ngsolve.Parameter(eps)   # a parameter: the continuation below changes it without new forms

    def g_eps(g):
        return 0.5 * (g + ngsolve.sqrt(g * g + eps_now * eps_now))

    def loads(v, sign=1.0):
        """The body force and the prescribed tractions tested with v (the weak form's right-hand side), as a
        list of integrals (empty without either: NGSolve drops a zero coefficient times the test function)."""
        terms = [] if body is None else [sign * InnerProduct(body, v) * dx]
        terms += [sign * InnerProduct(t, v) * ds(definedon=on(name)) for name, t in tractions.items()]
        return terms

    def reaction(vec_u, p, g):
        """The momentum residual tested with the lifting, per wall length: the driven wall's shear stress."""
        sigma = -p * ngsolve.Id(2) + 2.0 * p / g_eps(g) * Sym(grad(vec_u))
        work = InnerProduct(sigma, grad(lift))
        out = ngsolve.Integrate(work if body is None else work - InnerProduct(body, lift), mesh)
        for name, t in tractions.items():
            out -= ngsolve.Integrate(InnerProduct(t, lift), mesh, BND, definedon=on(name))
        return out / wall_length

    # -- (1) the initial state ---------------------------------------------------------------------
    # Stokes flow for a given viscosity. Where the walls leave the pressure level free, one pressure dof is
    # held at 0 (its continuity row is the redundant one: the rows sum to int div u = 0) and the mean is set
    # afterwards; a Lagrange multiplier for the mean would couple every pressure dof (a dense row that made
    # the sparse LU ~25 times slower)
    stokes_space = velocity_space * pressure_space
    (su, sp), (sv, sq) = stokes_space.TnT()
    stokes_state = ngsolve.GridFunction(stokes_space)
    stokes_free = free_dofs(stokes_space)
    first_pressure = velocity_space.ndof + next(i for i, f in enumerate(pressure_space.FreeDofs()) if f)
    if level_free:
        stokes_free[first_pressure] = False
    stokes_load = ngsolve.LinearForm(stokes_space)
    for term in loads(sv):
        stokes_load += term
    stokes_load.Assemble()
    constant = ngsolve.GridFunction(pressure_space)
    constant.Set(1.0)   # the function 1 (a hierarchical basis's dof vector of it is not all ones)

    def stokes(viscosity):
        a = ngsolve.BilinearForm((2.0 * viscosity * InnerProduct(Sym(grad(su)), Sym(grad(sv)))
                                  - sp * Trace(grad(sv)) - sq * Trace(grad(su))) * dx).Assemble()
        stokes_state.vec[:] = 0.0
        # definedon: without it Set(BND) fills only the Dirichlet boundaries, which a Periodic space forgets
        stokes_state.components[0].Set(wall_cf, BND, definedon=walls_region)
        r = stokes_state.vec.CreateVector()
        r.data = stokes_load.vec - a.mat * stokes_state.vec
        stokes_state.vec.data += a.mat.Inverse(stokes_free, inverse="umfpack") * r
        u, p = stokes_state.components
        if level_free:
            p.vec.data += (p_mean - ngsolve.Integrate(p, mesh) / area) * constant.vec
        return u, p

    u1, p1 = stokes(ngsolve.CoefficientFunction(1.0))
    newtonian_rate = ngsolve.GridFunction(ngsolve.H1(mesh, order=order))
    newtonian_rate.Set(ngsolve.sqrt(2.0 * InnerProduct(Sym(grad(u1)), Sym(grad(u1)))))
    newtonian_rate = ngsolve.IfPos(newtonian_rate, newtonian_rate, 0.0)   # the projection may dip below 0
    # the pressure of that flow (uniform in the annular cell, hydrostatic under gravity) is the initial one;
    # held above 1e-3 of its value on the driven wall (of its mean without one) so that mu = tau/P stays finite
    if load_driven:
        tau1_wall = None
        p_ref = ngsolve.Integrate(p1, mesh) / area
    else:
        tau1_wall = reaction(u1, p1, p1)   # viscosity p1/p1 = 1
        p_ref = ngsolve.Integrate(p1, mesh, BND, definedon=on(problem.driven_wall)) / wall_length
    if not p_ref > 0.0:
        return FlowResult.failed(problem, mesh, order, 34, time.perf_counter() - t_start)
    p_shape = ngsolve.GridFunction(pressure_space)
    p_shape.vec.data = p1.vec
    p_start = ngsolve.IfPos(p_shape - 1e-3 * p_ref, p_shape, 1e-3 * p_ref)
    fluidity_bcs = dict(fluid_bc)
    found = {}

    def mismatch(t):
        s = mat.mu_s * p_ref * (1.0 + math.exp(t))
        res = FluidityProblem(mesh, mu=(s / tau1_wall) * newtonian_rate / p_start, pressure=p_start,
                              material=mat, boundary=fluidity_bcs)
        g = _solve_fluidity(res, order)
        if g is None:
            return 50.0
        u, p = stokes(p_start / g_eps(g))
        s_out = reaction(u, p, g)
        found[t] = g
        return math.log(s_out / s) if (math.isfinite(s_out) and s_out > 0.0) else 50.0

    from scipy.optimize import brentq

    def initial_fluidity():
        """The fluidity of the scaled Newtonian stress matching the wall velocity, and log(S/S_y - 1); without
        a driven wall the fluidity of the Newtonian stress itself (tau = gamma_dot at unit viscosity: the
        loads fix it), and None."""
        found.clear()
        if load_driven:
            start = FluidityProblem(mesh, mu=newtonian_rate / p_start, pressure=p_start, material=mat,
                                    boundary=fluidity_bcs)
            return _solve_fluidity(start, order), None
        lo, hi = math.log(1e-3), math.log(20.0)
        if not (mismatch(lo) > 0.0 > mismatch(hi)):
            return None, None
        t_root = brentq(mismatch, lo, hi, xtol=1e-4)
        if t_root not in found:
            mismatch(t_root)
        return found[t_root], t_root

    t0 = time.perf_counter()
    g_start, t_root = initial_fluidity()
    if g_start is None:
        return FlowResult.failed(problem, mesh, order, 34, time.perf_counter() - t_start)
    t_search = time.perf_counter() - t0

    # -- (2) Newton on every field ---------------------------------------------------------------
    space = velocity_space * pressure_space * fluidity_space
    (u, p, g), (v, q, w) = space.TnT()
    rate = Sym(grad(u))
    gamma_dot = ngsolve.sqrt(2.0 * InnerProduct(rate, rate) + 1e-24)
    mu = gamma_dot / g_eps(g)
    k = rh.inverse_squared_cooperativity_length(mu, mat)
    g_loc = rh.local_fluidity(mu, p, mat)
    form = ngsolve.BilinearForm(space)
    form += (2.0 * p / g_eps(g) * InnerProduct(rate, Sym(grad(v))) - p * Trace(grad(v)) - q * Trace(grad(u))) * dx
    for term in loads(v, -1.0):
        form += term
    form += (grad(g) * grad(w) + k * (g - g_loc) * w) * dx(bonus_intorder=2 * order)
    h = ngsolve.specialcf.mesh_size
    beta = 20.0 * order * order
    for name, bc in fluid_bc.items():
        if bc.is_dirichlet:   # Nitsche: g = g_D weakly, g_D = g_loc(mu, P) depends on the solution
            target = g_loc if bc.kind == "local" else bc.value
            form += (-(grad(g) * n) * w - (grad(w) * n) * (g - target) + beta / h * (g - target) * w) * ds(
                skeleton=True, definedon=on(name), bonus_intorder=2 * order)

    state = ngsolve.GridFunction(space)
    us, ps, gs = state.components

    def start_from(g0):
        gs.Set(g0)
        u_start, p_start_ = stokes(p_start / g_eps(g0))
        us.vec.data = u_start.vec
        ps.vec.data = p_start_.vec

    start_from(g_start)
    # with the level free, the mean-pressure condition replaces the continuity row of one pressure dof (the
    # redundant one): Newton solves the bordered system [[K, b], [c', d]] by one sparse LU of K and two
    # back-substitutions
    pinned = first_pressure
    free = free_dofs(space)
    if level_free:
        free[pinned] = False
    project = ngsolve.Projector(free, True)
    mean_weights = ngsolve.LinearForm((q / area) * dx).Assemble().vec
    unit = state.vec.CreateVector()
    unit[:] = 0.0
    unit[pinned] = 1.0
    res, step, trial, column, y, z = (state.vec.CreateVector() for _ in range(6))

    def mean_gap(vec):
        return InnerProduct(mean_weights, vec) - p_mean if level_free else 0.0

    def residual_norm(vec):
        form.Apply(vec, res)
        res.data = project * res
        return math.hypot(res.Norm(), area * mean_gap(vec))

    def newton(threshold, limit, first):
        """Damped Newton until the residual is below ``threshold``: (status, iterations, residual)."""
        norm = residual_norm(state.vec)
        if norm <= threshold:
            return 31, 0, norm
        for it in range(1, limit + 1):
            form.AssembleLinearization(state.vec)
            form.Apply(state.vec, res)
            try:
                inverse = form.mat.Inverse(free, inverse="umfpack")
            except Exception:   # a singular Jacobian: report, do not raise
                return 3, it, norm
            if level_free:
                column.data = form.mat * unit
                y.data = inverse * res
                z.data = inverse * column
                y[pinned] = 0.0
                z[pinned] = 0.0
                dp = (mean_gap(state.vec) - InnerProduct(mean_weights, y)) / (mean_weights[pinned]
                                                                               - InnerProduct(mean_weights, z))
                step.data = y - dp * z
                step[pinned] = dp
            else:
                step.data = inverse * res
            damping = 1.0
            while True:
                trial.data = state.vec - damping * step
                trial_norm = residual_norm(trial)
                if math.isfinite(trial_norm) and trial_norm < (1.0 - 1e-4 * damping) * norm:
                    break
                damping /= 2.0
                if damping < 1.0 / 1024:
                    return (3 if not math.isfinite(trial_norm) else 33), it, norm
            state.vec.data = trial
            norm = trial_norm
            log.debug("newton %d (eps %g): residual %.3e, damping %g", it, eps_now.Get(), norm, damping)
            if progress is not None:
                progress(NewtonStep(iteration=first + it, residual=float(norm / r0) if r0 > 0 else 0.0,
                                    damping=damping, regularisation=float(eps_now.Get())))
            if norm <= threshold:
                return 31, it, norm
        return 32, limit, norm

    t0 = time.perf_counter()
    r0 = residual_norm(state.vec)
    status, niter, norm = newton(tol * r0, maxiter, 0)
    stages = [eps]
    if status != 31 and eps < _EPS_START:
        # continuation in the regularisation: a new initial state with eps = 1e-3 (viscosity at most ~2000 P
        # in stagnant zones), then each converged state starts the next, sqrt(10) times smaller, eps
        count = max(1, math.ceil(2.0 * math.log10(_EPS_START / eps)))   # sqrt(10) per stage
        stages = [float(e) for e in np.geomspace(_EPS_START, eps, count + 1)]
        eps_now.Set(stages[0])
        g_start, t_root = initial_fluidity()
        if g_start is None:
            return FlowResult.failed(problem, mesh, order, 34, time.perf_counter() - t_start)
        start_from(g_start)
        r0 = residual_norm(state.vec)   # the scale of the tolerances: the initial state's residual at 1e-3
        for e in stages:
            eps_now.Set(e)
            final = e == eps
            status, it, norm = newton((tol if final else max(tol, 1e-6)) * r0, maxiter, niter)
            niter += it
            if status != 31:
                break
    timings = {"total": time.perf_counter() - t_start, "initial_state": t_search,
               "newton": time.perf_counter() - t0}
    eps_reached = eps_now.Get()
    if load_driven:
        wall = {"wall_shear_stress": None, "mu_wall": None, "wall_speed": None, "wall_pressure": None}
        initial_stress = None
    else:
        s_wall = reaction(us, ps, gs)
        p_wall = ngsolve.Integrate(ps, mesh, BND, definedon=on(problem.driven_wall)) / wall_length
        wall = {"wall_shear_stress": float(s_wall), "mu_wall": float(s_wall / p_wall),
                "wall_speed": float(speed / wall_length), "wall_pressure": float(p_wall)}
        initial_stress = float(mat.mu_s * p_ref * (1.0 + math.exp(t_root)))
    return FlowResult(problem=problem, mesh=mesh, order=order, state=state, regularisation=eps_reached,
                      success=status == 31, status=status, message=FLOW_MESSAGES[status], niter=niter,
                      residual=float(norm / r0) if r0 > 0 else 0.0,
                      wall=wall, extra={"timings": timings, "regularisation_stages": stages,
                                        "initial_wall_stress": initial_stress})


def _solve_fluidity(problem, order):
    from .fluidity import solve_fluidity_fem

    res = solve_fluidity_fem(problem, order=order, preconditioner="direct")
    return res.gridfunction if res.status in (1, 6) else None


#: vertex fields of a flow result, with units
FLOW_FIELDS = {"velocity_x": "d/t_i", "velocity_y": "d/t_i", "pressure": "P_wall", "fluidity": "1/t_i",
               "mu": "-", "shear_rate": "1/t_i"}


@dataclass
class FlowResult(FieldResult):
    """The coupled steady flow: velocity, pressure, fluidity on the mesh, the driven wall's stress, status.

    ``state`` holds the grid functions (velocity, pressure, fluidity); ``coefficient(name)``
    gives a field as a coefficient function (the vertex fields below, ``velocity``, and ``local_fluidity``,
    ``inertial_number``, ``inverse_xi_squared``), the vertex arrays are computed on first use, ``scalars``
    carry ``wall_shear_stress``, ``mu_wall``, ``wall_speed``, ``wall_pressure`` (the mean of P on the
    driven wall), ``mean_pressure`` and ``ndof``.
    """

    problem: Any
    mesh: Any
    order: int
    state: Any
    regularisation: float
    success: bool
    status: int
    message: str
    niter: int
    residual: float
    wall: dict
    extra: dict = field(default_factory=dict)

    COORDINATE = "vertex"
    FIELDS: ClassVar[dict] = {"vertex": "-", "x": "d", "y": "d", **FLOW_FIELDS}

    @property
    def case(self):
        return self.problem

    @classmethod
    def failed(cls, problem, mesh, order, status, elapsed):
        return cls(problem=problem, mesh=mesh, order=order, state=None, regularisation=float("nan"),
                   success=False, status=status, message=FLOW_MESSAGES[status], niter=0, residual=float("nan"),
                   wall={"wall_shear_stress": None, "mu_wall": None, "wall_speed": None, "wall_pressure": None},
                   extra={"timings": {"total": elapsed}})

    def coefficient(self, name: str):
        if self.state is None:
            raise InputError("the solve failed; there are no fields")
        u, p, g = self.state.components
        eps = self.regularisation
        g_eps = 0.5 * (g + ngsolve.sqrt(g * g + eps * eps))
        rate = Sym(grad(u))
        gamma_dot = ngsolve.sqrt(2.0 * InnerProduct(rate, rate))
        mu = gamma_dot / g_eps
        mat = self.problem.material
        table = {"velocity": u, "velocity_x": u[0], "velocity_y": u[1], "pressure": p, "fluidity": g,
                 "shear_rate": gamma_dot, "mu": mu, "local_fluidity": rh.local_fluidity(mu, p, mat),
                 "inertial_number": rh.inertial_number(gamma_dot, p, mat),
                 "inverse_xi_squared": rh.inverse_squared_cooperativity_length(mu, mat)}
        if name not in table:
            raise InputError(f"field must be one of {', '.join(map(repr, table))}, got {name!r}")
        return table[name]

    @property
    def scalars(self) -> dict:
        out = dict(self.wall)
        if self.state is not None:
            out["mean_pressure"] = float(ngsolve.Integrate(self.state.components[1], self.mesh)
                                         / ngsolve.Integrate(ngsolve.CoefficientFunction(1.0), self.mesh))
            out["ndof"] = int(self.state.space.ndof)
        return out

    def __getattr__(self, name):
        return vertex_attribute(self, name, ("problem", "mesh", "state"), ("x", "y"), FLOW_FIELDS)

    def evaluate(self, points, field: str = "fluidity") -> np.ndarray:
        """A field at points inside the mesh, shape ``(n, 2)``; ``"velocity"`` gives shape ``(n, 2)``."""
        return evaluate_at(self.mesh, self.coefficient(field), points)

    def compare(self, reference, field: str = "fluidity", order: int | None = None) -> dict:
        """``l2``, ``relative_l2``, ``max`` of a scalar field minus ``reference(x, y)`` by quadrature."""
        return l2_difference(self.mesh, self.coefficient(field), reference,
                             2 * self.order + 2 if order is None else int(order))

    def to_vtu(self, path, subdivision: int | None = None) -> None:
        """Write the fields (velocity, pressure, fluidity, g_loc, mu, I, shear rate, xi, 1/xi**2) as a VTU file,
        whole or not at all (:func:`ngflow.fem.export.write_fields_vtu`; xi capped as said there)."""
        from .export import write_fields_vtu

        write_fields_vtu(self, path, subdivision)
