"""Sweeps and fits that scale from a laptop to a Dask cluster: batched solves, designs, resumable sweeps
written to NetCDF, and bootstrap / multi-start fits, on one set of engines.

* :func:`solve_many` (also ``ngflow.solve_many``): many cases, as results or one xarray Dataset.
* :class:`Design`, :func:`load_sweep_config`, :func:`run_sweep`: a grid, random or Latin-hypercube design
  over case and material parameters, run chunk by chunk with finished chunks kept, written whole.
* :func:`bootstrap_fit`, :func:`multistart_fit`: refits of :func:`ngflow.fit` on resampled data or from
  many starting points.
* Engines (:mod:`ngflow.sweep.engines`): ``"serial"``, ``"process"``, ``"dask"`` (the last in
  :mod:`ngflow.sweep.dask_engine`, imported only when asked for).

See ``docs/sweeps.md``. Names load on first use, so ``import ngflow.sweep`` is cheap.
"""

from __future__ import annotations

from .._lazy import lazy_namespace

_EXPORTS = {
    **dict.fromkeys(("solve_many", "records_to_dataset", "case_inputs", "STATUS_INVALID", "STATUS_RAISED"),
                    ".batch"),
    **dict.fromkeys(("ENGINES", "SerialEngine", "ProcessEngine", "get_engine", "chunk_size"), ".engines"),
    "DaskEngine": ".dask_engine",
    **dict.fromkeys(("Design", "Parameter", "load_sweep_config", "SweepConfig"), ".design"),
    **dict.fromkeys(("run_sweep", "sidecar_path", "open_result"), ".run"),
    **dict.fromkeys(("bootstrap_fit", "multistart_fit", "BootstrapResult", "MultistartResult",
                     "resample_dataset"), ".bootstrap"),
    "plot_sweep": "..plotting.sweep",
}

__all__ = list(_EXPORTS)


__getattr__, __dir__ = lazy_namespace(__name__, _EXPORTS)
