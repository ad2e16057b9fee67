"""The Dask distributed engine: the tasks of a sweep on a cluster (needs ``pip install 'ngflow[dask]'``).

Imported only when ``engine="dask"`` (or ``--scheduler``) is asked for; nothing else in ngflow imports dask.
Every worker must be able to import ngflow (the same version: the results are compared bit for bit with a
serial run in the tests). A task is a chunk of cases (:func:`ngflow.sweep.engines.chunk_size`), at least
~50 ms of work, because the scheduler spends ~2 ms per task.
"""

from __future__ import annotations

from ..errors import InputError, check_int, check_real
from ._workers import sigint_held_for_children

__all__ = ["DaskEngine", "WORKER_TRIM_THRESHOLD"]

#: Bytes of free heap a worker process of the local cluster keeps before returning memory to the system
#: (glibc's ``MALLOC_TRIM_THRESHOLD_``). Dask's nanny sets 64 KiB, so that workers give memory back; a solve
#: allocates and frees about 1 MB, and at 64 KiB every solve then trimmed the heap and faulted its pages in
#: again: 0.46 against 0.27 ms per distinct annular case (N = 2000), measured in a plain process with the
#: variable set. At 1 MiB it was 0.28 ms, at 16 MiB 0.27 ms, as without the variable.
WORKER_TRIM_THRESHOLD = 16 * 2**20


class DaskEngine:
    """Run tasks through a :class:`dask.distributed.Client`.

    Parameters
    ----------
    scheduler : str or Client, optional
        A scheduler address (``"tcp://host:8786"``) or an existing client (left open on exit). Without one a
        :class:`dask.distributed.LocalCluster` is started on entry and closed on exit.
    workers : int, optional
        Workers of the local cluster (default: the CPUs of this process), one thread each. Its worker
        processes trim their heap at :data:`WORKER_TRIM_THRESHOLD` instead of Dask's 64 KiB, which made every
        solve 1.7x slower; a cluster of your own gets the same from its configuration,
        ``distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_: 16777216``.
    processes : bool
        Local cluster workers as processes (default) or as threads of this process (starts in a fraction of
        a second; the solves then share the GIL).
    timeout : float
        Seconds to wait for a scheduler given by address (> 0).
    """

    name = "dask"

    def __init__(self, scheduler=None, workers: int | None = None, processes: bool = True, timeout: float = 10.0):
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise InputError("the 'dask' engine needs dask distributed: pip install 'ngflow[dask]'") from None
        from ._workers import default_workers

        if scheduler is not None and workers is not None:
            raise InputError("workers applies to a local Dask cluster; with a scheduler the cluster decides")
        self.scheduler = scheduler
        self._local_workers = default_workers() if workers is None else check_int("workers", workers, low=1)
        self.processes = bool(processes)
        self.timeout = check_real("timeout", timeout, low=0.0)
        self._client = None
        self._cluster = None
        self._own_client = False
        self._depth = 0

    @property
    def workers(self) -> int:
        """Workers known to the scheduler (the local cluster's count before start-up)."""
        if self._client is not None:
            n = len(self._client.scheduler_info().get("workers", {}))
            if n:
                return n
        return self._local_workers

    @property
    def client(self):
        return self._client

    def __enter__(self):
        self._depth += 1
        if self._client is not None:
            return self
        try:
            self._open()
        except BaseException:      # an interrupt or error while starting: nothing left running
            self._depth = 0
            self._close()
            raise
        return self

    def _open(self) -> None:
        import logging

        import dask
        from distributed import Client, LocalCluster

        if self.scheduler is None:
            # an interrupt during start-up is held until the cluster exists, then raised (and it is closed);
            # workers already booted ignore SIGINT (the preload), the parent handles it by closing them
            preload = {"preload": ["ngflow.sweep._dask_worker"]} if self.processes else {}
            self._own_client = True
            # the workers' heap trimmed at WORKER_TRIM_THRESHOLD, not at the nanny's 64 KiB (see there)
            environ = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": WORKER_TRIM_THRESHOLD}
            with sigint_held_for_children(), dask.config.set(environ):
                self._cluster = LocalCluster(n_workers=self._local_workers, threads_per_worker=1,
                                             processes=self.processes, dashboard_address=":0",
                                             silence_logs=logging.ERROR, **preload)
                self._client = Client(self._cluster)
        elif isinstance(self.scheduler, str):
            try:
                self._client = Client(self.scheduler, timeout=f"{self.timeout}s")
            except (OSError, TimeoutError) as exc:
                raise InputError(f"scheduler {self.scheduler}: cannot connect ({exc})") from None
            self._own_client = True
        else:
            self._own_client = False
            self._client = self.scheduler

    def __exit__(self, exc_type, exc, tb):
        self._depth -= 1
        if self._depth > 0:    # re-entered: the outermost exit closes
            return False
        self._depth = 0
        self._close()
        return False

    def _close(self) -> None:
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        if self._own_client and client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    def map_unordered(self, fn, tasks):
        from distributed import as_completed

        if self._client is None:
            raise RuntimeError("DaskEngine.map_unordered must be called inside 'with engine:'")
        futures = [self._client.submit(fn, task, pure=False) for task in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                yield index[fut.key], fut.result()
        finally:
            self._client.cancel([f for f in futures if not f.done()])
