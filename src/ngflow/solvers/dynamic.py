"""Steady states of either fluidity form by Newton's method on the fourth-order compact operator.

The material's equation (:func:`ngflow.rheology.fluidity_terms`) at steady state, on ``a <= x <= b`` with
metric ``J``::

    (1/J) (J g')' = r(g, mu, P)
    dynamic:  r = ((mu_s - mu) g + b t_i(P) mu g**2) / (A d)**2        (nonlinear; g = 0 is a solution)
    kk2012:   r = (g - g_loc) / xi**2                                 (linear: eq. 5 of the paper)

With ``u = sqrt(J) g`` this is ``u'' = f(u) = sqrt(J) r(u / sqrt(J)) - c u`` (``c = 1/(4 x**2)`` in polar),
discretised by the compact (Numerov-type) rows of :class:`~ngflow.numerics.compact.SteadyOperator` --- the
same rows the steady solver uses, so that for a kk2012 material the two agree to rounding --- and solved by
Newton's method with the analytic Jacobian ``D - W diag(f'(u))`` (a banded matrix; the dynamic form's
``f'`` changes sign, so the solve pivots). Newton starts from a flowing state, ``g = g_loc`` (or a given
profile, for continuation along a sweep); if it fails, or lands on the rest state ``g = 0`` while a flowing
one may exist, pseudo-transient continuation (implicit steps of the equation's own time dependence, the step
growing as the residual falls) follows the stable branch from that flowing state. Below the flow threshold
the rest state is the answer (status 20). A wall-speed drive is met by an outer Newton iteration on
``log(S/S_y - 1)`` with ``dV/dS`` from the sensitivity equation, as in :mod:`ngflow.solvers.steady`.

Where ``P = 0`` at an end (an incline's free surface) the law's pressure factor is singular (the dynamic
form's ``b t_i mu g**2`` grows like ``P**(-1/2)``) or not smooth (kk2012's ``g_loc ~ P**(1/2)``): the source is
split as ``r_0 + (P/P_1)**q r_1`` (:func:`ngflow.rheology.fluidity_terms_split`) and the rows integrate the
factor exactly against their basis (:class:`CompactRows`), which keeps the scheme's order.

References: Henann & Kamrin, PRL 113, 178001 (2014); Kamrin & Henann, Soft Matter 11, 179 (2015).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from scipy.linalg import solve_banded

from .. import rheology as rh
from ..cases.base import FlowCase
from ..defaults import POINTS, WALL_SPACING
from ..errors import MESSAGES, InputError, check_int, check_real
from ..numerics.compact import SteadyOperator
from ..numerics.mesh import clustered_mesh
from ..numerics.quadrature import cumulative_integral
from ..results import SteadyResult

__all__ = ["solve_dynamic", "CompactRows", "node_pressure"]

log = logging.getLogger(__name__)

#: status codes of this solver (messages in :data:`ngflow.errors.MESSAGES`)
CONVERGED, PRESCRIBED, ITERATION_LIMIT, STATIC, BELOW_THRESHOLD, NEWTON_FAILED = 0, 22, 2, 6, 20, 21
#: a state whose largest fluidity is below this fraction of the largest g_loc is the rest state
_REST_FRACTION = 1e-12


class CompactRows:
    """The compact rows of ``u'' = f_0 + w(x) f_1`` on a :class:`SteadyOperator` mesh: residuals, banded Jacobians.

    Every row is an exact identity ``(D u)_i = int kernel_i(x) u''(x) dx``: at an interior node the hat
    function on ``[x_{i-1}, x_{i+1}]`` (``D`` the three-point second difference), at a zero-flux end the Taylor
    remainder ``u_1 - (1 + h beta) u_0 = int_0^h (h - s) u''`` divided by ``h`` (``beta = J'/(2J)``, from
    ``g' = 0``). Interpolating ``u''`` quadratically over the row's three nodes gives the compact weights ``W``
    (exact to degree 4; the steady solver's rows). ``f_1`` is multiplied by a known weight ``w(x)`` that may be
    singular or not smooth at an end (``P**(-1/2)`` at a free surface): its weights ``W_1`` integrate
    ``kernel * w * basis`` exactly (product integration; Gauss-Legendre in ``tau`` with ``x - x_end ~ tau**2``
    on a cell touching that end), so the scheme keeps its order. Without a singular end ``W_1 = W diag(w)``.
    A Dirichlet end is left to the caller (its row is ``u_0 - value``). Banded storage, two diagonals each side.
    """

    LOWER = UPPER = 2
    _GAUSS = np.polynomial.legendre.leggauss(10)

    def __init__(self, op: SteadyOperator, k_blend=None, weight=None, singular_ends=()):
        x = op.x
        n = x.size
        self.op, self.n = op, n
        if k_blend is None or singular_ends:
            wl, wd, wu = op.wl, op.wd, op.wu
            self.blended = 0
        else:
            wl, wd, wu, self.blended = op.weights(np.asarray(k_blend, dtype=float))
        # triplets of every row: columns i-1, i, i+1 (0..2 and n-1..n-3 at the ends)
        dmat = np.zeros((n, 3))
        wmat = np.zeros((n, 3))
        cols = np.zeros((n, 3), dtype=np.int64)
        idx = np.arange(1, n - 1)
        cols[1:-1] = np.column_stack([idx - 1, idx, idx + 1])
        dmat[1:-1] = np.column_stack([op.dl0, op.d0, op.du0])
        wmat[1:-1] = np.column_stack([wl, wd, wu])
        h = np.diff(x)
        self.dirichlet = tuple(bool(d) for d in op.dirichlet)
        cols[0] = (0, 1, 2)
        cols[-1] = (n - 1, n - 2, n - 3)
        if not self.dirichlet[0]:
            dmat[0] = np.array([-1.0 - h[0] * op.beta[0], 1.0, 0.0]) / h[0]
            wmat[0] = np.array(op.neu_left) / h[0]
        if not self.dirichlet[1]:
            dmat[-1] = np.array([-1.0 + h[-1] * op.beta[-1], 1.0, 0.0]) / h[-1]
            wmat[-1] = np.array(op.neu_right) / h[-1]
        self.dmat, self.wmat, self.cols = dmat, wmat, cols
        self.rows = np.repeat(np.arange(n), 3).reshape(n, 3)
        self.dirichlet_rows = [i for i, d in zip((0, n - 1), self.dirichlet) if d]
        if weight is None:
            self.wmat1 = None
        elif singular_ends:
            self.wmat1 = self._product_weights(weight, singular_ends)
        else:
            self.wmat1 = wmat * np.asarray(weight(x), dtype=float)[cols]

    def _cell(self, lo, hi, singular_at):
        """Gauss points and weights on cells ``[lo, hi]`` (arrays); ``singular_at`` (bool array): the
        integrand's weight is singular at ``lo`` (-1: at ``hi``), handled by ``x = end + (other - end) tau**2``."""
        t, wt = self._GAUSS
        tau = 0.5 * (1.0 + t)
        plain = 0.5 * (lo + hi)[:, None] + 0.5 * (hi - lo)[:, None] * t[None, :]
        plain_w = 0.5 * (hi - lo)[:, None] * wt[None, :]
        out, out_w = plain.copy(), plain_w.copy()
        for flag, end, other in ((singular_at == 1, lo, hi), (singular_at == -1, hi, lo)):
            if np.any(flag):
                span = (other - end)[flag][:, None]
                out[flag] = end[flag][:, None] + span * tau[None, :] ** 2
                out_w[flag] = np.abs(span) * 2.0 * tau[None, :] * 0.5 * wt[None, :]
        return out, out_w

    def _product_weights(self, weight, singular_ends):
        x, n = self.op.x, self.n
        w1 = np.zeros((n, 3))
        xn = x[self.cols]                                   # the three interpolation nodes of each row

        def basis(k, pts, row_nodes):
            out = np.ones_like(pts)
            for j in range(3):
                if j != k:
                    out = out * (pts - row_nodes[:, j:j + 1]) / (row_nodes[:, k:k + 1] - row_nodes[:, j:j + 1])
            return out

        def flags(lo_idx, hi_idx):
            f = np.zeros(lo_idx.size, dtype=np.int64)
            if 0 in singular_ends:
                f[lo_idx == 0] = 1
            if n - 1 in singular_ends:
                f[hi_idx == n - 1] = -1
            return f

        def accumulate(rows, lo_idx, hi_idx, kernel):
            pts, wts = self._cell(x[lo_idx], x[hi_idx], flags(lo_idx, hi_idx))
            wv = np.asarray(weight(pts.ravel()), dtype=float).reshape(pts.shape)
            ker = kernel(pts)
            for k in range(3):
                w1[rows, k] += np.sum(wts * ker * wv * basis(k, pts, xn[rows]), axis=1)

        inner = np.arange(1, n - 1)
        accumulate(inner, inner - 1, inner,
                   lambda pts: (pts - x[inner - 1][:, None]) / (x[inner] - x[inner - 1])[:, None])
        accumulate(inner, inner, inner + 1,
                   lambda pts: (x[inner + 1][:, None] - pts) / (x[inner + 1] - x[inner])[:, None])
        h = np.diff(x)
        if not self.dirichlet[0]:
            r = np.array([0])
            accumulate(r, np.array([0]), np.array([1]), lambda pts: (x[1] - pts) / h[0])
        if not self.dirichlet[1]:
            r = np.array([n - 1])
            accumulate(r, np.array([n - 2]), np.array([n - 1]), lambda pts: (pts - x[n - 2]) / h[-1])
        return w1

    def _apply(self, mat, f):
        out = np.einsum("ij,ij->i", mat, f[self.cols])
        out[self.dirichlet_rows] = 0.0
        return out

    def apply_d(self, u):
        """``D u`` (rows of Dirichlet ends are zero)."""
        return self._apply(self.dmat, u)

    def apply_w(self, f, f1=None):
        """``W f + W_1 f1`` (rows of Dirichlet ends are zero)."""
        out = self._apply(self.wmat, f)
        if f1 is not None:
            out += self._apply(self.wmat1, f1)
        return out

    def residual(self, u, f, dirichlet_values=(0.0, 0.0), f1=None):
        """``D u - W f - W_1 f1`` with ``u_end - value`` in the Dirichlet rows."""
        r = self.apply_d(u) - self.apply_w(f, f1)
        for (i, d), value in zip(((0, self.dirichlet[0]), (-1, self.dirichlet[1])), dirichlet_values):
            if d:
                r[i] = u[i] - value
        return r

    def triplets(self, dfdu, df1du=None):
        """``(rows, cols, values)`` of ``D - W diag(dfdu) - W_1 diag(df1du)`` (Dirichlet rows: 1 on the diagonal)."""
        vals = self.dmat - self.wmat * dfdu[self.cols]
        if df1du is not None:
            vals = vals - self.wmat1 * df1du[self.cols]
        for i in self.dirichlet_rows:
            vals[i] = (1.0, 0.0, 0.0)
        return self.rows, self.cols, vals

    def banded(self, dfdu, df1du=None):
        """The Jacobian in :func:`scipy.linalg.solve_banded` storage ``(5, n)``."""
        rows, cols, vals = self.triplets(dfdu, df1du)
        ab = np.zeros((self.LOWER + self.UPPER + 1, self.n))
        np.add.at(ab, (self.UPPER + rows - cols, cols), vals)
        return ab

    def solve(self, dfdu, rhs, df1du=None):
        return solve_banded((self.LOWER, self.UPPER), self.banded(dfdu, df1du), rhs, check_finite=False)


def node_pressure(case: FlowCase, x: np.ndarray) -> tuple[np.ndarray, tuple]:
    """The case's pressure at the nodes and the end nodes where it vanishes (free surfaces).

    At such an end the law's factor ``(P/P_1)**(-1/2)`` (dynamic) or ``(P/P_1)**(1/2)`` (kk2012's ``g_loc``)
    is singular or not smooth; :class:`CompactRows` integrates it exactly. A pressure that is negative, not
    finite, or zero inside the interval is refused.
    """
    p = np.asarray(case.pressure(x), dtype=float)
    if not np.all(np.isfinite(p)) or np.any(p < 0.0) or np.any(p[1:-1] <= 0.0):
        raise InputError("the case's pressure must be finite, >= 0, and > 0 inside its interval")
    return p, tuple(i for i in (0, x.size - 1) if p[i] == 0.0)


class PressureWeight:
    """``(P(x)/P_1)**q`` of a case (a class, so that it pickles)."""

    def __init__(self, case, exponent: float):
        self.case, self.exponent = case, exponent

    def __call__(self, x):
        with np.errstate(divide="ignore"):
            return np.asarray(self.case.pressure(x), dtype=float) ** self.exponent


def _yield_points(case, s, a, b):
    """Interior points where ``s * friction_shape = mu_s`` (for the mesh clustering)."""
    probe = np.linspace(a, b, 2049)
    e = s * np.asarray(case.friction_shape(probe), dtype=float) - case.material.mu_s
    idx = np.nonzero(np.sign(e[:-1]) * np.sign(e[1:]) < 0)[0][:8]
    out = []
    for i in idx:
        lo, hi, flo = probe[i], probe[i + 1], e[i]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            fm = s * float(np.asarray(case.friction_shape(np.array([mid])))[0]) - case.material.mu_s
            if (fm > 0) == (flo > 0):
                lo, flo = mid, fm
            else:
                hi = mid
        out.append(0.5 * (lo + hi))
    return tuple(out)


def case_mesh(case: FlowCase, points: int, wall_spacing: float, drive_stress=None) -> np.ndarray:
    """Nodes clustered at the walls (not at a symmetry plane) and at the yield points of ``drive_stress``."""
    a, b = case.interval()
    spacing = tuple(wall_spacing if bc.kind != "symmetry" else None for bc in case.boundary_conditions())
    interior = () if drive_stress is None else _yield_points(case, drive_stress, a, b)
    return clustered_mesh(a, b, points, spacing[0], spacing[1], interior=interior,
                          interior_spacing=WALL_SPACING)


class _Terms:
    """``f = f0 + w f1`` (``u'' = f``) at one iterate, with its derivatives in ``u`` and ``S``, and the mass."""

    __slots__ = ("f0", "f1", "d0", "d1", "s0", "s1", "mass")

    def __init__(self, f0, f1, d0, d1, s0, s1, mass):
        self.f0, self.f1, self.d0, self.d1, self.s0, self.s1, self.mass = f0, f1, d0, d1, s0, s1, mass


class _Problem:
    """The discrete steady equation of one case on one mesh, at a drive stress ``S``."""

    def __init__(self, case: FlowCase, x: np.ndarray):
        self.case = case
        self.material = case.material.dimensionless()
        self.dynamic = self.material.model == "dynamic"
        self.bcs = case.boundary_conditions()
        polar = case.metric == "polar"
        if polar and x[0] <= 0.0:
            raise InputError("a polar interval must lie at r > 0")
        self.op = SteadyOperator(x, polar, tuple(bc.is_dirichlet for bc in self.bcs))
        self.x = x
        self.shape = np.asarray(case.friction_shape(x), dtype=float)
        if not np.all(np.isfinite(self.shape)):
            raise InputError("the case's friction must be finite on its interval")
        self.p, self.singular_ends = node_pressure(case, x)
        self.exponent = rh.fluidity_terms_split(0.0, 0.0, self.material)[2]
        self.weight = PressureWeight(case, self.exponent)
        kin = case.kinematics
        self.kin = kin
        self.speed_weights = kin.speed_weights(x, self.op.quad, case.drive_end)
        self.rows = None

    def mu(self, s):
        return s * self.shape

    def _rows(self, s):
        mu = self.mu(s)
        k_blend = np.abs(np.abs(mu) - self.material.mu_s) / rh.diffusivity(self.material) if self.dynamic else \
            rh.inverse_squared_cooperativity_length(np.abs(mu), self.material)
        self.rows = CompactRows(self.op, k_blend, self.weight, self.singular_ends)
        return self.rows

    def wall_values(self, s):
        """Dirichlet values of ``u`` and their derivatives in ``S``."""
        mu = self.mu(s)
        vals, dvals = [0.0, 0.0], [0.0, 0.0]
        for j, (bc, i) in enumerate(zip(self.bcs, (0, -1))):
            if bc.kind == "local":
                with np.errstate(divide="ignore", invalid="ignore"):
                    gl, dgl, _ = rh.local_fluidity_derivatives(abs(mu[i]), self.p[i], self.material)
                vals[j] = self.op.sqrtJ[i] * float(gl)
                dvals[j] = self.op.sqrtJ[i] * float(dgl) * self.shape[i]
            elif bc.kind == "value":
                vals[j] = self.op.sqrtJ[i] * bc.value
        return vals, dvals

    def terms(self, u, s, shift=None):
        """``f0 = sqrt(J) r_0 - c u``, ``f1 = sqrt(J) r_1`` (``r = r_0 + (P/P_1)**q r_1``), derivatives, mass."""
        op = self.op
        g = u * op.phi
        reg, sing, _ = rh.fluidity_terms_split(g, self.mu(s), self.material)
        return _Terms(op.sqrtJ * reg.source - op.liouville * u, op.sqrtJ * sing.source,
                      reg.dsource_dg - op.liouville, sing.dsource_dg,
                      op.sqrtJ * reg.dsource_dmu * self.shape, op.sqrtJ * sing.dsource_dmu * self.shape, reg.mass)

    def residual(self, u, t: _Terms, vals):
        return self.rows.residual(u, t.f0, vals, t.f1)

    def newton_step(self, t: _Terms, rhs, damp=None):
        d0 = t.d0 if damp is None else t.d0 + damp
        return self.rows.solve(d0, rhs, t.d1)

    def local_guess(self, s):
        with np.errstate(divide="ignore", invalid="ignore"):
            return rh.local_fluidity(np.abs(self.mu(s)), self.p, self.material)

    def speed(self, u, s):
        return float(self.speed_weights @ (self.mu(s) * u * self.op.phi))


def _norm(r):
    return float(np.max(np.abs(r)))


def _newton(prob: _Problem, s, u0, rtol, maxiter):
    """Newton with a residual-decrease line search and g >= 0; returns ``(u, converged, iterations)``."""
    vals, _ = prob.wall_values(s)
    u = u0.copy()
    t = prob.terms(u, s)
    r = prob.residual(u, t, vals)
    for it in range(1, maxiter + 1):
        scale = max(float(np.max(np.abs(u))), 1e-300)
        try:
            du = prob.newton_step(t, -r)
        except (np.linalg.LinAlgError, ValueError):
            return u, False, it
        if not np.all(np.isfinite(du)):
            return u, False, it
        if float(np.max(np.abs(du))) <= rtol * scale:
            return np.maximum(u + du, 0.0), True, it
        rn = _norm(r)
        lam = 1.0
        for _ in range(30):
            trial = np.maximum(u + lam * du, 0.0)
            tt = prob.terms(trial, s)
            rt = prob.residual(trial, tt, vals)
            if np.all(np.isfinite(rt)) and _norm(rt) <= (1.0 - 1e-4 * lam) * rn + 1e-300:
                break
            lam *= 0.5
        else:
            return u, False, it
        u, t, r = trial, tt, rt
        if float(np.max(np.abs(u))) == 0.0:
            return u, True, it
    return u, False, maxiter


def _pseudo_transient(prob: _Problem, s, u0, rtol, maxiter):
    """Implicit steps of ``m du/dt = u'' - f(u)`` (the equation's own time dependence, ``m > 0``) with the step
    growing as the residual falls (switched evolution relaxation); ends in Newton's iteration."""
    vals, _ = prob.wall_values(s)
    u = u0.copy()
    t = prob.terms(u, s)
    # kk2012's mass t0/xi**2 vanishes at yield; the pseudo-time needs only a positive one
    mass = np.maximum(t.mass, 1e-3 * float(np.max(t.mass)) + 1e-300)
    r = prob.residual(u, t, vals)
    r0 = max(_norm(r), 1e-300)
    dtau = 0.1 / max(float(np.max(np.abs(t.d0 / mass))), 1e-12)
    for it in range(1, maxiter + 1):
        try:
            du = prob.newton_step(t, -r, damp=mass / dtau)
        except (np.linalg.LinAlgError, ValueError):
            return u, False, it
        if not np.all(np.isfinite(du)):
            return u, False, it
        new = np.maximum(u + du, 0.0)
        tn = prob.terms(new, s)
        rn = prob.residual(new, tn, vals)
        if not np.all(np.isfinite(rn)):
            dtau *= 0.25
            continue
        step = float(np.max(np.abs(new - u)))
        ratio = _norm(r) / max(_norm(rn), 1e-300)
        u, t, r = new, tn, rn
        scale = max(float(np.max(np.abs(u))), 1e-300)
        if _norm(r) <= 1e-13 * r0 or (step <= rtol * scale and dtau > 1e8):
            return u, True, it
        dtau = min(dtau * min(max(ratio, 0.5), 10.0), 1e12)
    return u, False, maxiter


def _is_rest(prob: _Problem, u, s):
    gl = prob.local_guess(s)
    ref = max(float(np.max(gl)), 1e-300)
    return float(np.max(u * prob.op.phi)) <= _REST_FRACTION * ref


def _with_walls(prob, u, vals):
    for i, d, v in ((0, prob.rows.dirichlet[0], vals[0]), (-1, prob.rows.dirichlet[1], vals[1])):
        if d:
            u[i] = v
    return u


def _solve_at(prob: _Problem, s, guess, rtol, maxiter):
    """The steady fluidity at drive stress ``s``: ``(u, status, iterations)`` (status 0, 20 or 21)."""
    prob._rows(s)
    op = prob.op
    vals, _ = prob.wall_values(s)
    flowing = op.sqrtJ * np.maximum(prob.local_guess(s), 0.0)
    u0 = flowing if guess is None else op.sqrtJ * np.maximum(np.asarray(guess, dtype=float), 0.0)
    u0 = _with_walls(prob, u0.copy(), vals)
    u, ok, total = _newton(prob, s, u0, rtol, maxiter)
    if not ok or (prob.dynamic and _is_rest(prob, u, s)):
        # from a flowing state, follow the stable branch in pseudo-time
        u2, ok2, it2 = _pseudo_transient(prob, s, u0, rtol, 50 * maxiter)
        total += it2
        if ok2:
            u3, ok3, it3 = _newton(prob, s, u2, rtol, maxiter)     # polish
            total += it3
            u, ok = (u3 if ok3 else u2), True
        elif not ok:
            return u, NEWTON_FAILED, total
    if prob.dynamic and _is_rest(prob, u, s):
        return np.zeros_like(u), BELOW_THRESHOLD, total
    return u, CONVERGED, total


def _sensitivity(prob: _Problem, u, s):
    """``du/dS`` from ``J du_S = -dR/dS`` at a solution."""
    rows = prob.rows
    t = prob.terms(u, s)
    rhs = rows.apply_w(t.s0, t.s1)
    _, dvals = prob.wall_values(s)
    return prob.newton_step(t, _with_walls(prob, rhs, dvals))


def _match_speed(prob: _Problem, target, rtol, maxiter, initial_stress, guess):
    """Newton on ``t = log(S/S_y - 1)`` for ``log V(S) = log target``, bracketed; V = 0 below a threshold."""
    s_y = prob.case.yield_stress()
    if initial_stress is not None and initial_stress > s_y:
        t = math.log(initial_stress / s_y - 1.0)
    else:
        t = _local_start(prob, s_y, target)
    lo, hi = -math.inf, math.inf
    best = None
    total = 0
    log_target = math.log(target)
    for it in range(1, maxiter + 1):
        s = s_y * (1.0 + math.exp(t))
        u, status, n_in = _solve_at(prob, s, guess, rtol, 60)
        total += n_in
        if status == NEWTON_FAILED:
            return s, u, NEWTON_FAILED, it, math.inf
        speed = prob.speed(u, s) if status == CONVERGED else 0.0
        if not speed > 0.0:
            lo = max(lo, t)
            t = t + 2.0 if hi == math.inf else 0.5 * (t + hi)
            continue
        guess = u * prob.op.phi
        residual = abs(speed / target - 1.0)
        best = (s, u, residual)
        if residual <= rtol:
            return s, u, CONVERGED, it, residual
        f = math.log(speed) - log_target
        if f < 0.0:
            lo = max(lo, t)
        else:
            hi = min(hi, t)
        du = _sensitivity(prob, u, s)
        dspeed = speed / s + float(prob.speed_weights @ (prob.mu(s) * du * prob.op.phi))
        slope = dspeed * (s - s_y) / speed
        step = -f / slope if slope > 0.0 and math.isfinite(slope) else (2.0 if f < 0 else -2.0)
        t_new = t + max(-8.0, min(8.0, step))
        if not lo < t_new < hi:
            t_new = 0.5 * (lo + hi) if math.isfinite(lo) and math.isfinite(hi) else t + (8.0 if f < 0 else -8.0)
        t = t_new
    if best is None:
        return s_y, np.zeros(prob.x.size), ITERATION_LIMIT, maxiter, math.inf
    return best[0], best[1], ITERATION_LIMIT, maxiter, best[2]


def _local_start(prob: _Problem, s_y, target):
    """``t`` at which the local law's drive speed is ``target`` (bisection in t; quadratures only)."""
    def local_speed(t):
        s = s_y * (1.0 + math.exp(t))
        return float(prob.speed_weights @ (prob.mu(s) * prob.local_guess(s)))

    lo, hi = -30.0, 12.0
    if local_speed(hi) < target:
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if local_speed(mid) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def solve_dynamic(case: FlowCase, points: int = POINTS, *, rtol: float = 1e-10, maxiter: int = 60,
                  wall_spacing: float = WALL_SPACING, mesh: np.ndarray | None = None, initial=None,
                  initial_stress: float | None = None) -> SteadyResult:
    """Steady state of a 1D flow case in its material's model form (dynamic or kk2012), by Newton's method.

    Solves ``(1/J) (J g')' = r(g, mu, P)`` (module docstring) for ``g`` on the case's interval with its
    fluidity conditions; ``mu = S friction_shape(x)``, ``S`` given, prescribed, or found to match a wall speed.

    Parameters
    ----------
    case : FlowCase
        Any registered case (e.g. :class:`~ngflow.cases.incline.InclinedLayer`); its material's ``model``
        chooses the equation.
    points : int
        Mesh nodes (>= 5; ignored with ``mesh``).
    rtol : float
        Newton tolerance on the fluidity (max-norm, relative) and on a matched wall speed, in (0, 1e-2].
    maxiter : int
        Iteration limit of each Newton iteration (>= 1).
    wall_spacing : float
        Clustering length of the mesh at the walls (> 0, grain diameters).
    mesh : ndarray, optional
        Nodes spanning the case's interval (e.g. a transient run's, for comparisons).
    initial : ndarray or SteadyResult, optional
        A flowing fluidity to start from (continuation along a sweep); on a result's own nodes or ``mesh``.
    initial_stress : float, optional
        Starting drive stress of a wall-speed drive.

    Returns
    -------
    SteadyResult
        Status 20 (an answer: below the flow threshold ``g = 0`` is the only stable steady state; fields are
        zero) or 6 (static: ``mu <= mu_s`` everywhere); ``success`` False with status 21 when Newton and its
        continuation fail, or 2 when a wall speed is not matched within ``maxiter``.
    """
    if not isinstance(case, FlowCase):
        raise InputError(f"case must be a FlowCase (e.g. ngflow.InclinedLayer), got {type(case).__name__}")
    rtol = check_real("rtol", rtol, low=0.0, high=1e-2, high_open=False)
    maxiter = check_int("maxiter", maxiter, low=1)
    drive = case.drive()
    if mesh is None:
        points = check_int("points", points, low=5, high=200_000)
        wall_spacing = check_real("wall_spacing", wall_spacing, low=0.0)
        s_mesh = drive.value if drive.kind != "speed" else None
        x = case_mesh(case, points, wall_spacing, s_mesh)
    else:
        a, b = case.interval()
        x = np.asarray(mesh, dtype=float).copy()
        if x.ndim != 1 or x.size < 5 or not np.all(np.diff(x) > 0):
            raise InputError("mesh must be a strictly increasing 1D array of at least 5 nodes")
        if abs(x[0] - a) > 1e-9 * max(1.0, abs(a)) or abs(x[-1] - b) > 1e-9 * max(1.0, abs(b)):
            raise InputError(f"mesh must span the case's interval [{a:g}, {b:g}]")
        x[0], x[-1] = a, b
    prob = _Problem(case, x)
    guess = None
    if initial is not None:
        guess = _initial_on(initial, x, case)
    if drive.kind == "speed":
        s, u, status, niter, residual = _match_speed(prob, drive.value, rtol, maxiter, initial_stress, guess)
    else:
        s = drive.value
        if float(np.max(np.abs(prob.mu(s)))) <= prob.material.mu_s and _static_walls(prob, s):
            u, status, niter = np.zeros(x.size), STATIC, 0
        else:
            u, status, niter = _solve_at(prob, s, guess, rtol, maxiter)
            if status == CONVERGED:
                status = PRESCRIBED if drive.kind == "prescribed" else CONVERGED
        residual = 0.0
    return _result(prob, s, u, status, niter, residual)


def _static_walls(prob, s):
    """No wall condition forces flow (a given positive value would)."""
    return all(not (bc.kind == "value" and bc.value > 0) for bc in prob.bcs)


def _initial_on(initial, x, case):
    if isinstance(initial, SteadyResult):
        xs, gs = np.asarray(initial.x, dtype=float), np.asarray(initial.fluidity, dtype=float)
        if case.mirrored:
            keep = xs >= xs[(xs.size - 1) // 2]
            xs, gs = xs[keep], gs[keep]
        return np.interp(x, xs, gs)
    g = np.asarray(initial, dtype=float)
    if g.shape != x.shape or not np.all(np.isfinite(g)):
        raise InputError(f"initial must be a finite fluidity array of shape {x.shape} or a SteadyResult")
    return g


def _result(prob: _Problem, s, u, status, niter, residual) -> SteadyResult:
    case, x, op, mat = prob.case, prob.x, prob.op, prob.material
    mu = prob.mu(s)
    p = prob.p
    g = u * op.phi
    with np.errstate(divide="ignore", invalid="ignore"):
        gl = rh.local_fluidity(np.abs(mu), p, mat)
    gdot = np.abs(mu) * g
    with np.errstate(divide="ignore", invalid="ignore"):
        inertial = np.where(gdot > 0.0, gdot * rh.inertial_time(np.maximum(p, 0.0), mat), 0.0)
    kin = prob.kin
    v = kin.factor(x) * cumulative_integral(x, kin.weight(x) * gdot, op.deriv, from_end=kin.fixed_end == "b",
                                            positive=True)
    flux = float(op.quad @ v)
    i_wall = 0 if case.wall_end == "a" else -1
    i_drive = 0 if case.drive_end == "a" else -1
    coord = np.asarray(case.output_coordinate(x), dtype=float)
    fields = dict(mu=mu, pressure=p, fluidity=g, local_fluidity=gl, shear_rate=gdot, inertial_number=inertial,
                  velocity=v)
    center = float(v[i_drive]) if case.mirrored else None
    if case.mirrored:
        flux *= 2.0
        centre = coord[0]
        coord = np.concatenate([2 * centre - coord[:0:-1], coord])
        fields = {k: np.concatenate([f[:0:-1], f]) for k, f in fields.items()}
    message = MESSAGES[status]
    if prob.rows is not None and prob.rows.blended:
        message += f" ({prob.rows.blended} rows blended to second order where the mesh under-resolves xi)"
    success = status in (CONVERGED, PRESCRIBED, STATIC, BELOW_THRESHOLD)
    if not success:
        log.debug("%s: %s", case.name, message)
    scalars = {"mu_wall": float(mu[i_wall]), "wall_shear_stress": float(mu[i_wall] * p[i_wall]),
               "center_velocity": center, "drive_velocity": float(v[i_drive]), "flux": flux,
               "drive_stress": float(s)}
    return SteadyResult(case=case, x=coord, success=success, status=status, message=message, niter=niter,
                        residual=residual, scalars=scalars, **fields)
