"""Fourth-order quadrature on smooth non-uniform meshes: the end-corrected (Hermite) trapezoid rule.

On each cell ``int_{x_i}^{x_{i+1}} f = h/2 (f_i + f_{i+1}) - h**2/12 (f'_{i+1} - f'_i) + O(h**5)``, with the
derivatives from three-point differences (second order, smooth error), which keeps the rule fourth order.
"""

from __future__ import annotations

import numpy as np

__all__ = ["derivative_diagonals", "apply_derivative", "cumulative_integral", "integral_weights"]


def derivative_diagonals(x: np.ndarray):
    """Three-point first-derivative weights at each node, as ``(w_minus, w_0, w_plus)`` arrays of length n.

    Interior nodes use the centred non-uniform formula; the end nodes use one-sided three-point formulas,
    whose third weight is stored in ``w_plus`` at node 0 (``w_minus`` at node n-1) and whose second is ``w_0``.
    The layout is interpreted by :func:`apply_derivative`.
    """
    h = np.diff(x)
    hm, hp = h[:-1], h[1:]
    n = x.size
    wm, w0, wp = np.zeros(n), np.zeros(n), np.zeros(n)
    wm[1:-1] = -hp / (hm * (hm + hp))
    w0[1:-1] = (hp - hm) / (hm * hp)
    wp[1:-1] = hm / (hp * (hm + hp))
    h1, h2 = h[0], h[1]
    ends = np.array([-(2 * h1 + h2) / (h1 * (h1 + h2)), (h1 + h2) / (h1 * h2), -h1 / (h2 * (h1 + h2))])
    h1, h2 = h[-1], h[-2]
    ends_r = -np.array([-(2 * h1 + h2) / (h1 * (h1 + h2)), (h1 + h2) / (h1 * h2), -h1 / (h2 * (h1 + h2))])
    return wm, w0, wp, ends, ends_r


def apply_derivative(diag, f: np.ndarray) -> np.ndarray:
    """``f'`` at the nodes from the weights of :func:`derivative_diagonals`."""
    wm, w0, wp, ends, ends_r = diag
    df = np.empty_like(f)
    df[1:-1] = wm[1:-1] * f[:-2] + w0[1:-1] * f[1:-1] + wp[1:-1] * f[2:]
    df[0] = ends @ f[:3]
    df[-1] = ends_r @ f[-1:-4:-1]
    return df


def cumulative_integral(x: np.ndarray, f: np.ndarray, diag=None, from_end: bool = False,
                        positive: bool = False) -> np.ndarray:
    """``F(x_i) = int_{x_0}^{x_i} f`` at every node, fourth order; ``F[0] = 0``.

    With ``from_end``, ``int_{x_i}^{x_{n-1}} f`` instead, summed from the last node, so that values far
    smaller than the total (creep tails decades below the wall speed) keep their relative precision.
    With ``positive`` (for ``f >= 0``), a cell whose end correction would make its integral negative, which
    happens only where the mesh under-resolves ``f``, falls back to the trapezoid rule, so ``F`` is monotone.
    """
    diag = derivative_diagonals(x) if diag is None else diag
    h = np.diff(x)
    df = apply_derivative(diag, f)
    trapezoid = 0.5 * h * (f[:-1] + f[1:])
    cells = trapezoid - h * h / 12.0 * (df[1:] - df[:-1])
    if positive:
        cells = np.where(cells < 0.0, trapezoid, cells)
    out = np.empty_like(f)
    if from_end:
        out[-1] = 0.0
        out[:-1] = np.cumsum(cells[::-1])[::-1]
    else:
        out[0] = 0.0
        np.cumsum(cells, out=out[1:])
    return out


def integral_weights(x: np.ndarray, diag=None) -> np.ndarray:
    """Weights ``w`` with ``w @ f`` equal to ``cumulative_integral(x, f)[-1]`` for every ``f``."""
    diag = derivative_diagonals(x) if diag is None else diag
    n = x.size
    h = np.diff(x)
    w = np.zeros(n)
    w[:-1] += 0.5 * h
    w[1:] += 0.5 * h
    # the correction is -sum_j e_j f'_j with e_j = (h_{j-1}**2 - h_j**2) / 12
    e = np.zeros(n)
    e[1:] += h * h / 12.0
    e[:-1] -= h * h / 12.0
    wm, w0, wp, ends, ends_r = diag
    # transpose of the derivative operator applied to e
    w[:-2] -= e[1:-1] * wm[1:-1]
    w[1:-1] -= e[1:-1] * w0[1:-1]
    w[2:] -= e[1:-1] * wp[1:-1]
    w[:3] -= e[0] * ends
    w[-1:-4:-1] -= e[-1] * ends_r
    return w
