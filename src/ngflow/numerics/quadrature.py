"""Fourth-order quadrature on smooth non-uniform meshes: the end-corrected (Hermite) trapezoid rule.

On each cell ``int_{x_i}^{x_{i+1}} f = h/2 (f_i + f_{i+1}) - h**2/12 (f'_{i+1} - f'_i) + O(h**5)``, with the
derivatives from three-point differences (second order, smooth error), which keeps the rule fourth order.
Compiled with numba: these run once per mesh and once per result, on every node.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["derivative_diagonals", "apply_derivative", "cumulative_integral", "integral_weights"]


@njit(cache=True)
def _one_sided(h1, h2):
    """Three-point one-sided first-derivative weights at an end (cells h1 then h2 away from it)."""
    out = np.empty(3)
    out[0] = -(2 * h1 + h2) / (h1 * (h1 + h2))
    out[1] = (h1 + h2) / (h1 * h2)
    out[2] = -h1 / (h2 * (h1 + h2))
    return out


@njit(cache=True)
def derivative_diagonals(x):
    """Three-point first-derivative weights at each node, as ``(w_minus, w_0, w_plus, ends, ends_r)``.

    Interior nodes use the centred non-uniform formula; the end nodes use one-sided three-point formulas
    (``ends`` on nodes 0, 1, 2 and ``ends_r`` on nodes n-1, n-2, n-3). :func:`apply_derivative` reads this.
    """
    n = x.size
    wm, w0, wp = np.zeros(n), np.zeros(n), np.zeros(n)
    for i in range(1, n - 1):
        hm, hp = x[i] - x[i - 1], x[i + 1] - x[i]
        wm[i] = -hp / (hm * (hm + hp))
        w0[i] = (hp - hm) / (hm * hp)
        wp[i] = hm / (hp * (hm + hp))
    ends = _one_sided(x[1] - x[0], x[2] - x[1])
    ends_r = -_one_sided(x[n - 1] - x[n - 2], x[n - 2] - x[n - 3])
    return wm, w0, wp, ends, ends_r


@njit(cache=True)
def apply_derivative(diag, f):
    """``f'`` at the nodes from the weights of :func:`derivative_diagonals`."""
    wm, w0, wp, ends, ends_r = diag
    n = f.size
    df = np.empty(n)
    for i in range(1, n - 1):
        df[i] = wm[i] * f[i - 1] + w0[i] * f[i] + wp[i] * f[i + 1]
    df[0] = ends[0] * f[0] + ends[1] * f[1] + ends[2] * f[2]
    df[n - 1] = ends_r[0] * f[n - 1] + ends_r[1] * f[n - 2] + ends_r[2] * f[n - 3]
    return df


@njit(cache=True)
def _cumulative(x, f, diag, from_end, positive):
    df = apply_derivative(diag, f)
    n = f.size
    cells = np.empty(n - 1)
    for i in range(n - 1):
        h = x[i + 1] - x[i]
        trapezoid = 0.5 * h * (f[i] + f[i + 1])
        cell = trapezoid - h * h / 12.0 * (df[i + 1] - df[i])
        cells[i] = trapezoid if (positive and cell < 0.0) else cell
    out = np.empty(n)
    if from_end:
        out[n - 1] = 0.0
        for i in range(n - 2, -1, -1):
            out[i] = out[i + 1] + cells[i]
    else:
        out[0] = 0.0
        for i in range(1, n):
            out[i] = out[i - 1] + cells[i - 1]
    return out


def cumulative_integral(x: np.ndarray, f: np.ndarray, diag=None, from_end: bool = False,
                        positive: bool = False) -> np.ndarray:
    """``F(x_i) = int_{x_0}^{x_i} f`` at every node, fourth order; ``F[0] = 0``.

    With ``from_end``, ``int_{x_i}^{x_{n-1}} f`` instead, summed from the last node, so that values far
    smaller than the total (creep tails decades below the wall speed) keep their relative precision.
    With ``positive`` (for ``f >= 0``), a cell whose end correction would make its integral negative, which
    happens only where the mesh under-resolves ``f``, falls back to the trapezoid rule, so ``F`` is monotone.
    """
    x = np.ascontiguousarray(x, dtype=float)
    f = np.ascontiguousarray(f, dtype=float)
    diag = derivative_diagonals(x) if diag is None else diag
    return _cumulative(x, f, diag, from_end, positive)


@njit(cache=True)
def _weights(x, diag):
    wm, w0, wp, ends, ends_r = diag
    n = x.size
    w = np.zeros(n)
    e = np.zeros(n)   # the correction is -sum_j e_j f'_j with e_j = (h_{j-1}**2 - h_j**2) / 12
    for i in range(n - 1):
        h = x[i + 1] - x[i]
        w[i] += 0.5 * h
        w[i + 1] += 0.5 * h
        e[i + 1] += h * h / 12.0
        e[i] -= h * h / 12.0
    for i in range(1, n - 1):   # transpose of the derivative operator applied to e
        w[i - 1] -= e[i] * wm[i]
        w[i] -= e[i] * w0[i]
        w[i + 1] -= e[i] * wp[i]
    for j in range(3):
        w[j] -= e[0] * ends[j]
        w[n - 1 - j] -= e[n - 1] * ends_r[j]
    return w


def integral_weights(x: np.ndarray, diag=None) -> np.ndarray:
    """Weights ``w`` with ``w @ f`` equal to ``cumulative_integral(x, f)[-1]`` for every ``f``."""
    x = np.ascontiguousarray(x, dtype=float)
    diag = derivative_diagonals(x) if diag is None else diag
    return _weights(x, diag)
