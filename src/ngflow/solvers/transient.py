"""Transient 1D flows: momentum, elastic stress relaxation and the fluidity equation, integrated implicitly.

The equations on ``a <= x <= b`` (metric ``J = 1`` or ``x``; ``s = +1`` when the fixed wall is at ``a``, ``-1``
when it is at ``b``, so that the case's velocity ``v`` is positive)::

    rho dv/dt = s (1/J**2) d(J**2 (tau + beta dtau/dt))/dx + f(x, t)   momentum (f: gravity along the flow)
    dtau/dt   = G (gamma_dot - mu g),   gamma_dot = s J d(v/J)/dx         elastic relaxation, mu = tau / P
    lap g     = m(mu) dg/dt + r(g, mu, P)                               fluidity (rheology.fluidity_terms)

with ``G >> P`` (the elastic strain ``tau/G`` is small); at steady state ``tau`` is the case's stress field and
``v`` its kinematics, so a run started from rest ends on the steady solution of the material's model form.
``beta dtau/dt`` is a stiffness-proportional (Kelvin-Voigt) damping of the elastic waves, which ring undamped in
creeping zones (``g ~ 0``) and would otherwise hold the step at their period ``~ L/c``; it vanishes at steady
state and whenever the stress is steady, and its default, ``beta = 2 L/(pi c)`` (``c = sqrt(G/rho)``), damps
the longest wave critically (``damping=0`` keeps them).

Space. ``v`` and ``g`` live on the nodes, ``tau`` on the cells (a staggered grid), written as
``tau = tau_S(x) rho(x, t)`` with ``tau_S = friction_shape * P`` the case's static field (``rho`` is the drive
stress ``S``, or 1 for a prescribed field, at steady state): cell values of ``rho`` are the unknowns and are
interpolated linearly to the nodes, where ``mu = friction_shape * rho`` stays finite at a free surface. Each
equation is integrated over a control volume: momentum over the dual cells (the body force is the static
field's own divergence, so ``rho = 1`` is an exact discrete equilibrium), the elastic law over each cell with
the fourth-order Hermite rule of :mod:`ngflow.numerics.quadrature` for ``mu g / J`` and the fluidity by the
compact rows of :class:`~ngflow.solvers.dynamic.CompactRows` (the steady solvers' rows, with the ``dg/dt``
term inside them). At steady state the discrete equations are those of :func:`solve_steady` (kk2012) and
:func:`~ngflow.solvers.dynamic.solve_dynamic` on the same nodes, so the end state agrees with them to the
solvers' tolerances, not to a discretisation error.

Time. The semi-discrete system ``R(t, y, dy/dt) = 0`` is a differential-algebraic system (wall values, and the
kk2012 law at ``mu = mu_s`` where its ``dg/dt`` factor vanishes): it is integrated by the variable-step BDF2
method in residual form (BDF1 for the first step after a start or a breakpoint), solved by Newton's method
with the analytic banded Jacobian (LAPACK ``gbtrf``), the local error estimated from the divided differences
of the solution and controlled in a weighted RMS norm (L-stable: stiff elastic waves and fast fluidity decay
are damped, not resolved). ``g >= 0`` is enforced on every accepted step. Breakpoints (drive changes) end a
step exactly and restart the method.

Problem, state, stepper and observers are kept apart: :class:`TransientProblem` (what is solved),
:class:`TransientState` (the fields at one time), :class:`BDF2Stepper` (one step), observers such as
:class:`StopWhenSteady` (called after each accepted step); :func:`solve_transient` wires them.

References: Henann & Kamrin, PRL 113, 178001 (2014) (dynamic form; elasto-viscoplastic setting);
Kamrin & Koval, PRL 108, 178301 (2012); Hosea & Shampine, Appl. Numer. Math. 20, 21 (1996) (BDF2 error).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from .. import rheology as rh
from ..cases.base import FlowCase
from ..defaults import WALL_SPACING
from ..errors import MESSAGES, InputError, check_bool, check_int, check_real
from ..numerics.compact import SteadyOperator
from ..numerics.quadrature import derivative_diagonals
from ..results.transient import TransientResult
from .dynamic import CompactRows, PressureWeight, case_mesh, node_pressure

__all__ = ["solve_transient", "TransientProblem", "TransientState", "BDF2Stepper", "StopWhenSteady",
           "Progress", "StepChange", "Schedule", "DEFAULT_POINTS", "DENSITY", "SHEAR_MODULUS"]

log = logging.getLogger(__name__)

#: nodes of a transient run
DEFAULT_POINTS = 400
#: bulk density in the units of the flow (m/d**2 for disks, rho_s for spheres)
DENSITY = 1.0
#: elastic shear modulus in units of the reference pressure (G >> P)
SHEAR_MODULUS = 1e4
#: cap of the cooperativity length in the kk2012 form's dg/dt factor (grain diameters), as in Henann & Kamrin's
#: finite-element code; only transients within |mu - mu_s| < (A d / XI_MAX)**(1/alpha) of yield feel it
XI_MAX = 1000.0

ENDED, STEADY, STEP_TOO_SMALL, STEP_LIMIT, OBSERVER = 23, 24, 25, 26, 27


class StepChange:
    """A value that jumps at a time: ``before`` for ``t < at``, ``after`` from ``at`` on (e.g. a drive that stops).

    Its ``breakpoints`` tell the integrator to end a step exactly at ``at`` and restart there.
    """

    def __init__(self, before: float, after: float, at: float):
        self.before = check_real("before", before)
        self.after = check_real("after", after)
        self.at = check_real("at", at, low=0.0, low_open=False)
        self.breakpoints = (self.at,)

    def __call__(self, t):
        return self.before if t < self.at else self.after


class Schedule:
    """``value * r(t)`` switched off at ``stop``: ``r = 1 - exp(-(t/ramp)**2)`` (smooth start; 1 with no ramp).

    A drive for the command line and for scripts: a wall speed, wall stress or gravity factor that starts
    smoothly and stops at a time (a breakpoint, where the integrator restarts).
    """

    def __init__(self, value: float, ramp: float = 0.0, stop: float | None = None):
        self.value = check_real("value", value)
        self.ramp = check_real("ramp", ramp, low=0.0, low_open=False)
        self.stop = None if stop is None else check_real("stop", stop, low=0.0)
        self.breakpoints = () if self.stop is None else (self.stop,)

    def __call__(self, t):
        if self.stop is not None and t >= self.stop:
            return 0.0
        if self.ramp == 0.0:
            return self.value
        return -self.value * math.expm1(-(t / self.ramp) ** 2)


class _Constant:
    def __init__(self, value):
        self.value = float(value)
        self.breakpoints = ()

    def __call__(self, t):
        return self.value


def _as_function(name, value):
    if value is None:
        return None
    if callable(value):
        return value
    return _Constant(check_real(name, value))


@dataclass
class TransientState:
    """The fields at one time: ``v`` and ``g`` on the nodes, the cell stress ratio ``rho`` (``tau = tau_S rho``)."""

    t: float
    v: np.ndarray
    g: np.ndarray
    rho: np.ndarray


class TransientProblem:
    """The semi-discrete system of one case on one mesh: residual ``R(t, y, dy/dt)``, its Jacobian, drives.

    Parameters are those of :func:`solve_transient` (``case``, ``x``, drives, ``density``, ``shear_modulus``).
    Unknowns are interleaved per node, ``y = (v_0, g_0, rho_0, v_1, g_1, rho_1, ..., v_{n-1}, g_{n-1})`` (cell
    ``j`` follows node ``j``), so the Jacobian is banded.
    """

    def __init__(self, case: FlowCase, x: np.ndarray, *, wall_speed=None, wall_stress=None, body_force=None,
                 density: float = DENSITY, shear_modulus: float = SHEAR_MODULUS, damping: float | None = None,
                 lumped_mass: bool = False):
        self.case = case
        self.material = case.material.dimensionless()
        self.density = check_real("density", density, low=0.0)
        self.shear_modulus = check_real("shear_modulus", shear_modulus, low=0.0)
        x = np.asarray(x, dtype=float)
        n = x.size
        wave_speed = math.sqrt(self.shear_modulus / self.density)
        self.damping = (2.0 * (x[-1] - x[0]) / (math.pi * wave_speed) if damping is None
                        else check_real("damping", damping, low=0.0, low_open=False))
        self.x, self.n = x, n
        polar = case.metric == "polar"
        self.jac = x.copy() if polar else np.ones(n)
        self.sign = 1.0 if case.kinematics.fixed_end == "a" else -1.0
        self.i_fixed = 0 if case.kinematics.fixed_end == "a" else n - 1
        self.i_drive = n - 1 - self.i_fixed
        if (0 if case.drive_end == "a" else n - 1) != self.i_drive:
            raise InputError("the driving end and the fixed end of the kinematics must differ")
        self._drives(case, wall_speed, wall_stress, body_force)
        self.bcs = case.boundary_conditions()
        self.op = SteadyOperator(x, polar, tuple(bc.is_dirichlet for bc in self.bcs))
        self.shape = np.asarray(case.friction_shape(x), dtype=float)
        self.p, singular = node_pressure(case, x)
        self.end_nodes = np.array([0, n - 1])
        self.end_pressure = self.p[[0, -1]]
        self.local_ends = np.array([j for j, bc in enumerate(self.bcs) if bc.kind == "local"], dtype=np.int64)
        self.wall_values = np.array([bc.value if bc.kind == "value" else 0.0 for bc in self.bcs])
        self.exponent = rh.fluidity_terms_split(0.0, 0.0, self.material)[2]
        weight = PressureWeight(case, self.exponent)
        self.rows = CompactRows(self.op, None, weight, singular)
        # the dg/dt term takes the rows' compact weights (consistent: fourth order in transients too) or their
        # row sums on the diagonal (lumped: second order, but a local kick never gives values of the other sign)
        self.lumped = self.rows.wmat.sum(axis=1)
        self.lump = check_bool("lumped_mass", lumped_mass)
        self.mass_floor = 0.0 if self.material.model == "dynamic" else self.material.t0 / XI_MAX ** 2
        self.diagonal_slot = np.argmax(self.rows.cols == np.arange(n)[:, None], axis=1)
        self.fluid_rows = np.array([i for i in range(n) if i not in self.rows.dirichlet_rows], dtype=np.int64)
        self._geometry(case)
        self._layout()

    # --- set-up ---------------------------------------------------------------------------------------

    def _drives(self, case, wall_speed, wall_stress, body_force):
        drive = case.drive()
        if wall_speed is not None and wall_stress is not None:
            raise InputError("give at most one of wall_speed and wall_stress")
        kind = drive.kind
        if wall_speed is not None or wall_stress is not None:
            if kind == "prescribed":
                raise InputError(f"the {case.name} case is driven by its prescribed stress field (gravity): use "
                                 f"body_force to switch it, not wall_speed or wall_stress")
            kind = "speed" if wall_speed is not None else "stress"
        self.kind = kind
        self.speed = _as_function("wall_speed", wall_speed if wall_speed is not None else
                                  (drive.value if kind == "speed" else None))
        self.stress = _as_function("wall_stress", wall_stress if wall_stress is not None else
                                   (drive.value if kind == "stress" else None))
        if body_force is not None and kind != "prescribed":
            raise InputError(f"body_force applies to cases driven by gravity (a prescribed stress field); the "
                             f"{case.name} case is driven by its wall")
        if isinstance(body_force, bool) or body_force is None:
            factor = 1.0 if body_force is None else float(check_bool("body_force", body_force))
            self.body = _Constant(factor) if kind == "prescribed" else _Constant(0.0)
        else:
            self.body = _as_function("body_force", body_force)
        self.breakpoints = tuple(sorted(set(getattr(self.speed, "breakpoints", ()))
                                        | set(getattr(self.stress, "breakpoints", ()))
                                        | set(getattr(self.body, "breakpoints", ()))))

    def _geometry(self, case):
        x, n, jac = self.x, self.n, self.jac
        xm = 0.5 * (x[1:] + x[:-1])
        self.xm = xm
        def shape_p(pts):
            return np.asarray(case.friction_shape(pts), dtype=float) * np.asarray(case.pressure(pts), dtype=float)

        polar = case.metric == "polar"
        jm = xm if polar else np.ones(n - 1)
        self.tau_s_nodes = shape_p(x)
        tau_s_mid = shape_p(xm)
        if not np.all(tau_s_mid > 0.0):
            raise InputError("a transient run needs a positive static stress field friction_shape * P inside "
                             "the interval")
        self.tau_s_mid = tau_s_mid
        self.torque_mid = jm ** 2 * tau_s_mid                  # J**2 tau_S at the cell centres
        ends = jac[[0, -1]] ** 2 * self.tau_s_nodes[[0, -1]]    # J**2 tau_S at the ends
        self.torque_ends = ends
        if self.kind != "prescribed":
            spread = np.ptp(self.torque_mid) / np.max(np.abs(self.torque_mid))
            if spread > 1e-9:
                raise InputError(f"a wall-driven transient needs a stress field in equilibrium without a body "
                                 f"force (J**2 friction_shape P constant); the {case.name} case's varies by "
                                 f"{spread:.2g}")
        # dual cells: [x_a, xm_0], [xm_{i-1}, xm_i], [xm_{n-2}, x_b]
        lo = np.concatenate([[x[0]], xm])
        hi = np.concatenate([xm, [x[-1]]])
        self.dual = (hi ** 3 - lo ** 3) / 3.0 if polar else hi - lo       # int J**2 over the dual cell
        # static divergence of each dual cell: the body force that keeps rho = 1 in equilibrium
        right = np.concatenate([self.torque_mid, [ends[1]]])
        left = np.concatenate([[ends[0]], self.torque_mid])
        self.static_divergence = right - left
        # elastic mass: int_cell tau_S / J dx / G (rho constant over the cell)
        t, w = np.polynomial.legendre.leggauss(8)
        pts = xm[:, None] + 0.5 * np.diff(x)[:, None] * t[None, :]
        jp = pts if polar else np.ones_like(pts)
        self.elastic_mass = (0.5 * np.diff(x) * np.sum(w * shape_p(pts.ravel()).reshape(pts.shape) / jp, axis=1)
                             / self.shear_modulus)
        # nodal interpolation of the cell ratio: rho_i = sum_k pi[i, k] rho_k (linear; linear extrapolation at ends)
        rows, cols, vals = [], [], []
        for i in range(n):
            k = min(max(i - 1, 0), n - 3)
            if 0 < i < n - 1:
                k = i - 1
            x0, x1 = xm[k], xm[k + 1]
            t1 = (x[i] - x0) / (x1 - x0)
            rows += [i, i]
            cols += [k, k + 1]
            vals += [1.0 - t1, t1]
        self.pi = sp.csr_matrix((vals, (rows, cols)), shape=(n, n - 1))
        self.pi_coo = (np.array(rows), np.array(cols), np.array(vals))
        # Hermite cell rule: (H f)_j = h/2 (f_j + f_{j+1}) - h**2/12 (f'_{j+1} - f'_j), f' by three points
        wm, w0, wp, e0, e1 = derivative_diagonals(x)
        d_rows, d_cols, d_vals = [], [], []
        for i in range(1, n - 1):
            d_rows += [i, i, i]
            d_cols += [i - 1, i, i + 1]
            d_vals += [wm[i], w0[i], wp[i]]
        d_rows += [0, 0, 0, n - 1, n - 1, n - 1]
        d_cols += [0, 1, 2, n - 1, n - 2, n - 3]
        d_vals += list(e0) + list(e1)
        dmat = sp.csr_matrix((d_vals, (d_rows, d_cols)), shape=(n, n))
        h = np.diff(x)
        j = np.arange(n - 1)
        trap = sp.csr_matrix((np.concatenate([h / 2, h / 2]), (np.concatenate([j, j]), np.concatenate([j, j + 1]))),
                             shape=(n - 1, n))
        corr = sp.csr_matrix((np.concatenate([h * h / 12, -h * h / 12]),
                              (np.concatenate([j, j]), np.concatenate([j, j + 1]))), shape=(n - 1, n))
        self.hermite = (trap + corr @ dmat).tocsr()
        hc = self.hermite.tocoo()
        self.hermite_coo = (hc.row, hc.col, hc.data)

    def _layout(self):
        n = self.n
        self.iv = 3 * np.arange(n)
        self.ig = 3 * np.arange(n) + 1
        self.ir = 3 * np.arange(n - 1) + 2
        self.size = 3 * n - 1
        dirichlet_v = np.zeros(n, dtype=bool)
        dirichlet_v[self.i_fixed] = True
        if self.kind == "speed":
            dirichlet_v[self.i_drive] = True
        self.dirichlet_v = dirichlet_v
        dirichlet_g = np.zeros(n, dtype=bool)
        for i, bc in zip((0, n - 1), self.bcs):
            dirichlet_g[i] = bc.is_dirichlet
        self.dirichlet_g = dirichlet_g
        # components whose value a wall condition gives (left out of the error norm)
        algebraic = np.zeros(self.size, dtype=bool)
        algebraic[self.iv[dirichlet_v]] = True
        algebraic[self.ig[dirichlet_g]] = True
        self.algebraic = algebraic
        self.groups = {"velocity": self.iv, "fluidity": self.ig, "stress": self.ir}
        # natural units of each field, below which atol is absolute: g_loc at twice yield and the largest
        # pressure, the velocity that shears the whole interval at that rate (or the drive speed), unit load
        g_unit = float(rh.local_fluidity(2.0 * self.material.mu_s, max(float(np.max(self.p)), 1e-300),
                                         self.material))
        v_unit = max(abs(self.speed(0.0)) if self.speed is not None else 0.0,
                     (self.x[-1] - self.x[0]) * self.material.mu_s * g_unit)
        self.units = {"velocity": v_unit, "fluidity": g_unit, "stress": 1.0}
        # sparsity of the Jacobian: band widths and each entry's place in the banded storage
        r, c = self._jacobian_pattern()
        self.lower = int(max(0, np.max(r - c)))
        self.upper = int(max(0, np.max(c - r)))
        self._band_flat = (self.lower + self.upper + r - c) * self.size + c

    # --- packing ---------------------------------------------------------------------------------------

    def pack(self, state: TransientState) -> np.ndarray:
        y = np.empty(self.size)
        y[self.iv], y[self.ig], y[self.ir] = state.v, state.g, state.rho
        return y

    def unpack(self, t, y) -> TransientState:
        return TransientState(t, y[self.iv].copy(), y[self.ig].copy(), y[self.ir].copy())

    # --- the discrete equations -------------------------------------------------------------------------

    def _end_traction(self, t):
        """``J**2 tau`` imposed at the driven end (stress drive or prescribed field), or None."""
        if self.kind == "speed":
            return None
        level = self.stress(t) if self.kind == "stress" else self.body(t)
        return level * self.torque_ends[0 if self.i_drive == 0 else 1]

    def _wall_g(self, mu_nodes):
        """Dirichlet values of g and their derivative in mu at the two ends."""
        vals, dvals = self.wall_values.copy(), np.zeros(2)
        if self.local_ends.size:
            ends = self.local_ends
            m = mu_nodes[self.end_nodes[ends]]
            with np.errstate(divide="ignore", invalid="ignore"):
                gl, dgl, _ = rh.local_fluidity_derivatives(np.abs(m), self.end_pressure[ends], self.material)
            vals[ends] = gl
            dvals[ends] = dgl * np.where(m >= 0.0, 1.0, -1.0)
        return vals, dvals

    def apply_mass(self, y, e):
        """``dR/dy' e`` (``R`` is linear in ``y'``): the filter of the error estimate needs it."""
        op = self.op
        ev, eg, er = e[self.iv], e[self.ig], e[self.ir]
        out = np.zeros(self.size)
        damp = self.torque_mid * (self.damping * er)
        left = np.concatenate([[0.0], damp])
        right = np.concatenate([damp, [0.0]])
        mom = self.density * self.dual * ev - self.sign * (right - left)
        mom[self.dirichlet_v] = 0.0
        out[self.iv] = mom
        out[self.ir] = self.elastic_mass * er
        _, _, _, _, mu = self.fields(y)
        reg, _, _ = rh.fluidity_terms_split(y[self.ig], mu, self.material)
        mass, _ = self._mass(reg)
        rate = mass * op.sqrtJ * eg
        fl = np.zeros(self.n)
        if self.lump:
            fl[self.fluid_rows] = -self.lumped[self.fluid_rows] * rate[self.fluid_rows]
        else:
            fl = -self.rows.apply_w(rate)
        out[self.ig] = fl
        return out

    def _mass(self, reg):
        """The factor of dg/dt and its mu-derivative, floored at ``t0 / xi_max**2`` (kk2012 only: its
        ``t0/xi**2`` vanishes at yield, where the law would make ``dg/dt`` infinite wherever ``lap g != 0``).
        The floor changes no steady state."""
        if self.mass_floor <= 0.0:
            return reg.mass, reg.dmass_dmu
        below = reg.mass < self.mass_floor
        return np.where(below, self.mass_floor, reg.mass), np.where(below, 0.0, reg.dmass_dmu)

    def fields(self, y):
        """``(v, g, rho_cells, rho_nodes, mu_nodes)`` of a state vector."""
        v, g, rho = y[self.iv], y[self.ig], y[self.ir]
        rho_n = self.pi @ rho
        return v, g, rho, rho_n, self.shape * rho_n

    def residual(self, t, y, ydot):
        """``R(t, y, dy/dt)``: momentum (v rows), fluidity (g rows), elastic relaxation (rho rows)."""
        n, jac = self.n, self.jac
        v, g, rho, rho_n, mu = self.fields(y)
        vdot, gdot, rdot = ydot[self.iv], ydot[self.ig], ydot[self.ir]
        out = np.empty(self.size)
        # momentum over the dual cells
        torque = self.torque_mid * (rho + self.damping * rdot)
        traction = self._end_traction(t)
        left = np.concatenate([[traction if (traction is not None and self.i_drive == 0) else 0.0], torque])
        right = np.concatenate([torque, [traction if (traction is not None and self.i_drive == n - 1) else 0.0]])
        mom = self.density * self.dual * vdot - self.sign * (right - left) + self.sign * self.body(t) * \
            self.static_divergence
        mom[self.i_fixed] = v[self.i_fixed]
        if self.kind == "speed":
            mom[self.i_drive] = v[self.i_drive] - self.speed(t)
        out[self.iv] = mom
        # elastic relaxation over the cells: int (1/J)(tau_dot/G + mu g) = s [(v/J)_{j+1} - (v/J)_j]
        vj = v / jac
        out[self.ir] = self.elastic_mass * rdot + self.hermite @ (mu * g / jac) - self.sign * np.diff(vj)
        # fluidity: compact rows of u'' = m u_dot + sqrt(J) r - c u
        op = self.op
        u = op.sqrtJ * g
        reg, sing, _ = rh.fluidity_terms_split(g, mu, self.material)
        f0 = op.sqrtJ * reg.source - op.liouville * u
        f1 = op.sqrtJ * sing.source
        wall, _ = self._wall_g(mu)
        fl = self.rows.residual(u, f0, tuple(op.sqrtJ[[0, -1]] * wall), f1)
        mass, _ = self._mass(reg)
        rate = mass * op.sqrtJ * gdot
        if self.lump:
            fl[self.fluid_rows] -= self.lumped[self.fluid_rows] * rate[self.fluid_rows]
        else:
            fl -= self.rows.apply_w(rate)
        out[self.ig] = fl
        return out

    def _jacobian_pattern(self):
        """Rows and columns of every Jacobian entry, in the order :meth:`_jacobian_values` fills them."""
        n = self.n
        iv, ig, ir = self.iv, self.ig, self.ir
        free = np.nonzero(~self.dirichlet_v)[0]
        right, left = free[free < n - 1], free[free > 0]
        j = np.arange(n - 1)
        hr, hc, _ = self.hermite_coo
        pr, pc, pv = self.pi_coo
        R = self.rows
        keep = np.ones(n, dtype=bool)
        keep[R.dirichlet_rows] = False
        rr, cc = R.rows[keep].ravel(), R.cols[keep].ravel()
        walls = np.array(R.dirichlet_rows, dtype=np.int64)
        self._pattern_parts = dict(free=free, right=right, left=left, keep=keep, walls=walls)

        def through(rows_, nodes):       # each node's two interpolation cells
            return (np.concatenate([rows_, rows_]), np.concatenate([ir[pc[2 * nodes]], ir[pc[2 * nodes + 1]]]))

        blocks = [(iv, iv), (iv[right], ir[right]), (iv[left], ir[left - 1]), (ir, ir), (ir, iv[j + 1]), (ir, iv[j]),
                  (ir[hr], ig[hc]), through(ir[hr], hc), (ig[rr], ig[cc]), through(ig[rr], cc),
                  (ig[walls], ig[walls]), through(ig[walls], walls)]
        rows = np.concatenate([b[0] for b in blocks]).astype(np.int64)
        cols = np.concatenate([b[1] for b in blocks]).astype(np.int64)
        return rows, cols

    def _jacobian_values(self, y, ydot, alpha):
        """``dR/dy + alpha dR/d(dy/dt)`` in the order of :meth:`_jacobian_pattern`."""
        n, jac, op = self.n, self.jac, self.op
        v, g, rho, rho_n, mu = self.fields(y)
        gdot = ydot[self.ig]
        parts = self._pattern_parts
        pv = self.pi_coo[2]
        out = []
        # momentum: mass (1 in the wall rows), torques of the neighbouring cells (with the damping)
        mv = alpha * self.density * self.dual
        mv[self.dirichlet_v] = 1.0
        damped = 1.0 + alpha * self.damping
        out += [mv, -self.sign * self.torque_mid[parts["right"]] * damped,
                self.sign * self.torque_mid[parts["left"] - 1] * damped]
        # elastic: mass, velocity differences, Hermite rule of mu g / J (through g and through rho)
        j = np.arange(n - 1)
        hr, hc, hv = self.hermite_coo
        coeff = hv * g[hc] / jac[hc] * self.shape[hc]
        out += [alpha * self.elastic_mass, -self.sign / jac[j + 1], self.sign / jac[j], hv * mu[hc] / jac[hc],
                coeff * pv[2 * hc], coeff * pv[2 * hc + 1]]
        # fluidity rows
        reg, sing, _ = rh.fluidity_terms_split(g, mu, self.material)
        sq = op.sqrtJ
        d0 = sq * reg.dsource_dg - op.liouville * sq                           # d f0 / d g
        d1 = sq * sing.dsource_dg                                              # d f1 / d g
        m0 = sq * reg.dsource_dmu                                              # d f0 / d mu
        m1 = sq * sing.dsource_dmu                                             # d f1 / d mu
        R = self.rows
        cc = R.cols
        wvals = R.dmat * sq[cc] - R.wmat * d0[cc] - R.wmat1 * d1[cc]
        mvals = -(R.wmat * m0[cc] + R.wmat1 * m1[cc])
        mass, dmass = self._mass(reg)
        if self.lump:                   # the lumped dg/dt term sits on each row's diagonal
            fr = self.fluid_rows
            at = self.diagonal_slot[fr]
            wvals[fr, at] -= self.lumped[fr] * alpha * mass[fr] * sq[fr]
            mvals[fr, at] -= self.lumped[fr] * dmass[fr] * sq[fr] * gdot[fr]
        else:
            wvals -= R.wmat * (alpha * mass * sq)[cc]
            mvals -= R.wmat * (dmass * sq * gdot)[cc]
        keep = parts["keep"]
        cck = cc[keep].ravel()
        mk = mvals[keep].ravel() * self.shape[cck]
        out += [wvals[keep].ravel(), mk * pv[2 * cck], mk * pv[2 * cck + 1]]
        walls = parts["walls"]
        if walls.size:
            _, dwall = self._wall_g(mu)
            dw = np.array([dwall[0] if i == 0 else dwall[1] for i in walls])
            cw = -sq[walls] * dw * self.shape[walls]
            out += [sq[walls], cw * pv[2 * walls], cw * pv[2 * walls + 1]]
        else:
            out += [np.zeros(0)] * 3
        return np.concatenate(out)

    def banded_jacobian(self, t, y, ydot, alpha):
        """The Newton matrix ``dR/dy + alpha dR/dy'`` in LAPACK ``gbtrf`` storage ``(2 kl + ku + 1, size)``."""
        kl, ku = self.lower, self.upper
        vals = self._jacobian_values(y, ydot, alpha)
        ab = np.bincount(self._band_flat, weights=vals, minlength=(2 * kl + ku + 1) * self.size)
        return ab.reshape(2 * kl + ku + 1, self.size)

    # --- initial states and outputs -----------------------------------------------------------------------

    def consistent_walls(self, t, y):
        """Set the wall values (fixed wall, driven speed, wall fluidity) at time ``t``."""
        y = y.copy()
        y[self.iv[self.i_fixed]] = 0.0
        if self.kind == "speed":
            y[self.iv[self.i_drive]] = self.speed(t)
        _, _, _, _, mu = self.fields(y)
        wall, _ = self._wall_g(mu)
        for jx, i in ((0, 0), (1, self.n - 1)):
            if self.dirichlet_g[i]:
                y[self.ig[i]] = wall[jx]
        return y

    def output_fields(self, y):
        v, g, rho, rho_n, mu = self.fields(y)
        with np.errstate(divide="ignore", invalid="ignore"):
            gl = rh.local_fluidity(np.abs(mu), self.p, self.material)
        return {"velocity": v, "shear_stress": self.tau_s_nodes * rho_n, "mu": mu, "pressure": self.p,
                "fluidity": g, "local_fluidity": gl, "shear_rate": mu * g}

    def series(self, t, y):
        v, g, rho, rho_n, mu = self.fields(y)
        i_wall = 0 if self.case.wall_end == "a" else self.n - 1
        if self.kind == "stress":
            level = self.stress(t)
        else:       # the stress ratio at the wall (speed drive: the wall stress S; gravity: 1 at equilibrium)
            level = float(rho_n[i_wall])
        return {"wall_shear_stress": float(self.tau_s_nodes[i_wall] * rho_n[i_wall]),
                "drive_velocity": float(v[self.i_drive]), "drive_stress": level,
                "max_fluidity": float(np.max(g))}


