"""Steady 1D nonlocal fluidity solver: a fourth-order compact scheme and a Newton drive iteration.

Equation (Kamrin & Koval 2012, eq. 5) on ``a <= x <= b`` with metric ``J = 1`` (Cartesian) or ``J = x``
(polar)::

    (1/J) d/dx (J dg/dx) = k(x) (g - g_loc(x)),     k = 1/xi**2  (finite, zero at mu = mu_s)

The Liouville substitution ``g = u / sqrt(J)`` removes the first-derivative term::

    u'' = Q u - G,    Q = k - c,   G = k g_loc sqrt(J),   c = -(beta**2 + beta'),  beta = J'/(2J)

(``c = 1/(4x**2)`` in polar), which the three-point compact (Numerov-type) scheme for non-uniform meshes
solves to fourth order with one tridiagonal system. Where a cell is too coarse for the local ``xi`` the
weights are blended toward the second-order scheme, keeping the matrix an M-matrix (so ``g >= 0``).

The mesh is a smooth analytic map clustered at the walls and where ``mu`` crosses ``mu_s`` (``k`` is not
smooth there). A wall-speed drive is met by Newton's method on ``t = log(S/S_y - 1)`` for
``log V(S) = log V_wall``, started from the local law's stress (quadratures only), run first on an N/8 mesh
and finished on the full one, with ``dV/dS`` from the sensitivity equation (same factorisation, a second
right-hand side) and a bracket safeguard; ``mu - mu_s`` is formed without cancellation, so that slow drives
(``mu_wall -> mu_s``) converge as well as fast ones. The velocity follows from fourth-order quadrature of the
geometry's kinematics, summed from the fixed wall.
"""

from __future__ import annotations

import functools
import logging
import math

import numpy as np

from .. import rheology as rh
from ..errors import MESSAGES, InputError, check_real
from ..cases.base import FlowCase
from ..results import SteadyResult
from ..numerics import _kernels
from ..numerics.compact import SteadyOperator, solve_fluidity
from ..numerics.mesh import clustered_mesh
from ..numerics.quadrature import cumulative_integral

__all__ = ["solve_steady", "solve_fluidity", "SteadyOperator", "DEFAULT_POINTS"]

log = logging.getLogger(__name__)

DEFAULT_POINTS = 2000


_COARSE_MIN = 200
_COARSE_RATIO = 8
#: The coarse level need only be as good as its own discretisation error (a few 1e-6 at N/8 >= 250):
#: one fine Newton step then squares that residual.
_COARSE_RTOL = 1e-6


@functools.lru_cache(maxsize=64)
def _cached_operator(a, b, n, spacing, polar, dirichlet, interior=()) -> SteadyOperator:
    """Mesh and operator for a case's interval; cached because sweeps and fits reuse them."""
    if polar and a <= 0.0:
        raise InputError("a polar interval must lie at r > 0 (the axis is not supported by the 1D solver)")
    x = clustered_mesh(a, b, n, spacing[0], spacing[1], interior=interior, interior_spacing=_YIELD_SPACING)
    return SteadyOperator(x, polar, dirichlet)


#: Clustering length (grain diameters) of the mesh where mu crosses mu_s: there 1/xi^2 ~ |mu - mu_s|^(2 alpha)
#: is not smooth, and refining it lifts the accuracy of the scalars from ~1e-7 to ~1e-10 at N = 2000.
_YIELD_SPACING = 0.05


_PROBE, _REFINE = np.linspace(0.0, 1.0, 257), np.linspace(0.0, 1.0, 129)


