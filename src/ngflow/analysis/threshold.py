"""Flow thresholds of the dynamic form: where the rest state g = 0 loses stability.

Linearised about rest, the dynamic form (:mod:`ngflow.rheology.dynamic`) is
``t0 dg/dt = A**2 d**2 lap g + (|mu(x)| - mu_s) g``; with fluidity conditions ``g = 0`` or zero flux at the
walls, small perturbations grow at ``-lambda_1 / t0``, where ``lambda_1`` is the smallest eigenvalue of::

    L g = -A**2 d**2 (1/J) (J g')' - (|mu(x)| - mu_s) g,        J = 1 (Cartesian) or x (polar)

The flowing branch appears where ``lambda_1`` crosses zero (the onset is supercritical: the ``g**2`` term
saturates the growing mode, so the flowing state grows continuously from rest). ``lambda_1`` is computed on a
uniform mesh by the symmetric second-order finite-volume discretisation (half cells at zero-flux ends) and
Richardson-extrapolated from ``n`` and ``2n - 1`` nodes (fourth order), with
:func:`scipy.linalg.eigh_tridiagonal`; the critical load is the root of ``lambda_1`` found by Brent's method.

With ``g = g_loc`` at a wall whose friction exceeds ``mu_s`` the wall always drives flow (no threshold); the
kk2012 form has no rest state wherever ``g_loc > 0``. Closed forms for a uniform ``mu`` (an inclined layer):
``H_stop = c A d / sqrt(tan(theta) - mu_s)`` with ``c = pi/2`` (``g = 0`` at one end, zero flux at the other),
``pi`` (``g = 0`` at both) and ``0`` (zero flux at both: no size effect).

References: Kamrin & Henann, Soft Matter 11, 179 (2015); Henann & Kamrin, PRL 113, 178001 (2014).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.linalg import eigh_tridiagonal
from scipy.optimize import brentq

from .. import defaults
from ..cases.base import FlowCase, FluidityBC
from ..errors import ConvergenceError, InputError, check_int, check_real
from ..rheology import get_material

__all__ = ["EigenProblem", "smallest_eigenvalue", "growth_rate", "critical_value", "stopping_height",
           "stopping_height_formula", "arrests", "stopping_height_by_arrest", "critical_weight",
           "critical_wall_friction", "ThresholdCurve",
           "threshold_curve", "flow_rule", "DEFAULT_POINTS"]

#: nodes of the coarser of the two meshes of the Richardson pair (lambda_1 relative error ~1e-10)
DEFAULT_POINTS = 400


@dataclass(frozen=True)
class EigenProblem:
    """The linearised operator about rest on ``[a, b]``: ``excess(x) = |mu(x)| - mu_s``, ``A d``, the metric and
    the kind (``"zero"``: ``g = 0``, ``"flux"``: zero flux) of each end."""

    a: float
    b: float
    excess: Callable
    length: float
    polar: bool = False
    ends: tuple = ("zero", "flux")

    @classmethod
    def from_case(cls, case: FlowCase, stress: float | None = None) -> "EigenProblem":
        """The operator of a case at drive stress ``stress`` (default: the case's given or prescribed one),
        ``mu = stress * friction_shape``."""
        drive = case.drive()
        if stress is None and drive.kind == "speed":
            raise InputError("a flow threshold is a stress (or weight) at which flow appears: give the case a "
                             "wall_stress, not a wall_speed")
        mat = case.material.dimensionless()
        a, b = case.interval()
        s = drive.value if stress is None else stress
        return cls(a, b, _Excess(case, s, mat.mu_s), mat.A * mat.d, case.metric == "polar",
                   tuple(_end_kind(bc) for bc in case.boundary_conditions()))


class _Excess:
    """``|S friction_shape(x)| - mu_s`` (a class, so that problems pickle)."""

    def __init__(self, case, s, mu_s):
        self.case, self.s, self.mu_s = case, s, mu_s

    def __call__(self, x):
        return np.abs(self.s * np.asarray(self.case.friction_shape(x), dtype=float)) - self.mu_s


def _end_kind(bc) -> str:
    bc = FluidityBC.parse(bc)
    if bc.kind in ("zero_flux", "symmetry"):
        return "flux"
    if bc.kind == "value" and bc.value == 0.0:
        return "zero"
    raise InputError(f"a flow threshold needs g = 0 or zero-flux walls; a {bc.kind!r} wall"
                     f"{'' if bc.value is None else f' (g = {bc.value:g})'} drives flow at any load above yield")


def _lowest(problem: EigenProblem, n: int) -> float:
    """Smallest eigenvalue of the finite-volume operator on ``n`` uniform nodes (second order)."""
    x = np.linspace(problem.a, problem.b, n)
    h = x[1] - x[0]
    jac = x if problem.polar else np.ones(n)
    jmid = 0.5 * (x[1:] + x[:-1]) if problem.polar else np.ones(n - 1)
    vol = np.full(n, h)
    vol[[0, -1]] = 0.5 * h
    mass = jac * vol
    a2 = problem.length ** 2
    e = np.asarray(problem.excess(x), dtype=float)
    diag = a2 * (np.concatenate([[0.0], jmid]) + np.concatenate([jmid, [0.0]])) / h - e * mass
    off = -a2 * jmid / h
    keep = np.ones(n, dtype=bool)
    if problem.ends[0] == "zero":
        keep[0] = False
    if problem.ends[1] == "zero":
        keep[-1] = False
    idx = np.nonzero(keep)[0]
    d = diag[idx] / mass[idx]
    o = off[idx[:-1]] / np.sqrt(mass[idx[:-1]] * mass[idx[1:]])
    return float(eigh_tridiagonal(d, o, eigvals_only=True, select="i", select_range=(0, 0),
                                  check_finite=False)[0])


def smallest_eigenvalue(problem, points: int = DEFAULT_POINTS) -> float:
    """``lambda_1`` of ``-A**2 d**2 (1/J)(J g')' - (|mu| - mu_s) g`` with the problem's end conditions.

    Parameters
    ----------
    problem : EigenProblem or FlowCase
        A case with a given or prescribed stress and ``g = 0`` / zero-flux walls, or the operator itself.
    points : int
        Nodes of the coarser mesh (>= 5); the result is extrapolated from ``points`` and ``2 points - 1``.

    Returns
    -------
    float
        ``lambda_1`` (units of the friction); ``< 0``: rest is unstable and the flowing branch exists.
    """
    if isinstance(problem, FlowCase):
        problem = EigenProblem.from_case(problem)
    points = check_int("points", points, low=5, high=1_000_000)
    coarse = _lowest(problem, points)
    fine = _lowest(problem, 2 * points - 1)
    return (4.0 * fine - coarse) / 3.0


def growth_rate(problem, t0: float = 1.0, points: int = DEFAULT_POINTS) -> float:
    """``sigma_1 = -lambda_1 / t0``: the growth rate of the most unstable perturbation of rest."""
    return -smallest_eigenvalue(problem, points) / check_real("t0", t0, low=0.0)


def critical_value(problem_of: Callable, low: float, high: float, *, points: int = DEFAULT_POINTS,
                   rtol: float = 1e-12, expand: float = 2.0, max_expand: int = 60) -> float:
    """The parameter ``p`` in ``[low, ...)`` at which ``lambda_1(problem_of(p))`` crosses zero.

    ``lambda_1`` must be >= 0 at ``low`` (rest stable); ``high`` is multiplied by ``expand`` until
    ``lambda_1 < 0`` (at most ``max_expand`` times), then Brent's method finds the root to ``rtol``.
    Returns ``low`` when ``lambda_1(low) = 0`` to rounding and ``inf`` when no load up to the last ``high`` destabilises
    rest.
    """
    def lam(p):
        return smallest_eigenvalue(problem_of(p), points)

    points = check_int("points", points, low=5, high=1_000_000)

    f_low, f_high = lam(low), lam(high)
    ref = problem_of(low)
    ref = EigenProblem.from_case(ref) if isinstance(ref, FlowCase) else ref
    # eigenvalues are exact to ~eps times the matrix norm, (A d / h)**2 on the finer mesh
    noise = 1e-13 * (ref.length * (2 * points - 2) / (ref.b - ref.a)) ** 2
    if abs(f_low) <= noise:     # at the bracket's end to rounding (no size effect)
        return float(low)
    if f_low < 0.0:
        raise InputError(f"rest is already unstable at the lower end {low:g} of the search")
    for _ in range(max_expand):
        if f_high < 0.0:
            break
        low, high = high, high * expand
        f_high = lam(high)
    else:
        return math.inf
    return float(brentq(lam, low, high, xtol=1e-300, rtol=max(rtol, 4 * np.finfo(float).eps)))


def _layer(angle, material, base, surface):
    mat = get_material(material).dimensionless()
    angle = check_real("angle", angle, low=0.0, high=90.0)
    excess = math.tan(math.radians(angle)) - mat.mu_s
    if excess <= 0.0:
        raise InputError(f"angle must exceed atan(mu_s) = {math.degrees(math.atan(mat.mu_s)):.6g} degrees for a "
                         f"layer to flow at any thickness; got {angle:g}")
    return mat, excess, (_end_kind(base), _end_kind(surface))


def stopping_height(angle: float, material="glass-beads-dynamic", base=0.0, surface="zero_flux", *,
                    points: int = DEFAULT_POINTS) -> float:
    """``H_stop(theta)``: the thickness below which an inclined layer rests, from ``lambda_1(H) = 0``.

    ``lambda_1`` of ``-A**2 d**2 g'' - (tan(theta) - mu_s) g`` on ``[0, H]`` with the given base and surface
    conditions (``0.0``: ``g = 0``; ``"zero_flux"``), in grain diameters; 0 when both are zero flux (no size
    effect). Compare :func:`stopping_height_formula`.
    """
    mat, excess, ends = _layer(angle, material, base, surface)
    if ends == ("flux", "flux"):
        return 0.0
    length = mat.A * mat.d

    def problem(height):
        return EigenProblem(0.0, height, _Uniform(excess), length, False, ends)

    return critical_value(problem, 1e-3 * length, length, points=points)


class _Uniform:
    def __init__(self, value):
        self.value = value

    def __call__(self, x):
        return np.full(np.shape(x), self.value)


def stopping_height_formula(angle: float, material="glass-beads-dynamic", base=0.0, surface="zero_flux") -> float:
    """``H_stop = c A d / sqrt(tan(theta) - mu_s)``: ``c = pi/2`` for one ``g = 0`` end and one zero-flux end,
    ``pi`` for two ``g = 0`` ends, 0 for two zero-flux ends (Kamrin & Henann 2015)."""
    mat, excess, ends = _layer(angle, material, base, surface)
    c = {("zero", "flux"): 0.5 * math.pi, ("flux", "zero"): 0.5 * math.pi, ("zero", "zero"): math.pi,
         ("flux", "flux"): 0.0}[ends]
    return c * mat.A * mat.d / math.sqrt(excess)


def arrests(case: FlowCase, t_end: float = 100.0, *, seed: float = 1e-8, points: int = 40, rtol: float = 1e-6) -> bool:
    """Whether a small fluidity perturbation of rest decays in a transient run of ``case`` (dynamic form).

    The run starts at rest in static equilibrium with ``g = seed * s (2 - s)``, ``s`` the distance from the
    first ``g = 0`` wall over the cell size (zero flux at the far end; ``g = seed`` if no wall fixes g), and the
    fluidity's largest value at ``t_end`` is compared with that at ``t_end / 2``, when the slowest mode leads:
    growth means the layer starts to flow (H > H_stop), decay that it arrests.
    """
    from ..solvers.transient import TransientState, solve_transient
    from ..solvers.dynamic import case_mesh

    x = case_mesh(case, check_int("points", points, low=5), defaults.WALL_SPACING)
    a, b = case.interval()
    kinds = [_end_kind(bc) for bc in case.boundary_conditions()]
    if kinds[0] == "zero":
        s = (x - a) / (b - a)
    elif kinds[1] == "zero":
        s = (b - x) / (b - a)
    else:
        s = np.ones_like(x)
    g0 = seed * s * (2.0 - s) if kinds != ["flux", "flux"] else seed * np.ones_like(x)
    rest = TransientState(0.0, np.zeros(x.size), g0, np.ones(x.size - 1))
    res = solve_transient(case, t_end, mesh=x, initial=rest, rtol=rtol, save_times=[0.0, 0.5 * t_end, t_end],
                          atol={"fluidity": 1e-6 * seed})
    if not res.success:
        raise InputError(f"the transient run of the arrest test failed: {res.message}")
    return bool(np.max(res.fluidity[-1]) < np.max(res.fluidity[1]))


def stopping_height_by_arrest(angle: float, material="glass-beads-dynamic", base=0.0, surface="zero_flux", *,
                              bracket=(1.0, 10.0), tol: float = 1e-3, t_end: float = 200.0, points: int = 40) -> float:
    """``H_stop`` by bisection on arrest in transient runs (:func:`arrests` on an :class:`InclinedLayer`), to a
    relative ``tol``: an independent check of :func:`stopping_height` through the full transient solver."""
    from ..cases.incline import InclinedLayer

    lo, hi = (check_real("bracket[0]", bracket[0], low=0.0), check_real("bracket[1]", bracket[1], low=0.0))
    mat = get_material(material)

    def stops(height):
        return arrests(InclinedLayer(thickness=height, angle=angle, material=mat, base=base, surface=surface),
                       t_end, points=points)

    if not (stops(lo) and not stops(hi)):
        raise InputError(f"bracket [{lo:g}, {hi:g}] d does not contain H_stop (the thin end must arrest, the "
                         f"thick end flow)")
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if stops(mid):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def critical_weight(width: float, material="glass-beads-dynamic", wall=0.0, *,
                    points: int = DEFAULT_POINTS) -> float:
    """The weight density ``w_c`` above which a vertical chute of width ``W`` flows (``mu = w |x|``, the wall
    friction ``w W / 2``), for a ``g = 0`` or zero-flux wall; ``w_c W / 2 -> mu_s`` as ``W -> inf``."""
    from ..cases import VerticalChute

    mat = get_material(material)
    _end_kind(wall)
    reference = VerticalChute(width=width, weight=1.0, material=mat, wall=wall)   # friction_shape = |x|
    w_y = 2.0 * mat.mu_s / reference.width
    return critical_value(lambda w: EigenProblem.from_case(reference, stress=w), w_y, 2.0 * w_y, points=points)


def critical_wall_friction(height: float, weight: float = 0.0, material="glass-beads-dynamic", top_wall=0.0,
                           bottom_wall=0.0, *, points: int = DEFAULT_POINTS) -> float:
    """The wall friction ``S_c`` (shear stress over the moving wall's pressure) above which a planar cell of
    height ``H`` with gravity (``mu = S / (1 + w y)``) flows, for ``g = 0`` or zero-flux walls.

    Without gravity: ``S_c = mu_s + c**2 A**2 d**2 / H**2`` with ``c = pi`` (two ``g = 0`` walls), ``pi/2``
    (one) or 0 (none).
    """
    from ..cases import PlanarShear

    mat = get_material(material)
    for bc in (top_wall, bottom_wall):
        _end_kind(bc)
    reference = PlanarShear(height=height, weight=weight, wall_stress=1.0, material=mat, top_wall=top_wall,
                            bottom_wall=bottom_wall)
    return critical_value(lambda s: EigenProblem.from_case(reference, stress=s), mat.mu_s, 2.0 * mat.mu_s,
                          points=points)


@dataclass
class ThresholdCurve:
    """A threshold against a size or an angle: ``parameter`` (name, units) -> ``critical`` (name, units), with
    the closed form where one exists (NaN otherwise)."""

    geometry: str
    parameter: str
    parameter_units: str
    values: np.ndarray
    critical_name: str
    critical_units: str
    critical: np.ndarray
    formula: np.ndarray
    attrs: dict = field(default_factory=dict)

    def to_dataframe(self):
        import pandas as pd

        return pd.DataFrame({self.parameter: self.values, self.critical_name: self.critical,
                             f"{self.critical_name}_formula": self.formula})

    def to_xarray(self):
        import xarray as xr

        coords = {self.parameter: (self.parameter, self.values, {"units": self.parameter_units})}
        data = {self.critical_name: (self.parameter, self.critical, {"units": self.critical_units}),
                f"{self.critical_name}_formula": (self.parameter, self.formula, {"units": self.critical_units})}
        attrs = {"geometry": self.geometry, **{k: v for k, v in self.attrs.items() if v is not None}}
        return xr.Dataset(data, coords=coords, attrs=attrs)


def threshold_curve(geometry: str, values, *, material="glass-beads-dynamic", points: int = DEFAULT_POINTS,
                    **conditions) -> ThresholdCurve:
    """Thresholds over a sweep: ``"incline"`` (``values`` = angles in degrees -> ``H_stop``; conditions
    ``base``, ``surface``), ``"chute"`` (widths -> critical weight; ``wall``) or ``"planar"`` (heights ->
    critical wall friction; ``weight``, ``top_wall``, ``bottom_wall``)."""
    values = np.atleast_1d(np.asarray(values, dtype=float))
    if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values)):
        raise InputError("values must be a non-empty 1D sequence of finite numbers")
    mat = get_material(material)
    attrs = {"material": mat.name or "custom", "points": points,
             **{k: str(v) for k, v in conditions.items()}}
    if geometry == "incline":
        base, surface = conditions.get("base", 0.0), conditions.get("surface", "zero_flux")
        crit = [stopping_height(a, mat, base, surface, points=points) for a in values]
        formula = [stopping_height_formula(a, mat, base, surface) for a in values]
        return ThresholdCurve("incline", "angle", "degree", values, "H_stop", "d", np.array(crit),
                              np.array(formula), attrs)
    if geometry == "chute":
        wall = conditions.get("wall", 0.0)
        crit = [critical_weight(w, mat, wall, points=points) for w in values]
        return ThresholdCurve("chute", "width", "d", values, "critical_weight", "P_wall/d", np.array(crit),
                              np.full(values.size, np.nan), attrs)
    if geometry == "planar":
        weight = conditions.get("weight", 0.0)
        top, bottom = conditions.get("top_wall", 0.0), conditions.get("bottom_wall", 0.0)
        crit = [critical_wall_friction(h, weight, mat, top, bottom, points=points) for h in values]
        formula = np.full(values.size, np.nan)
        if weight == 0.0:
            c = {("zero", "zero"): math.pi, ("zero", "flux"): 0.5 * math.pi, ("flux", "zero"): 0.5 * math.pi,
                 ("flux", "flux"): 0.0}[(_end_kind(top), _end_kind(bottom))]
            m = mat.dimensionless()
            formula = m.mu_s + (c * m.A * m.d / values) ** 2
        return ThresholdCurve("planar", "height", "d", values, "critical_wall_friction", "-", np.array(crit),
                              np.asarray(formula, dtype=float), attrs)
    raise InputError(f"geometry must be one of 'incline', 'chute', 'planar', got {geometry!r}")


def flow_rule(angle: float, ratios, *, packing_fraction: float = 0.6, material="glass-beads-dynamic",
              points: int = 600) -> dict:
    """Pouliquen's flow rule: the depth-averaged Froude number ``u_mean / sqrt(g H)`` of steady layers at
    ``H = ratio * H_stop(theta)``.

    In the inclined layer's units (stresses ``rho_b g d``, velocities ``d / t_i`` at that stress, so a speed of
    1 is ``sqrt(phi g d)``), ``Fr = (flux / H) sqrt(phi d / H)`` with ``phi = rho_b / rho_s`` the packing
    fraction. Pouliquen (1999) found ``Fr = beta H / H_stop`` with ``beta`` ~ 0.136 for glass beads; the
    thick-layer limit of the linear local law is ``Fr = (2/5) I sqrt(phi cos theta) H`` with
    ``I = (tan theta - mu_s) / b`` (Bagnold), which does not collapse across angles.

    Returns ``{"ratio", "thickness", "froude", "bagnold_froude", "status"}`` (arrays over ``ratios``); a layer
    at rest has ``froude = 0``.
    """
    from ..cases import InclinedLayer
    from ..solvers import solve

    phi = check_real("packing_fraction", packing_fraction, low=0.0, high=1.0, high_open=False)
    mat = get_material(material)
    h_stop = stopping_height(angle, mat)
    ratios = np.asarray(ratios, dtype=float)
    theta = np.radians(angle)
    local_i = (np.tan(theta) - mat.mu_s) / mat.b
    out = {"ratio": ratios, "thickness": ratios * h_stop, "froude": np.zeros(ratios.size),
           "bagnold_froude": 0.4 * local_i * np.sqrt(phi * np.cos(theta)) * ratios * h_stop,
           "status": np.zeros(ratios.size, dtype=int), "h_stop": h_stop}
    for i, h in enumerate(out["thickness"]):
        res = solve(InclinedLayer(thickness=float(h), angle=float(angle), material=mat), points=points)
        if not res.success:
            raise ConvergenceError(f"the inclined layer H = {h:g} d at {angle:g} deg: {res.message}")
        out["status"][i] = res.status
        flux = res.scalars["flux"] if res.status != 20 else 0.0
        out["froude"][i] = flux / h * np.sqrt(phi / h)
    return out