class BDF2Stepper:
    """One step of the variable-step BDF2 method (BDF1 after a start) on ``R(t, y, dy/dt) = 0``.

    ``dy/dt`` at ``t_{n+1}`` is the derivative of the quadratic through the last two accepted points and the new
    one: ``alpha_0 y + beta``. Newton's method with a frozen (per step) banded Jacobian solves for ``y``; the
    local error of BDF2 is ``h (h + h_n) / (6 alpha_0) y'''`` with ``y'''`` from the divided differences of four
    points (three at the first BDF2 step, a conservative BDF1-level estimate).
    """

    def __init__(self, problem: TransientProblem, rtol: float, atol, max_newton: int = 8):
        self.problem = problem
        self.rtol = rtol
        self.atol = atol if isinstance(atol, dict) else dict.fromkeys(problem.groups, atol)
        self.max_newton = max_newton
        self.newton_iterations = 0
        self.factorizations = 0
        self._matrix = None           # (LU, pivots, alpha) of the last iteration matrix
        self.scale = dict(problem.units)

    def weights(self, y_old, y_new):
        p = self.problem
        w = np.empty(p.size)
        for name, idx in p.groups.items():
            self.scale[name] = max(self.scale[name], float(np.max(np.abs(y_new[idx]))))
            w[idx] = 1.0 / (self.atol[name] * self.scale[name] + self.rtol * np.maximum(np.abs(y_old[idx]),
                                                                                  np.abs(y_new[idx])))
        w[p.algebraic] = 0.0
        return w

    def step(self, t, h, history):
        """Advance from the last point of ``history`` (list of ``(t, y)``, newest last) by ``h``.

        Returns ``(y_new, error_norm, converged, update_norm)``.
        """
        p = self.problem
        tn, yn = history[-1]
        t1 = tn + h
        order = 2 if len(history) >= 2 else 1
        if order == 1:
            alpha, beta = 1.0 / h, -yn / h
            pred = yn.copy() if len(history) < 2 else yn + h * (yn - history[-2][1]) / (tn - history[-2][0])
        else:
            tp, yp = history[-2]
            hp = tn - tp
            om = h / hp
            alpha = (1.0 + 2.0 * om) / ((1.0 + om) * h)
            beta = -(1.0 + om) / h * yn + om * om / ((1.0 + om) * h) * yp
            pred = _extrapolate(history, t1)
        y = p.consistent_walls(t1, pred)
        w = self.weights(yn, y)
        converged, norm = False, math.inf

        def ydot(z):
            return alpha * z + beta

        for sweep in range(3):
            # simplified Newton with a frozen iteration matrix, damped by the natural monotonicity test (the next
            # update must shrink); the previous step's matrix is kept while alpha stays within 20 % and Newton
            # converged fast with it, and refreshed at the current iterate when it stalls
            saved = self._matrix
            if sweep == 0 and saved is not None and abs(alpha / saved[2] - 1.0) <= 0.2:
                lu, piv = saved[0], saved[1]
            else:
                ab = p.banded_jacobian(t1, y, ydot(y), alpha)
                lu, piv, info = lapack.dgbtrf(ab, p.lower, p.upper)
                self.factorizations += 1
                if info != 0:
                    self._matrix = None
                    return y, math.inf, False, math.inf
                self._matrix = (lu, piv, alpha)
            dy, info = lapack.dgbtrs(lu, p.lower, p.upper, -p.residual(t1, y, ydot(y)), piv)
            self.newton_iterations += 1
            if info != 0 or not np.all(np.isfinite(dy)):
                return y, math.inf, False, math.inf
            norm = float(np.sqrt(np.mean((dy * w) ** 2)))
            if norm <= 1e-3:
                y = y + dy
                converged = True
                break
            for _ in range(self.max_newton):
                lam, accepted = 1.0, False
                for _ in range(6):
                    trial = y + lam * dy
                    step, info = lapack.dgbtrs(lu, p.lower, p.upper, -p.residual(t1, trial, ydot(trial)), piv)
                    self.newton_iterations += 1
                    trial_norm = float(np.sqrt(np.mean((step * w) ** 2))) if info == 0 else math.inf
                    if np.isfinite(trial_norm) and trial_norm <= (1.0 - 0.25 * lam) * norm:
                        accepted = True
                        break
                    lam *= 0.5
                if not accepted:
                    break
                y = trial
                theta = trial_norm / norm
                if trial_norm <= 1e-10 or (lam == 1.0 and theta < 1.0 and theta / (1.0 - theta) * trial_norm <= 0.03):
                    y = y + step
                    norm = trial_norm
                    converged = True
                    break
                dy, norm = step, trial_norm
            if converged:
                break
            self._matrix = None
        if not converged:
            return y, math.inf, False, norm
        g = y[p.ig]
        y[p.ig] = np.maximum(g, 0.0)
        w = self.weights(yn, y)
        if len(history) >= 3 and order == 2:
            dd = _divided_difference([(ti, yi) for ti, yi in history[-3:]] + [(t1, y)])
            err = h * (h + (tn - history[-2][0])) / (6.0 * alpha) * 6.0 * dd
        elif len(history) >= 2:
            dd = _divided_difference([(ti, yi) for ti, yi in history[-2:]] + [(t1, y)])
            err = h * h * dd                                     # (h**2/2) y'' with y'' = 2 dd
        else:
            err = np.zeros_like(y)
        if np.any(err):
            # Shampine's filter: (dR/dy + alpha dR/dy')^-1 alpha dR/dy' err; R is linear in y', so dR/dy' err is a
            # difference of residuals. Stiff components (fast decay, kk2012's vanishing dg/dt factor at yield)
            # and algebraic ones are damped out of the estimate; smooth ones keep it.
            filtered, info = lapack.dgbtrs(lu, p.lower, p.upper, alpha * p.apply_mass(y, err), piv)
            if info == 0 and np.all(np.isfinite(filtered)):
                err = filtered
        error = float(np.sqrt(np.mean((err * w) ** 2)))
        return y, error, True, norm


