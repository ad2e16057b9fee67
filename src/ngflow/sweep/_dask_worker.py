"""Preload of the workers of a local Dask cluster started by :class:`~ngflow.sweep.dask_engine.DaskEngine`.

Ctrl-C in a terminal reaches every process of the group; the parent handles it (it closes the cluster), so
each worker ignores SIGINT instead of printing a traceback. Run by Dask in the worker's own main thread.
"""

from __future__ import annotations

import signal
import threading


def dask_setup(worker=None) -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
