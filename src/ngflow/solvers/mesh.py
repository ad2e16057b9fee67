"""Deprecated: this module lives in :mod:`ngflow.numerics.mesh`."""

from .._deprecated import moved
from ..numerics.mesh import *  # noqa: F401,F403
from ..numerics.mesh import __all__  # noqa: F401

moved("ngflow.solvers.mesh", "ngflow.numerics.mesh")