def _divided_difference(points):
    """The highest divided difference of ``[(t, y), ...]`` (vectors)."""
    ts = [t for t, _ in points]
    vals = [y for _, y in points]
    for level in range(1, len(points)):
        vals = [(vals[i + 1] - vals[i]) / (ts[i + level] - ts[i]) for i in range(len(vals) - 1)]
    return vals[0]


def _extrapolate(history, t):
    """The polynomial through the last (up to three) accepted points, at ``t``."""
    pts = history[-3:]
    out = np.zeros_like(pts[-1][1])
    for i, (ti, yi) in enumerate(pts):
        li = 1.0
        for k, (tk, _) in enumerate(pts):
            if k != i:
                li *= (t - tk) / (ti - tk)
        out = out + li * yi
    return out


class StopWhenSteady:
    """Observer: stop once every field's relative rate ``|dy/dt| / max|y|`` is below ``tol`` (per time unit)."""

    def __init__(self, tol: float = 1e-8):
        self.tol = check_real("stop_when_steady", tol, low=0.0)

    def __call__(self, problem, t, h, y_old, y_new):
        for name, idx in problem.groups.items():
            keep = ~problem.algebraic[idx]
            a, b = y_old[idx][keep], y_new[idx][keep]
            ref = max(float(np.max(np.abs(b))), 1e-300)
            if float(np.max(np.abs(b - a))) / h > self.tol * ref:
                return False
        return True


