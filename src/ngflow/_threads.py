"""Thread settings of the BLAS libraries, for the *caller* to choose: ngflow's library calls never change them.

The spline eigen-solves of :func:`ngflow.analysis.locus.infer_locus` (and so of ``ngflow paper``'s fig. 3d)
work on matrices of at most ~250 x 250. A multi-threaded BLAS spends longer waiting for its threads than
computing on such matrices, far longer on a loaded machine: three profile inversions (annular, planar,
chute) measured on the 2-core reference machine, 7 repeats, take 122 ms (median) single-threaded against
276-1343 ms with OpenBLAS's default of 2 threads while other jobs ran.

A thread count is process-wide state, so a library function must not set it behind its caller's back (a
caller may run its own threaded linear algebra, or many ngflow calls in parallel processes). The command
line (``ngflow paper``), the benchmarks and anyone else who wants the speed opt in around their own block::

    from ngflow._threads import single_threaded_blas

    with single_threaded_blas():
        loc = ngflow.infer_locus(x, v, case=case, wall_stress=s)

On leaving the block the previous limits are restored.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

__all__ = ["single_threaded_blas"]


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Limit every loaded BLAS library (OpenBLAS, MKL, BLIS, ...) to one thread inside a ``with`` block.

    Yields
    ------
    None
        Inside the block BLAS calls run single-threaded; the caller's previous limits are restored on exit,
        also when the block raises.

    Notes
    -----
    Uses :func:`threadpoolctl.threadpool_limits` with ``user_api="blas"``; OpenMP pools (numba's, if any)
    are left alone. Only libraries already loaded when the block starts are limited, so import numpy and
    scipy (``import ngflow`` does) before entering it.

    Examples
    --------
    >>> from ngflow._threads import single_threaded_blas
    >>> with single_threaded_blas():
    ...     pass
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield
