"""Steady 1D nonlocal fluidity solver: a fourth-order compact scheme and a Newton drive iteration.

Equation (Kamrin & Koval 2012, eq. 5) on ``a <= x <= b`` with metric ``J = 1`` (Cartesian) or ``J = x``
(polar)::

    (1/J) d/dx (J dg/dx) = k(x) (g - g_loc(x)),     k = 1/xi**2  (finite, zero at mu = mu_s)

The Liouville substitution ``g = u / sqrt(J)`` removes the first-derivative term::

    u'' = Q u - G,    Q = k - c,   G = k g_loc sqrt(J),   c = -(beta**2 + beta'),  beta = J'/(2J)

(``c = 1/(4x**2)`` in polar), which the three-point compact (Numerov-type) scheme for non-uniform meshes
solves to fourth order with one tridiagonal system. Where a cell is too coarse for the local ``xi`` the
weights are blended toward the second-order scheme, keeping the matrix an M-matrix (so ``g >= 0``).

The mesh is a smooth analytic map clustered at the walls; where ``mu`` crosses ``mu_s`` (``k`` behaves like
``|mu - mu_s|**(2 alpha)`` there) a node sits on the point and the mesh is graded toward it, which keeps the
scheme fourth order in N (error of S - S_y ~1e-11 at N = 2000 on the paper's cases). A wall-speed drive is
met by Newton's method on ``t = log(S/S_y - 1)`` for ``log V(S) = log V_wall``, started from the local law's
stress (quadratures only), run first on a max(200, N/8) mesh (which places the yield-point node, at every N)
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

from ..defaults import MAXITER, POINTS, RTOL, WALL_SPACING, YIELD_SPACING
from ..errors import MESSAGES, InputError, check_int, check_real
from ..cases.base import FlowCase
from ..results import SteadyResult
from ..numerics import _kernels
from ..numerics.compact import M_MATRIX_LIMIT, SteadyOperator, solve_fluidity
from ..numerics.mesh import clustered_mesh

__all__ = ["solve_steady", "solve_fluidity", "SteadyOperator", "DEFAULT_POINTS", "MAX_POINTS",
           "WALL_SPACING_RANGE"]

log = logging.getLogger(__name__)
_empty = np.empty

DEFAULT_POINTS = POINTS

#: Most mesh nodes a solve accepts. The discretisation error of the scalars is below 1e-12 by N ~ 16000;
#: beyond that rounding grows with N (faster than N**2 in the chute's plug, where the rows of the
#: tridiagonal system nearly sum to zero: 5e-9 at N = 256000, 2.5e-6 at 2e6), so more nodes only hurt.
MAX_POINTS = 100_000
#: Clustering lengths at the walls accepted by the solver, in grain diameters.
WALL_SPACING_RANGE = (1e-4, 10.0)

_COARSE_MIN = 200
_COARSE_RATIO = 8
#: The coarse level need only be as good as its own discretisation error (a few 1e-6 at N/8 >= 250):
#: one fine Newton step then squares that residual.
_COARSE_RTOL = 1e-6
#: Statuses of a result that is an answer (``success = True``).
_ANSWERS = (0, 1, 6)
#: Largest relative residual of a discrete equation (row of the tridiagonal system) the self-check
#: accepts, against the row's own rounding scale (sum of the magnitudes of its terms); a correct solve
#: leaves ~1e-15, a broken one O(1).
_ROW_RESIDUAL_LIMIT = 1e-8
#: Absolute floor of the row scale in that test: values near 1e-300 carry absolute rounding (subnormals).
_SUBNORMAL_FLOOR = 1e-280
#: Largest mismatch between the profile's drive-end speed (cumulative quadrature) and the speed the
#: drive iteration matched (quadrature weights): they are the same integral unless a cell fell back to
#: the trapezoid rule where the mesh under-resolves the shear rate.
_PROFILE_SPEED_LIMIT = 1e-8


@functools.lru_cache(maxsize=64)
def _cached_operator(a, b, n, spacing, polar, dirichlet, interior=()) -> SteadyOperator:
    """Mesh and operator for a case's interval; cached because sweeps and fits reuse them."""
    if polar and a <= 0.0:
        raise InputError("a polar interval must lie at r > 0 (the axis is not supported by the 1D solver)")
    x = clustered_mesh(a, b, n, spacing[0], spacing[1], uniform_fraction=_uniform_fraction(b - a),
                       interior=interior, interior_spacing=_YIELD_SPACING,
                       interior_nodes=True)
    return SteadyOperator(x, polar, dirichlet)