def _yield_points(case: FlowCase, s: float, a: float, b: float, limit: int = 8) -> tuple:
    """Interior points where ``s * friction_shape(x) = mu_s``, rounded (for the mesh cache) to 1/64 of the
    clustering length: brackets from a 257-point probe, one 129-point refinement, then interpolation."""
    mu_s = case.material.mu_s
    probe = a + (b - a) * _PROBE
    fp = s * np.asarray(case.friction_shape(probe), dtype=float) - mu_s
    idx = np.nonzero(fp[:-1] * fp[1:] < 0.0)[0][:limit]
    if idx.size == 0:
        return ()
    xs = probe[idx, None] + (probe[1] - probe[0]) * _REFINE[None, :]
    fs = s * np.asarray(case.friction_shape(xs), dtype=float) - mu_s
    j = np.argmax(fs[:, :-1] * fs[:, 1:] <= 0.0, axis=1)
    rows = np.arange(idx.size)
    lo, hi, flo, fhi = xs[rows, j], xs[rows, j + 1], fs[rows, j], fs[rows, j + 1]
    root = lo - flo * (hi - lo) / np.where(fhi != flo, fhi - flo, 1.0)
    grid = _YIELD_SPACING / 64
    return tuple(float(round(r / grid) * grid) for r in root)


class _Evaluator:
    """Solves the linear fluidity problem at a given drive stress S, with dV/dS on request."""

    def __init__(self, case: FlowCase, op: SteadyOperator):
        self.case = case
        self.material = case.material.dimensionless()
        self.bcs = case.boundary_conditions()
        self.op = op
        x = op.x
        self.shape = np.asarray(case.friction_shape(x), dtype=float)
        self.pressure = np.asarray(case.pressure(x), dtype=float)
        if not math.isfinite(float(self.shape.sum()) + float(self.pressure.sum())):
            raise InputError("the case's stress field is not finite on its interval")
        if not self.pressure.min() > 0.0:
            raise InputError("the case's pressure must be positive on its whole interval")
        kin = case.kinematics
        if kin.fixed_end == case.drive_end:
            raise InputError("the driving end and the fixed end of the kinematics must differ")
        i_drive = 0 if case.drive_end == "a" else -1
        # V = factor(x_drive) * int weight * gamma_dot over the whole interval
        self.speed_weights = abs(float(kin.factor(x[[i_drive]])[0])) * self.op.quad * kin.weight(x)
        self.cu = self.speed_weights * self.op.phi * self.shape   # V = S * cu @ u
        self.local_weights = self.speed_weights * self.shape      # V_loc = S * local_weights @ g_loc
        # mu / mu(S_y) = shape / shape_max; its distance from 1, kept apart to avoid cancellation near yield
        m_max = case.material.mu_s / case.yield_stress()
        self.shape_rel = self.shape / m_max
        self.shape_dev = (self.shape - m_max) / m_max
        self.blended = 0

    def stress(self, s: float, eps: float | None = None):
        """Friction and its excess over yield at drive stress ``s``; with ``eps = s/S_y - 1`` given, the
        excess is formed without cancellation, so that wall speeds down to 1e-8 and below stay exact."""
        mu = s * self.shape
        if eps is None:
            return mu, mu - self.material.mu_s
        return mu, self.material.mu_s * (self.shape_dev + eps * self.shape_rel)

    def fields(self, s: float, eps: float | None = None):
        mu, excess = self.stress(s, eps)
        k, dk, gl, dgl = rh.nonlocal_coefficients(mu, self.pressure, self.material, excess)
        return mu, k, dk, gl, dgl

    def local_speed(self, s: float, eps: float):
        """Drive speed of the local law (g = g_loc) and its S-derivative: quadrature only, no solve."""
        mu, excess = self.stress(s, eps)
        gl, dgl, _ = rh.local_fluidity_derivatives(mu, self.pressure, self.material, excess)
        base = float(self.local_weights @ gl)
        return s * base, base + s * float(self.local_weights @ (dgl * self.shape))

    def _bc_values(self, gl, dgl):
        u, du = [0.0, 0.0], [0.0, 0.0]
        for j, (bc, i) in enumerate(zip(self.bcs, (0, -1))):
            if bc.kind == "local":
                u[j] = self.op.sqrtJ[i] * gl[i]
                du[j] = self.op.sqrtJ[i] * dgl[i] * self.shape[i]
            elif bc.kind == "value":
                u[j] = self.op.sqrtJ[i] * bc.value
        return u, du

    def solve(self, s: float, derivative: bool, eps: float | None = None):
        """``(u, V, dV/dS or None)`` at drive stress ``s``, or None if the solve is not finite."""
        op = self.op
        mu, k, dk, gl, dgl = self.fields(s, eps)
        wl, wd, wu, self.blended = op.weights(k)
        self.last_local = (s, gl)
        bc = op.bc_template.copy()
        (bc[_kernels.BC_VALUE_A], bc[_kernels.BC_VALUE_B]), (bc[_kernels.BC_DVALUE_A], bc[_kernels.BC_DVALUE_B]) = \
            self._bc_values(gl, dgl)
        u, speed, dspeed = _kernels.iterate(k, dk, gl, dgl, self.shape, op.sqrtJ, op.liouville, wl, wd, wu,
                                            op.dl0, op.d0, op.du0, bc, self.cu, s, derivative)
        if not (math.isfinite(speed) and math.isfinite(float(u.sum()))):
            return None
        return u, speed, (dspeed if derivative else None)


