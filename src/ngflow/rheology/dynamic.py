"""The fluidity equation in time: the paper's law relaxing, and the dynamic form of Henann & Kamrin (2014).

Both model forms (:attr:`Material.model <ngflow.rheology.Material>`) are written as one statement about the
Laplacian, ``lap g = (1/J) (J g')'``::

    lap g = m dg/dt + r(g, mu, P)

* ``"kk2012"`` (Kamrin & Koval 2012, eq. 5 relaxing): ``t0 dg/dt = xi**2 lap g - (g - g_loc)``, so
  ``m = t0 / xi**2`` and ``r = (g - g_loc) / xi**2`` (finite: ``1/xi**2`` vanishes at ``mu = mu_s``, where the
  law becomes ``lap g = 0``);
* ``"dynamic"`` (Henann & Kamrin, PRL 113, 178001 (2014); Kamrin & Henann, Soft Matter 11, 179 (2015)):
  ``t0 dg/dt = A**2 d**2 lap g - (mu_s - mu) g - b t_i(P) mu g**2``, so ``m = t0 / (A d)**2`` and
  ``r = ((mu_s - mu) g + b t_i mu g**2) / (A d)**2``; ``t_i = d sqrt(rho_s / P)`` in 3D and ``sqrt(m / P)`` for
  2D disks. ``g = 0`` is always a solution.

Here ``mu`` is ``|tau| / P`` (the laws take the signed friction and use its magnitude). At ``P = 0`` (a free
surface) ``t_i`` is infinite and so is the ``g**2`` coefficient; callers evaluate it at a positive pressure
(the solvers use the cell-averaged ``t_i`` next to such a node).

Where the steady states coincide and where they differ (with ``alpha = 1/2`` and ``xi_form = "hk2013"`` the
kk2012 form has the same length, ``xi**2 = (A d)**2 / |mu - mu_s|``; ``e = |mu| - mu_s``)::

    kk2012:   (A d)**2 lap g = |e| (g - g_loc)
    dynamic:  (A d)**2 lap g = -e g + b t_i |mu| g**2  =  e g (g - g_loc) / g_loc   (above yield)

* homogeneous flow (uniform ``mu`` and ``P``, no wall forcing): both give ``g = g_loc`` (and ``g = 0`` below
  yield);
* above yield they agree to first order in ``g - g_loc`` (the same linearisation), and below yield to first
  order in ``g`` (creep tails): they differ at second order, where nonlocality is strong;
* with walls ``g = 0`` or zero flux, the dynamic form has the rest state ``g = 0`` and flows only above a
  size-dependent threshold (e.g. ``H_stop`` on an incline); the kk2012 form flows wherever ``mu > mu_s``
  somewhere, at any size;
* in time, a homogeneous kk2012 state relaxes at the rate ``1/t0``; the dynamic form starts up logistically at
  the rate ``(mu - mu_s)/t0`` (:func:`homogeneous_fluidity`).

The functions use only the operations of :mod:`ngflow.rheology._ops` (as :mod:`ngflow.rheology.laws`), except
the closed-form references :func:`homogeneous_fluidity`, which are NumPy.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._ops import ops_for
from .laws import inertial_time, nonlocal_coefficients
from .material import Material

__all__ = ["FluidityTerms", "fluidity_terms", "fluidity_terms_split", "diffusivity", "g_squared_coefficient",
           "dynamic_fluidity_rate",
           "homogeneous_fluidity", "linear_growth_rate"]


class FluidityTerms(NamedTuple):
    """``lap g = mass * dg/dt + source``; derivatives with respect to ``g`` and to the signed ``mu``."""

    mass: object
    source: object
    dsource_dg: object
    dsource_dmu: object
    dmass_dmu: object


def diffusivity(material: Material) -> float:
    """``(A d)**2``: the coefficient of ``lap g`` in the dynamic form."""
    return (material.A * material.d) ** 2


def g_squared_coefficient(mu, pressure, material: Material):
    """``b t_i(P) |mu|``: the coefficient of ``g**2`` in the dynamic form (infinite at ``P = 0``)."""
    ops = ops_for(mu, pressure)
    return material.b * ops.abs(ops.asarray(mu)) * inertial_time(pressure, material)


def _sign(mu, ops):
    return 1.0 * ops.heaviside(mu) - 1.0 * ops.heaviside(-mu)


def fluidity_terms(g, mu, pressure, material: Material, excess=None) -> FluidityTerms:
    """The material's fluidity equation as ``lap g = m dg/dt + r(g, mu, P)`` (see the module docstring).

    kk2012: ``m = t0/xi**2``, ``r = (g - g_loc)/xi**2``; dynamic: ``m = t0/(A d)**2``,
    ``r = ((mu_s - |mu|) g + b t_i |mu| g**2) / (A d)**2``.

    Parameters
    ----------
    g, mu, pressure : array_like
        Fluidity, signed friction ``tau/P`` and pressure (broadcast together); ``pressure > 0`` for the
        dynamic form.
    material : Material
    excess : array_like, optional
        ``|mu| - mu_s`` formed by the caller without cancellation.

    Returns
    -------
    FluidityTerms
        ``(mass, source, dsource_dg, dsource_dmu, dmass_dmu)``, each of the broadcast shape; the ``mu``
        derivatives are with respect to the signed ``mu`` (zero at ``mu = 0``).

    References
    ----------
    Kamrin & Koval, PRL 108, 178301 (2012), eq. (5); Henann & Kamrin, PRL 113, 178001 (2014).
    """
    ops = ops_for(g, mu, pressure, excess)
    gg = ops.asarray(g)
    m = ops.asarray(mu)
    a = ops.abs(m)
    sign = _sign(m, ops)
    e = (a - material.mu_s) if excess is None else ops.asarray(excess)
    if material.model == "dynamic":
        inv = 1.0 / diffusivity(material)
        t_i = inertial_time(pressure, material)
        beta = material.b * a * t_i
        source = (beta * gg - e) * gg * inv
        dsource_dg = (2.0 * beta * gg - e) * inv
        dsource_dmu = sign * (material.b * t_i * gg - 1.0) * gg * inv
        mass = material.t0 * inv + 0.0 * gg
        return FluidityTerms(mass, source, dsource_dg, dsource_dmu, 0.0 * mass)
    k, dk, gl, dgl = nonlocal_coefficients(a, pressure, material, e)
    source = k * (gg - gl)
    return FluidityTerms(material.t0 * k + 0.0 * gg, source, k + 0.0 * gg, sign * (dk * (gg - gl) - k * dgl),
                         sign * material.t0 * dk + 0.0 * gg)


def fluidity_terms_split(g, mu, material: Material, excess=None):
    """The source split by its pressure dependence: ``r(g, mu, P) = r_0 + r_1 (P / P_1)**q``.

    The law depends on ``P`` only through ``t_i(P) = t_i(P_1) (P/P_1)**(-1/2)`` (``P_1 = 1``), so the
    dynamic form has ``r_0 = (mu_s - |mu|) g / (A d)**2``, ``r_1 = b t_i(1) |mu| g**2 / (A d)**2``, ``q = -1/2``,
    and the kk2012 form ``r_0 = g / xi**2``, ``r_1 = -g_loc(mu, 1) / xi**2``, ``q = +1/2``. A solver whose
    pressure vanishes at a free surface integrates ``(P/P_1)**q`` exactly against its basis (the factor is
    singular or not smooth there) and evaluates ``r_0``, ``r_1`` at the nodes.

    Returns
    -------
    (FluidityTerms, FluidityTerms, float)
        The regular part (with the mass), the part multiplying ``(P/P_1)**q`` (mass zero), and ``q``.
    """
    ops = ops_for(g, mu, excess)
    gg = ops.asarray(g)
    m = ops.asarray(mu)
    a = ops.abs(m)
    sign = _sign(m, ops)
    e = (a - material.mu_s) if excess is None else ops.asarray(excess)
    zero = 0.0 * gg
    if material.model == "dynamic":
        inv = 1.0 / diffusivity(material)
        t1 = inertial_time(1.0, material)
        regular = FluidityTerms(material.t0 * inv + zero, -e * gg * inv, -e * inv + zero, -sign * gg * inv, zero)
        beta1 = material.b * a * t1 * inv
        singular = FluidityTerms(zero, beta1 * gg * gg, 2.0 * beta1 * gg, sign * material.b * t1 * inv * gg * gg,
                                 zero)
        return regular, singular, -0.5
    k, dk, gl, dgl = nonlocal_coefficients(a, 1.0, material, e)
    regular = FluidityTerms(material.t0 * k + zero, k * gg, k + zero, sign * dk * gg, sign * material.t0 * dk + zero)
    singular = FluidityTerms(zero, -k * gl + zero, zero, -sign * (dk * gl + k * dgl) + zero, zero)
    return regular, singular, 0.5


def dynamic_fluidity_rate(g, laplacian, mu, pressure, material: Material):
    """``dg/dt = [A**2 d**2 lap g - (mu_s - |mu|) g - b t_i(P) |mu| g**2] / t0`` (the dynamic form).

    ``g``, ``laplacian`` (``lap g``), ``mu`` and ``pressure`` broadcast together. Reference: Henann & Kamrin,
    PRL 113, 178001 (2014), eq. (2).
    """
    ops = ops_for(g, laplacian, mu, pressure)
    gg = ops.asarray(g)
    a = ops.abs(ops.asarray(mu))
    return (diffusivity(material) * ops.asarray(laplacian) - (material.mu_s - a) * gg
            - g_squared_coefficient(mu, pressure, material) * gg * gg) / material.t0


def homogeneous_fluidity(t, g0, mu, pressure, material: Material):
    """Exact ``g(t)`` of a homogeneous state (``lap g = 0``) at fixed ``mu`` and ``P``, from ``g(0) = g0``.

    dynamic form, ``t0 g' = e g - beta g**2`` (``e = |mu| - mu_s``, ``beta = b t_i |mu|``), a logistic
    (Bernoulli) equation::

        g(t) = g0 exp(e t/t0) / [1 + beta g0 (exp(e t/t0) - 1) / e]

    i.e. ``g_loc / [1 + (g_loc/g0 - 1) exp(-e t/t0)]`` above yield, decay as ``exp(-(mu_s - |mu|) t/t0)``
    for small ``g`` below yield, and ``g0 / (1 + beta g0 t/t0)`` at ``e = 0``. kk2012 form:
    ``g(t) = g_loc + (g0 - g_loc) exp(-t/t0)``. NumPy only (a reference solution, not a law); broadcasts.
    """
    t = np.asarray(t, dtype=float)
    g0 = np.asarray(g0, dtype=float)
    a = np.abs(np.asarray(mu, dtype=float))
    e = a - material.mu_s
    if material.model != "dynamic":
        from .laws import local_fluidity

        gl = local_fluidity(a, pressure, material)
        return gl + (g0 - gl) * np.exp(-t / material.t0)
    beta = material.b * a * inertial_time(pressure, material)
    s = t / material.t0
    # (exp(e s) - 1)/e, finite as e -> 0
    ratio = np.where(e != 0.0, np.expm1(e * s) / np.where(e != 0.0, e, 1.0), s)
    return g0 * np.exp(e * s) / (1.0 + beta * g0 * ratio)


def linear_growth_rate(mu, wavenumber, material: Material):
    """Growth rate ``sigma`` of a small perturbation ``exp(sigma t) cos(k x)`` of the homogeneous state.

    dynamic form, about rest (``g = 0``): ``sigma = [(|mu| - mu_s) - A**2 d**2 k**2] / t0`` (positive: the
    rest state is unstable and flow starts). kk2012 form, about ``g_loc``:
    ``sigma = -(1 + xi**2 k**2) / t0`` (always negative: its steady state is unique), ``-inf`` at
    ``mu = mu_s``. ``mu`` and ``wavenumber`` broadcast.
    """
    ops = ops_for(mu, wavenumber)
    a = ops.abs(ops.asarray(mu))
    k2 = ops.asarray(wavenumber) ** 2
    if material.model == "dynamic":
        return ((a - material.mu_s) - diffusivity(material) * k2) / material.t0
    kxi = nonlocal_coefficients(a, 1.0, material)[0]
    with np.errstate(divide="ignore"):
        return -(1.0 + k2 / kxi) / material.t0
