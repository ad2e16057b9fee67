"""Deprecated: the dataset format lives in :mod:`ngflow.io.datasets`."""

from ._deprecated import moved
from .io.datasets import *  # noqa: F401,F403
from .io.datasets import __all__  # noqa: F401

moved("ngflow.datasets", "ngflow.io.datasets")
