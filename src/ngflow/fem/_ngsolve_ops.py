"""The law's elementwise operations on NGSolve coefficient functions, registered with the rheology layer.

:mod:`ngflow.rheology.laws` is written with ``asarray``, ``maximum``, ``heaviside``, ``abs`` and ``sqrt``
only; here they are spelled with ``IfPos`` so that ``local_fluidity(mu, P, material)`` and
``inverse_squared_cooperativity_length(mu, material)`` return coefficient functions when ``mu`` is one:
the law is evaluated at the quadrature points of the assembly, never re-typed.
"""

from __future__ import annotations

try:
    import ngsolve
except ImportError as exc:   # say what to install, not only what is missing
    raise ImportError("ngflow.fem needs NGSolve: pip install 'ngflow[fem]' (or pip install ngsolve)") from exc

from ..rheology import _ops

__all__ = ["NGSOLVE", "as_coefficient", "is_coefficient", "register"]


def is_coefficient(value) -> bool:
    """True for an NGSolve ``CoefficientFunction`` (grid functions and parameters are ones)."""
    return isinstance(value, ngsolve.CoefficientFunction)


def as_coefficient(value):
    """``value`` as a coefficient function (a number becomes a constant one)."""
    return value if is_coefficient(value) else ngsolve.CoefficientFunction(float(value))


NGSOLVE = _ops.Ops(
    asarray=as_coefficient,
    maximum=lambda a, b: ngsolve.IfPos(a - b, a, b),
    heaviside=lambda x: ngsolve.IfPos(x, 1.0, 0.0),   # strict: 0 at x = 0, as NumPy's x > 0
    abs=lambda x: ngsolve.IfPos(x, x, -x),
    sqrt=ngsolve.sqrt,
)


def register() -> None:
    """Register :data:`NGSOLVE` for coefficient functions (once; importing this module does it)."""
    if not any(ops is NGSOLVE for _, ops in _ops._REGISTRY):
        _ops.register_ops(is_coefficient, NGSOLVE)


register()