class Progress:
    """Observer: ``callback(t, state)`` every ``every`` time units (never stops the run)."""

    def __init__(self, callback: Callable, every: float = 0.0):
        self.callback, self.every, self.next = callback, float(every), 0.0

    def __call__(self, problem, t, h, y_old, y_new):
        if t >= self.next:
            self.callback(t, problem.unpack(t, y_new))
            self.next = t + self.every
        return False


def solve_transient(case: FlowCase, t_end: float, *, points: int = DEFAULT_POINTS, mesh=None, initial="rest",
                    seed: float = 0.0, wall_speed=None, wall_stress=None, body_force=None, density: float = DENSITY,
                    shear_modulus: float = SHEAR_MODULUS, damping: float | None = None, lumped_mass: bool = False,
                    rtol: float = 1e-5, atol: float = 1e-8,
                    first_step: float | None = None, max_step: float | None = None, fixed_step: float | None = None,
                    max_steps: int = 100_000, save_every: float | None = None, save_times=None,
                    stop_when_steady: float | None = None, observers=(), wall_spacing: float = WALL_SPACING
                    ) -> TransientResult:
    """Integrate a 1D flow case in time: momentum, elastic relaxation and the material's fluidity equation.

    ``rho dv/dt = s (1/J**2)(J**2 tau)' + f``, ``dtau/dt = G (s J (v/J)' - mu g)``,
    ``lap g = m dg/dt + r(g, mu, P)`` (module docstring), from an initial state to ``t_end``.

    Parameters
    ----------
    case : FlowCase
        Annular or planar shear (wall driven), a chute or an incline (gravity), or a :class:`StressField`.
        Its material's ``model`` and ``t0`` give the fluidity equation.
    t_end : float
        Final time (> 0, units of the inertial time ``t_i``).
    points, mesh : int, ndarray
        Nodes (>= 5), wall-clustered; or the nodes themselves.
    initial : {"rest", "steady"} or TransientState or SteadyResult
        ``"rest"``: ``v = 0``, the stress in equilibrium with the initial load (unloaded for a wall-speed
        drive), ``g = seed``; ``"steady"``: the steady state of the material's form at the initial drive; a
        state or a steady result on these nodes.
    seed : float
        Initial fluidity at rest (>= 0); the dynamic form needs ``seed > 0`` to start between ``g = 0`` walls.
    wall_speed, wall_stress : float or callable, optional
        Override the case's drive with a wall speed or wall shear stress ``f(t)`` (e.g. :class:`StepChange`).
    body_force : bool or callable, optional
        Gravity along the flow of a chute or incline: on (default), off, or a factor ``f(t)``.
    density, shear_modulus : float
        Bulk density (> 0) and elastic shear modulus (> 0, in the reference pressure; ``G >> P``).
    damping : float, optional
        Time ``beta`` of the stiffness-proportional damping of elastic waves (>= 0; default ``2 L / (pi c)``,
        critical for the longest wave, ``c = sqrt(G / rho)``); see the module docstring.
    lumped_mass : bool
        Put the ``dg/dt`` term's weights on the diagonal (second order in space during transients, but no
        values of the wrong sign after a sharp local change); default the compact weights (fourth order).
    rtol, atol : float (atol: or a dict by field, "velocity", "fluidity", "stress")
        Local error tolerances; ``atol`` is relative to each field's scale, the larger of its largest magnitude
        so far and a natural unit (``g_loc`` at twice yield for ``g``, the drive speed or the velocity that
        shears the interval at that rate for ``v``, 1 for the stress ratio).
    first_step, max_step : float, optional
        Initial and largest step sizes.
    fixed_step : float, optional
        Constant steps of this size, no error control (for convergence studies).
    max_steps : int
        Limit on accepted steps.
    save_every, save_times : float or array, optional
        Output times (interpolated on the method's quadratic); default: the initial and final states.
    stop_when_steady : float, optional
        Stop when every relative rate ``|dy/dt| / max|y|`` is below this (per time unit).
    observers : sequence of callables
        ``observer(problem, t, h, y_old, y_new) -> bool`` after each accepted step; True stops the run.
    wall_spacing : float
        Clustering length of the mesh at the walls.

    Returns
    -------
    TransientResult
        Fields at the saved times, time series, status 23 (final time), 24 (steady), 27 (an observer);
        ``success`` False with 25 (step size underflow) or 26 (step limit).
    """
    if not isinstance(case, FlowCase):
        raise InputError(f"case must be a FlowCase (e.g. ngflow.AnnularShear), got {type(case).__name__}")
    t_end = check_real("t_end", t_end, low=0.0)
    rtol = check_real("rtol", rtol, low=0.0, high=1.0)
    if isinstance(atol, dict):
        unknown = set(atol) - {"velocity", "fluidity", "stress"}
        if unknown:
            raise InputError(f"atol keys must be among 'velocity', 'fluidity', 'stress', got {sorted(unknown)}")
        atol = {k: check_real(f"atol[{k!r}]", atol.get(k, 1e-8), low=0.0) for k in ("velocity", "fluidity", "stress")}
    else:
        atol = check_real("atol", atol, low=0.0)
    seed = check_real("seed", seed, low=0.0, low_open=False)
    max_steps = check_int("max_steps", max_steps, low=1)
    if mesh is None:
        points = check_int("points", points, low=5, high=100_000)
        drive = case.drive()
        x = case_mesh(case, points, check_real("wall_spacing", wall_spacing, low=0.0),
                      drive.value if drive.kind == "prescribed" else None)
    else:
        x = np.asarray(mesh, dtype=float).copy()
        a, b = case.interval()
        if x.ndim != 1 or x.size < 5 or not np.all(np.diff(x) > 0):
            raise InputError("mesh must be a strictly increasing 1D array of at least 5 nodes")
        if abs(x[0] - a) > 1e-9 * max(1.0, abs(a)) or abs(x[-1] - b) > 1e-9 * max(1.0, abs(b)):
            raise InputError(f"mesh must span the case's interval [{a:g}, {b:g}]")
        x[0], x[-1] = a, b
    problem = TransientProblem(case, x, wall_speed=wall_speed, wall_stress=wall_stress, body_force=body_force,
                               density=density, shear_modulus=shear_modulus, damping=damping, lumped_mass=lumped_mass)
    y0 = _initial(problem, initial, seed)
    if fixed_step is not None:
        fixed_step = check_real("fixed_step", fixed_step, low=0.0)
    if max_step is not None:
        max_step = check_real("max_step", max_step, low=0.0)
    if first_step is not None:
        first_step = check_real("first_step", first_step, low=0.0)
    times = _save_times(t_end, save_every, save_times)
    obs = list(observers)
    if stop_when_steady is not None:
        obs.append(StopWhenSteady(stop_when_steady))
    stepper = BDF2Stepper(problem, rtol, atol)
    return _integrate(problem, stepper, y0, t_end, times, obs, first_step, max_step, fixed_step, max_steps)


