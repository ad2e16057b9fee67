"""The constitutive law of nonlocal granular fluidity: a material and pure, vectorised functions.

Kamrin & Koval, Phys. Rev. Lett. 108, 178301 (2012), equations (1)-(5):

* local law, eq. (1): ``I = H(mu - mu_s) (mu - mu_s) / b`` with ``I = gamma_dot * t_i(P)``;
* granular fluidity, eq. (3): ``g = gamma_dot / mu`` and ``g_loc = I(mu) / (mu t_i(P))``;
* cooperativity length, eq. (4): ``xi = A d (c(mu) / |mu - mu_s|)**alpha``;
* steady nonlocal law, eq. (5): ``xi**2 laplacian(g) = g - g_loc``.

The inertial time ``t_i(P)`` is ``sqrt(m / P)`` for 2D disks (P a force per length) and
``d sqrt(rho_s / P)`` for 3D spheres. Nothing here knows about geometries or solvers. The functions use only the elementwise operations of
:mod:`ngflow.rheology._ops` (no ``np.divide(where=)``), so they evaluate on NumPy arrays and, with a
registered set of operations, on a finite-element library's coefficient functions.
"""

from __future__ import annotations

from ._ops import ops_for
from .material import Material

__all__ = [
    "inertial_time",
    "inertial_number",
    "local_friction",
    "local_inertial_number",
    "local_fluidity",
    "local_fluidity_derivatives",
    "cooperativity_length",
    "inverse_squared_cooperativity_length",
    "inverse_squared_cooperativity_length_derivative",
    "nonlocal_coefficients",
]

def inertial_time(pressure, material: Material):
    """Inertial time ``t_i``: ``sqrt(m/P)`` in 2D, ``d sqrt(rho_s/P)`` in 3D; shape of ``pressure``."""
    ops = ops_for(pressure)
    p = ops.asarray(pressure)
    if material.dimension == 2:
        return ops.sqrt(material.mass / p)
    return material.d * ops.sqrt(material.density / p)


def _rate(pressure, material: Material, ops):
    """``1 / t_i(P)``."""
    p = ops.asarray(pressure)
    if material.dimension == 2:
        return ops.sqrt(p / material.mass)
    return ops.sqrt(p / material.density) / material.d


def inertial_number(shear_rate, pressure, material: Material):
    """Inertial number ``I = gamma_dot t_i(P)`` (eq. 1 of the paper and its 3D form); broadcasts."""
    ops = ops_for(shear_rate, pressure)
    return ops.asarray(shear_rate) * inertial_time(pressure, material)


def local_friction(inertial, material: Material):
    """Local law ``mu(I) = mu_s + b I`` for ``I >= 0`` (the inverse of eq. 1 above yield)."""
    return material.mu_s + material.b * ops_for(inertial).asarray(inertial)


def local_inertial_number(mu, material: Material):
    """Eq. (1): ``I(mu) = H(mu - mu_s) (mu - mu_s) / b``, zero at and below yield."""
    ops = ops_for(mu)
    return ops.maximum(ops.asarray(mu) - material.mu_s, 0.0) / material.b


def local_fluidity(mu, pressure, material: Material):
    """Eq. (3): ``g_loc = H(mu - mu_s) (mu - mu_s) / (b mu t_i(P))``; zero at and below yield."""
    return local_fluidity_derivatives(mu, pressure, material)[0]


def local_fluidity_derivatives(mu, pressure, material: Material, excess=None):
    """``g_loc`` and its partial derivatives ``(g_loc, dg_loc/dmu, dg_loc/dP)``, each of the broadcast shape.

    Above yield ``dg_loc/dmu = mu_s / (b mu**2 t_i)`` and ``dg_loc/dP = g_loc / (2P)``; all three vanish
    at and below yield (the one-sided derivative from below is returned at ``mu = mu_s``).
    ``excess``, optional, is ``mu - mu_s`` computed by the caller without cancellation (for ``mu`` within
    rounding of ``mu_s``, as in the rate-independent limit); by default it is formed from ``mu``.
    """
    ops = ops_for(mu, pressure, excess)
    m = ops.asarray(mu)
    p = ops.asarray(pressure)
    e = (m - material.mu_s) if excess is None else ops.asarray(excess)
    g, dg_dmu = _local(m, p, e, material, ops)
    return g, dg_dmu, g / (2.0 * p)


