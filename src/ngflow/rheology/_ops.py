"""The few elementwise operations the laws use, for NumPy arrays and for other kinds of values.

The laws are written with ``maximum``, ``heaviside`` (1 where the argument is > 0, else 0), ``abs`` and
``sqrt`` only — no ``np.divide(where=)``, no in-place updates — so that they evaluate unchanged on the
coefficient objects of a finite-element library (where ``heaviside`` is an ``IfPos``). A library registers
its operations with :func:`register_ops`; NumPy is the default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

__all__ = ["Ops", "NUMPY", "ops_for", "register_ops"]


@dataclass(frozen=True)
class Ops:
    """Elementwise operations of one kind of value (``heaviside`` may return booleans where they act as
    0 and 1 in arithmetic, as NumPy's do)."""

    asarray: Callable[[Any], Any]
    maximum: Callable[[Any, Any], Any]
    heaviside: Callable[[Any], Any]
    abs: Callable[[Any], Any]
    sqrt: Callable[[Any], Any]


NUMPY = Ops(asarray=lambda x: np.asarray(x, dtype=float), maximum=np.maximum,
            heaviside=lambda x: np.greater(x, 0.0), abs=np.abs, sqrt=np.sqrt)

_REGISTRY: list[tuple[Callable[[Any], bool], Ops]] = []


def register_ops(accepts: Callable[[Any], bool], ops: Ops) -> None:
    """Use ``ops`` for every value ``x`` with ``accepts(x)`` true (checked before NumPy)."""
    _REGISTRY.append((accepts, ops))


def ops_for(*values) -> Ops:
    """The operations for the first value a registered kind accepts; NumPy otherwise."""
    for accepts, ops in _REGISTRY:
        if any(accepts(v) for v in values):
            return ops
    return NUMPY