#: Intervals longer than this (grain diameters) give less of the mesh to its uniform part.
_UNIFORM_LENGTH = 1000.0


def _uniform_fraction(length: float) -> float:
    """Share of the mesh map given to uniform spacing: half up to 1000 d; beyond, shrinking like
    ``sqrt(1000 d / L)``, since on long intervals the flow lives within the wall and yield-point clusters
    (a 1e5 d planar cell with gravity had 3.7e-8 in S at N = 2000 with half of its nodes spread uniformly)."""
    return 0.5 * min(1.0, math.sqrt(_UNIFORM_LENGTH / length))


#: Clustering length (grain diameters) of the mesh where mu crosses mu_s: there 1/xi^2 ~ |mu - mu_s|^(2 alpha)
#: is not smooth. Clustering there lifted the scalars from ~1e-7 to ~1e-10 at N = 2000; a node on the point
#: with the mesh graded toward it (``interior_nodes``) gives fourth order in N and ~1e-11 (issue 8).
_YIELD_SPACING = YIELD_SPACING


_PROBE, _REFINE = np.linspace(0.0, 1.0, 257), np.linspace(0.0, 1.0, 129)


def _yield_points(case: FlowCase, s: float, a: float, b: float, limit: int = 8) -> tuple:
    """Interior points where ``s * friction_shape(x) = mu_s`` (the fine mesh puts a node on each): the
    case's closed form, else brackets from a 257-point probe, one 129-point refinement, then a few
    vectorised Illinois (regula falsi) steps, exact to rounding even on 1e5 d intervals (linear
    interpolation in the 129-point bracket was off by ~0.05 d there). Not rounded: the node must sit on the
    point (the mesh cache still serves a repeated case, whose coarse pass gives the same stress).

    A probe value exactly at yield counts as a root (a strict sign test missed the chute's yield point when
    it fell on a probe node, leaving it unclustered).
    """
    exact = case.yield_positions(s)
    if exact is not None:
        inside = [float(r) for r in exact if a < r < b]
        inside.sort()
        return tuple(inside[:limit])
    mu_s = case.material.mu_s

    def excess(x):
        return s * np.asarray(case.friction_shape(x), dtype=float) - mu_s

    probe = a + (b - a) * _PROBE
    above = excess(probe) > 0.0
    idx = np.nonzero(above[:-1] != above[1:])[0][:limit]
    if idx.size == 0:
        return ()
    xs = probe[idx, None] + (probe[1] - probe[0]) * _REFINE[None, :]
    above = excess(xs) > 0.0
    j = np.argmax(above[:, :-1] != above[:, 1:], axis=1)
    rows = np.arange(idx.size)
    lo, hi = xs[rows, j], xs[rows, j + 1]
    flo, fhi = excess(lo), excess(hi)
    previous = np.zeros(idx.size, dtype=np.int8)     # +1: hi was replaced last time, -1: lo was
    for _ in range(8):
        denom = np.where(fhi != flo, fhi - flo, 1.0)
        mid = np.clip(lo - flo * (hi - lo) / denom, lo, hi)
        fm = excess(mid)
        left = (fm > 0.0) == (fhi > 0.0)      # the root lies in [lo, mid]: mid replaces hi
        side = np.where(left, 1, -1).astype(np.int8)
        again = side == previous              # Illinois: halve the end kept twice, for superlinear steps
        hi, fhi = np.where(left, mid, hi), np.where(left, fm, fhi)
        lo, flo = np.where(left, lo, mid), np.where(left, flo, fm)
        flo = np.where(left & again, 0.5 * flo, flo)
        fhi = np.where(~left & again, 0.5 * fhi, fhi)
        previous = side
    root = np.where(np.abs(flo) < np.abs(fhi), lo, hi)
    return tuple(float(r) for r in root)


#: The fields of :meth:`_Evaluator._level`, in its order, which must be the C's DRIVE_* order.
_LEVEL = ("LAW_INDEX", "LAW_PARAMS", "EXPONENT", "BASE", "MU_S", "SHAPE", "PRESSURE", "ARRAYS", "OPERATOR",
          "GUARD", "LIMIT", "ENDS", "LOCAL_INDEX")