def _save_times(t_end, save_every, save_times):
    if save_times is not None:
        ts = np.unique(np.asarray(save_times, dtype=float))
        if ts.size == 0 or not np.all(np.isfinite(ts)) or ts[0] < 0.0 or ts[-1] > t_end:
            raise InputError(f"save_times must be finite times in [0, t_end = {t_end:g}]")
        return ts
    if save_every is not None:
        dt = check_real("save_every", save_every, low=0.0)
        k = int(math.floor(t_end / dt + 1e-9))
        ts = dt * np.arange(k + 1)
        return np.unique(np.append(ts[ts <= t_end], t_end))
    return np.array([0.0, t_end])


def _initial(problem: TransientProblem, initial, seed):
    from ..results import SteadyResult

    n = problem.n
    if isinstance(initial, str):
        if initial == "rest":
            level = {"speed": 0.0, "stress": problem.stress(0.0) if problem.stress else 0.0,
                     "prescribed": problem.body(0.0)}[problem.kind]
            state = TransientState(0.0, np.zeros(n), np.full(n, seed), np.full(n - 1, level))
        elif initial == "steady":
            state = _steady_state(problem)
        else:
            raise InputError(f"initial must be 'rest', 'steady', a TransientState or a SteadyResult, got {initial!r}")
    elif isinstance(initial, SteadyResult):
        state = _from_steady(problem, initial)
    elif isinstance(initial, TransientState):
        state = initial
        for name, arr, size in (("v", state.v, n), ("g", state.g, n), ("rho", state.rho, n - 1)):
            if np.shape(arr) != (size,) or not np.all(np.isfinite(arr)):
                raise InputError(f"initial state's {name} must be finite with shape ({size},)")
    else:
        raise InputError(f"initial must be 'rest', 'steady', a TransientState or a SteadyResult, got {initial!r}")
    y = problem.pack(state)
    y[problem.ig] = np.maximum(y[problem.ig], 0.0)
    return problem.consistent_walls(0.0, y)


