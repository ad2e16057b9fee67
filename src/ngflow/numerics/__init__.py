"""Numerics on 1D meshes: smooth clustered meshes, fourth-order quadrature, the compact operator and its solve.

Nothing here knows a geometry or a material law: inputs are nodes and coefficient arrays.
"""

from .compact import SteadyOperator, solve_fluidity
from .mesh import clustered_mesh
from .quadrature import cumulative_integral, integral_weights

__all__ = ["clustered_mesh", "cumulative_integral", "integral_weights", "SteadyOperator", "solve_fluidity"]
