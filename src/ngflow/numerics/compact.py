"""The fourth-order compact operator of the steady fluidity equation on a 1D mesh, and its linear solve.

``(1/J) d/dx (J dg/dx) = k(x) (g - s(x))`` with ``J = 1`` (Cartesian) or ``J = x`` (polar). The Liouville
substitution ``g = u / sqrt(J)`` gives ``u'' = Q u - G`` (``Q = k - c``, ``c = 1/(4x**2)`` in polar), which the
three-point compact (Numerov-type) scheme for non-uniform meshes solves to fourth order with one tridiagonal
system; zero-flux ends use a fourth-order compact closure. Where a cell is too coarse for the local ``xi`` the
weights blend toward the second-order scheme, keeping the matrix an M-matrix (so ``g >= 0``).

This layer knows meshes and coefficient arrays only: no geometry, no material. The steady solver and
(later) implicit time steppers build on :class:`SteadyOperator` and :func:`solve_fluidity`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..cases.base import FluidityBC
from ..errors import ConvergenceError, InputError
from . import _kernels

_empty = np.empty

__all__ = ["SteadyOperator", "solve_fluidity"]

#: Blend toward second order where a_+ Q h_+ (the size of an off-diagonal correction) exceeds this.
M_MATRIX_LIMIT = 0.5
#: The operator data's layout (``OP_*`` of the compiled kernels): rows of n, rows of n - 2, end weights.
_FULL_ROWS, _INNER_ROWS, _ENDS_SIZE = _kernels.OP_FULL_ROWS, _kernels.OP_INNER_ROWS, _kernels.OP_ENDS_SIZE
#: where the sqrt(J) row starts in the data (row OP_SQRT_J of n)
_SQRT_J_AT = _kernels.OP_SQRT_J
if ((_kernels.OP_SQRT_J, _kernels.OP_LIOUVILLE, _kernels.OP_BETA, _kernels.OP_PHI, _kernels.OP_WM, _kernels.OP_W0,
     _kernels.OP_WP, _kernels.OP_QUAD) != tuple(range(_FULL_ROWS))
        or (_kernels.OP_WL, _kernels.OP_WD, _kernels.OP_WU, _kernels.OP_DL0, _kernels.OP_D0, _kernels.OP_DU0,
            _kernels.OP_HM, _kernels.OP_HP) != tuple(range(_INNER_ROWS))):
    raise ImportError("ngflow.numerics.compact and the compiled kernels disagree on the operator's layout: "
                      "reinstall the package (pip install -e .)")


def _row(block: str, i: int) -> cached_property:
    """Row ``i`` of one of the operator's blocks, as a read-only view made on first use (a solve's compiled
    calls read the data whole, so most operators never need most of their views)."""
    return cached_property(lambda op: getattr(op, block)[i])


@dataclass
class SteadyOperator:
    """Everything about the discrete operator that depends only on the mesh, metric and boundary kinds.

    ``data`` holds every mesh array in the ``OP_*`` layout of the compiled kernels; the named arrays below
    are read-only views of it."""

    x: np.ndarray
    polar: bool
    dirichlet: tuple[bool, bool]

    def __post_init__(self):
        x = np.ascontiguousarray(self.x, dtype=float)
        n = x.size
        if n < 3:
            raise ValueError(f"the operator needs at least 3 nodes, got {n}")
        # every mesh array in one compiled call, into one vector (the OP_* layout, which the compiled drive
        # level, result and self-check read whole): rows of n, rows of n - 2, the ends' derivative weights and
        # the boundary data template
        self.data = data = _empty(_FULL_ROWS * n + _INNER_ROWS * (n - 2) + _ENDS_SIZE + _kernels.BC_SIZE)
        self.guard, increasing = _kernels.steady_operator(x, self.polar, self.dirichlet, data)
        # checked once per operator (cached with its mesh), read by every solve's self-check; without it the
        # arrays are meaningless, so NaN (a solve on them fails as not finite)
        self.nodes_increasing = bool(increasing)
        if not increasing:
            data.fill(np.nan)
        data.flags.writeable = False   # cached and shared: its views are read-only too
        #: sqrt(J) at a and at b (a solve's Dirichlet values), read without making the row's view
        self.sqrt_j_ends = (float(data[_SQRT_J_AT]), float(data[_SQRT_J_AT + n - 1]))
        if isinstance(self.x, np.ndarray):
            self.x.flags.writeable = False

    # the blocks of rows of n and of n - 2, and the ends' one-sided derivative weights (3 each)
    _full = cached_property(lambda op: op.data[:_FULL_ROWS * op.x.size].reshape(_FULL_ROWS, op.x.size))
    _inner = cached_property(lambda op: op.data[_FULL_ROWS * op.x.size:_FULL_ROWS * op.x.size
                                      + _INNER_ROWS * (op.x.size - 2)].reshape(_INNER_ROWS, op.x.size - 2))
    _ends = cached_property(lambda op: op.data[-_ENDS_SIZE - _kernels.BC_SIZE:-_kernels.BC_SIZE])
    # compact weights (exact for polynomials of degree 4 on any mesh) and the cells either side
    wl, wd, wu, dl0, d0, du0, hm, hp = (_row("_inner", i) for i in range(_INNER_ROWS))
    # sqrt(J), the Liouville term c = -(beta**2 + beta'), beta = J'/(2J), phi = 1/sqrt(J) (J = x or 1)
    sqrtJ, liouville, beta, phi = (_row("_full", i) for i in range(4))
    # fourth-order derivative (wm, w0, wp, ends, ends_r) and quadrature (numerics.quadrature)
    deriv = cached_property(lambda op: (op._full[4], op._full[5], op._full[6], op._ends[:3], op._ends[3:]))
    quad = _row("_full", 7)
    #: the drive iterate's boundary data template, which holds the zero-flux closures' weights
    bc_template = cached_property(lambda op: op.data[-_kernels.BC_SIZE:])

    @property
    def neu_left(self) -> tuple:
        """The zero-flux closure's weights (A, B, C) at ``a``: ``u_1 - u_0 - h1 u'_0 = A u''_0 + B u''_1 +
        C u''_2`` exact to degree 4 (from each end inwards; :attr:`neu_right` at ``b``)."""
        a = _kernels.BC_NEUMANN_A
        return tuple(self.bc_template[a:a + 3].tolist())

    @property
    def neu_right(self) -> tuple:
        """The zero-flux closure's weights at ``b`` (see :attr:`neu_left`)."""
        b = _kernels.BC_NEUMANN_B
        return tuple(self.bc_template[b:b + 3].tolist())

    def weights(self, k: np.ndarray):
        """Interior weights, blended toward second order only where the mesh under-resolves xi: the compact
        ones where ``k_max * guard <= 0.5`` (a cheap sufficient test for an M-matrix), else row by row
        ``theta = min(1, 0.5 / load)`` toward the second-order scheme (compiled: ``_kernels.blend_weights``).
        Returns ``(wl, wd, wu, blended rows)``."""
        out = np.empty((3, self.x.size - 2))
        count = _kernels.blend_weights(k, self.liouville, self.wl, self.wd, self.wu, self.hm, self.hp,
                                       self.guard, M_MATRIX_LIMIT, *out)
        if count == 0:   # not needed, or no row changed (theta = 1 leaves the weights' bits as they are)
            return self.wl, self.wd, self.wu, 0
        return out[0], out[1], out[2], count


