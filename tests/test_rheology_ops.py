"""The material laws use only the elementwise operations of :mod:`ngflow.rheology._ops`.

A stand-in for a finite-element library's coefficient functions — a value that supports arithmetic but
refuses to become a NumPy array, as an NGSolve ``CoefficientFunction`` does — is registered with its own
operations; every law must then give the same numbers as on NumPy arrays. A law that called
``np.divide(where=)``, ``np.where`` or an in-place update would fail here.
"""

from __future__ import annotations

import numpy as np
import pytest

from ngflow import rheology as rh
from ngflow.rheology import _ops


class Coef:
    """Arithmetic-only wrapper: no ``__array__``, no comparisons, no item assignment."""

    __array_ufunc__ = None   # NumPy must not treat it as an array

    def __init__(self, v):
        self.v = np.asarray(v, dtype=float)

    def _wrap(self, other):
        return other.v if isinstance(other, Coef) else other

    def __add__(self, o): return Coef(self.v + self._wrap(o))
    __radd__ = __add__
    def __sub__(self, o): return Coef(self.v - self._wrap(o))
    def __rsub__(self, o): return Coef(self._wrap(o) - self.v)
    def __mul__(self, o): return Coef(self.v * self._wrap(o))
    __rmul__ = __mul__
    def __truediv__(self, o): return Coef(self.v / self._wrap(o))
    def __rtruediv__(self, o): return Coef(self._wrap(o) / self.v)
    def __pow__(self, o): return Coef(self.v ** self._wrap(o))
    def __neg__(self): return Coef(-self.v)


def _ifpos(x, a, b):
    x, a, b = (c.v if isinstance(c, Coef) else c for c in (x, a, b))
    return Coef(np.where(x > 0.0, a, b))


COEF_OPS = _ops.Ops(asarray=lambda x: x if isinstance(x, Coef) else Coef(x),
                    maximum=lambda a, b: _ifpos(a - b, a, b), heaviside=lambda x: _ifpos(x, 1.0, 0.0),
                    abs=lambda x: _ifpos(x, x, -x), sqrt=lambda x: x ** 0.5)


@pytest.fixture(autouse=True)
def coef_ops(monkeypatch):
    monkeypatch.setattr(_ops, "_REGISTRY", [(lambda x: isinstance(x, Coef), COEF_OPS)])


@pytest.mark.parametrize("preset", sorted(rh.MATERIALS))
def test_laws_on_coefficient_objects_match_numpy(preset):
    mat = rh.MATERIALS[preset]
    mu = np.array([0.0, 0.05, mat.mu_s - 1e-9, mat.mu_s, mat.mu_s + 1e-12, 0.45, 0.9])
    p = np.linspace(0.5, 2.0, mu.size)
    for law in (rh.local_fluidity, lambda m, q, mt: rh.local_fluidity_derivatives(m, q, mt),
                lambda m, q, mt: rh.nonlocal_coefficients(m, q, mt),
                lambda m, q, mt: rh.inverse_squared_cooperativity_length_derivative(m, mt),
                lambda m, q, mt: rh.local_inertial_number(m, mt),
                lambda m, q, mt: rh.inertial_number(m, q, mt)):
        ref = law(mu, p, mat)
        got = law(Coef(mu), Coef(p), mat)
        ref = ref if isinstance(ref, tuple) else (ref,)
        got = got if isinstance(got, tuple) else (got,)
        for r, g in zip(ref, got):
            assert isinstance(g, Coef)
            np.testing.assert_array_equal(g.v, r)


def test_the_stand_in_refuses_numpy():
    """The check above means something only if NumPy calls on the stand-in fail."""
    with pytest.raises(TypeError):
        np.divide(Coef([1.0]), 2.0, where=True)