#: The rows of an evaluator's block of S-independent arrays (``_kernels.level_arrays``), in the C's order.
_ARRAYS = ("SPEED_WEIGHTS", "CU", "LOCAL_WEIGHTS", "SHAPE_REL", "SHAPE_DEV")
#: The rows of a result's block of fields (``_kernels.steady_fields``), in the C's order.
_FIELDS = ("MU", "FLUIDITY", "LOCAL_FLUIDITY", "SHEAR_RATE", "INERTIAL", "VELOCITY")
if ([_kernels.DRIVE["DRIVE_" + name] for name in _LEVEL] != list(range(_kernels.DRIVE["DRIVE_SIZE"]))
        or [getattr(_kernels, "LEVEL_" + name) for name in _ARRAYS] != list(range(_kernels.LEVEL_ROWS))
        or [getattr(_kernels, "FIELD_" + name) for name in _FIELDS] != list(range(_kernels.FIELD_ROWS))):
    raise ImportError("ngflow.solvers.steady and the compiled kernels disagree on the drive iterate's layout: "
                      "reinstall the package (pip install -e .)")
_END_KINDS = {"local": _kernels.DRIVE["END_LOCAL"], "value": _kernels.DRIVE["END_VALUE"]}
_END_OTHER = _kernels.DRIVE["END_OTHER"]


@functools.lru_cache(maxsize=64)
def _compiled_laws(material) -> tuple:
    """The compiled nonlocal law, local law and inertial number of a (hashable, frozen) material: one
    look-up a solve."""
    return tuple(_kernels.compiled_law(kernel, material) for kernel in ("nonlocal", "local", "inertial"))


class _Problem:
    """What a solve's levels share: the case's material (dimensionless) and its compiled laws, the wall
    conditions and their drive-iterate codes, the kinematics, the drive and the friction at yield (read once
    per solve, not once per mesh level)."""

    __slots__ = ("material", "law", "local_law", "inertial", "bcs", "ends", "kin", "drive", "m_max")

    def __init__(self, case: FlowCase):
        self.material = material = case.material.dimensionless()
        # the law's loops compiled from ngflow.rheology.laws (bit for bit the NumPy evaluation, ~2x faster)
        self.law, self.local_law, self.inertial = _compiled_laws(material)
        self.bcs = bcs = case.boundary_conditions()
        ends = []
        for bc in bcs:
            ends += [_END_KINDS.get(bc.kind, _END_OTHER), bc.value if bc.kind == "value" else 0.0]
        self.ends = np.array(ends, dtype=float)
        self.kin = kin = case.kinematics
        if kin.fixed_end == case.drive_end:
            raise InputError("the driving end and the fixed end of the kinematics must differ")
        self.drive = drive = case.drive()
        # mu / mu(S_y) = shape / shape_max (only a wall-speed drive uses it; a prescribed field of zero
        # friction has no yield stress at all); None: the shape's own maximum, on each level's nodes
        self.m_max = None if drive.kind != "speed" else case.material.mu_s / case.yield_stress()