def _steady_state(problem: TransientProblem):
    import dataclasses

    from .dynamic import solve_dynamic

    case = problem.case
    if problem.kind == "speed":
        case = dataclasses.replace(case, wall_speed=problem.speed(0.0), wall_stress=None)
    elif problem.kind == "stress":
        case = dataclasses.replace(case, wall_stress=problem.stress(0.0), wall_speed=None)
    elif problem.body(0.0) != 1.0:
        raise InputError("initial='steady' with gravity off or scaled at t = 0 has no steady flowing state; "
                         "start from rest")
    res = solve_dynamic(case, mesh=problem.x)
    if not res.success:
        raise InputError(f"initial='steady': the steady solve failed ({res.message})")
    return _from_steady(problem, res)


def _from_steady(problem: TransientProblem, res):
    x = np.asarray(res.x, dtype=float)
    coord = np.asarray(problem.case.output_coordinate(problem.x), dtype=float)
    keep = x >= coord[0] - 1e-12 if problem.case.mirrored else np.ones(x.size, dtype=bool)
    x = x[keep]

    def take(f):
        return np.asarray(f, dtype=float)[keep]
    v = np.interp(coord, x, take(res.velocity))
    g = np.interp(coord, x, take(res.fluidity))
    level = res.scalars.get("drive_stress")
    if level is None:
        level = res.scalars["mu_wall"] / float(problem.shape[0 if problem.case.wall_end == "a" else -1])
    if problem.kind == "prescribed":
        level = 1.0
    return TransientState(0.0, v, g, np.full(problem.n - 1, float(level)))


