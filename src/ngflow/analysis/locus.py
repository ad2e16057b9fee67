"""The mu-I locus and the cooperativity length inferred from a measured (or computed) velocity profile.

Given positions ``x``, speeds ``v(x)`` and the stress field ``mu(x)``, ``P(x)`` of a steady 1D flow, this
module returns the fields the nonlocal law is written in (Kamrin & Koval 2012, eqs. 1, 3, 5)::

    gamma_dot = |dv/dx|                 (Cartesian: planar shear, chute)
    gamma_dot = |r d(v/r)/dr|           (polar: annular shear, x = r/d)
    I = gamma_dot t_i(P),   g = gamma_dot / mu,   g_loc = g_loc(mu, P)
    xi**2 = (g - g_loc) / laplacian(g),  laplacian(g) = g'' (Cartesian) or (1/r) (r g')' (polar)

Method (derivatives of noisy, non-uniform data)
-----------------------------------------------
Speeds in these flows span many decades and noise in measured speeds is close to multiplicative, so the
fit is made to ``s(x) = log v`` (points with ``v <= 0`` are dropped), where the noise is additive and of
uniform size. ``s`` is a penalised quintic B-spline (an O'Sullivan smoothing spline): uniform knots, at most
one interval per four data points and at most 240 intervals, and coefficients minimising

    sum_i (y_i - s(x_i))**2 + lam * integral (s'''')**2 dx,

whose null space (cubics) includes the exponential tails ``s`` linear of the rate-independent zones. The
smoothing ``lam`` is chosen by generalized cross-validation (Craven & Wahba 1979): minimise
``n RSS(lam) / (n - tr H(lam))**2``, computed exactly for every ``lam`` from one generalised eigen-decomposition
(Demmler-Reinsch). A number may be given instead (``smoothing=lam``), or the noise level
(``smoothing=("noise", sigma)``: the discrepancy rule ``RSS = (n - tr H) sigma**2``, sigma the standard
deviation of ``log v``, i.e. the relative noise). The Laplacian is formed from ``s', s'', s'''`` in ratio
form (``laplacian(g) / g`` from the derivatives of ``log g``), so profiles decaying over many decades lose
no precision, and ``mu'``, ``mu''`` come from an interpolating cubic spline of the (noise-free) stress samples.

The eigen-decomposition is of a matrix of at most ~250 x 250, where a multi-threaded BLAS mostly waits for
its threads (three inversions: 122 ms single-threaded, 0.28-1.3 s with 2 OpenBLAS threads on a loaded 2-core
machine). Nothing here changes the process-wide thread settings: a caller who wants the speed (the command
line, a benchmark, a script) wraps its own block in :func:`ngflow._threads.single_threaded_blas`.

Where the profile is informative
--------------------------------
``xi**2`` is a ratio of two small quantities wherever the flow is nearly local (``g ~ g_loc``: far above
yield) or barely curved (at the yield point, where ``xi`` diverges), and at the walls, where the rough-wall
condition ``g = g_loc`` makes both vanish. Rather than fixed cut-offs, every point carries a standard error
of ``xi**2`` from the spline's Bayesian posterior covariance ``sigma**2 (B'B + lam Omega)**-1`` (Wahba 1983)
propagated to first order, and ``informative`` marks the points where ``xi**2 > 0``, its relative
standard error is at most ``max_relative_error`` (default 0.1, i.e. about 5 % on ``xi``) and
``mu >= 0.05 max(mu)`` (``g = gamma_dot/mu`` is a 0/0 where the shear stress vanishes, as on a chute's
centre line). Speeds below ``velocity_floor * max(v)`` and points within ``wall_trim`` grain diameters of
the ends of the data are not fitted (``log v`` is singular at a fixed wall).

What that leaves, measured on the model's own profiles with 2 % multiplicative noise (tests/test_locus.py;
20 seeds): the creeping zones below yield, ``0.157 <= mu <= 0.19-0.23`` in annular shear (R = 50 d,
V = 2.5; about a third of the gap) and ``0.21 <= mu <= 0.22-0.23`` in planar shear (w_g = 0.04; some seeds
none), where ``xi`` is recovered within 10 % (worst 6.9 % and 6.2 %). Above yield ``g - g_loc`` is a fraction
of a percent of ``g``, and the chute's central plug varies by only ~3 % in speed, so at that noise level
those points are (correctly) not informative. On noise-free model profiles every point with
``|mu - mu_s| > 0.02`` is informative and ``xi**2`` comes back within 5e-4 (fig. 3d of ``ngflow paper``).

Reference: K. Kamrin & G. Koval, Phys. Rev. Lett. 108, 178301 (2012), eqs. (1)-(5) and Fig. 3(d).
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, sparse
from scipy.interpolate import BSpline, make_interp_spline
from scipy.optimize import brentq, minimize_scalar

from .. import defaults
from .. import rheology as rh
from ..errors import InputError, check_choice, check_int, check_real
from ..cases import FlowCase
from ..io.atomic import write_atomic

__all__ = ["LogSplineFit", "fit_log_profile", "LocusResult", "infer_locus", "locus_from_result", "LOCUS_FIELDS"]

log = logging.getLogger(__name__)

#: Columns of :class:`LocusResult` in export order, with units (the paper's dimensionless system).
LOCUS_FIELDS = {
    "x": "d",
    "velocity": "d/t_i (smoothed)",
    "mu": "-",
    "pressure": "P_wall",
    "shear_rate": "1/t_i",
    "inertial_number": "-",
    "fluidity": "1/t_i",
    "local_fluidity": "1/t_i",
    "laplacian_fluidity": "1/(t_i d^2)",
    "xi_squared": "d^2",
    "xi_squared_stderr": "d^2",
    "informative": "bool",
}

_MAX_INTERVALS = 240
_POINTS_PER_INTERVAL = 4
_MIN_POINTS = 16
_MIN_RELATIVE_STRESS = 0.05


@dataclass(frozen=True)
class LogSplineFit:
    """A penalised B-spline fit ``s(x)`` of ``y = log v``, with its smoothing and posterior covariance.

    Attributes
    ----------
    knots, coefficients, degree
        The B-spline (``scipy.interpolate.BSpline(knots, coefficients, degree)``).
    lam : float
        Smoothing parameter (multiplies the penalty ``integral (s'''')**2 dx``).
    sigma : float
        Noise standard deviation of ``y``: given, or estimated as ``sqrt(RSS / (n - edf))``.
    edf : float
        Effective degrees of freedom ``tr H``.
    covariance : ndarray, shape (m, m)
        Posterior covariance of the coefficients, ``sigma**2 (B'B + lam Omega)**-1``.
    rule : str
        How ``lam`` was chosen: ``"gcv"``, ``"noise"`` or ``"given"``.
    """

    knots: np.ndarray
    coefficients: np.ndarray
    degree: int
    lam: float
    sigma: float
    edf: float
    covariance: np.ndarray
    rule: str

    def basis(self, x, nu: int = 0) -> np.ndarray:
        """Dense matrix (len(x), m) of the ``nu``-th derivatives of the B-spline basis at ``x``."""
        m = self.coefficients.size
        spl = BSpline(self.knots, np.eye(m), self.degree, extrapolate=True)
        return spl.derivative(nu)(np.asarray(x, dtype=float)) if nu else spl(np.asarray(x, dtype=float))

    def __call__(self, x, nu: int = 0) -> np.ndarray:
        """``s^(nu)(x)``."""
        spl = BSpline(self.knots, self.coefficients, self.degree, extrapolate=True)
        return spl.derivative(nu)(np.asarray(x, dtype=float)) if nu else spl(np.asarray(x, dtype=float))


def _penalty(knots, degree: int, order: int) -> np.ndarray:
    """``Omega_jk = integral B_j^(order) B_k^(order) dx`` by Gauss-Legendre quadrature (exact)."""
    breaks = np.unique(knots[degree:-degree])
    nodes, weights = np.polynomial.legendre.leggauss(degree - order + 1)
    half = 0.5 * np.diff(breaks)
    mid = 0.5 * (breaks[1:] + breaks[:-1])
    xq = (mid[:, None] + half[:, None] * nodes[None, :]).ravel()
    wq = (half[:, None] * weights[None, :]).ravel()
    m = knots.size - degree - 1
    d = BSpline(knots, np.eye(m), degree).derivative(order)(xq)
    return (d * wq[:, None]).T @ d


def _demmler_reinsch(knots, degree: int, order: int, gram, omega):
    """Eigenvalues ``e`` and vectors ``U`` with ``omega U = gram U diag(e)``, ``U' gram U = I``.

    The penalty's null space (polynomials of degree < ``order``) is built exactly and split off first:
    the penalty's eigenvalues span ~(number of intervals)**(2 order) and in one generalised eigen-solve
    rounding would tilt the null space by ~1e-3, which a large ``lam`` turns into a bias of the trend.
    """
    m = gram.shape[0]
    greville = np.array([np.mean(knots[j + 1:j + degree + 1]) for j in range(m)])
    lo, hi = knots[0], knots[-1]
    t = (greville - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
    colloc = BSpline.design_matrix(np.clip(greville, lo, hi), knots, degree).toarray()
    poly = np.polynomial.legendre.legvander(t, order - 1)          # exact in the spline space
    null = linalg.solve(colloc, poly)                              # B-spline coefficients of the polynomials
    w, v = linalg.eigh(null.T @ gram @ null)
    null = null @ (v / np.sqrt(w))                                 # gram-orthonormal
    comp = linalg.null_space(null.T @ gram)                        # gram-orthogonal complement
    e, vc = linalg.eigh(comp.T @ omega @ comp, comp.T @ gram @ comp)
    return np.concatenate([np.zeros(order), np.maximum(e, 0.0)]), np.hstack([null, comp @ vc])


def fit_log_profile(x, y, *, smoothing="gcv", intervals: int | None = None, degree: int = 5,
                    penalty_order: int = 4) -> LogSplineFit:
    """Fit a penalised B-spline ``s`` to ``y`` (typically ``log v``) on non-uniform ``x``.

    ``s = argmin sum (y_i - s(x_i))**2 + lam integral (s^(q))**2 dx`` with ``q = penalty_order``; ``lam`` is
    chosen by generalized cross-validation, by the discrepancy rule for a known noise level, or given.

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Sample positions (distinct, any order) and values, finite; ``n >= 16``.
    smoothing : "gcv" or float or ("noise", sigma)
        ``"gcv"`` (default), a smoothing parameter ``lam >= 0``, or the known standard deviation of ``y``.
    intervals : int, optional
        Number of uniform knot intervals (default ``min(240, n // 4)``), >= 4.
    degree : int
        Spline degree (default 5, so that ``s'''`` is continuous), > ``penalty_order``.
    penalty_order : int
        Derivative order in the penalty (default 4), in [1, degree - 1].

    Returns
    -------
    LogSplineFit

    References
    ----------
    F. O'Sullivan, Stat. Sci. 1, 502 (1986); P. Craven & G. Wahba, Numer. Math. 31, 377 (1979);
    G. Wahba, J. R. Stat. Soc. B 45, 133 (1983).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.ndim != 1 or x.shape != y.shape:
        raise InputError(f"x and y must be 1D arrays of the same length, got shapes {x.shape} and {y.shape}")
    if x.size < _MIN_POINTS:
        raise InputError(f"the profile needs at least {_MIN_POINTS} usable points, got {x.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise InputError("x and y must be finite")
    degree = check_int("degree", degree, low=2, high=7)
    if not isinstance(penalty_order, (int, np.integer)) or not 1 <= penalty_order < degree:
        raise InputError(f"penalty_order must be an integer in [1, degree - 1] = [1, {degree - 1}], "
                         f"got {penalty_order!r}")
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    if np.any(np.diff(x) <= 0.0):
        raise InputError("x must not contain repeated positions")
    n = x.size
    if intervals is None:
        intervals = max(4, min(_MAX_INTERVALS, n // _POINTS_PER_INTERVAL))
    else:
        intervals = check_int("intervals", intervals, low=4)
    lo, hi = x[0], x[-1]
    inner = np.linspace(lo, hi, intervals + 1)
    knots = np.concatenate([np.full(degree, lo), inner, np.full(degree, hi)])
    b = BSpline.design_matrix(x, knots, degree)   # sparse, degree + 1 entries a row
    gram = (b.T @ b).toarray()
    omega = _penalty(knots, degree, penalty_order)
    # a vanishing ridge keeps the Gram matrix definite where a knot interval holds too few points
    gram_r = gram + 1e-12 * np.trace(gram) / gram.shape[0] * np.eye(gram.shape[0])
    # BLAS threads are the caller's choice (see the module docstring): no thread limits set here
    eig, u = _demmler_reinsch(knots, degree, penalty_order, gram_r, omega)
    z = u.T @ (b.T @ y)                         # coefficients of the fit in the eigenbasis
    scale = float(np.trace(gram) / max(np.trace(omega), 1e-300))

    def fit_of(lam):
        # the residual is formed explicitly (not from the eigen-sums): noise-free data need RSS ~ 1e-20
        shrink = 1.0 / (1.0 + lam * eig)
        coef = u @ (shrink * z)
        res = y - b @ coef
        return coef, float(res @ res), float(np.sum(shrink))

    rule = "given"
    if isinstance(smoothing, str):
        check_choice("smoothing", smoothing, ("gcv",))
        rule = "gcv"

        def gcv(t):
            _, rss, edf = fit_of(scale * 10.0 ** t)
            return n * rss / max(n - edf, 1e-9) ** 2

        grid = np.linspace(-16.0, 20.0, 73)
        vals = np.array([gcv(t) for t in grid])
        k = int(np.argmin(vals))
        lo_t, hi_t = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        best = minimize_scalar(gcv, bounds=(lo_t, hi_t), method="bounded", options={"xatol": 1e-3})
        t_best = best.x if best.fun <= vals[k] else grid[k]
        lam = scale * 10.0 ** t_best
        sigma = None
    elif isinstance(smoothing, tuple) and len(smoothing) == 2 and smoothing[0] == "noise":
        rule = "noise"
        sigma = check_real("smoothing noise sigma", smoothing[1], low=0.0)

        def discrepancy(t):
            _, rss, edf = fit_of(scale * 10.0 ** t)
            return rss - (n - edf) * sigma ** 2

        grid = np.linspace(-16.0, 20.0, 73)
        vals = np.array([discrepancy(t) for t in grid])
        sign = np.nonzero(np.diff(np.sign(vals)) > 0)[0]
        if sign.size == 0:
            t_best = grid[0] if vals[0] > 0 else grid[-1]
        else:
            j = int(sign[0])
            t_best = brentq(discrepancy, grid[j], grid[j + 1], xtol=1e-4)
        lam = scale * 10.0 ** t_best
    else:
        lam = check_real("smoothing", smoothing, low=0.0, low_open=False)
        sigma = None
    coef, rss, edf = fit_of(lam)
    if sigma is None:
        sigma = math.sqrt(rss / max(n - edf, 1.0))
    shrink = 1.0 / (1.0 + lam * eig)
    cov = sigma ** 2 * (u * shrink) @ u.T
    log.debug("log-profile spline: n=%d, intervals=%d, lam=%.3g (%s), edf=%.1f, sigma=%.3g",
              n, intervals, lam, rule, edf, sigma)
    return LogSplineFit(knots=knots, coefficients=coef, degree=int(degree), lam=float(lam), sigma=float(sigma),
                        edf=float(edf), covariance=cov, rule=rule)


@dataclass
class LocusResult:
    """Fields of the nonlocal law inferred from one velocity profile (all arrays of shape (n,)).

    Attributes
    ----------
    x : ndarray
        Positions used (sorted, ``v > 0``), in grain diameters.
    velocity : ndarray
        Smoothed speed ``exp(s(x))``.
    mu, pressure : ndarray
        Stress field at ``x`` (``P`` in units of the reference pressure).
    shear_rate, inertial_number, fluidity, local_fluidity : ndarray
        ``gamma_dot``, ``I = gamma_dot t_i(P)``, ``g = gamma_dot / mu`` and ``g_loc(mu, P)`` (eqs. 1, 3).
    laplacian_fluidity : ndarray
        ``laplacian(g)`` in the profile's metric.
    xi_squared, xi_squared_stderr : ndarray
        ``xi**2 = (g - g_loc) / laplacian(g)`` (eq. 5) and its standard error.
    informative : ndarray of bool
        Where ``xi**2 > 0`` and its relative standard error is at most the requested bound.
    metric : str
        ``"cartesian"`` or ``"polar"``.
    fit : LogSplineFit
        The spline of ``log v``.
    """

    x: np.ndarray
    velocity: np.ndarray
    mu: np.ndarray
    pressure: np.ndarray
    shear_rate: np.ndarray
    inertial_number: np.ndarray
    fluidity: np.ndarray
    local_fluidity: np.ndarray
    laplacian_fluidity: np.ndarray
    xi_squared: np.ndarray
    xi_squared_stderr: np.ndarray
    informative: np.ndarray
    metric: str
    fit: LogSplineFit
    info: dict = field(default_factory=dict)

    def columns(self) -> dict[str, np.ndarray]:
        """The columns of :data:`LOCUS_FIELDS` as a dict of arrays."""
        return {name: getattr(self, name) for name in LOCUS_FIELDS}

    def to_dataframe(self):
        """The fields as a :class:`pandas.DataFrame` (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.columns())

    def to_csv(self, path) -> None:
        """Write the fields as CSV with ``#`` header lines (method, smoothing, units); atomic."""
        lines = [f"# ngflow locus inferred from a velocity profile ({self.metric} metric)",
                 f"# smoothing: {json.dumps(self.info)}",
                 "# units: " + "; ".join(f"{k} [{u}]" for k, u in LOCUS_FIELDS.items()),
                 ",".join(LOCUS_FIELDS)]
        cols = self.columns()
        table = np.column_stack([np.asarray(c, dtype=float) for c in cols.values()])
        body = "\n".join(",".join(f"{v:.17g}" for v in row) for row in table)
        write_atomic(path, "\n".join(lines) + "\n" + body + "\n")


def _as_profile(name, values, n):
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise InputError(f"{name} must be a scalar or a 1D array of the length of x ({n}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr


def _stress_from_case(case: FlowCase, x, wall_stress):
    drive = case.drive()
    if drive.kind == "speed":
        if wall_stress is None:
            raise InputError("a wall-speed-driven case does not fix the stress: give wall_stress (S/P_wall > 0), "
                             "the measured driving-wall shear stress, or mu and pressure arrays")
        s = check_real("wall_stress", wall_stress, low=0.0)
    else:
        s = drive.value if wall_stress is None else check_real("wall_stress", wall_stress, low=0.0)
    return s * np.asarray(case.friction_shape(x), dtype=float), np.asarray(case.pressure(x), dtype=float)


def _xi_squared_terms(s1, s2, s3, x, mu, dmu, d2mu, ratio_local, polar):
    """``xi**2`` and ``laplacian(g)/g`` from the derivatives of ``s = log v`` (vectorised, ratio form)."""
    if polar:
        q, dq, d2q = 1.0 / x - s1, -1.0 / x ** 2 - s2, 2.0 / x ** 3 - s3
    else:
        q, dq, d2q = -s1, -s2, -s3
    # log g = s + log|q| - log mu
    l1 = s1 + dq / q - dmu / mu
    l2 = s2 + d2q / q - (dq / q) ** 2 - d2mu / mu + (dmu / mu) ** 2
    lap_over_g = l2 + l1 * l1 + (l1 / x if polar else 0.0)
    return (1.0 - ratio_local) / lap_over_g, lap_over_g


def infer_locus(x, velocity, *, mu=None, pressure=None, case: FlowCase | None = None, wall_stress=None,
                metric: str | None = None, material=None, smoothing="gcv", intervals: int | None = None,
                velocity_floor: float = 1e-9, wall_trim: float = 5.0,
                max_relative_error: float = 0.1) -> LocusResult:
    """Infer ``I(x)``, ``mu(x)``, ``g(x)``, ``g_loc(x)`` and ``xi**2 = (g - g_loc)/laplacian(g)`` from a profile.

    ``gamma_dot = |v'|`` (Cartesian) or ``|r (v/r)'|`` (polar); ``g = gamma_dot/mu``; ``g_loc`` from eq. (3);
    ``laplacian(g) = g''`` or ``(1/r)(r g')'``; derivatives from a GCV-smoothed quintic spline of ``log v``
    (see the module docstring for the method and for where ``xi**2`` is informative).

    Parameters
    ----------
    x, velocity : array_like, shape (n,)
        Positions (grain diameters; ``r/d`` for the polar metric) and speeds; points with ``v <= 0`` or
        non-finite values are dropped, at least 16 must remain.
    mu, pressure : array_like, shape (n,) or scalar, optional
        Stress field at ``x`` (``mu >= 0``, ``P > 0``, in units of the reference pressure); give these, or
    case : FlowCase, optional
        A flow case whose ``friction_shape`` and ``pressure`` give the field; a wall-speed-driven case also
        needs ``wall_stress``. Its metric and material are used unless given.
    wall_stress : float, optional
        The drive stress ``S`` (``mu = S * case.friction_shape(x)``).
    metric : {"cartesian", "polar"}, optional
        Geometry of the Laplacian (default the case's, else Cartesian).
    material : str or Material, optional
        For ``g_loc`` and ``t_i`` (default the case's, else ``"kk2012-disks"``), used in dimensionless form.
    smoothing, intervals
        Passed to :func:`fit_log_profile`.
    velocity_floor : float
        Points with ``v <= velocity_floor * max(v)`` are dropped, in [0, 1) (default 1e-9: below it a
        solver's velocities, formed by quadrature from the moving wall, carry rounding error).
    wall_trim : float
        Distance (grain diameters, >= 0, default 5) dropped inside each end of the retained points: at a
        fixed wall ``v -> 0`` and ``log v`` is singular (``v ~ cosh(u) - 1``, ``u`` the distance in units of
        ``xi``), which no smooth spline of ``log v`` follows within a few ``xi``; at a rough driving wall
        ``g = g_loc`` makes ``xi**2`` a 0/0 anyway.
    max_relative_error : float
        Bound on the relative standard error of ``xi**2`` for ``informative``, in (0, 1].

    Returns
    -------
    LocusResult

    Reference: Kamrin & Koval, PRL 108, 178301 (2012), eqs. (1), (3), (5) and Fig. 3(d).
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(velocity, dtype=float)
    if x.ndim != 1 or v.shape != x.shape:
        raise InputError(f"x and velocity must be 1D arrays of the same length, got shapes {x.shape} and {v.shape}")
    max_relative_error = check_real("max_relative_error", max_relative_error, low=0.0, high=1.0, high_open=False)
    if case is not None:
        if not isinstance(case, FlowCase):
            raise InputError(f"case must be a FlowCase (e.g. ngflow.AnnularShear), got {type(case).__name__}")
        if mu is not None or pressure is not None:
            raise InputError("give either case (with wall_stress if it is speed-driven) or mu and pressure, not both")
        metric = case.metric if metric is None else metric
        material = case.material if material is None else material
    elif mu is None:
        raise InputError("give the stress field: mu (and pressure, default 1) arrays, or a flow case")
    metric = "cartesian" if metric is None else metric
    check_choice("metric", metric, ("cartesian", "polar"))
    polar = metric == "polar"
    mat = rh.get_material(defaults.MATERIAL if material is None else material).dimensionless()
    velocity_floor = check_real("velocity_floor", velocity_floor, low=0.0, high=1.0, low_open=False)
    wall_trim = check_real("wall_trim", wall_trim, low=0.0, low_open=False)
    keep = np.isfinite(x) & np.isfinite(v) & (v > 0.0)
    if np.any(keep):
        keep &= v > velocity_floor * np.max(v[keep])
    if np.any(keep):
        lo, hi = np.min(x[keep]) + wall_trim, np.max(x[keep]) - wall_trim
        keep &= (x >= lo) & (x <= hi)
    if polar and np.any(x[keep] <= 0.0):
        raise InputError("the polar metric needs positions x = r/d > 0")
    if case is not None:
        mu_all, p_all = _stress_from_case(case, x, wall_stress)
    else:
        mu_all = _as_profile("mu", mu, x.size)
        p_all = _as_profile("pressure", 1.0 if pressure is None else pressure, x.size)
    if np.any(mu_all[keep] < 0.0):
        raise InputError("mu must be >= 0")
    if np.any(p_all[keep] <= 0.0):
        raise InputError("pressure must be > 0")
    order = np.argsort(x[keep], kind="stable")
    xs, vs = x[keep][order], v[keep][order]
    mus, ps = mu_all[keep][order], p_all[keep][order]
    fit = fit_log_profile(xs, np.log(vs), smoothing=smoothing, intervals=intervals)
    s = [fit(xs, nu) for nu in range(4)]
    mu_spl = make_interp_spline(xs, mus, k=3)
    dmu, d2mu = mu_spl.derivative(1)(xs), mu_spl.derivative(2)(xs)
    vel = np.exp(s[0])
    q = (1.0 / xs - s[1]) if polar else -s[1]
    gdot = np.abs(vel * q)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = gdot / mus
        g_loc = rh.local_fluidity(mus, ps, mat)
        ratio_local = g_loc / g
        xi2, lap_over_g = _xi_squared_terms(s[1], s[2], s[3], xs, mus, dmu, d2mu, ratio_local, polar)
        stderr = _xi_squared_stderr(fit, xs, s, mus, dmu, d2mu, g_loc, polar)
        rel = stderr / np.abs(xi2)
    # where the shear stress nearly vanishes (a chute's centre line) g = gamma_dot/mu is a 0/0, which the
    # first-order error estimate does not see
    stressed = mus >= _MIN_RELATIVE_STRESS * np.max(mus)
    informative = stressed & np.isfinite(xi2) & (xi2 > 0.0) & np.isfinite(rel) & (rel <= max_relative_error)
    info = {"method": "penalised quintic B-spline of log v, penalty on s''''", "rule": fit.rule,
            "lam": fit.lam, "sigma_log_v": fit.sigma, "edf": fit.edf, "intervals": int(fit.knots.size - 2 * fit.degree - 1),
            "points": int(xs.size), "velocity_floor": velocity_floor, "wall_trim": wall_trim,
            "max_relative_error": max_relative_error}
    return LocusResult(x=xs, velocity=vel, mu=mus, pressure=ps, shear_rate=gdot,
                       inertial_number=rh.inertial_number(gdot, ps, mat), fluidity=g, local_fluidity=g_loc,
                       laplacian_fluidity=lap_over_g * g, xi_squared=xi2, xi_squared_stderr=stderr,
                       informative=informative, metric=metric, fit=fit, info=info)


def _xi_squared_stderr(fit: LogSplineFit, xs, s, mus, dmu, d2mu, g_loc, polar):
    """First-order standard error of ``xi**2`` from the posterior covariance of the spline coefficients."""

    def xi2_of(s0, s1, s2, s3):
        vel = np.exp(s0)
        q = (1.0 / xs - s1) if polar else -s1
        g = np.abs(vel * q) / mus
        return _xi_squared_terms(s1, s2, s3, xs, mus, dmu, d2mu, g_loc / g, polar)[0]

    base = xi2_of(*s)
    jac = None
    for k in range(4):
        step = 1e-6 * np.maximum(1.0, np.abs(s[k]))
        shifted = list(s)
        shifted[k] = s[k] + step
        partial = (xi2_of(*shifted) - base) / step
        term = sparse.csr_array(partial[:, None] * fit.basis(xs, k))
        jac = term if jac is None else jac + term
    # jac has degree + 1 entries a row: a sparse product, not an (n x m) x (m x m) dense one
    var = np.asarray(jac.multiply(jac @ fit.covariance).sum(axis=1)).ravel()
    return np.sqrt(np.maximum(var, 0.0))


def locus_from_result(result, **options) -> LocusResult:
    """:func:`infer_locus` on a solved profile (a :class:`~ngflow.SteadyResult`): its x, velocity, mu, P, metric."""
    return infer_locus(result.x, result.velocity, mu=result.mu, pressure=result.pressure,
                       metric=result.case.metric, material=result.case.material, **options)
