"""The constitutive law of nonlocal granular fluidity: a material and pure, vectorised functions.

Kamrin & Koval, Phys. Rev. Lett. 108, 178301 (2012), equations (1)-(5):

* local law, eq. (1): ``I = H(mu - mu_s) (mu - mu_s) / b`` with ``I = gamma_dot * t_i(P)``;
* granular fluidity, eq. (3): ``g = gamma_dot / mu`` and ``g_loc = I(mu) / (mu t_i(P))``;
* cooperativity length, eq. (4): ``xi = A d (c(mu) / |mu - mu_s|)**alpha``;
* steady nonlocal law, eq. (5): ``xi**2 laplacian(g) = g - g_loc``.

The inertial time ``t_i(P)`` is ``sqrt(m / P)`` for 2D disks (P a force per length) and
``d sqrt(rho_s / P)`` for 3D spheres. Nothing here knows about geometries or solvers.
"""

from .material import MATERIALS, Material, ModelForm, XiForm, get_material
from .laws import (cooperativity_length, inertial_number, inertial_time, inverse_squared_cooperativity_length,
                   inverse_squared_cooperativity_length_derivative, local_fluidity, local_fluidity_derivatives,
                   local_friction, local_inertial_number, nonlocal_coefficients)
from .dynamic import (FluidityTerms, diffusivity, dynamic_fluidity_rate, fluidity_terms, fluidity_terms_split,
                      g_squared_coefficient, homogeneous_fluidity, linear_growth_rate)

__all__ = ["Material", "MATERIALS", "get_material", "XiForm", "inertial_time", "inertial_number", "local_friction",
           "local_inertial_number", "local_fluidity", "local_fluidity_derivatives", "cooperativity_length",
           "inverse_squared_cooperativity_length", "inverse_squared_cooperativity_length_derivative",
           "nonlocal_coefficients", "ModelForm", "FluidityTerms", "fluidity_terms", "fluidity_terms_split",
           "diffusivity", "g_squared_coefficient", "dynamic_fluidity_rate", "homogeneous_fluidity",
           "linear_growth_rate"]