def _integrate(problem, stepper, y0, t_end, times, observers, first_step, max_step, fixed_step, max_steps):
    breaks = [b for b in problem.breakpoints if 0.0 < b < t_end]
    t, y = 0.0, y0
    history = [(t, y)]
    saved_t, saved_y = [], []
    k_save = 0
    while k_save < times.size and times[k_save] <= 0.0:
        saved_t.append(times[k_save])
        saved_y.append(y.copy())
        k_save += 1
    span = t_end
    h = fixed_step if fixed_step is not None else (first_step if first_step is not None else 1e-6 * max(span, 1.0))
    h_max = max_step if max_step is not None else span
    steps = rejected = 0
    status = ENDED
    last_norm = 0.0
    h_min = 1e-14 * max(span, 1.0)
    while t < t_end * (1 - 1e-15):
        if steps >= max_steps:
            status = STEP_LIMIT
            break
        target = min([t_end] + [b for b in breaks if b > t * (1 + 1e-15) + 1e-300])
        hit = False
        if fixed_step is None:
            h = min(h, h_max)
        if t + h >= target * (1 - 1e-12):
            h = target - t
            hit = True
        elif fixed_step is None and t + 2 * h > target:
            h = 0.5 * (target - t)
        y_new, err, ok, norm = stepper.step(t, h, history)
        if not ok:
            if fixed_step is not None:
                status = STEP_TOO_SMALL
                break
            rejected += 1
            h *= 0.25
            if h < h_min:
                status = STEP_TOO_SMALL
                break
            continue
        if fixed_step is None and err > 1.0:
            rejected += 1
            h *= max(0.2, 0.9 * err ** (-1.0 / 3.0))
            if h < h_min:
                status = STEP_TOO_SMALL
                break
            continue
        t_new = target if hit else t + h
        last_norm = norm
        steps += 1
        # outputs inside (t, t_new]
        while k_save < times.size and times[k_save] <= t_new * (1 + 1e-14):
            ts = times[k_save]
            pts = history[-2:] + [(t_new, y_new)]
            saved_t.append(ts)
            saved_y.append(y_new.copy() if abs(ts - t_new) <= 1e-14 * max(1.0, t_new) else _extrapolate(pts, ts))
            k_save += 1
        stop = False
        for ob in observers:
            if ob(problem, t_new, h, y, y_new):
                stop = True
                status = STEADY if isinstance(ob, StopWhenSteady) else OBSERVER
                break
        if hit and t_new in breaks:
            history = [(t_new, y_new)]       # restart the method after a drive change
        else:
            history = (history + [(t_new, y_new)])[-3:]
        t, y = t_new, y_new
        if stop:
            break
        if fixed_step is None:
            fac = 2.0 if err == 0.0 else min(2.0, max(0.2, 0.9 * err ** (-1.0 / 3.0)))
            if hit and t in breaks:
                h = first_step if first_step is not None else 1e-6 * max(span, 1.0)
            else:
                h = h * fac
    if not saved_t or saved_t[-1] < t:
        saved_t.append(t)
        saved_y.append(y.copy())
    return _result(problem, np.array(saved_t), saved_y, status, steps, rejected, stepper, last_norm, t)