def _local(m, p, e, material: Material, ops):
    """``(g_loc, dg_loc/dmu)`` from friction ``m``, pressure ``p`` and excess ``e = m - mu_s``."""
    # above yield mu > mu_s, so max(mu, mu_s) = mu there, and the factor H(e) or max(e, 0) makes every
    # other point zero: no division by a vanishing mu, and no branch
    mm = ops.maximum(m, material.mu_s)
    per_mu = _rate(p, material, ops) / (material.b * mm)   # rate / (b mu)
    return ops.maximum(e, 0.0) * per_mu, ops.heaviside(e) * (material.mu_s * per_mu / mm)


def cooperativity_length(mu, material: Material):
    """Eq. (4): ``xi = A d (c / |mu - mu_s|)**alpha`` with ``c = 1 + H(mu_s - mu)`` (kk2012) or 1 (hk2013);
    ``A`` is ``A_below`` below yield for the ``"split"`` form.

    Infinite at ``mu = mu_s``; solvers use :func:`inverse_squared_cooperativity_length`, which is finite.
    """
    inv = inverse_squared_cooperativity_length(mu, material)
    ops = ops_for(inv)
    if ops is ops_for():   # NumPy: infinity at mu_s is the answer, not an error
        import numpy as np

        with np.errstate(divide="ignore"):
            return 1.0 / np.sqrt(inv)
    return 1.0 / ops.sqrt(inv)


def inverse_squared_cooperativity_length(mu, material: Material):
    """``1/xi**2 = (|mu - mu_s| / c)**(2 alpha) / (A d)**2``: finite everywhere, zero at ``mu = mu_s``."""
    return inverse_squared_cooperativity_length_derivative(mu, material)[0]


def inverse_squared_cooperativity_length_derivative(mu, material: Material, excess=None):
    """``1/xi**2`` and its derivative with respect to ``mu``, each of the shape of ``mu``.

    ``1/xi**2 = f |mu - mu_s|**(2 alpha) / (A d)**2`` with ``f = c**(-2 alpha)`` below yield and 1 above, so
    the derivative is ``2 alpha (1/xi**2) / (mu - mu_s)``; it is set to zero at ``mu = mu_s`` itself (its value
    for ``alpha > 1/2``; the mean of the one-sided limits at 1/2; infinite for ``alpha < 1/2``).
    ``excess`` is as in :func:`local_fluidity_derivatives`.
    """
    ops = ops_for(mu, excess)
    e = (ops.asarray(mu) - material.mu_s) if excess is None else ops.asarray(excess)
    return _cooperativity(e, material, ops)


def _cooperativity(e, material: Material, ops):
    """``(1/xi**2, d(1/xi**2)/dmu)`` from the excess friction ``e = mu - mu_s``."""
    two_alpha = 2.0 * material.alpha
    k = ops.abs(e) ** two_alpha * (1.0 / (material.A * material.d) ** 2)
    below = material.subyield_scale   # 2**(-2 alpha) (kk2012), 1 (hk2013), (A / A_below)**2 (split)
    if below != 1.0:
        k = k * (1.0 + (below - 1.0) * ops.heaviside(-e))
    # at e = 0 exactly, k = 0 and the denominator is 1: the derivative is set to 0 there, without a branch
    dk = two_alpha * k / (e + (1.0 - ops.heaviside(ops.abs(e))))
    return k, dk


def nonlocal_coefficients(mu, pressure, material: Material, excess=None):
    """Everything the steady law needs at once: ``(1/xi**2, d(1/xi**2)/dmu, g_loc, dg_loc/dmu)``.

    :func:`inverse_squared_cooperativity_length_derivative` and :func:`local_fluidity_derivatives` at the
    same point (solvers call this in their inner loop). ``excess`` is ``mu - mu_s`` formed without
    cancellation, as there.
    """
    ops = ops_for(mu, pressure, excess)
    m = ops.asarray(mu)
    e = (m - material.mu_s) if excess is None else ops.asarray(excess)
    k, dk = _cooperativity(e, material, ops)
    gloc, dgloc = _local(m, ops.asarray(pressure), e, material, ops)
    return k, dk, gloc, dgloc
