"""Deprecated: this module lives in :mod:`ngflow.numerics.quadrature`."""

from .._deprecated import moved
from ..numerics.quadrature import *  # noqa: F401,F403
from ..numerics.quadrature import __all__  # noqa: F401

moved("ngflow.solvers.quadrature", "ngflow.numerics.quadrature")
