"""A 2D flat-bottomed silo draining through an orifice: coupled flow with inertia, nonlocal or local law.

Geometry (lengths in grain diameters ``d``): the silo ``-W/2 <= x <= W/2``, ``0 <= y <= H``, rough walls
``x = +-W/2`` and a rough floor ``y = 0`` with the orifice ``|x| < D/2`` in it. The flow is symmetric about
``x = 0``; the half ``0 <= x <= W/2`` is solved, with the symmetry line of :class:`ngflow.fem.FlowBC` on
``x = 0`` (``u_x = 0``, zero shear traction, zero fluidity flux). Quasi-steady: the top ``y = H`` carries the
weight of the grains above it as a pressure ``P_top`` and lets them in (free velocity, traction
``-P_top n``), so that what drains through the orifice is fed from the top and the flow is steady; the
orifice is traction free (the grains fall out freely).

Units: ``d``, the bulk density ``rho`` and gravity ``G``: pressure in ``rho G d``, velocity in
``sqrt(G d)``, time in ``sqrt(d/G)``; the flow rate ``Q`` (area per time, per unit depth: the mass flow
rate is ``rho Q``) in ``d sqrt(G d)``. The grains are the 2D disks of the material (``d = m = 1``: a bulk
density of one disk mass per ``d**2``, solid fraction ``pi/4``), so that the law's ``sqrt(P/m)`` is in
``sqrt(G/d)``.

Equations, steady, with inertia (the free fall through the orifice is what sets the Beverloo scaling;
Dunatunga & Kamrin, JFM 2015, computed such flows with inertia)::

    (u . grad) u = div(-P I + 2 (P_+/g_eps) D(u)) - e_y,      div u = 0,
    nonlocal:  lap(g) = k(mu) (g - g_loc(mu, P_+)),      local:  g = g_loc(mu, P_+),
    mu = gamma_dot / g_eps,   gamma_dot = sqrt(2 D:D + gamma_floor**2)

with ``k`` (``1/xi**2``) and ``g_loc`` the package's laws (:mod:`ngflow.rheology`) evaluated on NGSolve
coefficient functions. The local law is the nonlocal one without cooperativity (``A -> 0``): pointwise
``g = g_loc``, i.e. ``mu = mu_s + b I`` where the material flows, ``g = 0`` (rigid) below yield. Fluidity on the walls and the floor: zero flux (default) or ``g = g_loc``
(rough walls, Nitsche's method); zero flux on the top, the orifice and the symmetry line.

Regularisations: ``g_eps = (g + sqrt(g**2 + eps**2))/2`` (a smooth ``max(g, 0)``, as in
:mod:`ngflow.fem.flow`) and a pressure floor in the law and the viscosity, ``P_+ = (P + sqrt(P**2 +
delta**2))/2``: at the traction-free orifice ``P -> 0``, ``mu = tau/P -> infinity`` and ``g_loc ~ sqrt(P)``
is singular, and next to the orifice's corners the pressure of the discrete solution is negative. ``delta``
is refined by continuation (halved from 0.1 down to ``pressure_floor``); the flow rate converges linearly in
``delta`` (docs/fem.md: 13.98, 13.94, 13.91, 13.90, 13.89 at ``delta`` = 0.1 ... 1e-3 for ``D = 6`` with
``g = g_loc`` walls; converged in ``eps`` as O(eps**2); not mesh-converged, by 1-5 %).

Solution: implicit (backward Euler) pseudo-time marching from rest with Newton's method at every step on
all fields (velocity, pressure, fluidity; Taylor-Hood P2/P1 and P2 fluidity, Jacobian from NGSolve's
symbolic linearisation, one sparse LU per Newton step), the step doubled after an easy step and cut by 3
after a failed one, until it exceeds ``1e4``: then Newton on the steady equations. Plain Newton on the
steady equations from the Newtonian flow failed at every regularisation tried (docs/fem.md); marching the
physical transient (the silo starting from rest) converges. (Starting a finer mesh from a coarse mesh's
solution interpolated onto it failed: the interpolant is not discretely divergence free, and its residual
was 3.5 times that of the silo at rest.)

References
----------
Beverloo, Leniger & van de Velde, Chem. Eng. Sci. 15, 260 (1961); Kamrin & Koval, PRL 108, 178301 (2012);
Dunatunga & Kamrin, J. Fluid Mech. 779, 483 (2015); Staron, Lagree & Popinet, Phys. Fluids 24, 103301 (2012).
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
from netgen.occ import OCCGeometry, WorkPlane
from ngsolve import BND, InnerProduct, Sym, Trace, ds, dx, grad

from .. import errors
from .. import rheology as rh
from ..errors import InputError, check_bool, check_choice, check_int, check_real
from ..results.base import FieldResult
from ..rheology import Material, get_material
from .result import evaluate_at, vertex_attribute, write_vtu

__all__ = ["SILO_MESSAGES", "Silo", "SiloResult", "beverloo_fit", "silo_geometry", "solve_silo"]

log = logging.getLogger(__name__)

#: boundaries of the half silo
BOUNDARIES = ("orifice", "floor", "wall", "top", "axis")
LAWS = ("nonlocal", "local")
WALL_FLUIDITY = ("local", "zero_flux")
#: the pressure floor of the first stage; later stages halve it
_DELTA_START = 0.1
#: pseudo-time step beyond which the march switches to the steady equations
_DT_STEADY = 1e4
#: statuses: steady state reached, time step below its minimum, step limit, non-finite values
SILO_MESSAGES = {code: errors.MESSAGES[code] for code in (24, 25, 26, 3)}


@dataclass(frozen=True)
class Silo:
    """A 2D flat-bottomed silo of width ``W`` and height ``H`` draining through a central orifice ``D``.

    Solved for the steady (quasi-steady: fed through the top) velocity, pressure and fluidity with inertia;
    see :mod:`ngflow.fem.silo`. Lengths in grain diameters, pressure in ``rho G d``.

    Parameters
    ----------
    orifice : float
        ``D``, the orifice width, in [2, W/2] d.
    width : float
        ``W``, in [10, 200] d (default 30).
    height : float
        ``H``, in [5, 200] d (default 30).
    top_pressure : float
        ``P_top``, the weight of the grains above the top, in [0.5, 100] ``rho G d`` (default 2).
    law : {"nonlocal", "local"}
        The steady nonlocal law (Kamrin & Koval 2012) or the local mu(I) law it reduces to without
        cooperativity (default ``"nonlocal"``).
    material : str or Material
        A 2D material obeying the steady law (default ``"kk2012-disks"``); made dimensionless
        (``d = m = 1``).
    wall_fluidity : {"zero_flux", "local"}
        The fluidity on the walls and the floor (nonlocal law only): zero flux (Henann & Kamrin's natural
        condition, default) or ``g = g_loc`` (the paper's rough wall, by Nitsche's method; with it the solve
        fails on meshes refined into the orifice's corner, where P and g_loc are singular: docs/fem.md).
    label : str
    """

    orifice: float = 6.0
    width: float = 30.0
    height: float = 30.0
    top_pressure: float = 2.0
    law: str = "nonlocal"
    material: Material | str = "kk2012-disks"
    wall_fluidity: str = "zero_flux"
    label: str = ""

    solver: ClassVar[str] = "fem-silo"
    name: ClassVar[str] = "silo"
    coordinates: ClassVar[str] = "cartesian"

    def __post_init__(self):
        set_ = object.__setattr__
        w = check_real("width", self.width, low=10.0, high=200.0, low_open=False, high_open=False)
        set_(self, "width", w)
        set_(self, "orifice", check_real("orifice", self.orifice, low=2.0, high=w / 2, low_open=False,
                                         high_open=False))
        set_(self, "height", check_real("height", self.height, low=5.0, high=200.0, low_open=False,
                                        high_open=False))
        set_(self, "top_pressure", check_real("top_pressure", self.top_pressure, low=0.5, high=100.0,
                                              low_open=False, high_open=False))
        check_choice("law", self.law, LAWS)
        check_choice("wall_fluidity", self.wall_fluidity, WALL_FLUIDITY)
        mat = get_material(self.material)
        if mat.dimension != 2:
            raise InputError(f"material must be a 2D material (dimension 2, disks) for the 2D silo; "
                             f"{mat.name or 'the material'} has dimension {mat.dimension}")
        if mat.model != "kk2012":
            raise InputError(f"material must obey the steady law (model 'kk2012'); got model {mat.model!r}")
        set_(self, "material", mat.dimensionless())
        if not isinstance(self.label, str):
            raise InputError(f"label must be a string, got {self.label!r}")

    def parameters(self) -> dict:
        """Plain-data description, for reports."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "material"}
        out["material"] = self.material.name
        return out

    def replace(self, **changes) -> Silo:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


def silo_geometry(case: Silo, orifice_maxh: float) -> OCCGeometry:
    """The half silo ``0 <= x <= W/2``, ``0 <= y <= H`` with the boundaries of :data:`BOUNDARIES`; the orifice
    meshed with elements of at most ``orifice_maxh``, its corner ``(D/2, 0)`` with half that."""
    a, half, h = case.orifice / 2, case.width / 2, case.height
    wp = WorkPlane()
    corners = [(a, 0.0), (half, 0.0), (half, h), (0.0, h), (0.0, 0.0)]
    for (x, y), name in zip(corners, BOUNDARIES):
        wp.LineTo(x, y, name)
    face = wp.Face()
    for edge in face.edges:
        if edge.name == "orifice":
            edge.maxh = orifice_maxh
    for vertex in face.vertices:
        p = vertex.center
        if abs(p.y) < 1e-9 and abs(p.x - a) < 1e-9:   # the orifice's corner: the pressure's singular point
            vertex.maxh = orifice_maxh / 2
    return OCCGeometry(face, dim=2)


def _smooth_max(a, e):
    """``(a + sqrt(a**2 + e**2))/2``, as ``e**2 / (2 (sqrt(a**2 + e**2) - a))`` where ``a < 0`` (no cancellation)."""
    root = ngsolve.sqrt(a * a + e * e)
    return ngsolve.IfPos(a, 0.5 * (a + root), 0.5 * e * e / (root - a))


class _Forms:
    """The discrete problem on one mesh: spaces, the residual form (with a pseudo-time term), the state."""

    def __init__(self, case: Silo, mesh, order: int, eps: float, delta: float, rate_floor: float,
                 bonus: int | None = None):
        self.case, self.mesh, self.order = case, mesh, order
        mat = case.material
        half = "axis" in mesh.GetBoundaries()   # the half silo (symmetry line x = 0) or the whole one
        self.copies = 2.0 if half else 1.0
        velocity = ngsolve.VectorH1(mesh, order=order, dirichletx="axis|floor|wall" if half else "floor|wall",
                                    dirichlety="floor|wall")
        self.space = velocity * ngsolve.H1(mesh, order=order - 1) * ngsolve.H1(mesh, order=order)
        self.nvel = velocity.ndof
        (u, p, g), (v, q, w) = self.space.TnT()
        self.state = ngsolve.GridFunction(self.space)
        self.old = ngsolve.GridFunction(self.space)
        self.eps = ngsolve.Parameter(eps)
        self.delta = ngsolve.Parameter(delta)
        self.inv_dt = ngsolve.Parameter(0.0)
        self.rate_floor = rate_floor
        ge, pp = _smooth_max(g, self.eps), _smooth_max(p, self.delta)
        rate = Sym(grad(u))
        gamma_dot = ngsolve.sqrt(2.0 * InnerProduct(rate, rate) + rate_floor ** 2)
        mu = gamma_dot / ge
        u_old, _, g_old = self.old.components
        form = ngsolve.BilinearForm(self.space)
        # integrands compiled (NGSolve's expression-tree flattening): the linearisation is ~the cost of a step
        form += ((grad(u) * u) * v + 2.0 * pp / ge * InnerProduct(rate, Sym(grad(v))) - p * Trace(grad(v))
                 - q * Trace(grad(u)) + v[1]).Compile() * dx
        form += case.top_pressure * v[1] * ds(definedon=mesh.Boundaries("top"))   # traction -P_top n, n = e_y
        form += self.inv_dt * ((u - u_old) * v + (g - g_old) * w) * dx
        bonus = 2 * order if bonus is None else bonus   # extra quadrature degrees for the law's kinks
        if case.law == "nonlocal":
            k = rh.inverse_squared_cooperativity_length(mu, mat)
            g_loc = rh.local_fluidity(mu, pp, mat)
            form += (grad(g) * grad(w) + k * (g - g_loc) * w).Compile() * dx(bonus_intorder=bonus)
            if case.wall_fluidity == "local":   # Nitsche: g = g_loc(mu, P) weakly on the walls and the floor
                n, h = ngsolve.specialcf.normal(2), ngsolve.specialcf.mesh_size
                beta = 20.0 * order * order
                for name in ("wall", "floor"):
                    form += (-(grad(g) * n) * w - (grad(w) * n) * (g - g_loc) + beta / h * (g - g_loc) * w).Compile() * ds(
                        skeleton=True, definedon=mesh.Boundaries(name), bonus_intorder=bonus)
        else:   # the local law: g = g_loc(mu, P) pointwise (the nonlocal law's limit of zero cooperativity)
            form += ((g - rh.local_fluidity(mu, pp, mat)) * w).Compile() * dx(bonus_intorder=bonus)
        self.form = form
        self.free = np.flatnonzero(np.asarray(self.space.FreeDofs(), dtype=bool))
        self._res = self.state.vec.CreateVector()
        self._trial = self.state.vec.CreateVector()

    def rest(self) -> None:
        """The silo at rest: hydrostatic pressure, a uniform small fluidity (the march's start)."""
        u, p, g = self.state.components
        u.Set((0.0, 0.0))
        p.Set(self.case.top_pressure + (self.case.height - ngsolve.y))
        g.Set(0.05)

    def residual(self, vec) -> np.ndarray:
        self.form.Apply(vec, self._res)
        return np.array(self._res.FV().NumPy()[self.free])

    def steady_residual(self) -> float:
        keep = self.inv_dt.Get()
        self.inv_dt.Set(0.0)
        norm = float(np.linalg.norm(self.residual(self.state.vec)))
        self.inv_dt.Set(keep)
        return norm

    def _solve(self, rhs):
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        self.form.AssembleLinearization(self.state.vec)
        rows, cols, vals = self.form.mat.COO()
        n = self.space.ndof
        jac = sp.csr_matrix((np.asarray(vals), (np.asarray(rows), np.asarray(cols))), shape=(n, n))
        return splu(jac[self.free][:, self.free].tocsc()).solve(rhs)

    def newton(self, atol: float, limit: int = 12, rtol: float = 1e-6):
        """Damped Newton on the current (pseudo-time) equations until the residual is below ``rtol`` times its
        first value or below ``atol``: (converged, iterations)."""
        r = self.residual(self.state.vec)
        norm0 = norm = float(np.linalg.norm(r))
        for it in range(1, limit + 1):
            try:
                step = self._solve(r)
            except RuntimeError:   # a singular Jacobian
                return False, it
            if not np.all(np.isfinite(step)):
                return False, it
            damping = 1.0
            while True:
                self._trial.data = self.state.vec
                self._trial.FV().NumPy()[self.free] -= damping * step
                r_trial = self.residual(self._trial)
                trial = float(np.linalg.norm(r_trial))
                if math.isfinite(trial) and trial < (1.0 - 1e-4 * damping) * norm:
                    break
                damping /= 2.0
                if damping < 1.0 / 64:
                    return False, it
            self.state.vec.data = self._trial
            r, norm = r_trial, trial
            if norm < rtol * norm0 or norm < atol:
                return True, it
        return False, limit

    def flux(self, name: str) -> float:
        """Downward flux through a boundary of the whole silo (twice the half's), ``-int u_y``."""
        uy = self.state.components[0][1]
        return -self.copies * float(ngsolve.Integrate(uy, self.mesh, BND, definedon=self.mesh.Boundaries(name)))


def _march(forms: _Forms, dt: float, tol: float, max_steps: int, history: list, stage: dict, reference: float):
    """Backward-Euler pseudo-time steps with Newton until the steady residual is below ``tol`` times
    ``reference`` (the residual of the silo at rest): (status, steps, Newton iterations, relative residual)."""
    saved = forms.state.vec.CreateVector()
    r0 = reference
    if not math.isfinite(forms.steady_residual()):
        return 3, 0, 0, float("nan")
    newton_its = 0
    for step in range(1, max_steps + 1):
        forms.old.vec.data = forms.state.vec
        saved.data = forms.state.vec
        steady = dt >= _DT_STEADY
        forms.inv_dt.Set(0.0 if steady else 1.0 / dt)
        ok, its = forms.newton(atol=1e-2 * tol * r0)   # each step to 1e-6 of its start, or below the goal
        newton_its += its
        if not ok:
            forms.state.vec.data = saved
            dt /= 3.0
            history.append({**stage, "step": step, "dt": dt, "accepted": False, "newton": its})
            if dt < 1e-6:
                return 25, step, newton_its, forms.steady_residual() / r0
            continue
        residual = forms.steady_residual()
        history.append({**stage, "step": step, "dt": dt, "accepted": True, "newton": its,
                        "residual": residual / r0, "flow_rate": forms.flux("orifice")})
        log.debug("silo %s step %d: dt %.3g, %d Newton, residual %.3e, Q %.5f", stage, step, dt, its,
                  residual / r0, history[-1]["flow_rate"])
        if not math.isfinite(residual):
            return 3, step, newton_its, float("nan")
        if residual <= tol * r0:
            return 24, step, newton_its, residual / r0
        grow = 2.0 if its <= 4 else 1.4 if its <= 7 else 1.0   # fewer Newton steps, a longer pseudo-time step
        dt = min(_DT_STEADY, grow * dt)
    return 26, max_steps, newton_its, forms.steady_residual() / r0


def _mesh(case, maxh, orifice_maxh, whole=False):
    mesh = silo_geometry(case, orifice_maxh).GenerateMesh(maxh=maxh, grading=0.25)
    return ngsolve.Mesh(_mirrored(mesh) if whole else mesh)


def _mirrored(half):
    """The whole silo's mesh: the half mesh and its mirror image in ``x = 0``, joined on the axis (which is
    no longer a boundary), so that the whole silo's discrete problem is exactly symmetric."""
    from netgen.meshing import Element1D, Element2D, FaceDescriptor, Mesh, MeshPoint, Pnt

    out = Mesh(dim=2)
    coords = half.Coordinates()
    points = [out.Add(MeshPoint(Pnt(x, y, 0.0))) for x, y in coords[:, :2]]
    images = [points[i] if abs(x) < 1e-12 else out.Add(MeshPoint(Pnt(-x, y, 0.0)))
              for i, (x, y) in enumerate(coords[:, :2])]
    out.Add(FaceDescriptor(surfnr=1, domin=1, bc=1))
    for el in half.Elements2D():
        v = [p.nr - 1 for p in el.vertices]
        out.Add(Element2D(1, [points[i] for i in v]))
        out.Add(Element2D(1, [images[i] for i in v[::-1]]))   # reversed: the image keeps the orientation
    names = {}
    for el in half.Elements1D():
        name = half.GetBCName(el.index - 1)
        if name == "axis":
            continue
        if name not in names:
            names[name] = len(names) + 1
            out.SetBCName(names[name] - 1, name)
        v = [p.nr - 1 for p in el.vertices]
        out.Add(Element1D([points[i] for i in v], index=names[name]))
        out.Add(Element1D([images[i] for i in v[::-1]], index=names[name]))
    return out


def solve_silo(case: Silo, *, order: int = 2, maxh: float = 2.0, orifice_maxh: float = 0.25,
               pressure_floor: float = 1e-2, regularisation: float = 1e-2, rate_floor: float = 1e-10,
               tol: float = 1e-8, max_steps: int = 400, whole: bool = False,
               quadrature_bonus: int | None = None) -> SiloResult:
    """Solve the silo's steady flow by pseudo-time marching and continuation in the pressure floor.

    See :mod:`ngflow.fem.silo` for the equations.

    Parameters
    ----------
    case : Silo
    order : int
        Velocity and fluidity order ``p`` (pressure ``p - 1``, Taylor-Hood), 2 or 3.
    maxh : float
        Largest element, in (0, 10] d.
    orifice_maxh : float
        Largest element on the orifice, in (0, maxh] (half of it at the orifice's corner).
    pressure_floor : float
        ``delta`` of ``P_+``, in [1e-4, 0.1] ``rho G d``: solved first at 0.1, then halved down to it.
    regularisation : float
        ``eps`` of ``g_eps``, in [1e-3, 0.1] ``sqrt(G/d)``.
    rate_floor : float
        ``gamma_floor`` in ``gamma_dot``, in (0, 1e-3] (keeps its derivative finite at rest).
    tol : float
        Each stage stops when the steady residual has fallen by this factor, in (0, 1e-4].
    max_steps : int
        Pseudo-time steps per stage, >= 1.
    whole : bool
        Solve the whole silo, on the half mesh and its mirror image, instead of the half with the symmetry
        line (twice the dofs; a check of the symmetry condition). The two agree to the quadrature error of
        the law's kinks, which NGSolve's triangle rules, not symmetric under the mirror, integrate slightly
        differently on the two halves (measured on the small silo of the tests: Q 7e-4 apart with the default
        bonus, 1.4e-5 with ``quadrature_bonus = 6 order``).
    quadrature_bonus : int, optional
        Extra quadrature degrees for the fluidity equation's terms (``k``, ``g_loc``: kinked at
        ``mu = mu_s``), 0-20; default ``2 order``.

    Returns
    -------
    SiloResult
        Fields, ``scalars`` (``flow_rate``, ``top_flux``, ``mass_balance``, ``stagnant_fraction``, ...),
        status 24 when steady, else ``success`` False with the message from :data:`SILO_MESSAGES` (the last
        converged stage's fields are kept; ``pressure_floor`` says which).
    """
    if not isinstance(case, Silo):
        raise InputError(f"case must be an ngflow.fem.Silo, got {type(case).__name__}")
    order = check_int("order", order, low=2, high=3)
    maxh = check_real("maxh", maxh, low=0.0, high=10.0, high_open=False)
    orifice_maxh = check_real("orifice_maxh", orifice_maxh, low=0.0, high=maxh, high_open=False)
    delta = check_real("pressure_floor", pressure_floor, low=1e-4, high=_DELTA_START, low_open=False,
                       high_open=False)
    eps = check_real("regularisation", regularisation, low=1e-3, high=0.1, low_open=False, high_open=False)
    rate_floor = check_real("rate_floor", rate_floor, low=0.0, high=1e-3, high_open=False)
    tol = check_real("tol", tol, low=0.0, high=1e-4, high_open=False)
    max_steps = check_int("max_steps", max_steps, low=1)
    whole = check_bool("whole", whole)
    bonus = 2 * order if quadrature_bonus is None else check_int("quadrature_bonus", quadrature_bonus, low=0,
                                                                 high=20)

    t_start = time.perf_counter()
    floors = [_DELTA_START]
    while floors[-1] > delta * (1.0 + 1e-9):
        floors.append(max(floors[-1] / 2.0, delta))
    history: list = []
    forms = _Forms(case, _mesh(case, maxh, orifice_maxh, whole), order, eps, _DELTA_START, rate_floor, bonus)
    t_mesh = time.perf_counter() - t_start
    forms.rest()
    reference = forms.steady_residual()   # the residual of the silo at rest: the scale of the tolerance
    status, steps, newton_its, residual, reached = 24, 0, 0, float("nan"), None
    saved = forms.state.vec.CreateVector()
    for i, floor in enumerate(floors):
        forms.delta.Set(floor)
        saved.data = forms.state.vec
        # from rest a short first step; a later stage starts from the last one's steady state
        status, s, n, residual = _march(forms, 0.02 if i == 0 else 0.5, tol, max_steps, history,
                                        {"pressure_floor": floor}, reference)
        steps, newton_its = steps + s, newton_its + n
        log.info("silo D = %g, delta = %g: status %d after %d steps (residual %.2e)", case.orifice, floor,
                 status, s, residual)
        if status != 24:
            forms.state.vec.data = saved
            break
        reached = floor
    if reached is not None:
        forms.delta.Set(reached)
    forms.inv_dt.Set(0.0)
    timings = {"mesh": t_mesh, "total": time.perf_counter() - t_start}
    return SiloResult(case=case, mesh=forms.mesh, order=order, forms=forms, success=status == 24,
                      status=status, message=SILO_MESSAGES[status], niter=newton_its, residual=float(residual),
                      regularisation=eps, pressure_floor=float("nan") if reached is None else float(reached),
                      extra={"timings": timings, "steps": steps, "history": history, "maxh": maxh,
                             "orifice_maxh": orifice_maxh, "rate_floor": rate_floor})


def beverloo_fit(orifice, flow_rate) -> dict:
    """Fit the 2D Beverloo law ``Q = C (D - k)**1.5`` (lengths in d, ``Q`` in ``d sqrt(G d)``).

    ``Q**(2/3) = C**(2/3) (D - k)`` is linear in ``D``: its least-squares line gives ``C`` and ``k``, refined
    by least squares on ``Q`` itself. Returns ``C``, ``k``, ``rms`` (root-mean-square relative misfit of
    ``Q``) and ``max`` (largest relative misfit).
    """
    from scipy.optimize import least_squares

    d = np.asarray(orifice, dtype=float)
    q = np.asarray(flow_rate, dtype=float)
    if d.shape != q.shape or d.ndim != 1 or d.size < 3:
        raise InputError(f"orifice and flow_rate must be 1D arrays of one length >= 3, got shapes {d.shape}, "
                         f"{q.shape}")
    if not (np.all(np.isfinite(q)) and np.all(q > 0.0)):
        raise InputError("flow_rate must be positive and finite")
    slope, intercept = np.polyfit(d, q ** (2.0 / 3.0), 1)
    c0, k0 = slope ** 1.5, -intercept / slope

    def misfit(par):
        c, k = par
        return c * np.maximum(d - k, 0.0) ** 1.5 / q - 1.0

    fit = least_squares(misfit, [c0, k0])
    c, k = fit.x
    rel = misfit(fit.x)
    return {"C": float(c), "k": float(k), "rms": float(np.sqrt(np.mean(rel ** 2))), "max": float(np.max(np.abs(rel)))}


#: vertex fields of a silo result, with units (lengths d, pressure rho G d, time sqrt(d/G))
SILO_FIELDS = {"velocity_x": "sqrt(G d)", "velocity_y": "sqrt(G d)", "speed": "sqrt(G d)", "pressure": "rho G d",
               "fluidity": "sqrt(G/d)", "mu": "-", "shear_rate": "sqrt(G/d)", "inertial_number": "-",
               "local_fluidity": "sqrt(G/d)"}


@dataclass
class SiloResult(FieldResult):
    """The silo's steady flow on the half silo ``0 <= x <= W/2``: velocity, pressure, fluidity, flow rate.

    ``scalars``: ``flow_rate`` (``Q`` through the orifice of the whole silo, ``d sqrt(G d)``), ``top_flux``
    (what enters through the top), ``mass_balance`` (``|Q - top_flux| / Q``), ``stagnant_fraction`` (the
    fraction of the silo's area moving slower than 1 % of the mean descent speed ``Q/W``),
    ``orifice_velocity`` (``Q/D``), ``min_pressure``, ``pressure_floor`` and ``regularisation`` reached,
    ``ndof``. ``coefficient(name)`` gives a field as a coefficient function; vertex arrays on first use.
    """

    case: Silo
    mesh: Any
    order: int
    forms: Any
    success: bool
    status: int
    message: str
    niter: int
    residual: float
    regularisation: float
    pressure_floor: float
    extra: dict = field(default_factory=dict)

    COORDINATE = "vertex"
    FIELDS: ClassVar[dict] = {"vertex": "-", "x": "d", "y": "d", **SILO_FIELDS}
    STAGNANT_SPEED: ClassVar[float] = 0.01   # of the mean descent speed Q/W

    @property
    def problem(self):
        return self.case

    def coefficient(self, name: str):
        """A field as a coefficient function (names of :data:`SILO_FIELDS`, and ``velocity``)."""
        forms, mat = self.forms, self.case.material
        u, p, g = forms.state.components
        ge, pp = _smooth_max(g, forms.eps), _smooth_max(p, forms.delta)
        rate = Sym(grad(u))
        gamma_dot = ngsolve.sqrt(2.0 * InnerProduct(rate, rate))
        mu = gamma_dot / ge
        table = {"velocity": u, "velocity_x": u[0], "velocity_y": u[1], "speed": ngsolve.Norm(u), "pressure": p,
                 "fluidity": g, "mu": mu, "shear_rate": gamma_dot,
                 "inertial_number": rh.inertial_number(gamma_dot, pp, mat),
                 "local_fluidity": rh.local_fluidity(mu, pp, mat)}
        if name not in table:
            raise InputError(f"field must be one of {', '.join(map(repr, table))}, got {name!r}")
        return table[name]

    @property
    def scalars(self) -> dict:
        forms, case = self.forms, self.case
        q, q_top = forms.flux("orifice"), forms.flux("top")
        slow = self.STAGNANT_SPEED * abs(q) / case.width
        area = case.width * case.height / forms.copies
        stagnant = ngsolve.Integrate(ngsolve.IfPos(slow - ngsolve.Norm(forms.state.components[0]), 1.0, 0.0),
                                     forms.mesh, order=2 * self.order + 2) / area
        probe = ngsolve.GridFunction(ngsolve.H1(self.mesh, order=1))
        probe.Set(forms.state.components[1])
        return {"flow_rate": q, "top_flux": q_top, "mass_balance": abs(q - q_top) / abs(q) if q else float("nan"),
                "stagnant_fraction": float(stagnant), "orifice_velocity": q / case.orifice,
                "min_pressure": float(np.min(probe.vec.FV().NumPy())), "pressure_floor": self.pressure_floor,
                "regularisation": self.regularisation, "ndof": int(forms.space.ndof)}

    def __getattr__(self, name):
        return vertex_attribute(self, name, ("case", "mesh", "forms"), ("x", "y"), SILO_FIELDS)

    def evaluate(self, points, field: str = "speed") -> np.ndarray:
        """A field at points ``(x, y)`` of the half silo, shape ``(n, 2)``."""
        return evaluate_at(self.mesh, self.coefficient(field), points)

    def to_vtu(self, path, subdivision: int | None = None) -> None:
        """Write the fields as a VTU file, whole or not at all (:func:`ngflow.fem.result.write_vtu`)."""
        write_vtu(path, self.mesh, {n: self.coefficient(n) for n in SILO_FIELDS},
                  self.order - 1 if subdivision is None else subdivision)