def solve_fluidity(x, inverse_xi_squared, target, metric: str = "cartesian", boundary=("local", "local")):
    """Solve the linear nonlocal law on given nodes for given coefficient arrays.

    ``(1/J) d/dx (J dg/dx) = k(x) (g - s(x))`` with ``J = 1`` (``"cartesian"``) or ``J = x`` (``"polar"``),
    ``k = 1/xi**2 >= 0`` and the target fluidity ``s`` (``g_loc`` in the steady law; any array here, which is
    what manufactured solutions and implicit time steps need).

    Parameters
    ----------
    x : ndarray, shape (n,)
        Strictly increasing nodes (a smooth mesh for fourth order), n >= 5; ``x > 0`` for polar.
    inverse_xi_squared, target : ndarray, shape (n,)
        ``k`` and ``s`` at the nodes.
    metric : {"cartesian", "polar"}
    boundary : pair of FluidityBC, str or float
        At ``x[0]`` and ``x[-1]``: ``"local"`` (``g = s``), a number (``g`` given), ``"zero_flux"`` or
        ``"symmetry"`` (``dg/dx = 0``).

    Returns
    -------
    ndarray, shape (n,)
        The fluidity ``g`` at the nodes.
    """
    x = np.asarray(x, dtype=float)
    k = np.asarray(inverse_xi_squared, dtype=float)
    src = np.asarray(target, dtype=float)
    if x.ndim != 1 or x.size < 5 or not np.all(np.diff(x) > 0):
        raise InputError("x must be a strictly increasing 1D array of at least 5 nodes")
    if k.shape != x.shape or src.shape != x.shape:
        raise InputError("inverse_xi_squared and target must have the shape of x")
    if not (np.all(np.isfinite(k)) and np.all(np.isfinite(src))) or np.any(k < 0):
        raise InputError("inverse_xi_squared must be finite and >= 0, target finite")
    if metric not in ("cartesian", "polar"):
        raise InputError(f"metric must be 'cartesian' or 'polar', got {metric!r}")
    if metric == "polar" and x[0] <= 0:
        raise InputError("polar nodes must lie at x > 0")
    bcs = [FluidityBC.parse(b) for b in boundary]
    op = SteadyOperator(x, metric == "polar", tuple(b.is_dirichlet for b in bcs))
    bc = op.bc_template.copy()
    for slot, bcond, i in ((_kernels.BC_VALUE_A, bcs[0], 0), (_kernels.BC_VALUE_B, bcs[1], -1)):
        if bcond.is_dirichlet:
            bc[slot] = op.sqrtJ[i] * (src[i] if bcond.kind == "local" else bcond.value)
    wl, wd, wu, _ = op.weights(k)
    zeros = np.zeros_like(k)
    u, _, _ = _kernels.iterate(k, zeros, src, zeros, zeros, op.sqrtJ, op.liouville, wl, wd, wu, op.dl0, op.d0,
                               op.du0, bc, zeros, 1.0, False)
    if not np.all(np.isfinite(u)):
        raise ConvergenceError("the tridiagonal solve failed (singular or non-finite system)")
    return op.phi * u
