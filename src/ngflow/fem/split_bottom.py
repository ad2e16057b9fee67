"""The split-bottom cell: a rotating bottom disk under a layer of grains, axisymmetric, nonlocal fluidity.

Geometry (meridian plane ``0 <= r <= R_o``, ``0 <= z <= H``, lengths in grain diameters ``d``): the bottom
disk ``r < R_s`` rotates at ``Omega``, the rest of the bottom and the outer cylinder ``r = R_o`` are fixed,
the top ``z = H`` is a free surface (Fenistein & van Hecke, Nature 425, 256 (2003)).

Reduction (the primary flow only). The velocity is azimuthal, ``v = r omega(r, z) e_theta``; the pressure is
the weight of the grains above, ``P = phi (H + z_0 - z)`` in units of ``rho_s G d`` (``phi`` the solid
fraction, ``z_0`` a surface layer that keeps ``P > 0`` at the free surface); the only shear stresses are
``tau_r = eta r d(omega)/dr`` and ``tau_z = eta r d(omega)/dz`` with ``eta = P/g`` (``gamma_dot = mu g``,
stress along the strain rate), ``gamma_dot = r |grad omega|`` and ``mu = gamma_dot / g``. The azimuthal
momentum balance ``(1/r**2) d/dr (r**2 tau_r) + d/dz tau_z = 0`` is, multiplied by ``r**2``,

    div(r**3 (P/g) grad omega) = 0           (div and grad of the (r, z) plane)

and the fluidity obeys the nonlocal law (Kamrin & Koval 2012, eq. 5) with the axisymmetric Laplacian,

    (1/r) div(r grad g) = k(mu) (g - g_loc(mu, P)),    k = 1/xi**2 = |mu - mu_s|**(2 alpha) / (A d)**2,

``k`` and ``g_loc`` from :mod:`ngflow.rheology` evaluated on NGSolve coefficient functions. The fluidity is
solved in units of ``Omega`` (``g = Omega g_hat``): then ``mu = r |grad omega| / g_hat`` and the viscosity
``P/g_hat`` do not contain ``Omega``, which enters only through ``g_loc / Omega``. Weak forms, for test
functions ``v`` (zero on the bottom and the outer wall) and ``w``::

    int r**3 (P/g_eps) grad omega . grad v = 0,
    int r (grad g . grad w + k (g - g_loc/Omega) w) = 0        (+ Nitsche terms on "local" walls)

Natural conditions: zero shear traction ``r**3 eta d(omega)/dn = 0`` and zero fluidity flux at the free
surface and on the axis (where the weights vanish). The bottom's velocity jumps from ``Omega r`` to 0 at
``r = R_s``; the jump is spread linearly over a gap of width ``gap`` (1 d by default, a grain between the
disk and the fixed plate), meshed finer, so the shear rate there is finite.

Regularisation of ``g -> 0`` (the rigid zones under the disk's centre and beside the wall):
``g_eps = (g + sqrt(g**2 + eps**2))/2``, a smooth ``max(g, 0)``, in the viscosity and in ``mu``, written
without cancellation for ``g < 0``; ``eps`` is in units of ``Omega`` (``regularisation``). Reported
numbers are checked against it (docs/fem-split-bottom.md).

Solution: pseudo-transient continuation (PTC, "switched evolution relaxation"): Newton steps on the
shifted Jacobian ``J + sigma |diag J|``, ``sigma`` scaled by the ratio of successive residuals (so it
vanishes and the last steps are Newton's, quadratic), a step refused if the residual grows by half and
``sigma`` raised tenfold; from the local mu(I) law evaluated on the Newtonian flow of viscosity ``P``, at
``eps = 0.1``, then down to the requested ``eps`` in steps of ``sqrt(10)``, each stage from the last.
Plain damped Newton stalled (line search) from every initial state tried, at every ``eps``.

References
----------
Fenistein & van Hecke, Nature 425, 256 (2003); Fenistein, van de Meent & van Hecke, PRL 92, 094301 (2004);
Kamrin & Koval, PRL 108, 178301 (2012); Henann & Kamrin, PNAS 110, 6730 (2013).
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
from ngsolve import BND, ds, dx, grad

from .. import errors
from .. import rheology as rh
from ..errors import InputError, check_choice, check_int, check_real
from ..results.base import FieldResult
from ..rheology import Material, get_material
from .result import evaluate_at, vertex_attribute, write_vtu

__all__ = [
    "SPLIT_BOTTOM_MESSAGES",
    "SplitBottom",
    "SplitBottomResult",
    "fenistein_centre",
    "fit_shear_zone",
    "solve_split_bottom",
    "split_bottom_geometry",
]

log = logging.getLogger(__name__)

#: statuses of the split-bottom solve, from the one table :data:`ngflow.errors.MESSAGES`
SPLIT_BOTTOM_MESSAGES = {code: errors.MESSAGES[code] for code in (35, 36, 37, 3)}

#: the boundaries of the meridian section, bottom first, counter-clockwise
BOUNDARIES = ("disk", "gap", "bottom", "wall", "surface", "axis")
#: the rough walls (fixed or moving): a fluidity condition applies there
WALLS = ("disk", "gap", "bottom", "wall")
WALL_FLUIDITY = ("zero_flux", "local")
#: the largest regularisation of the continuation, in units of Omega
_EPS_START = 0.1


@dataclass(frozen=True)
class SplitBottom:
    """The split-bottom cell (axisymmetric): a disk of radius ``R_s`` rotating under a layer of depth ``H``.

    Solved for the azimuthal angular velocity ``omega(r, z)`` (in units of ``Omega``) and the fluidity;
    see :mod:`ngflow.fem.split_bottom` for the equations and the reduction.

    Parameters
    ----------
    disk_radius : float
        ``R_s``, the rotating disk's radius, in [5, 500] grain diameters.
    depth : float
        ``H``, the layer's depth, in [1, 500] d and at most ``1.5 R_s``.
    outer_radius : float, optional
        ``R_o``, the fixed outer cylinder's radius, ``> R_s + 2 gap`` (default ``1.5 R_s``).
    material : str or Material
        A 3D material (default ``"hk2013-glass-beads"``); lengths and densities per grain (``d = rho_s = 1``).
    rotation_rate : float
        ``Omega`` in units of ``sqrt(G/d)``, in (0, 1] (default 1e-3: a disk edge speed ``R_s Omega`` of
        0.04 sqrt(G d) at ``R_s = 40``, quasi-static; Fenistein's 0.1 rev/s with 0.3 mm beads is ~3e-3).
    packing_fraction : float
        ``phi`` in the pressure ``P = phi (H + z_0 - z)`` (units ``rho_s G d``), in (0, 1) (default 0.6).
    surface_layer : float
        ``z_0``, in (0, 5] d (default 0.5): the pressure at the free surface is that of ``z_0`` of grains.
    gap : float
        Width over which the bottom's velocity falls from the disk's to 0 at ``r = R_s``, in [0.1, 5] d (1).
    wall_fluidity : {"zero_flux", "local"}
        The fluidity condition on the walls (bottom, disk, outer cylinder): zero flux (Henann & Kamrin's
        choice, default) or ``g = g_loc`` (imposed weakly, by Nitsche's method).
    label : str
    """

    disk_radius: float = 40.0
    depth: float = 16.0
    outer_radius: float | None = None
    material: Material | str = "hk2013-glass-beads"
    rotation_rate: float = 1e-3
    packing_fraction: float = 0.6
    surface_layer: float = 0.5
    gap: float = 1.0
    wall_fluidity: str = "zero_flux"
    label: str = ""

    solver: ClassVar[str] = "fem-split-bottom"
    name: ClassVar[str] = "split-bottom"
    coordinates: ClassVar[str] = "axisymmetric"

    def __post_init__(self):
        set_ = object.__setattr__
        rs = check_real("disk_radius", self.disk_radius, low=5.0, high=500.0, low_open=False, high_open=False)
        set_(self, "disk_radius", rs)
        h = check_real("depth", self.depth, low=1.0, high=min(500.0, 1.5 * rs), low_open=False, high_open=False)
        set_(self, "depth", h)
        gap = check_real("gap", self.gap, low=0.1, high=5.0, low_open=False, high_open=False)
        set_(self, "gap", gap)
        ro = 1.5 * rs if self.outer_radius is None else self.outer_radius
        set_(self, "outer_radius", check_real("outer_radius", ro, low=rs + 2.0 * gap, high=10.0 * rs,
                                              high_open=False))
        mat = get_material(self.material)
        if mat.dimension != 3:
            raise InputError(f"material must be a 3D material (dimension 3, spheres) for the split-bottom cell; "
                             f"{mat.name or 'the material'} has dimension {mat.dimension}")
        if mat.model != "kk2012":
            raise InputError(f"material must obey the steady law (model 'kk2012'); got model {mat.model!r}")
        set_(self, "material", mat.dimensionless())
        set_(self, "rotation_rate", check_real("rotation_rate", self.rotation_rate, low=0.0, high=1.0,
                                               high_open=False))
        set_(self, "packing_fraction", check_real("packing_fraction", self.packing_fraction, low=0.0, high=1.0))
        set_(self, "surface_layer", check_real("surface_layer", self.surface_layer, low=0.0, high=5.0,
                                               high_open=False))
        check_choice("wall_fluidity", self.wall_fluidity, WALL_FLUIDITY)
        if not isinstance(self.label, str):
            raise InputError(f"label must be a string, got {self.label!r}")

    @property
    def aspect(self) -> float:
        """``H / R_s``."""
        return self.depth / self.disk_radius

    def parameters(self) -> dict:
        """Plain-data description, for reports."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "material"}
        out["material"] = self.material.name
        return out

    def replace(self, **changes) -> SplitBottom:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def pressure(self):
        """``P = phi (H + z_0 - z)`` as a coefficient function of the meridian plane (``y = z``)."""
        return self.packing_fraction * (self.depth + self.surface_layer - ngsolve.y)

    def bottom_velocity(self, mesh):
        """``omega / Omega`` on the walls: 1 on the disk, falling linearly across the gap, 0 elsewhere."""
        r = ngsolve.x
        ramp = (self.disk_radius + 0.5 * self.gap - r) / self.gap
        return mesh.BoundaryCF({"disk": 1.0, "gap": ramp}, default=0.0)


def split_bottom_geometry(case: SplitBottom, gap_maxh: float | None = None) -> OCCGeometry:
    """The meridian section ``0 <= r <= R_o``, ``0 <= z <= H`` with the named boundaries of :data:`BOUNDARIES`;
    the gap ``|r - R_s| < gap/2`` on the bottom is meshed with elements of at most ``gap_maxh`` (default
    ``gap/4``)."""
    rs, ro, h, s = case.disk_radius, case.outer_radius, case.depth, case.gap
    wp = WorkPlane()
    wp.MoveTo(0.0, 0.0)
    for (x, y), name in zip(((rs - s / 2, 0.0), (rs + s / 2, 0.0), (ro, 0.0), (ro, h), (0.0, h), (0.0, 0.0)),
                            BOUNDARIES):
        wp.LineTo(x, y, name)
    face = wp.Face()
    for edge in face.edges:
        if edge.name == "gap":
            edge.maxh = s / 4 if gap_maxh is None else gap_maxh
    return OCCGeometry(face, dim=2)


def fenistein_centre(depth, disk_radius):
    """Fenistein & van Hecke's centre of the surface shear zone: ``R_c = R_s (1 - (H/R_s)**(5/2))``."""
    return disk_radius * (1.0 - (np.asarray(depth, dtype=float) / disk_radius) ** 2.5)


def fit_shear_zone(r, omega) -> tuple[float, float, float, float]:
    """Least-squares fit of ``omega(r) = a (1 + erf((R_c - r)/W))/2`` to a surface profile.

    The sign convention of this cell: the inner part (the disk) rotates, so ``omega`` falls from ``a`` to 0
    outward; Fenistein & van Hecke rotate the outer part and write ``(1 + erf((r - R_c)/W))/2``, the same
    ``R_c`` and ``W``. ``W`` is ``sqrt(2)`` times the standard deviation of the strain-rate profile. The
    amplitude ``a`` (the centre's angular velocity) is fitted too: it is 1 within 1e-3 for ``H/R_s <= 0.5``,
    and falls below 1 once the zone closes under the surface (``H/R_s >~ 0.6``, Fenistein & van Hecke's
    "trumpet" regime), where a fixed ``a = 1`` would misplace ``R_c`` and ``W``.

    Parameters
    ----------
    r, omega : array_like, shape (n,)
        Radii and angular velocities (in units of the disk's), n >= 4.

    Returns
    -------
    (centre, width, amplitude, rms) : tuple of float
        ``R_c``, ``W``, ``a`` and the root-mean-square misfit.
    """
    from scipy.optimize import least_squares
    from scipy.special import erf

    r = np.asarray(r, dtype=float)
    omega = np.asarray(omega, dtype=float)
    if r.ndim != 1 or r.shape != omega.shape or r.size < 4:
        raise InputError(f"r and omega must be 1D arrays of one shape, at least 4 points; got {r.shape}, "
                         f"{omega.shape}")
    # start from the half-value crossing and the 16-84 % spread
    top = max(float(omega[0]), 1e-12)
    rev_r, rev_om = r[::-1], omega[::-1] / top
    centre0 = float(np.interp(0.5, rev_om, rev_r)) if omega[0] > omega[-1] else float(np.mean(r))
    width0 = max(abs(float(np.interp(0.16, rev_om, rev_r) - np.interp(0.84, rev_om, rev_r))) / 1.4,
                 1e-3 * (r.max() - r.min()))
    span = r.max() - r.min()
    fit = least_squares(lambda p: 0.5 * p[2] * (1.0 + erf((p[0] - r) / p[1])) - omega, [centre0, width0, top],
                        bounds=([r.min() - span, 1e-6, 0.0], [r.max() + span, np.inf, np.inf]))
    return float(fit.x[0]), float(fit.x[1]), float(fit.x[2]), float(np.sqrt(np.mean(fit.fun ** 2)))


def solve_split_bottom(case: SplitBottom, *, order: int = 2, maxh: float = 1.0, gap_maxh: float | None = None,
                       regularisation: float = 1e-2, tol: float = 1e-7, maxiter: int = 400,
                       surface_points: int = 401, start: SplitBottomResult | None = None) -> SplitBottomResult:
    """Solve the split-bottom cell's coupled ``(omega, g)`` problem; fit the surface shear zone.

    ``div(r**3 (P/g_eps) grad omega) = 0`` and ``(1/r) div(r grad g) = k(mu)(g - g_loc(mu, P))`` with
    ``mu = r |grad omega| / g_eps``; see the module docstring. The local law is the limit ``A -> 0``
    (a material with a small ``A``).

    Parameters
    ----------
    case : SplitBottom
    order : int
        Polynomial order of both fields, 2 to 4 (the shear rate is a gradient).
    maxh : float
        Largest element, in (0, 10] d.
    gap_maxh : float, optional
        Largest element on the gap (default ``gap/4``), in (0, maxh].
    regularisation : float
        ``eps`` of ``g_eps = (g + sqrt(g**2 + eps**2))/2`` in units of ``Omega``, in [1e-6, 0.1]. Solved
        first at 0.1, then in steps of sqrt(10) down to it.
    tol : float
        Each stage stops when the residual has fallen by this factor, in (0, 1e-4] (default 1e-7: the last
        steps are Newton's and usually overshoot it by orders, but at R_s = 40, H/R_s = 0.5 the last stage
        stalled at 8.8e-8, at a kink of the law, where R_c and W no longer change).
    maxiter : int
        Iteration limit of all stages together, >= 1.
    surface_points : int
        Points of the surface profile ``omega(r, H)`` on ``0 <= r <= R_o`` that the fit uses, >= 10.
    start : SplitBottomResult, optional
        A converged solution of a cell of the same geometry on the same mesh options (another material or
        rotation rate: a continuation step, e.g. in ``A`` towards the local law), taken as the initial state
        in place of the local law's; then only the requested ``eps`` is solved.

    Returns
    -------
    SplitBottomResult
        Fields, the surface profile, ``scalars`` (``centre_radius``, ``width``, ``centre_omega``, ``fit_rms``,
        Fenistein's ``fenistein_centre_radius``, ``ndof``), status; ``success`` False with the message
        from :data:`SPLIT_BOTTOM_MESSAGES` if a stage fails (the last converged stage's fields are kept,
        ``regularisation`` says which).

    References
    ----------
    Fenistein & van Hecke, Nature 425, 256 (2003); Henann & Kamrin, PNAS 110, 6730 (2013).
    """
    if not isinstance(case, SplitBottom):
        raise InputError(f"case must be an ngflow.fem.SplitBottom, got {type(case).__name__}")
    order = check_int("order", order, low=2, high=4)
    maxh = check_real("maxh", maxh, low=0.0, high=10.0, high_open=False)
    if gap_maxh is not None:
        gap_maxh = check_real("gap_maxh", gap_maxh, low=0.0, high=maxh, high_open=False)
    eps_target = check_real("regularisation", regularisation, low=1e-6, high=_EPS_START, low_open=False,
                            high_open=False)
    tol = check_real("tol", tol, low=0.0, high=1e-4, high_open=False)
    maxiter = check_int("maxiter", maxiter, low=1)
    surface_points = check_int("surface_points", surface_points, low=10)

    t_start = time.perf_counter()
    mesh = ngsolve.Mesh(split_bottom_geometry(case, gap_maxh).GenerateMesh(maxh=maxh))
    problem = _Forms(case, mesh, order)
    t_mesh = time.perf_counter() - t_start

    # continuation in eps, from 0.1 down in steps of sqrt(10) (the rotation rate could be continued too: the
    # stage table carries it)
    stages = [(case.rotation_rate, _EPS_START)]
    while stages[-1][1] > eps_target * (1.0 + 1e-9):
        stages.append((case.rotation_rate, max(stages[-1][1] / math.sqrt(10.0), eps_target)))
    if start is not None:
        _check_start(start, case, mesh, order)
        stages = [(case.rotation_rate, eps_target)]
        problem.state.vec.data = start.forms.state.vec
    else:
        problem.initial_state()
    status, niter, history, reached, residual = 35, 0, [], None, float("nan")
    saved = problem.state.vec.CreateVector()
    for i, (rate, eps) in enumerate(stages):
        problem.rotation_rate.Set(rate)
        problem.eps.Set(eps)
        saved.data = problem.state.vec
        # the first stage starts far from the solution (shift 1), a later one from the previous stage's
        status, it, residual, _ = _ptc(problem, tol, maxiter - niter, 1.0 if i == 0 else 1e-2)
        niter += it
        history.append({"rotation_rate": rate, "regularisation": eps, "iterations": it, "residual": residual,
                        "status": status})
        log.info("split-bottom stage Omega = %g, eps = %g: status %s after %d steps (residual %.2e)", rate, eps,
                 status, it, residual)
        if status != 35:
            problem.state.vec.data = saved   # keep the last converged stage
            break
        if rate == case.rotation_rate:
            reached = eps
        if niter >= maxiter and i < len(stages) - 1:
            status = 36
            break
    problem.rotation_rate.Set(case.rotation_rate)
    if reached is not None:
        problem.eps.Set(reached)
    t_solve = time.perf_counter() - t_start - t_mesh

    r_surf = np.linspace(0.0, case.outer_radius, surface_points)
    omega_surf = evaluate_at(mesh, problem.omega, np.column_stack([r_surf, np.full_like(r_surf, case.depth)]))
    if reached is not None:
        centre, width, amplitude, rms = fit_shear_zone(r_surf, omega_surf)
    else:
        centre = width = amplitude = rms = float("nan")
    success = status == 35
    return SplitBottomResult(
        case=case, mesh=mesh, order=order, forms=problem, success=success, status=status,
        message=SPLIT_BOTTOM_MESSAGES[status], niter=niter, residual=float(residual),
        regularisation=float("nan") if reached is None else float(reached),
        surface={"r": r_surf, "omega": omega_surf},
        fit={"centre_radius": centre, "width": width, "centre_omega": amplitude, "fit_rms": rms},
        extra={"timings": {"mesh": t_mesh, "solve": t_solve, "total": time.perf_counter() - t_start},
               "stages": history, "maxh": maxh, "gap_maxh": case.gap / 4 if gap_maxh is None else gap_maxh})


def _check_start(start, case, mesh, order) -> None:
    """Refuse a start that is not a converged solution on the same mesh (its dofs would mean nothing here)."""
    if not isinstance(start, SplitBottomResult) or not start.success:
        raise InputError("start must be a converged SplitBottomResult (success True)")
    same = (start.order == order and start.mesh.nv == mesh.nv and start.mesh.ne == mesh.ne
            and np.allclose(start.mesh.ngmesh.Coordinates(), mesh.ngmesh.Coordinates()))
    if not same or any(getattr(start.case, n) != getattr(case, n) for n in ("disk_radius", "depth", "outer_radius",
                                                                            "gap")):
        raise InputError("start must be a solution of the same geometry (disk_radius, depth, outer_radius, gap) "
                         "on the same mesh options (maxh, gap_maxh, order)")


class _Forms:
    """The discrete problem: spaces, the residual form, the state and its fields as coefficient functions."""

    def __init__(self, case: SplitBottom, mesh, order: int):
        self.case, self.mesh, self.order = case, mesh, order
        mat = case.material
        walls = "|".join(f"^{n}$" for n in WALLS)
        self.velocity_space = ngsolve.H1(mesh, order=order, dirichlet=walls)
        self.fluidity_space = ngsolve.H1(mesh, order=order)
        self.space = self.velocity_space * self.fluidity_space
        self.eps = ngsolve.Parameter(_EPS_START)
        self.state = ngsolve.GridFunction(self.space)
        r = ngsolve.x
        self.pressure = case.pressure()
        # Omega as a parameter: the local law's continuation lowers it from a fast, nearly Newtonian flow
        self.rotation_rate = ngsolve.Parameter(case.rotation_rate)
        omega_scale = self.rotation_rate
        # the momentum equation divided by R_o**2 P(0), so that both blocks of the residual are of one size
        self.scale = 1.0 / (case.outer_radius ** 2 * case.packing_fraction * (case.depth + case.surface_layer))

        (om, g), (v, w) = self.space.TnT()
        rate = self.rate(om)
        ge = self.g_eps(g)
        mu = rate / ge
        g_loc = rh.local_fluidity(mu, self.pressure, mat) / omega_scale
        form = ngsolve.BilinearForm(self.space)
        form += self.scale * r ** 3 * self.pressure / ge * grad(om) * grad(v) * dx
        bonus = 2 * order
        k = rh.inverse_squared_cooperativity_length(mu, mat)
        form += r * (grad(g) * grad(w) + k * (g - g_loc) * w) * dx(bonus_intorder=bonus)
        if case.wall_fluidity == "local":
            # Nitsche: g = g_wall weakly, g_wall the local law at the wall's shear rate in its inverse form,
            # gamma_dot / mu(I) with mu(I) = mu_s + b I: the root of g = g_loc(gamma_dot / g), so the same
            # condition, but smooth (g_loc(gamma_dot/g) has a slope ~ 1/gamma_dot in g where the wall is at
            # rest, and with it the iteration stalled even from the zero-flux solution)
            target = rate / rh.local_friction(rh.inertial_number(rate * omega_scale, self.pressure, mat), mat)
            n = ngsolve.specialcf.normal(2)
            h = ngsolve.specialcf.mesh_size
            beta = 20.0 * order * order
            for name in WALLS:
                form += r * (-(grad(g) * n) * w - (grad(w) * n) * (g - target) + beta / h * (g - target) * w) \
                    * ds(skeleton=True, definedon=mesh.Boundaries(f"^{name}$"), bonus_intorder=bonus)
        self.form = form
        self.free = self.space.FreeDofs()

    def g_eps(self, g):
        """``(g + sqrt(g**2 + eps**2))/2``, as ``eps**2 / (2 (sqrt(g**2 + eps**2) - g))`` where ``g < 0``."""
        root = ngsolve.sqrt(g * g + self.eps * self.eps)
        return ngsolve.IfPos(g, 0.5 * (g + root), 0.5 * self.eps * self.eps / (root - g))

    @staticmethod
    def rate(om):
        """``gamma_dot / Omega = r |grad omega|`` (a floor of 1e-10 keeps its derivative finite at rest)."""
        return ngsolve.x * ngsolve.sqrt(grad(om) * grad(om) + 1e-20)

    @property
    def omega(self):
        return self.state.components[0]

    @property
    def fluidity(self):
        """``g / Omega``."""
        return self.state.components[1]

    def initial_state(self) -> None:
        """Newtonian flow of viscosity ``P``, and the local law's fluidity for its shear rate:
        ``g = gamma_dot / mu(I)``, ``mu(I) = mu_s + b I``, ``I = gamma_dot t_i(P)``."""
        case, mesh = self.case, self.mesh
        u, v = self.velocity_space.TnT()
        a = ngsolve.BilinearForm(ngsolve.x ** 3 * self.pressure * grad(u) * grad(v) * dx).Assemble()
        om = ngsolve.GridFunction(self.velocity_space)
        om.Set(case.bottom_velocity(mesh), BND)
        rhs = om.vec.CreateVector()
        rhs.data = -a.mat * om.vec
        om.vec.data += a.mat.Inverse(self.velocity_space.FreeDofs(), inverse="umfpack") * rhs
        self.omega.vec.data = om.vec
        rate = self.rate(om)
        inertial = rh.inertial_number(rate * self.rotation_rate, self.pressure, case.material)
        self.fluidity.Set(rate / rh.local_friction(inertial, case.material))

    def residual(self, vec, out) -> float:
        """The residual of ``vec`` into ``out`` (free dofs only) and its Euclidean norm."""
        self.form.Apply(vec, out)
        values = out.FV().NumPy()
        values[~np.asarray(self.free, dtype=bool)] = 0.0
        return float(np.linalg.norm(values))


def _ptc(problem: _Forms, tol: float, maxiter: int, sigma: float = 1.0):
    """Pseudo-transient continuation to ``tol`` times the initial residual: (status, steps, relative residual,
    norms)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    state = problem.state
    res, trial = state.vec.CreateVector(), state.vec.CreateVector()
    norm = problem.residual(state.vec, res)
    norm0 = norm
    norms = [norm]
    if norm == 0.0:
        return 35, 0, 0.0, norms
    free = np.flatnonzero(np.asarray(problem.free, dtype=bool))
    n = problem.space.ndof
    for it in range(1, maxiter + 1):
        problem.form.AssembleLinearization(state.vec)
        rows, cols, vals = problem.form.mat.COO()
        jac = sp.csr_matrix((np.asarray(vals), (np.asarray(rows), np.asarray(cols))), shape=(n, n))[free][:, free]
        shift = np.abs(jac.diagonal())
        rhs = np.array(res.FV().NumPy()[free])
        while True:
            try:
                step = splu((jac + sp.diags(sigma * shift)).tocsc()).solve(rhs)
            except RuntimeError:   # singular: more shift
                step = None
            if step is not None and np.all(np.isfinite(step)):
                trial.data = state.vec
                trial.FV().NumPy()[free] -= step
                trial_norm = problem.residual(trial, res)
                if math.isfinite(trial_norm) and trial_norm < 1.5 * norm:
                    break
            sigma *= 10.0
            if sigma > 1e12:
                problem.residual(state.vec, res)
                return 37, it, norm / norm0, norms
        state.vec.data = trial
        sigma *= min(trial_norm / norm, 2.0)
        norm = trial_norm
        norms.append(norm)
        log.debug("ptc %d (eps %g): residual %.3e, shift %.2e", it, problem.eps.Get(), norm, sigma)
        if norm <= tol * norm0:
            return 35, it, norm / norm0, norms
    if not math.isfinite(norm):
        return 3, maxiter, float("nan"), norms
    return 36, maxiter, norm / norm0, norms


#: vertex fields of a split-bottom result, with units (lengths d, pressure rho_s G d, time sqrt(d/G))
SPLIT_BOTTOM_FIELDS = {"angular_velocity": "Omega", "azimuthal_velocity": "sqrt(G d)", "fluidity": "sqrt(G/d)",
                       "local_fluidity": "sqrt(G/d)", "mu": "-", "pressure": "rho_s G d",
                       "shear_rate": "sqrt(G/d)", "inertial_number": "-"}


@dataclass
class SplitBottomResult(FieldResult):
    """The split-bottom flow: ``omega(r, z)`` and ``g(r, z)`` on the meridian mesh, the surface profile, the fit.

    ``scalars``: ``centre_radius``, ``width`` and ``centre_omega`` (the fit of :func:`fit_shear_zone` to
    ``omega(r, H)``), ``fit_rms``, ``fenistein_centre_radius`` (``R_s (1 - (H/R_s)**2.5)``), ``aspect`` (``H/R_s``),
    ``regularisation`` reached, ``ndof``. ``surface`` holds the profile (``r``, ``omega``);
    ``coefficient(name)`` gives a field as a coefficient function, vertex arrays are computed on first use.
    """

    case: SplitBottom
    mesh: Any
    order: int
    forms: Any
    success: bool
    status: int
    message: str
    niter: int
    residual: float
    regularisation: float
    surface: dict
    fit: dict
    extra: dict = field(default_factory=dict)

    COORDINATE = "vertex"
    FIELDS: ClassVar[dict] = {"vertex": "-", "r": "d", "z": "d", **SPLIT_BOTTOM_FIELDS}

    @property
    def problem(self):
        return self.case

    def coefficient(self, name: str):
        """A field as a coefficient function (names of :data:`SPLIT_BOTTOM_FIELDS`; ``shear_rate`` and the
        fluidity in ``sqrt(G/d)``, i.e. times ``Omega``)."""
        forms, case = self.forms, self.case
        om, g = forms.omega, forms.fluidity
        omega_scale = case.rotation_rate
        rate = forms.rate(om)
        mu = rate / forms.g_eps(g)
        table = {"angular_velocity": om, "azimuthal_velocity": omega_scale * ngsolve.x * om,
                 "fluidity": omega_scale * g, "local_fluidity": rh.local_fluidity(mu, forms.pressure, case.material),
                 "mu": mu, "pressure": forms.pressure, "shear_rate": omega_scale * rate,
                 "inertial_number": rh.inertial_number(omega_scale * rate, forms.pressure, case.material)}
        if name not in table:
            raise InputError(f"field must be one of {', '.join(map(repr, table))}, got {name!r}")
        return table[name]

    @property
    def scalars(self) -> dict:
        case = self.case
        return {**self.fit, "fenistein_centre_radius": float(fenistein_centre(case.depth, case.disk_radius)),
                "aspect": case.aspect, "regularisation": self.regularisation, "ndof": int(self.forms.space.ndof)}

    def __getattr__(self, name):
        return vertex_attribute(self, name, ("case", "mesh", "forms"), ("r", "z"), SPLIT_BOTTOM_FIELDS)

    def evaluate(self, points, field: str = "angular_velocity") -> np.ndarray:
        """A field at points ``(r, z)`` inside the section, shape ``(n, 2)``."""
        return evaluate_at(self.mesh, self.coefficient(field), points)

    def residual_norms(self) -> tuple[float, float]:
        """Euclidean norms of the discrete residual's momentum and fluidity blocks (free dofs) at the state."""
        forms = self.forms
        out = forms.state.vec.CreateVector()
        forms.residual(forms.state.vec, out)
        values = out.FV().NumPy()
        nv = forms.velocity_space.ndof
        return float(np.linalg.norm(values[:nv])), float(np.linalg.norm(values[nv:]))

    def to_vtu(self, path, subdivision: int | None = None) -> None:
        """Write the fields as a VTU file, whole or not at all (:func:`ngflow.fem.result.write_vtu`)."""
        write_vtu(path, self.mesh, {n: self.coefficient(n) for n in SPLIT_BOTTOM_FIELDS},
                  self.order - 1 if subdivision is None else subdivision)