def _result(problem, times, ys, status, steps, rejected, stepper, norm, t_final):
    case = problem.case
    cols = {k: [] for k in ("velocity", "shear_stress", "mu", "pressure", "fluidity", "local_fluidity",
                            "shear_rate")}
    series = {k: [] for k in ("wall_shear_stress", "drive_velocity", "drive_stress", "max_fluidity")}
    for ti, yi in zip(times, ys):
        for k, v in problem.output_fields(yi).items():
            cols[k].append(v)
        for k, v in problem.series(ti, yi).items():
            series[k].append(v)
    fields = {k: np.array(v) for k, v in cols.items()}
    coord = np.asarray(case.output_coordinate(problem.x), dtype=float)
    if case.mirrored:
        centre = coord[0]
        coord = np.concatenate([2 * centre - coord[:0:-1], coord])
        fields = {k: np.concatenate([f[:, :0:-1], f], axis=1) for k, f in fields.items()}
    series = {k: np.array(v) for k, v in series.items()}
    success = status in (ENDED, STEADY, OBSERVER)
    scalars = {k: float(v[-1]) for k, v in series.items()}
    scalars.update(t_final=float(t_final), steps=int(steps), rejected_steps=int(rejected),
                   newton_iterations=int(stepper.newton_iterations), factorizations=int(stepper.factorizations))
    message = MESSAGES[status]
    if not success:
        log.debug("%s transient: %s at t = %g", case.name, message, t_final)
    return TransientResult(case=case, time=times, x=coord, series=series, scalars=scalars, success=success,
                           status=status, message=message, niter=int(steps), residual=float(norm), **fields)
