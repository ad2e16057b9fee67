"""Deprecated: the dataset format lives in :mod:`ngflow.io` (:mod:`ngflow.io.datasets`, :mod:`ngflow.io.spec`)."""

from ._deprecated import moved
from .io.datasets import *  # noqa: F401,F403
from .io.datasets import __all__ as _model
from .io.spec import dataset_from_spec, read_dataset, write_dataset  # noqa: F401

__all__ = [*_model, "dataset_from_spec", "read_dataset", "write_dataset"]

moved("ngflow.datasets", "ngflow.io")
