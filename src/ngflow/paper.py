"""Deprecated: the paper's figures live in :mod:`ngflow.reproduction.paper`."""

from ._deprecated import moved
from .reproduction.paper import *  # noqa: F401,F403
from .reproduction.paper import __all__  # noqa: F401

moved("ngflow.paper", "ngflow.reproduction.paper")
