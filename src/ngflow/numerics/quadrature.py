"""Fourth-order quadrature on smooth non-uniform meshes: the end-corrected (Hermite) trapezoid rule.

On each cell ``int_{x_i}^{x_{i+1}} f = h/2 (f_i + f_{i+1}) - h**2/12 (f'_{i+1} - f'_i) + O(h**5)``, with the
derivatives from three-point differences (second order, smooth error), which keeps the rule fourth order.
The loops are compiled C (:mod:`ngflow.numerics._ckernels`, built at install time): these run once per mesh
and once per result, on every node. This module allocates the outputs.
"""

from __future__ import annotations

import numpy as np

from ._kernels import _c   # the compiled module; _kernels explains its absence

__all__ = ["derivative_diagonals", "apply_derivative", "cumulative_integral", "integral_weights"]


def _vector(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def derivative_diagonals(x):
    """Three-point first-derivative weights at each node, as ``(w_minus, w_0, w_plus, ends, ends_r)``.

    Interior nodes use the centred non-uniform formula; the end nodes use one-sided three-point formulas
    (``ends`` on nodes 0, 1, 2 and ``ends_r`` on nodes n-1, n-2, n-3). :func:`apply_derivative` reads this.

    Parameters
    ----------
    x : array_like, shape (n,)
        Strictly increasing nodes, n >= 3.

    Returns
    -------
    tuple of ndarray
        ``w_minus, w_0, w_plus`` of shape (n,) (zero at the end nodes) and ``ends, ends_r`` of shape (3,).
    """
    x = _vector(x)
    w = np.empty((3, x.size))
    ends = np.empty((2, 3))
    _c.derivative_diagonals(x, w[0], w[1], w[2], ends[0], ends[1])
    return w[0], w[1], w[2], ends[0], ends[1]


def _call(kernel, arrays, flags=()):
    """``kernel(*arrays, *flags, out)``; arrays that are not C-contiguous float64 vectors (the compiled code
    raises TypeError on those) are converted and the call repeated, so the usual call pays no conversion."""
    try:
        return kernel(*arrays, *flags, np.empty(len(arrays[0])))
    except TypeError:
        arrays = [_vector(a) for a in arrays]
        return kernel(*arrays, *flags, np.empty(arrays[0].size))


def apply_derivative(diag, f):
    """``f'`` at the nodes from the weights of :func:`derivative_diagonals`."""
    return _call(_c.apply_derivative, (*diag, f))


def cumulative_integral(x: np.ndarray, f: np.ndarray, diag=None, from_end: bool = False,
                        positive: bool = False) -> np.ndarray:
    """``F(x_i) = int_{x_0}^{x_i} f`` at every node, fourth order; ``F[0] = 0``.

    With ``from_end``, ``int_{x_i}^{x_{n-1}} f`` instead, summed from the last node, so that values far
    smaller than the total (creep tails decades below the wall speed) keep their relative precision.
    With ``positive`` (for ``f >= 0``), a cell whose end correction would make its integral negative, which
    happens only where the mesh under-resolves ``f``, falls back to the trapezoid rule, so ``F`` is monotone.
    """
    diag = derivative_diagonals(x) if diag is None else diag
    return _call(_c.cumulative_integral, (x, f, *diag), (from_end, positive))


def integral_weights(x: np.ndarray, diag=None) -> np.ndarray:
    """Weights ``w`` with ``w @ f`` equal to ``cumulative_integral(x, f)[-1]`` for every ``f``."""
    diag = derivative_diagonals(x) if diag is None else diag
    return _call(_c.integral_weights, (x, *diag))
