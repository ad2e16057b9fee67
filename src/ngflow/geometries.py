"""Deprecated: the flow cases live in :mod:`ngflow.cases`."""

from ._deprecated import moved
from .cases import *  # noqa: F401,F403
from .cases import __all__  # noqa: F401

moved("ngflow.geometries", "ngflow.cases")
