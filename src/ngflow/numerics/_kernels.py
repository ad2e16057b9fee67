"""Inner loop of the steady solver: assembly and tridiagonal solves of one iterate, compiled C.

Numerics only: the material law is evaluated by :mod:`ngflow.rheology` (NumPy) and arrives here as arrays.
Each kernel replaces a few dozen NumPy calls, whose fixed cost dominated a solve at N ~ 2000. The C code
(:mod:`ngflow.numerics._ckernels`, source ``_ckernels.c``) is compiled once when the package is installed,
so no process pays a JIT's import, cache-load or compilation time; this module allocates the outputs and
converts arguments that are not C-contiguous float64 vectors. The kernels release the GIL.
"""

from __future__ import annotations

import functools
import math

import numpy as np

try:
    from . import _ckernels as _c
except ImportError as exc:   # pragma: no cover - only a broken or source-only checkout gets here
    raise ImportError(
        "ngflow's compiled kernels (ngflow.numerics._ckernels) are missing: install the package with pip "
        "(`pip install -e .` in a checkout), which compiles them") from exc

# boundary-data layout of the ``bc`` array passed to :func:`iterate`, defined once, in the C source
from ._ckernels import (  # noqa: F401
    BC_BETA_A, BC_BETA_B,          # J'/(2J) at the ends
    BC_DIRICHLET_A, BC_DIRICHLET_B,
    BC_DVALUE_A, BC_DVALUE_B,      # du/dS at a Dirichlet end
    BC_H_A, BC_H_B,                # first and last cell
    BC_NEUMANN_A,                  # 6, 7, 8: compact zero-flux weights at a
    BC_NEUMANN_B,                  # 9, 10, 11: at b
    BC_SIZE,
    BC_VALUE_A, BC_VALUE_B,        # u at a Dirichlet end
)
# layout of the steady operator's data vector (rows of n, rows of n - 2, the ends' derivative weights, the
# boundary data template) and of a drive level's block of S-independent arrays, defined in the C source
from ._ckernels import (  # noqa: F401
    OP_SQRT_J, OP_LIOUVILLE, OP_BETA, OP_PHI, OP_WM, OP_W0, OP_WP, OP_QUAD, OP_FULL_ROWS,
    OP_WL, OP_WD, OP_WU, OP_DL0, OP_D0, OP_DU0, OP_HM, OP_HP, OP_INNER_ROWS, OP_ENDS_SIZE,
    LEVEL_SPEED_WEIGHTS, LEVEL_CU, LEVEL_LOCAL_WEIGHTS, LEVEL_SHAPE_REL, LEVEL_SHAPE_DEV, LEVEL_ROWS,
)
# rows of a steady solution's block of fields (steady_fields)
from ._ckernels import (  # noqa: F401
    FIELD_MU, FIELD_FLUIDITY, FIELD_LOCAL_FLUIDITY, FIELD_SHEAR_RATE, FIELD_INERTIAL, FIELD_VELOCITY, FIELD_ROWS,
)

__all__ = [
    "iterate", "compact_weights", "solve_tridiagonal", "row_residual", "first_nonfinite", "steady_profile",
    "profile_check", "steady_check", "steady_fields", "steady_operator", "blend_weights", "drive_stress",
    "drive_iterate", "level_arrays", "drive_newton", "drive_local_guess", "DRIVE", "CompiledLaw", "compiled_law"]

_empty = np.empty


