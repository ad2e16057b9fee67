"""The local mu(I) law alone as a steady 1D solver, for comparison with the nonlocal model.

Eq. (1) of Kamrin & Koval (2012): ``gamma_dot = I(mu) / t_i(P)`` with ``I = H(mu - mu_s)(mu - mu_s)/b``:
no flow wherever ``mu <= mu_s`` (plugs), and a wall-speed drive met by matching the kinematics' integral.
"""

from __future__ import annotations

import math

import numpy as np

from .. import rheology as rh
from ..defaults import POINTS, WALL_SPACING
from ..errors import MESSAGES, InputError, check_int, check_real
from ..cases import FlowCase
from ..results import SteadyResult
from ..numerics.mesh import clustered_mesh
from .steady import MAX_POINTS, WALL_SPACING_RANGE

__all__ = ["solve_local"]


def solve_local(case: FlowCase, points: int = POINTS, *, wall_spacing: float = WALL_SPACING) -> SteadyResult:
    """The local mu(I) law alone (eq. 1) for a flow case: ``gamma_dot = I(mu)/t_i(P)``, zero where ``mu <= mu_s``.

    ``v(x) = factor(x) * integral_x^{x_fixed} weight * gamma_dot`` as for the nonlocal solver; a wall-speed
    drive is matched by Brent's method on ``log V`` against ``log(S/S_y - 1)``. The fields use the
    :class:`~ngflow.SteadyResult` layout with ``fluidity = local_fluidity = g_loc``.

    Parameters
    ----------
    case : FlowCase
        Any flow case (its stress field, kinematics and drive are used; its fluidity conditions are not).
    points : int
        Mesh nodes, in [5, :data:`~ngflow.solvers.steady.MAX_POINTS`].
    wall_spacing : float
        Clustering length of the mesh at the walls, in :data:`~ngflow.solvers.steady.WALL_SPACING_RANGE`.

    Returns
    -------
    SteadyResult
    """
    if not isinstance(case, FlowCase):
        raise InputError(f"case must be a FlowCase (e.g. ngflow.AnnularShear), got {type(case).__name__}")
    points = check_int("points", points, low=5, high=MAX_POINTS)
    wall_spacing = check_real("wall_spacing", wall_spacing, low=WALL_SPACING_RANGE[0], high=WALL_SPACING_RANGE[1],
                              low_open=False, high_open=False)
    a, b = case.interval()
    spacing = tuple(wall_spacing if bc.kind != "symmetry" else None for bc in case.boundary_conditions())
    x = clustered_mesh(a, b, points, spacing[0], spacing[1])
    mat = case.material.dimensionless()
    shape = np.asarray(case.friction_shape(x), dtype=float)
    p = np.asarray(case.pressure(x), dtype=float)
    kin = case.kinematics
    rate = 1.0 / rh.inertial_time(p, mat)
    factor = kin.factor(x)
    i_drive = 0 if case.drive_end == "a" else -1
    # cells are integrated by 3-point Gauss-Legendre on the exact integrand, split at the yield point where
    # mu crosses mu_s inside a cell: sixth order on each smooth piece, exactly zero in a plug (a rule using
    # nodal derivatives would smear the kink into small negative speeds there)
    gauss_t, gauss_w = np.polynomial.legendre.leggauss(3)

    def integrand(s, xq):
        mu = s * np.asarray(case.friction_shape(xq), dtype=float)
        t_i = rh.inertial_time(np.asarray(case.pressure(xq), dtype=float), mat)
        return kin.weight(xq) * rh.local_inertial_number(mu, mat) / t_i

    def cell_integrals(s, lo, hi):
        mid, half = 0.5 * (hi + lo), 0.5 * (hi - lo)
        xq = mid[:, None] + half[:, None] * gauss_t[None, :]
        return half * (integrand(s, xq) @ gauss_w)

    from scipy.optimize import brentq   # here, not at the top: scipy.optimize costs ~0.3 s to import

    def fields(s):
        mu = s * shape
        gdot = rh.local_inertial_number(mu, mat) * rate
        lo, hi = x[:-1].copy(), x[1:].copy()
        excess = mu - mat.mu_s
        cross = np.nonzero(np.sign(excess[:-1]) * np.sign(excess[1:]) < 0)[0]
        cells = cell_integrals(s, lo, hi)
        for i in cross:
            f = lambda z: s * float(case.friction_shape(np.array([z]))[0]) - mat.mu_s  # noqa: E731
            z = brentq(f, x[i], x[i + 1], xtol=1e-14 * max(1.0, abs(x[i])))
            cells[i] = cell_integrals(s, np.array([x[i], z]), np.array([z, x[i + 1]])).sum()
        cum = np.concatenate([[0.0], np.cumsum(cells)])
        if kin.fixed_end == "b":
            # summed from the fixed end, so that slow speeds keep their relative precision
            v = factor * np.concatenate([np.cumsum(cells[::-1])[::-1], [0.0]])
        else:
            v = factor * cum
        return mu, gdot, v

    drive = case.drive()
    niter, residual, status = 1, 0.0, 1
    if drive.kind == "speed":
        s_y = case.yield_stress()
        target = math.log(drive.value)

        def mismatch(t):
            v = fields(s_y * (1.0 + math.exp(t)))[2][i_drive]
            return (math.log(v) if v > 0 else -800.0) - target

        lo, hi = -40.0, 2.0
        while mismatch(hi) < 0.0 and hi < 60.0:
            hi += 4.0
        t, info = brentq(mismatch, lo, hi, xtol=1e-13, rtol=1e-14, full_output=True, disp=False)
        s, niter, status = s_y * (1.0 + math.exp(t)), info.iterations, 0 if info.converged else 2
    else:
        s = drive.value
    mu, gdot, v = fields(s)
    if drive.kind != "speed" and not np.any(mu > mat.mu_s):
        status = 6   # static everywhere: the same answer, and message, as the nonlocal solver's
    if drive.kind == "speed":
        residual = abs(v[i_drive] / drive.value - 1.0)
    g_loc = rh.local_fluidity(mu, p, mat)
    i_wall = 0 if case.wall_end == "a" else -1
    coord = np.asarray(case.output_coordinate(x), dtype=float)
    out = dict(velocity=v, mu=mu, pressure=p, fluidity=g_loc, local_fluidity=g_loc, shear_rate=gdot,
               inertial_number=rh.inertial_number(gdot, p, mat))
    center = float(v[i_drive]) if case.mirrored else None
    if case.mirrored:
        coord = np.concatenate([2 * coord[0] - coord[:0:-1], coord])
        out = {k: np.concatenate([f[:0:-1], f]) for k, f in out.items()}
    return SteadyResult(case=case, x=coord, success=status in (0, 1, 6), status=status,
                        message=MESSAGES[status] + " (local law, eq. 1)", niter=niter, residual=residual,
                        scalars={"mu_wall": float(mu[i_wall]), "wall_shear_stress": float(mu[i_wall] * p[i_wall]),
                                 "center_velocity": center}, **out)
