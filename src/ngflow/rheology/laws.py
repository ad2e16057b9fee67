"""The constitutive law of nonlocal granular fluidity: a material and pure, vectorised functions.

Kamrin & Koval, Phys. Rev. Lett. 108, 178301 (2012), equations (1)-(5):

* local law, eq. (1): ``I = H(mu - mu_s) (mu - mu_s) / b`` with ``I = gamma_dot * t_i(P)``;
* granular fluidity, eq. (3): ``g = gamma_dot / mu`` and ``g_loc = I(mu) / (mu t_i(P))``;
* cooperativity length, eq. (4): ``xi = A d (c(mu) / |mu - mu_s|)**alpha``;
* steady nonlocal law, eq. (5): ``xi**2 laplacian(g) = g - g_loc``.

The inertial time ``t_i(P)`` is ``sqrt(m / P)`` for 2D disks (P a force per length) and
``d sqrt(rho_s / P)`` for 3D spheres. Nothing here knows about geometries or solvers.
"""

from __future__ import annotations

import numpy as np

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

def _arr(x):
    return np.asarray(x, dtype=float)


def inertial_time(pressure, material: Material):
    """Inertial time ``t_i``: ``sqrt(m/P)`` in 2D, ``d sqrt(rho_s/P)`` in 3D; shape of ``pressure``."""
    p = _arr(pressure)
    if material.dimension == 2:
        return np.sqrt(material.mass / p)
    return material.d * np.sqrt(material.density / p)


def inertial_number(shear_rate, pressure, material: Material):
    """Inertial number ``I = gamma_dot t_i(P)`` (eq. 1 of the paper and its 3D form); broadcasts."""
    return _arr(shear_rate) * inertial_time(pressure, material)


def local_friction(inertial, material: Material):
    """Local law ``mu(I) = mu_s + b I`` for ``I >= 0`` (the inverse of eq. 1 above yield)."""
    i = _arr(inertial)
    return material.mu_s + material.b * i


def local_inertial_number(mu, material: Material):
    """Eq. (1): ``I(mu) = H(mu - mu_s) (mu - mu_s) / b``, zero at and below yield."""
    return np.maximum(_arr(mu) - material.mu_s, 0.0) / material.b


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
    m = _arr(mu)
    p = _arr(pressure)
    rate = 1.0 / inertial_time(p, material)
    excess = np.maximum((m - material.mu_s) if excess is None else _arr(excess), 0.0)
    above = excess > 0.0
    bm = material.b * m
    shape = np.broadcast(m, p).shape
    g = np.divide(excess * rate, bm, out=np.zeros(shape), where=above)
    dg_dmu = np.divide(material.mu_s * rate, bm * m, out=np.zeros(shape), where=above)
    dg_dp = g / (2.0 * p)
    return g, dg_dmu, dg_dp


def cooperativity_length(mu, material: Material):
    """Eq. (4): ``xi = A d (c / |mu - mu_s|)**alpha`` with ``c = 1 + H(mu_s - mu)`` (kk2012) or 1 (hk2013).

    Infinite at ``mu = mu_s``; solvers use :func:`inverse_squared_cooperativity_length`, which is finite.
    """
    inv = inverse_squared_cooperativity_length(mu, material)
    with np.errstate(divide="ignore"):
        return 1.0 / np.sqrt(inv)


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
    excess = (_arr(mu) - material.mu_s) if excess is None else _arr(excess)
    two_alpha = 2.0 * material.alpha
    inv = np.abs(excess) ** two_alpha
    inv *= 1.0 / (material.A * material.d) ** 2
    if material.subyield_factor != 1.0:
        inv *= 1.0 + (material.subyield_factor ** (-two_alpha) - 1.0) * (excess < 0.0)
    dinv = np.divide(two_alpha * inv, excess, out=np.zeros(inv.shape), where=excess != 0.0)
    return inv, dinv


def nonlocal_coefficients(mu, pressure, material: Material, excess=None):
    """Everything the steady law needs at once: ``(1/xi**2, d(1/xi**2)/dmu, g_loc, dg_loc/dmu)``.

    The same values as :func:`inverse_squared_cooperativity_length_derivative` and
    :func:`local_fluidity_derivatives`, sharing their intermediate arrays (solvers call this in their
    inner loop). ``excess`` is ``mu - mu_s`` formed without cancellation, as there.
    """
    m = _arr(mu)
    e = (m - material.mu_s) if excess is None else _arr(excess)
    two_alpha = 2.0 * material.alpha
    k = np.abs(e) ** two_alpha
    k *= 1.0 / (material.A * material.d) ** 2
    if material.subyield_factor != 1.0:
        k *= np.where(e < 0.0, material.subyield_factor ** (-two_alpha), 1.0)
    zeros = np.zeros(k.shape)
    dk = np.divide(two_alpha * k, e, out=zeros.copy(), where=e != 0.0)
    above = e > 0.0
    rate_over_b = np.sqrt(_arr(pressure) / material.mass if material.dimension == 2
                          else _arr(pressure) / material.density) / (material.b * (1.0 if material.dimension == 2
                                                                                     else material.d))
    inv_bmu = np.divide(rate_over_b, m, out=zeros.copy(), where=above)   # rate / (b mu) above yield
    gloc = e * inv_bmu
    dgloc = np.divide(material.mu_s * inv_bmu, m, out=zeros, where=above)
    return k, dk, gloc, dgloc