def _vector(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def iterate(k, dk, gl, dgl, shape, sqrt_j, liouville, wl, wd, wu, dl0, d0, du0, bc, cu, s, derivative):
    """One drive iterate: solve ``u'' = Q u - G`` and return ``(u, V, dV/dS)``.

    ``Q = k - c`` and ``G = k g_loc sqrt J`` (``c`` = ``liouville``); ``V = s * cu @ u``; ``dV/dS`` from the
    sensitivity equation ``A u_S = W (Q_S u - G_S)`` (same factorisation) when ``derivative``, else NaN.

    Parameters
    ----------
    k, dk, gl, dgl, shape, sqrt_j, liouville, cu : array_like, shape (n,)
        ``1/xi**2`` and its S-derivative, ``g_loc`` and its S-derivative (per unit ``shape``), the friction
        shape ``mu / S``, ``sqrt(J)``, the Liouville term ``c`` and the speed weights; n >= 3.
    wl, wd, wu, dl0, d0, du0 : array_like, shape (n - 2,)
        Compact-scheme weights and second-difference coefficients of the interior rows.
    bc : array_like, shape (BC_SIZE,)
        Boundary data in the ``BC_*`` layout.
    s : float
        Drive stress.
    derivative : bool
        Whether to solve the sensitivity equation.

    Returns
    -------
    u : ndarray, shape (n,)
    speed : float
    dspeed : float
    """
    try:
        return _c.iterate(k, dk, gl, dgl, shape, sqrt_j, liouville, wl, wd, wu, dl0, d0, du0, bc, cu, s,
                          derivative, _empty(len(k)))
    except TypeError:   # not C-contiguous float64 vectors: convert, and let real errors surface
        arrays = [_vector(a) for a in (k, dk, gl, dgl, shape, sqrt_j, liouville, wl, wd, wu, dl0, d0, du0,
                                       bc, cu)]
        return _c.iterate(*arrays, s, derivative, _empty(arrays[0].size))


def compact_weights(x):
    """Interior weights of the compact scheme on nodes ``x`` (each of length n - 2).

    ``(u_{i+1} - u_i)/h+ - (u_i - u_{i-1})/h- = wl u''_{i-1} + wd u''_i + wu u''_{i+1}`` is exact for
    polynomials of degree 4 on any mesh; returns ``(wl, wd, wu, dl0, d0, du0, guard)`` with ``dl0 = 1/h-``,
    ``du0 = 1/h+``, ``d0 = -(dl0 + du0)`` and ``guard = max(wu h+, wl h-)`` (the M-matrix test's scale).
    """
    x = _vector(x)
    out = _empty((6, max(x.size - 2, 0)))
    guard = _c.compact_weights(x, *out)
    return (*out, guard)


def solve_tridiagonal(dl, d, du, r):
    """Solve ``dl[i] u[i-1] + d[i] u[i] + du[i] u[i+1] = r[i]`` as :func:`iterate` does (no pivoting).

    For diagonally dominant systems of at least 3 rows; ``dl[0]`` and ``du[-1]`` are not read. The
    elimination runs from both ends with division-free pivots (see ``_ckernels.c``); exposed for tests and
    benchmarks.
    """
    arrays = [_vector(a) for a in (dl, d, du, r)]
    return _c.solve_tridiagonal(*arrays, _empty(arrays[1].size))


def row_residual(k, gl, sqrt_j, liouville, u, wl, wd, wu, dl0, du0, floor):
    """Largest relative residual of the interior rows of ``u'' = Q u - G`` at ``u`` (NaN if any is NaN).

    Row ``i`` in difference form, ``dl0 (u[i-1] - u[i]) + du0 (u[i+1] - u[i]) = wl f[i-1] + wd f[i] +
    wu f[i+1]`` with ``f = (k - c) u - k gl sqrt_j``, measured against the sum of its terms' magnitudes plus
    ``floor``; the steady solver's self-check. Arrays of length n (k, gl, sqrt_j, liouville, u) and n - 2.
    """
    try:
        return _c.row_residual(k, gl, sqrt_j, liouville, u, wl, wd, wu, dl0, du0, float(floor))
    except TypeError:   # not C-contiguous float64 vectors: convert, and let real errors surface
        arrays = [_vector(a) for a in (k, gl, sqrt_j, liouville, u, wl, wd, wu, dl0, du0)]
        return _c.row_residual(*arrays, float(floor))


def steady_operator(x, polar, dirichlet, data):
    """Every mesh array of the steady operator into the vector ``data`` in the ``OP_*`` layout
    (``OP_FULL_ROWS`` rows of n, ``OP_INNER_ROWS`` rows of n - 2, the ``OP_ENDS_SIZE`` one-sided derivative
    weights, the ``BC_SIZE`` boundary data template; ``dirichlet`` the ends' kinds); returns ``(guard,
    increasing)``. See :class:`ngflow.numerics.compact.SteadyOperator`."""
    return _c.steady_operator(x, polar, dirichlet[0], dirichlet[1], data)


def blend_weights(k, liouville, wl, wd, wu, hm, hp, guard, limit, bl, bd, bu) -> int:
    """The M-matrix blend of the compact weights into ``bl, bd, bu``; returns the blended rows (0: none
    needed, outputs untouched). See :meth:`ngflow.numerics.compact.SteadyOperator.weights`."""
    arrays = [_vector(a) for a in (k, liouville, wl, wd, wu, hm, hp)]
    return _c.blend_weights(*arrays, float(guard), float(limit), bl, bd, bu)


def drive_stress(s, eps, mu_s, shape, shape_dev, shape_rel):
    """``(mu, mu - mu_s)`` at drive stress ``s``: ``mu = s shape``; the excess as ``mu - mu_s`` or, with
    ``eps = s/S_y - 1`` given, ``mu_s (shape_dev + eps shape_rel)`` (no cancellation near yield)."""
    out = _empty((2, len(shape)))
    _c.drive_stress(s, eps, mu_s, shape, shape_dev, shape_rel, out[0], out[1])
    return out[0], out[1]


#: Layout of the static data of :func:`drive_iterate` (``DRIVE_*``) and its end kinds (``END_*``), from the C.
DRIVE = {name: getattr(_c, name) for name in dir(_c) if name.startswith(("DRIVE_", "END_"))}


def drive_iterate(level, s, eps, derivative, fields, weights, u):
    """One whole drive iterate in one compiled call; ``level`` is the tuple in the :data:`DRIVE` layout
    (built by the steady solver's evaluator). Returns ``(V, dV/dS, blended rows, finite)``; ``fields``
    (6 x n) receives ``k, dk, g_loc, dg_loc/dmu, mu, mu - mu_s``, ``weights`` (3 x (n - 2)) the blended
    weights when rows were blended, ``u`` the solution."""
    return _c.drive_iterate(level, s, eps, derivative, fields, weights, u)


def level_arrays(shape, pressure, weight, scale, operator, m_max, arrays) -> int:
    """A drive level's S-independent arrays written into the rows of ``arrays`` (``LEVEL_ROWS`` x n), after
    checking the stress field: the speed weights ``sw = scale quad weight`` (``quad`` the operator's
    quadrature weights; the kinematics' ``speed_weights``), ``cu = sw phi shape``, ``local_weights = sw
    shape``, ``shape_rel = shape / m_max``, ``shape_dev = (shape - m_max) / m_max``; ``operator`` is a
    :class:`~ngflow.numerics.compact.SteadyOperator`'s ``data``. Returns 0 valid, 1 not finite, 2 pressure
    not positive, 3 shape negative."""
    try:
        return _c.level_arrays(shape, pressure, weight, scale, operator, m_max, arrays)
    except TypeError:   # not C-contiguous float64 vectors: convert, and let real errors surface
        return _c.level_arrays(_vector(shape), _vector(pressure), _vector(weight), float(scale), operator,
                               float(m_max), arrays)


def drive_newton(level, s_y, log_target, t, rtol, maxiter, fields, weights, u):
    """Newton's method for the drive stress on one level, every iterate a :func:`drive_iterate`, in one
    compiled call. ``fields``, ``weights`` and ``u`` are pairs of blocks (6 x n, 3 x (n - 2) and n) that
    hold two iterates. Returns ``(t, iterations, status, residual, dlogV/dt, slot, V, s, eps, blended
    rows)``: the best iterate is in blocks ``[slot]`` (-1: none); status 0 converged, 2 iteration limit, 3
    not finite, 4 stalled."""
    return _c.drive_newton(level, s_y, log_target, t, rtol, maxiter, *fields, *weights, *u)


def drive_local_guess(level, s_y, log_target) -> float:
    """The local law's starting ``t = log(S/S_y - 1)`` for :func:`drive_newton` (quadratures, no solve)."""
    return _c.drive_local_guess(level, s_y, log_target)


def steady_profile(x, u, phi, mu, weight, factor, deriv, from_end: bool):
    """``(g, gdot, v)`` of a steady solution ``u``: ``g = phi u``, ``gdot = mu g`` and ``v = factor F``, with
    ``F`` the fourth-order cumulative integral of ``weight gdot`` from end b (``from_end``) or a, cells the
    end correction would make negative kept at the trapezoid (``numerics.quadrature.cumulative_integral``
    with ``positive``); ``deriv`` the derivative diagonals ``(wm, w0, wp, ends, ends_r)``."""
    out = _empty((3, len(u)))
    try:
        _c.steady_profile(x, u, phi, mu, weight, factor, *deriv, from_end, out[0], out[1], out[2])
    except TypeError:   # not C-contiguous float64 vectors: convert, and let real errors surface
        arrays = [_vector(a) for a in (x, u, phi, mu, weight, factor, *deriv)]
        _c.steady_profile(*arrays, bool(from_end), out[0], out[1], out[2])
    return out[0], out[1], out[2]


def steady_fields(x, operator, u, mu, gl, pressure, weight, factor, from_end: bool, inertial, out):
    """A steady solution's fields into the rows of ``out`` (``FIELD_ROWS`` x n, ``FIELD_*``): ``mu`` and
    ``gl`` copied, ``(g, gdot, v)`` of :func:`steady_profile` (``phi`` and the derivative diagonals read from
    ``operator``, a :class:`~ngflow.numerics.compact.SteadyOperator`'s ``data``) and the inertial number of
    ``gdot`` and ``pressure`` by ``inertial``, the material's ``CompiledLaw("inertial", ...)``, in one call."""
    try:
        _c.steady_fields(x, operator, u, mu, gl, pressure, weight, factor, from_end, inertial.index, inertial.params,
                         out)
    except TypeError:   # not C-contiguous float64 vectors: convert, and let real errors surface
        arrays = [_vector(a) for a in (x, operator, u, mu, gl, pressure, weight, factor)]
        _c.steady_fields(*arrays, bool(from_end), inertial.index, inertial.params, out)
    return out


def profile_check(g, v, factor, fixed_at_b: bool) -> int:
    """The steady self-check's sign and shape tests in one pass: 0 valid, 1 ``g < 0`` somewhere, 2 the
    speed ``v / factor`` is not zero at the fixed wall (end b if ``fixed_at_b``, else a), 3 it is not
    non-increasing from the driven end to the fixed one (NaN fails)."""
    try:
        return _c.profile_check(g, v, factor, fixed_at_b)
    except TypeError:   # not C-contiguous float64 vectors: convert, and let real errors surface
        return _c.profile_check(_vector(g), _vector(v), _vector(factor), bool(fixed_at_b))


def steady_check(arrays, u, g, v, factor, fixed_at_b, k, gl, operator, weights, floor, value_a, value_b):
    """The steady self-check's compiled tests in one call: ``(first_nonfinite(*arrays), profile_check(g, v,
    factor, fixed_at_b), worst)``, with ``worst`` the largest of :func:`row_residual` (the interior rows, with
    ``sqrt_j``, ``liouville``, ``dl0`` and ``du0`` those of ``operator``, a
    :class:`~ngflow.numerics.compact.SteadyOperator`'s ``data``, and ``wl``, ``wd``, ``wu`` its own if
    ``weights`` is None, else the rows of that (3, n - 2) block) and, at each end whose ``value`` is given
    (a float; None: not a Dirichlet end), ``|u_end - value| / (|value| + floor)``; NaN if any row is NaN.
    ``arrays`` is a tuple of float64 vectors. Every test runs whatever the others find (the caller reports
    them in its own order)."""
    try:
        return _c.steady_check(arrays, u, g, v, factor, fixed_at_b, k, gl, operator, weights, floor, value_a,
                               value_b)
    except TypeError:   # not C-contiguous float64 vectors: convert, and let real errors surface
        vectors = [_vector(a) for a in (u, g, v, factor, k, gl, operator)]
        block = None if weights is None else np.ascontiguousarray(weights, dtype=float)
        return _c.steady_check(tuple(_vector(a) for a in arrays), *vectors[:4], bool(fixed_at_b), *vectors[4:],
                               block, float(floor), value_a, value_b)


def first_nonfinite(*arrays) -> int:
    """Index of the first of ``arrays`` (float64 vectors) that holds a NaN or an infinity, or -1."""
    try:
        return _c.first_nonfinite(*arrays)
    except TypeError:
        return _c.first_nonfinite(*[_vector(a) for a in arrays])


class CompiledLaw:
    """One of the law's functions for one material, compiled: C generated from :mod:`ngflow.rheology.laws`.

    ``CompiledLaw("nonlocal", material)(mu, pressure, excess)`` returns what
    ``rheology.nonlocal_coefficients(mu, pressure, material, excess)`` returns, bit for bit, in one or two C
    loops instead of ~20 NumPy calls; ``"local"`` is ``rheology.local_fluidity_derivatives`` and
    ``"inertial"`` (inputs ``shear_rate, pressure``) ``rheology.inertial_number``. The C is
    generated from the Python law by :mod:`ngflow.numerics._lawgen` (the law is written once); the array
    power ``|mu - mu_s|**(2 alpha)`` is left to NumPy between the loops, which evaluates it with SIMD code
    (see there). Inputs are float64 vectors of one length (``excess`` is ``mu - mu_s`` formed by the caller).
    """

    __slots__ = ("index", "params", "exponents", "n_outputs", "powers")

    def __init__(self, kernel: str, material):
        if kernel not in _c.LAW_KERNELS:
            raise ValueError(f"kernel must be one of {_c.LAW_KERNELS}, got {kernel!r}")
        variant = _c.LAW_VARIANTS.index((material.dimension, material.subyield_scale != 1.0))
        self.index = _c.LAW_KERNELS.index(kernel) * len(_c.LAW_VARIANTS) + variant
        self.params = np.array([_parameter(material, name) for name in _c.LAW_PARAMETERS], dtype=float)
        self.params.flags.writeable = False
        self.exponents = _c.law_exponents(self.index, self.params)
        _, self.n_outputs, _, powers = _c.law_info(self.index)
        self.powers = powers[:-1]

    def __call__(self, *inputs):
        try:
            return self._evaluate(list(inputs))
        except TypeError:   # not C-contiguous float64 vectors: convert, and let real errors surface
            return self._evaluate([_vector(a) for a in inputs])

    def _evaluate(self, arrays):
        n = len(arrays[0])
        exps = iter(self.exponents)
        for stage, count in enumerate(self.powers):
            bases = _empty((count, n))     # one allocation; its rows are the C loop's outputs
            _c.law_stage(self.index, stage, self.params, *arrays, *bases)
            # the law's own ``ndarray ** float``: NumPy's (SIMD) power, as in the NumPy evaluation
            arrays.extend(base ** next(exps) for base in bases)
        outputs = _empty((self.n_outputs, n))
        _c.law_stage(self.index, len(self.powers), self.params, *arrays, *outputs)
        return tuple(outputs)


@functools.lru_cache(maxsize=64)
def compiled_law(kernel: str, material) -> CompiledLaw:
    """:class:`CompiledLaw` of a (hashable, frozen) material, built once per process."""
    return CompiledLaw(kernel, material)


def _parameter(material, name: str) -> float:
    value = getattr(material, name)
    return math.nan if value is None else float(value)   # a 2D disk has no density, a 3D sphere no mass