def solve_steady(case: FlowCase, points: int = DEFAULT_POINTS, *, rtol: float = 1e-10, maxiter: int = 60,
                 wall_spacing: float = 0.05, initial_stress: float | None = None, mesh: np.ndarray | None = None
                 ) -> SteadyResult:
    """Solve a steady 1D flow case of the nonlocal fluidity model.

    Parameters
    ----------
    case : FlowCase
        Geometry, material, boundary conditions and drive (e.g. :class:`~ngflow.AnnularShear`).
    points : int
        Number of mesh nodes on the solved interval (>= 5); ignored if ``mesh`` is given.
    rtol : float
        Relative tolerance on the drive speed, in (0, 1e-2].
    maxiter : int
        Iteration limit of the drive stress iteration (>= 1).
    wall_spacing : float
        Clustering length of the mesh at the walls, in grain diameters (> 0).
    initial_stress : float, optional
        Starting guess for the drive stress ``S`` (e.g. from a neighbouring case in a sweep).
    mesh : ndarray, optional
        Nodes to use instead of the clustered mesh (increasing, spanning the case's interval).

    Returns
    -------
    SteadyResult
        Coordinate, fields, scalars and convergence information. ``success`` is False, with a message
        from :data:`ngflow.errors.MESSAGES`, when the drive iteration does not converge.
    """
    if not isinstance(case, FlowCase):
        raise InputError(f"case must be a FlowCase (e.g. ngflow.AnnularShear), got {type(case).__name__}")
    rtol = check_real("rtol", rtol, low=0.0, high=1e-2, high_open=False)
    if not isinstance(maxiter, int) or maxiter < 1:
        raise InputError(f"maxiter must be an integer >= 1, got {maxiter!r}")
    a, b = case.interval()
    bcs = case.boundary_conditions()
    polar = case.metric == "polar"
    dirichlet = tuple(bc.is_dirichlet for bc in bcs)
    coarse = None
    drive = case.drive()
    if mesh is None:
        wall_spacing = check_real("wall_spacing", wall_spacing, low=0.0)
        spacing = tuple(wall_spacing if bc.kind != "symmetry" else None for bc in bcs)

        def fine_for(s_guess):
            interior = () if s_guess is None else _yield_points(case, s_guess, a, b)
            return _Evaluator(case, _cached_operator(a, b, points, spacing, polar, dirichlet, interior))

        if drive.kind == "speed" and points >= _COARSE_RATIO * _COARSE_MIN:
            coarse = _Evaluator(case, _cached_operator(a, b, points // _COARSE_RATIO, spacing, polar, dirichlet))
    else:
        x = np.asarray(mesh, dtype=float)
        if x.ndim != 1 or x.size < 5 or not np.all(np.diff(x) > 0):
            raise InputError("mesh must be a strictly increasing 1D array of at least 5 nodes")
        if abs(x[0] - a) > 1e-12 * max(1.0, abs(a)) or abs(x[-1] - b) > 1e-12 * max(1.0, abs(b)):
            raise InputError(f"mesh must span the case's interval [{a:g}, {b:g}]")
        x = x.copy()
        x[0], x[-1] = a, b
        fixed = _Evaluator(case, SteadyOperator(x, polar, dirichlet))
        fine_for = lambda s_guess: fixed
    if drive.kind == "speed":
        s, out, niter, status, residual, eps, ev = _match_speed(fine_for, case, drive.value, rtol, maxiter,
                                                                initial_stress, coarse)
    else:
        ev = fine_for(drive.value)
        s, eps = drive.value, None
        out = ev.solve(s, derivative=False)
        niter, residual = 1, 0.0
        status = 1 if out is not None else 3
        if out is not None and out[1] <= 0.0:
            status = 5
    x = ev.op.x
    if out is None:
        return SteadyResult.failed(case, x, status, MESSAGES[status], niter)
    u = out[0]
    return _build_result(case, ev, x, s, eps, u, status, niter, residual)


def _match_speed(fine_for, case: FlowCase, target: float, rtol: float, maxiter: int,
                 initial_stress: float | None, coarse: "_Evaluator | None"):
    """Find S with V(S) = target; returns ``(S, solution, iterations, status, residual, eps, evaluator)``.

    With a coarse evaluator, Newton runs there first; its stress places the fine mesh's yield-point
    clustering (``fine_for(S)``), and one or two fine Newton steps finish, since the coarse residual is
    already at the coarse mesh's O(h**4) error.
    """
    s_y = case.yield_stress()
    log_target = math.log(target)
    if initial_stress is not None:
        s0 = check_real("initial_stress", initial_stress, low=s_y)
        t0 = math.log(s0 / s_y - 1.0)
    else:
        t0 = _local_law_guess(coarse if coarse is not None else fine_for(None), s_y, log_target)
    used = 0
    if coarse is not None:
        t_c, _, it_c, status_c, _, _ = _newton(coarse, s_y, log_target, t0, _COARSE_RTOL, maxiter)
        used += it_c
        if status_c == 0:
            t0 = t_c
        ev = fine_for(s_y * (1.0 + math.exp(t0)))
    else:
        ev = fine_for(None)   # the mesh must not depend on a warm start (fits difference results)
    t, out, it, status, residual, _ = _newton(ev, s_y, log_target, t0, rtol, max(1, maxiter - used))
    return s_y * (1.0 + math.exp(t)), out, used + it, status, residual, math.exp(t), ev


def _local_law_guess(ev: _Evaluator, s_y: float, log_target: float) -> float:
    """Starting t = log(S/S_y - 1) from the local law (g = g_loc), which costs quadratures, not solves.

    Newton on log V_loc to 1e-2 (the nonlocal speed differs from the local one by the creep anyway), a few
    steps; it saves about one nonlocal solve per drive on average.
    """
    t = math.log(0.3)
    for _ in range(12):
        eps = math.exp(t)
        s = s_y * (1.0 + eps)
        speed, dspeed = ev.local_speed(s, eps)
        if not speed > 0.0:
            t += 2.0
            continue
        f = math.log(speed) - log_target
        slope = dspeed * s_y * eps / speed
        if abs(f) < 1e-2 or not slope > 0.0:
            break
        t -= max(-8.0, min(8.0, f / slope))
    return t


def _newton(ev: _Evaluator, s_y: float, log_target: float, t: float, rtol: float, maxiter: int):
    """Newton on t = log(S/S_y - 1) for log V = log target, kept inside a bracket once one is known.

    Returns ``(t, solution, iterations, status, residual, dlogV/dt)``.
    """
    lo, hi = -math.inf, math.inf
    best = None
    slope = math.nan
    want_slope = True
    for it in range(1, maxiter + 1):
        eps = math.exp(t)
        s = s_y * (1.0 + eps)
        out = ev.solve(s, derivative=want_slope, eps=eps)
        if out is None:
            return t, None, it, 3, math.inf, math.nan
        u, speed, dspeed = out
        if not (speed > 0.0 and math.isfinite(speed)):
            # numerically below yield: move up
            lo = max(lo, t)
            t = t + 2.0 if hi == math.inf else 0.5 * (t + hi)
            want_slope = True
            continue
        f = math.log(speed) - log_target
        if dspeed is not None:
            slope = dspeed * s_y * eps / speed
        residual = abs(speed / math.exp(log_target) - 1.0)
        best = (t, out, residual, slope)
        if residual <= rtol:
            return t, out, it, 0, residual, slope
        if f < 0.0:
            lo = max(lo, t)
        else:
            hi = min(hi, t)
        step = -f / slope if slope > 0.0 and math.isfinite(slope) else (2.0 if f < 0 else -2.0)
        # close to the root the Newton step lands within rtol (observed r_next <= 0.2 r**2 on the paper's
        # cases): the next solve needs no slope; if it misses, a chord step with this slope follows
        want_slope = not (dspeed is not None and 0.5 * f * f < rtol)
        t_new = t + max(-8.0, min(8.0, step))
        if not (lo < t_new < hi):
            t_new = 0.5 * (lo + hi) if math.isfinite(lo) and math.isfinite(hi) else t + (8.0 if f < 0 else -8.0)
            want_slope = True
        if abs(t_new - t) < 1e-15 * max(1.0, abs(t)):
            return best[0], best[1], it, 4, best[2], best[3]
        t = t_new
    if best is None:
        return t, None, maxiter, 2, math.inf, math.nan
    return best[0], best[1], maxiter, 2, best[2], best[3]


def _build_result(case, ev: _Evaluator, x, s, eps, u, status, niter, residual) -> SteadyResult:
    op = ev.op
    mu, excess = ev.stress(s, eps)
    p = ev.pressure
    mat = ev.material
    g = op.phi * u
    last_s, gl = getattr(ev, "last_local", (None, None))
    if last_s != s:
        gl = rh.local_fluidity_derivatives(mu, p, mat, excess)[0]
    gdot = mu * g
    inertial = rh.inertial_number(gdot, p, mat)
    kin = case.kinematics
    integrand = kin.weight(x) * gdot
    # integrate from the fixed wall, so that slow creep keeps its relative precision
    v = kin.factor(x) * cumulative_integral(x, integrand, op.deriv, from_end=kin.fixed_end == "b", positive=True)
    i_wall = 0 if case.wall_end == "a" else -1
    i_drive = 0 if case.drive_end == "a" else -1
    mu_wall = float(mu[i_wall])
    wall_stress = float(mu[i_wall] * p[i_wall])
    center = float(v[i_drive]) if case.mirrored else None
    coord = np.asarray(case.output_coordinate(x), dtype=float)
    fields = dict(mu=mu, pressure=p, fluidity=g, local_fluidity=gl, shear_rate=gdot,
                  inertial_number=inertial, velocity=v)
    if case.mirrored:
        centre = coord[0]
        coord = np.concatenate([2 * centre - coord[:0:-1], coord])
        fields = {k: np.concatenate([f[:0:-1], f]) for k, f in fields.items()}
    msg = MESSAGES[status]
    if ev.blended:
        msg += f" ({ev.blended} rows blended to second order where the mesh under-resolves xi)"
    if status in (0, 1):
        log.debug("%s solved: S=%.12g, niter=%d", case.name, s, niter)
    return SteadyResult(
        case=case, x=coord, success=status in (0, 1), status=status, message=msg, niter=niter,
        residual=residual,
        scalars={"mu_wall": mu_wall, "wall_shear_stress": wall_stress, "center_velocity": center},
        **fields,
    )
