"""What every engine needs of worker processes: how many to start, and starting them safely under Ctrl-C.

Shared by :mod:`~ngflow.sweep.engines` and :mod:`~ngflow.sweep.dask_engine` (kept apart so that neither
imports the other: the Dask engine is loaded only when asked for).
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

__all__ = ["default_workers", "sigint_held_for_children", "main_module_hidden"]


def default_workers() -> int:
    """The CPUs this process may use (its affinity mask where the platform reports one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def sigint_held_for_children():
    """Start worker processes under this block: Ctrl-C stays this process's to handle, and is not lost.

    Ctrl-C in a terminal reaches the whole process group; it is the parent's to handle (cancel what has not
    started, keep what has finished), not each booting worker's to print a traceback for. Inside the block
    SIGINT is blocked in this thread, so children started from it (or from threads started inside it)
    inherit the blocked mask, which survives fork and exec where a Python handler does not; and an interrupt
    that arrives meanwhile (the kernel hands it to another thread) is only recorded, then passed to the
    previous handler when the block ends, so it is raised here, after the workers exist, never halfway
    through starting them. Main thread on POSIX only; elsewhere a no-op. An ignored SIGINT stays ignored.
    """
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    seen = []
    previous_mask = mask(signal.SIG_BLOCK, {signal.SIGINT})
    previous = signal.getsignal(signal.SIGINT)
    if callable(previous):
        signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    try:
        yield
    finally:
        if callable(previous):
            signal.signal(signal.SIGINT, previous)
        mask(signal.SIG_SETMASK, previous_mask)
        if seen:
            previous(signal.SIGINT, None)      # Python's default handler (or the CLI's) raises KeyboardInterrupt


@contextlib.contextmanager
def main_module_hidden():
    """Start worker processes under this block and they do not import the caller's ``__main__``.

    A ``spawn`` or ``forkserver`` child runs the parent's main script (or ``-m`` module) again, as
    ``__mp_main__``, before its first task: a script without an ``if __name__ == "__main__":`` guard then
    repeats its work, or its solve_many, in every worker, and fails (``BrokenProcessPool``). Workers that run
    ngflow's own functions on ngflow's objects need nothing from it; so inside the block the main module
    shows no ``__file__`` and no ``__spec__`` (what :mod:`multiprocessing` reads to send it to children),
    and both are put back on leaving. Not for tasks that hold objects of classes defined in ``__main__``
    (their workers must import it to unpickle them).
    """
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    names = vars(main)
    saved = {k: names[k] for k in ("__file__", "__spec__") if k in names}
    try:
        names.pop("__file__", None)
        if "__spec__" in saved:
            names["__spec__"] = None
        yield
    finally:
        names.update(saved)