class _Evaluator:
    """Solves the linear fluidity problem at a given drive stress S, with dV/dS on request."""

    def __init__(self, case: FlowCase, op: SteadyOperator, problem: _Problem | None = None):
        pb = _Problem(case) if problem is None else problem
        self.case = case
        self.material = pb.material
        self.law, self.local_law, self.inertial = pb.law, pb.local_law, pb.inertial
        self.bcs, self.drive = pb.bcs, pb.drive
        self.op = op
        x = op.x
        self.shape = np.asarray(case.friction_shape(x), dtype=float)
        self.pressure = np.asarray(case.pressure(x), dtype=float)
        self.kin = kin = pb.kin
        # the kinematics on the nodes, for the speed weights and the result's velocity
        self.weight, self.factor = kin.weight(x), kin.factor(x)
        # mu / mu(S_y) = shape / shape_max; its distance from 1, kept apart to avoid cancellation near yield
        m_max = float(np.max(self.shape)) if pb.m_max is None else pb.m_max
        # V = factor(x_drive) * int weight * gamma_dot over the whole interval (the speed weights), V = S cu @ u,
        # V_loc = S local_weights @ g_loc, the shape ratios: one compiled pass that also checks the stress
        # field on the solver's own nodes (a field can dip below zero between a case's probes)
        self.arrays = _empty((_kernels.LEVEL_ROWS, x.size))
        problem = _kernels.level_arrays(self.shape, self.pressure, self.weight,
                                        kin.speed_scale(self.factor, case.drive_end), op.data, m_max, self.arrays)
        if problem == 1:
            raise InputError("the case's stress field is not finite on its interval")
        if problem == 2:
            raise InputError("the case's pressure must be positive on its whole interval")
        if problem == 3:
            i = int(np.argmin(self.shape))
            raise InputError(f"mu must be >= 0 on the whole interval; it is {self.shape[i]:.3g} (per unit drive "
                             f"stress) at x = {x[i]:.6g}")
        self.blended = 0
        self.level = self._level(pb.ends)

    # the rows of the S-independent block (see _ARRAYS)
    speed_weights = property(lambda self: self.arrays[0], doc="``w`` with the drive-end speed ``V = w @ gamma_dot``")
    cu = property(lambda self: self.arrays[1], doc="``V = S cu @ u``")
    local_weights = property(lambda self: self.arrays[2], doc="``V_loc = S local_weights @ g_loc``")
    shape_rel = property(lambda self: self.arrays[3], doc="``mu / mu(S_y)``")
    shape_dev = property(lambda self: self.arrays[4], doc="``mu / mu(S_y) - 1``, without cancellation")

    def stress(self, s: float, eps: float | None = None):
        """Friction and its excess over yield at drive stress ``s``; with ``eps = s/S_y - 1`` given, the
        excess is formed without cancellation, so that wall speeds down to 1e-8 and below stay exact
        (compiled, ``_kernels.drive_stress``; the drive iterate uses the same C)."""
        return _kernels.drive_stress(s, eps, self.material.mu_s, self.shape, self.shape_dev, self.shape_rel)

    def fields(self, s: float, eps: float | None = None):
        mu, excess = self.stress(s, eps)
        k, dk, gl, dgl = self.law(mu, self.pressure, excess)   # rheology.nonlocal_coefficients
        return mu, k, dk, gl, dgl

    def _bc_values(self, gl, dgl):
        """The Dirichlet ends' ``u = sqrt(J) g`` and ``du/dS`` (floats; 0 at an end that is not Dirichlet) from
        the case's conditions: the self-check's own derivation of what the compiled drive iterate imposed there
        (sqrt(J) at the ends kept with the operator, so that no row view is made for it)."""
        u, du = [0.0, 0.0], [0.0, 0.0]
        for j, i in ((0, 0), (1, -1)):
            bc = self.bcs[j]
            sqrt_j = self.op.sqrt_j_ends[j]
            if bc.kind == "local":
                u[j] = sqrt_j * float(gl[i])
                du[j] = sqrt_j * float(dgl[i]) * float(self.shape[i])
            elif bc.kind == "value":
                u[j] = sqrt_j * bc.value
        return u, du

    def _level(self, ends) -> tuple:
        """The static data of the compiled drive iterate, in the ``_ckernels`` DRIVE_* layout (the order of
        :data:`_LEVEL`, checked against the C at import), built once: the operator's data and the block of
        S-independent arrays go whole."""
        op = self.op
        return (self.law.index, self.law.params, self.law.exponents[0], np.empty(op.x.size), self.material.mu_s,
                self.shape, self.pressure, self.arrays, op.data, op.guard, M_MATRIX_LIMIT, ends,
                self.local_law.index)

    def solve(self, s: float, derivative: bool, eps: float | None = None):
        """``(u, V, dV/dS or None)`` at drive stress ``s``, or None if the solve is not finite.

        One compiled call (``_ckernels.drive_iterate``): the friction, the law (its generated loops), the
        M-matrix blend of the weights, the Dirichlet ends' values, the rows and their solve, and the
        sensitivity solve when ``derivative``."""
        n = self.op.x.size
        fields, weights, u = _empty((6, n)), _empty((3, n - 2)), _empty(n)
        speed, dspeed, self.blended, finite = _kernels.drive_iterate(self.level, s, eps, derivative, fields,
                                                                      weights, u)
        if not finite:
            return None
        self.accept(s, eps, fields, weights, self.blended)
        return u, speed, (dspeed if derivative else None)

    def accept(self, s, eps, fields, weights, blended):
        """Keep an iterate's fields (k, dk, g_loc, dg_loc/dmu, mu, mu - mu_s) and weights (its blended rows, or
        None: the operator's own) for its result and self-check, which would otherwise compute them again."""
        self.blended = blended
        self.last_rows = (s, eps, fields, weights if blended else None)


def solve_steady(case: FlowCase, points: int = POINTS, *, rtol: float = RTOL, maxiter: int = MAXITER,
                 wall_spacing: float = WALL_SPACING, initial_stress: float | None = None,
                 mesh: np.ndarray | None = None) -> SteadyResult:
    """Solve a steady 1D flow case of the nonlocal fluidity model.

    Parameters
    ----------
    case : FlowCase
        Geometry, material, boundary conditions and drive (e.g. :class:`~ngflow.AnnularShear`).
    points : int
        Number of mesh nodes on the solved interval, in [5, :data:`MAX_POINTS`]; ignored if ``mesh`` is given.
    rtol : float
        Relative tolerance on the drive speed, in (0, 1e-2].
    maxiter : int
        Iteration limit of the drive stress iteration (>= 1).
    wall_spacing : float
        Clustering length of the mesh at the walls, in grain diameters, in :data:`WALL_SPACING_RANGE`.
    initial_stress : float, optional
        Starting guess for the drive stress ``S`` (e.g. from a neighbouring case in a sweep); it never
        changes the mesh, so results are the same with or without it.
    mesh : ndarray, optional
        Nodes to use instead of the clustered mesh (increasing, spanning the case's interval).

    Returns
    -------
    SteadyResult
        Coordinate, fields, scalars and convergence information. A case whose friction is at or below
        ``mu_s`` everywhere (and whose walls impose no fluidity) is static: the exact solution ``g = 0``,
        ``v = 0`` is returned with ``success = True`` and status 6. ``success`` is False, with a message
        from :data:`ngflow.errors.MESSAGES`, when the drive iteration does not converge or the solution
        fails the post-solve self-check (status 7: sorted finite nodes, finite fields, ``g >= 0``, the
        discrete equations satisfied, the speed monotone between its wall values and matching the drive).
    """
    if not isinstance(case, FlowCase):
        raise InputError(f"case must be a FlowCase (e.g. ngflow.AnnularShear), got {type(case).__name__}")
    if getattr(case.material, "model", "kk2012") != "kk2012":
        raise InputError(f"material.model must be 'kk2012' for the steady solver (its law is linear in g); got "
                         f"{case.material.model!r}: use ngflow.solve(case), which picks method='dynamic-1d'")
    rtol = check_real("rtol", rtol, low=0.0, high=1e-2, high_open=False)
    maxiter = check_int("maxiter", maxiter, low=1)
    a, b = case.interval()
    problem = _Problem(case)
    bcs, drive = problem.bcs, problem.drive
    polar = case.metric == "polar"
    bc_a, bc_b = bcs
    dirichlet = (bc_a.is_dirichlet, bc_b.is_dirichlet)
    coarse = None
    if mesh is None:
        points = check_int("points", points, low=5, high=MAX_POINTS)
        wall_spacing = check_real("wall_spacing", wall_spacing, low=WALL_SPACING_RANGE[0],
                                  high=WALL_SPACING_RANGE[1], low_open=False, high_open=False)
        spacing = (wall_spacing if bc_a.kind != "symmetry" else None,
                   wall_spacing if bc_b.kind != "symmetry" else None)

        def fine_for(s_guess):
            interior = () if s_guess is None else _yield_points(case, s_guess, a, b)
            return _Evaluator(case, _cached_operator(a, b, points, spacing, polar, dirichlet, interior), problem)

        if drive.kind == "speed":
            # a coarse pass at every N places the fine mesh's yield-point clustering (issue 8: with it only
            # for N >= 1600 the error jumped by 1000x between N = 1599 and 1600); no clustering of its own
            n_coarse = min(points, max(_COARSE_MIN, points // _COARSE_RATIO))
            coarse = _Evaluator(case, _cached_operator(a, b, n_coarse, spacing, polar, dirichlet), problem)
    else:
        x = np.asarray(mesh, dtype=float)
        if x.ndim != 1 or x.size < 5 or not np.all(np.diff(x) > 0) or not np.all(np.isfinite(x)):
            raise InputError("mesh must be a strictly increasing finite 1D array of at least 5 nodes")
        if x.size > MAX_POINTS:
            raise InputError(f"mesh must have at most {MAX_POINTS} nodes (more add rounding, not accuracy), "
                             f"got {x.size}")
        if abs(x[0] - a) > 1e-12 * max(1.0, abs(a)) or abs(x[-1] - b) > 1e-12 * max(1.0, abs(b)):
            raise InputError(f"mesh must span the case's interval [{a:g}, {b:g}]")
        x = x.copy()
        x[0], x[-1] = a, b
        fixed = _Evaluator(case, SteadyOperator(x, polar, dirichlet), problem)
        fine_for = lambda s_guess: fixed   # noqa: E731
    if drive.kind == "speed":
        s, out, niter, status, residual, eps, ev = _match_speed(fine_for, case, drive.value, rtol, maxiter,
                                                                initial_stress, coarse)
    else:
        ev = fine_for(drive.value)
        s, eps = drive.value, None
        if _is_static(ev, s):
            u = np.zeros_like(ev.op.x)
            return _build_result(case, ev, ev.op.x, s, eps, u, 6, 0, 0.0, speed=0.0)
        out = ev.solve(s, derivative=False)
        niter, residual = 1, 0.0
        status = 1 if out is not None else 3
    x = ev.op.x
    if out is None:
        return SteadyResult.failed(case, x, status, MESSAGES[status], niter)
    return _build_result(case, ev, x, s, eps, out[0], status, niter, residual, speed=out[1])


def _is_static(ev: "_Evaluator", s: float) -> bool:
    """True when ``g = 0`` is the exact solution: the friction is at or below ``mu_s`` at every node (so
    ``g_loc = 0``) and no wall imposes a positive fluidity (a wall with ``g = value > 0`` drives creep)."""
    _, excess = ev.stress(s)
    if np.any(excess > 0.0):
        return False
    return all(bc.kind != "value" or bc.value == 0.0 for bc in ev.bcs)


def _match_speed(fine_for, case: FlowCase, target: float, rtol: float, maxiter: int,
                 initial_stress: float | None, coarse: "_Evaluator | None"):
    """Find S with V(S) = target; returns ``(S, solution, iterations, status, residual, eps, evaluator)``.

    With a coarse evaluator, Newton runs there first, from the local law's stress (never from
    ``initial_stress``, so that the mesh depends on the case and N alone: fits difference results); its
    stress places the fine mesh's yield-point clustering (``fine_for(S)``), and one or two fine Newton steps
    finish, since the coarse residual is already at the coarse mesh's O(h**4) error.
    """
    s_y = case.yield_stress()
    log_target = math.log(target)
    t_start = None
    if initial_stress is not None:
        s0 = check_real("initial_stress", initial_stress, low=s_y)
        t_start = math.log(s0 / s_y - 1.0)
    used = 0
    if coarse is not None:
        t_local = _local_law_guess(coarse, s_y, log_target)
        t_c, _, it_c, status_c, _, _ = _newton(coarse, s_y, log_target, t_local, _COARSE_RTOL, maxiter)
        used += it_c
        t_mesh = t_c if status_c == 0 else t_local
        ev = fine_for(s_y * (1.0 + math.exp(t_mesh)))
        t0 = t_mesh if t_start is None else t_start
    else:
        ev = fine_for(None)   # a given mesh
        t0 = _local_law_guess(ev, s_y, log_target) if t_start is None else t_start
    t, out, it, status, residual, _ = _newton(ev, s_y, log_target, t0, rtol, max(1, maxiter - used))
    return s_y * (1.0 + math.exp(t)), out, used + it, status, residual, math.exp(t), ev


def _local_law_guess(ev: _Evaluator, s_y: float, log_target: float) -> float:
    """Starting t = log(S/S_y - 1) from the local law (g = g_loc), which costs quadratures, not solves.

    Newton on log V_loc to 1e-2 (the nonlocal speed differs from the local one by the creep anyway), a few
    steps; it saves about one nonlocal solve per drive on average. One compiled call
    (``_kernels.drive_local_guess``)."""
    return _kernels.drive_local_guess(ev.level, s_y, log_target)


def _newton(ev: _Evaluator, s_y: float, log_target: float, t: float, rtol: float, maxiter: int):
    """Newton on t = log(S/S_y - 1) for log V = log target, kept inside a bracket once one is known: the
    whole loop in one compiled call (``_kernels.drive_newton``, which documents the steps).

    Returns ``(t, solution, iterations, status, residual, dlogV/dt)``; the solution ``(u, V, None)`` is that
    of the best iterate, or None when no iterate is an answer.
    """
    n = ev.op.x.size
    # two iterates' blocks, apart (the best one's fields outlive the other's)
    fields = (_empty((6, n)), _empty((6, n)))
    weights = (_empty((3, n - 2)), _empty((3, n - 2)))
    u = (_empty(n), _empty(n))
    t, it, status, residual, slope, slot, speed, s, eps, blended = _kernels.drive_newton(
        ev.level, s_y, log_target, t, rtol, maxiter, fields, weights, u)
    if slot < 0:
        return t, None, it, status, residual, slope
    ev.accept(s, eps, fields[slot], weights[slot], blended)
    return t, (u[slot], speed, None), it, status, residual, slope


def _build_result(case, ev: _Evaluator, x, s, eps, u, status, niter, residual, speed) -> SteadyResult:
    op = ev.op
    p = ev.pressure
    last = getattr(ev, "last_rows", None)
    if last is not None and last[0] == s and last[1] == eps:
        rows = last[2]                         # the accepted iterate's own (copied into the result's block:
        mu, gl = rows[4], rows[2]              # it would otherwise keep all six of the iterate's rows alive)
    else:                                      # (a static case: no iterate)
        mu, excess = ev.stress(s, eps)
        gl = ev.local_law(mu, p, excess)[0]
    # mu and g_loc; g = phi u, gdot = mu g, v = factor * the integral of weight * gdot from the fixed wall (so
    # that slow creep keeps its relative precision; numerics.quadrature.cumulative_integral); the inertial
    # number (rheology.inertial_number, compiled): one compiled call into one block
    out = _kernels.steady_fields(x, op.data, u, mu, gl, p, ev.weight, ev.factor, ev.kin.fixed_end == "b",
                                 ev.inertial, _empty((_kernels.FIELD_ROWS, x.size)))
    mu, g, gl, gdot, inertial, v = out[0], out[1], out[2], out[3], out[4], out[5]
    fields = dict(mu=mu, pressure=p, fluidity=g, local_fluidity=gl, shear_rate=gdot,
                  inertial_number=inertial, velocity=v)
    problem = _self_check(case, ev, s, eps, u, fields, speed, status)
    if problem is not None:
        log.warning("%s: self-check failed: %s", case.name, problem)
        return SteadyResult.failed(case, x, 7, f"{MESSAGES[7]}: {problem}", niter)
    i_wall = 0 if case.wall_end == "a" else -1
    i_drive = 0 if case.drive_end == "a" else -1
    mu_wall = float(mu[i_wall])
    wall_stress = float(mu[i_wall] * p[i_wall])
    # the centre-line speed of any flow whose free end is a mirror plane (the chute, or a measured half-chute
    # given as a StressField with a symmetry condition there)
    on_centre = case.mirrored or ev.bcs[0 if case.drive_end == "a" else 1].kind == "symmetry"
    center = float(v[i_drive]) if on_centre else None
    coord = np.asarray(case.output_coordinate(x), dtype=float)
    if case.mirrored:
        centre = coord[0]
        coord = np.concatenate([2 * centre - coord[:0:-1], coord])
        fields = {k: np.concatenate([f[:0:-1], f]) for k, f in fields.items()}
    msg = MESSAGES[status]
    if ev.blended:
        msg += f" ({ev.blended} rows blended to second order where the mesh under-resolves xi)"
    if status in _ANSWERS:
        log.debug("%s solved: S=%.12g, niter=%d", case.name, s, niter)
    return SteadyResult(
        case=case, x=coord, success=status in _ANSWERS, status=status, message=msg, niter=niter,
        residual=residual,
        scalars={"mu_wall": mu_wall, "wall_shear_stress": wall_stress, "center_velocity": center},
        **fields,
    )


def _self_check(case, ev: _Evaluator, s, eps, u, fields, speed, status) -> str | None:
    """What, if anything, is wrong with a solution: the properties every exact solution has.

    Sorted finite nodes; finite fields; ``g >= 0``; every row of the discrete equations satisfied to
    rounding; the angular (polar) or plain speed ``v / factor`` zero at the fixed wall and monotone from
    the driven end to it (so between its wall values); the profile's drive-end speed equal to the one the
    solve computed and, for a wall-speed drive, to the target. Returns None when all hold.
    """
    if not ev.op.nodes_increasing:
        return "the mesh nodes are not strictly increasing"
    op = ev.op
    k, gl, dgl, weights = _iterate_rows(ev, s, eps)
    # the Dirichlet ends' values derived here from the case's conditions (not read from the iterate)
    values = ev._bc_values(gl, dgl)[0]
    bc_a, bc_b = ev.bcs
    value_a = values[0] if bc_a.is_dirichlet else None
    value_b = values[1] if bc_b.is_dirichlet else None
    g, v = fields["fluidity"], fields["velocity"]
    # finite u and fields; g >= 0 and the speed v / factor zero at the fixed wall and non-increasing towards
    # it (so also >= 0 everywhere; NaN fails); the discrete equations' rows, in difference form (row sum
    # exactly zero, so the check adds no cancellation), each against its own rounding scale plus a floor
    # (creep tails of 1e-300 and below carry the absolute rounding of subnormal numbers): one compiled call,
    # reported in this order
    bad, shape, worst = _kernels.steady_check(
        (u, *fields.values()), u, g, v, ev.factor, ev.kin.fixed_end == "b", k, gl, op.data, weights,
        _SUBNORMAL_FLOOR, value_a, value_b)
    if bad >= 0:
        name = "fluidity" if bad == 0 else list(fields)[bad - 1].replace("_", " ")
        return f"the {name} is not finite"
    if shape == 1:
        return f"the fluidity is negative (min {g.min():.3g})"
    if value_a is None or value_b is None:
        worst = _zero_flux_rows(ev, u, k, gl, worst)
    if not worst <= _ROW_RESIDUAL_LIMIT:
        return f"the discrete equations are not satisfied (largest relative row residual {worst:.3g})"
    if shape == 2:
        return "the velocity at the fixed wall is not zero"
    if shape == 3:
        return "the velocity is not monotone between its wall values"
    i_drive = 0 if case.drive_end == "a" else -1
    v_drive = float(fields["velocity"][i_drive])
    if abs(v_drive - speed) > _PROFILE_SPEED_LIMIT * abs(speed):
        return f"the profile's drive speed {v_drive:.12g} differs from the solved one {speed:.12g}"
    drive = ev.drive   # (the case's, read once a solve)
    if drive.kind == "speed" and status == 0 and abs(v_drive / drive.value - 1.0) > _PROFILE_SPEED_LIMIT:
        return f"the profile's drive speed {v_drive:.12g} differs from the wall speed {drive.value:.12g}"
    if status != 6 and not speed > 0.0:
        return "no flow although the friction exceeds mu_s somewhere"
    return None


def _iterate_rows(ev: _Evaluator, s, eps):
    """``(k, g_loc, dg_loc/dmu, weights)`` at ``s``: the accepted iterate's own, else evaluated; ``weights``
    is the (3, n - 2) block of blended rows (wl, wd, wu), or None where they are the operator's own."""
    last = getattr(ev, "last_rows", None)
    if last is not None and last[0] == s and last[1] == eps:
        fields = last[2]
        return fields[0], fields[2], fields[3], last[3]
    _, k, _, gl, dgl = ev.fields(s, eps)
    wl, wd, wu, blended = ev.op.weights(k)
    return k, gl, dgl, (np.array((wl, wd, wu)) if blended else None)


def _zero_flux_rows(ev: _Evaluator, u, k, gl, worst: float) -> float:
    """The largest of ``worst`` and the relative residuals of the zero-flux ends' compact closures
    (``u' = beta u``, read from each end inwards), each against its own rounding scale; NaN stays NaN."""
    op = ev.op
    x = op.x
    rows = [float(worst)]
    # u'' and its rounding scale at a zero-flux end's nodes
    pick = np.array([0, 1, 2, -3, -2, -1])
    q = k[pick] - op.liouville[pick]
    big = k[pick] * gl[pick] * op.sqrtJ[pick]
    f_end, fa_end = q * u[pick] - big, np.abs(q * u[pick]) + np.abs(big)
    f = dict(zip((0, 1, 2, -3, -2, -1), f_end))
    fa = dict(zip((0, 1, 2, -3, -2, -1), fa_end))
    for bc, i, near, nxt, weights in ((ev.bcs[0], 0, 1, 2, op.neu_left), (ev.bcs[1], -1, -2, -3, op.neu_right)):
        if bc.is_dirichlet:   # (its row is in worst)
            continue
        h = abs(x[near] - x[i])
        sign = -1.0 if i == 0 else 1.0   # zero flux: u' = beta u, read from each end inwards
        wa, wb, wc = weights
        lhs = (u[near] - u[i]) + sign * h * op.beta[i] * u[i]
        r = abs(lhs - (wa * f[i] + wb * f[near] + wc * f[nxt]))
        sc = (abs(u[near]) + abs(u[i]) + abs(h * op.beta[i] * u[i]) + abs(wa) * fa[i] + abs(wb) * fa[near]
              + abs(wc) * fa[nxt])
        rows.append(float(r / (sc + _SUBNORMAL_FLOOR)))
    return math.nan if any(r != r for r in rows) else max(rows)   # NaN anywhere stays NaN
