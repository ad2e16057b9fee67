"""A sweep run to completion chunk by chunk: finished chunks kept beside the output, the result written whole.

:func:`run_sweep` builds the design's cases, splits the rows not yet done into chunks and runs them on an
engine. Each finished chunk is written at once (atomically) into the *sidecar* folder ``RESULT.nc.partial``
beside the output, as ``rows-<start>-<stop>.npz``, with a ``manifest.json`` holding a fingerprint of the
sweep (the design's points, the solve options, the ngflow version). When every row is done the chunks are
joined in row order into one :class:`xarray.Dataset`, written to NetCDF (``engine="scipy"``, NetCDF-3;
no netCDF4 needed) by one rename, and the sidecar is removed. So:

* an interrupted or crashed run leaves its finished chunks in the sidecar and no output file; running it
  again skips them (the rows still to do are chunked afresh, so a different ``workers`` or chunk size is
  fine) and the result is the same, bit for bit, as an uninterrupted run;
* a sidecar whose fingerprint differs (another configuration) is refused, by name, unless ``restart``.

Cases the design cannot build (parameters refused by the case class) and solves that fail are rows like any
other: ``success = False``, their ``status`` and ``message`` recorded, NaN in every scalar and profile.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import io
import json
import os
import re
import shutil
import time

import numpy as np

from ..errors import InputError, check_int
from .batch import ChunkTask, concat_records, records_to_dataset, run_tasks
from .design import Design, SweepConfig

__all__ = ["run_sweep", "SweepRun", "sidecar_path", "open_result", "SIDECAR_SUFFIX"]

#: The sidecar folder of ``RESULT.nc`` is ``RESULT.nc.partial``.
SIDECAR_SUFFIX = ".partial"
_CHUNK = re.compile(r"^rows-(\d+)-(\d+)\.npz$")
_MANIFEST = "manifest.json"
_FORMAT = 1


def sidecar_path(out) -> str:
    """The folder where the finished chunks of the sweep writing ``out`` are kept."""
    return os.fspath(out) + SIDECAR_SUFFIX


@dataclasses.dataclass
class SweepRun:
    """The outcome of :func:`run_sweep`.

    Attributes
    ----------
    dataset : xarray.Dataset
        The result (also written to ``out``).
    out : str
    cases : int
        Rows of the design.
    resumed : int
        Rows taken from the sidecar (done by an earlier, interrupted run).
    solved : int
        Rows solved by this run.
    failed : int
        Rows with ``success = False`` (invalid cases, failed or raising solves).
    invalid : int
        Rows whose case could not be built.
    task_seconds : list of float
        Duration of each task of this run (in its worker).
    elapsed : float
        Wall-clock seconds of this run.
    """

    dataset: object
    out: str
    cases: int
    resumed: int
    solved: int
    failed: int
    invalid: int
    task_seconds: list
    elapsed: float


def _fingerprint(design: Design, table: dict, points: int, profiles: int, options: dict) -> str:
    from .. import __version__

    h = hashlib.sha256()
    h.update(json.dumps({"design": design.to_dict(), "points": points, "profiles": profiles,
                         "options": {k: repr(v) for k, v in sorted(options.items())}, "version": __version__,
                         "format": _FORMAT}, sort_keys=True, default=repr).encode())
    for name in sorted(table):
        h.update(name.encode())
        h.update(np.ascontiguousarray(table[name], dtype=np.float64).tobytes())
    return h.hexdigest()


def _pack(records: dict) -> bytes:
    arrays = {k: records[k] for k in ("success", "status", "niter", "residual", "message")}
    arrays["applicable"] = np.array(records["applicable"], dtype=str)
    for name, col in records["scalars"].items():
        arrays[f"scalar:{name}"] = col
    for name, col in records["profiles"].items():
        arrays[f"profile:{name}"] = col
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _unpack(path: str) -> dict:
    with np.load(path, allow_pickle=False) as z:
        rec = {k: z[k] for k in ("success", "status", "niter", "residual", "message")}
        rec["applicable"] = [str(a) for a in z["applicable"]]
        rec["scalars"] = {k[7:]: z[k] for k in z.files if k.startswith("scalar:")}
        rec["profiles"] = {k[8:]: z[k] for k in z.files if k.startswith("profile:")}
    return rec


def _check_out(out: str, force: bool) -> None:
    if os.path.isdir(out):
        raise InputError(f"output {out} is a folder; give a file name (RESULT.nc)")
    if os.path.exists(out) and not force:
        raise InputError(f"output {out} exists; choose another name or pass --force to replace it")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        raise InputError(f"output {out}: the folder {parent} does not exist")


def _open_sidecar(side: str, fingerprint: str, n: int, restart: bool) -> dict:
    """Existing finished chunks ``(start, stop) -> path`` of the same sweep; refuse another sweep's sidecar."""
    if os.path.lexists(side) and not os.path.isdir(side):
        raise InputError(f"{side} exists and is not a folder (it is where a sweep keeps its finished chunks)")
    if restart and os.path.isdir(side):
        shutil.rmtree(side)
    if not os.path.isdir(side):
        return {}
    manifest = os.path.join(side, _MANIFEST)
    try:
        with open(manifest, encoding="utf-8") as fh:
            info = json.load(fh)
    except (OSError, ValueError):
        info = {}
    if not info and not any(_CHUNK.match(name) for name in os.listdir(side)):
        return {}       # interrupted before its first chunk: nothing to keep, nothing to refuse
    if info.get("fingerprint") != fingerprint:
        raise InputError(f"{side} holds the finished chunks of a different sweep (another configuration, "
                         f"points, profiles or ngflow version); remove it, or pass --restart to discard it")
    done = {}
    for name in os.listdir(side):
        m = _CHUNK.match(name)
        if m:
            a, b = int(m.group(1)), int(m.group(2))
            if 0 <= a < b <= n:
                done[(a, b)] = os.path.join(side, name)
    # overlapping chunks (two runs at once) are harmless, but keep one cover: earliest start, longest first
    kept, covered = {}, np.zeros(n, dtype=bool)
    for (a, b), path in sorted(done.items(), key=lambda kv: (kv[0][0], -kv[0][1])):
        if not covered[a:b].any():
            kept[(a, b)] = path
            covered[a:b] = True
    return kept


def run_sweep(config, out, *, engine="serial", workers: int | None = None, scheduler=None,
              chunk_size: int | None = None, points: int | None = None, profiles: int | None = None,
              force: bool = False, restart: bool = False, progress: bool = False, before_write=None,
              on_error: str = "record", **options) -> SweepRun:
    """Run a sweep and write its result to ``out`` (NetCDF), resuming from the sidecar of an earlier run.

    Parameters
    ----------
    config : SweepConfig or Design
        What to solve (:func:`~ngflow.sweep.load_sweep_config`, or a :class:`~ngflow.sweep.Design`).
    out : str or path
        The NetCDF file to write (whole, by a rename, once every row is done).
    engine, workers, scheduler, chunk_size
        As for :func:`~ngflow.sweep.solve_many`; ``engine="auto"`` picks Dask when a scheduler is given,
        else a process pool of ``workers`` when the rows to solve pay for its start-up, else this process
        (:func:`~ngflow.sweep.engines.choose_engine`).
    points, profiles : int, optional
        Override the configuration's mesh nodes and profile grid.
    force : bool
        Replace an existing ``out`` (otherwise refused before anything is solved).
    restart : bool
        Discard the sidecar of an earlier run instead of resuming from it.
    progress : bool
        A tqdm bar on stderr when it is a terminal.
    before_write : callable, optional
        Called just before ``out`` is written (a check that the run was not interrupted).
    on_error : {"record", "raise"}
        A solve that raises is recorded as a failed row (default) or stops the sweep (finished chunks kept).

    Returns
    -------
    SweepRun
    """
    from .engines import choose_engine, chunk_bounds, estimated_solve_seconds
    from .engines import chunk_size as auto_chunk

    if isinstance(config, Design):
        config = SweepConfig(design=config)
    if not isinstance(config, SweepConfig):
        raise InputError(f"config must be a SweepConfig or a Design, got {type(config).__name__}")
    design = config.design
    points = config.points if points is None else check_int("points", points, low=5, high=200_000)
    profiles = config.profiles if profiles is None else check_int("profiles", profiles, low=0, high=100_000)
    out = os.fspath(out)
    _check_out(out, force)
    t0 = time.perf_counter()
    table = design.table()
    cases, invalid = design.cases(table)
    n = len(cases)
    if all(c is None for c in cases):
        raise InputError(f"every design point is refused by {design.geometry}; the first: {invalid[0]}")
    solve_options = {"points": points, **options}
    fingerprint = _fingerprint(design, table, points, profiles, options)
    side = sidecar_path(out)
    done = _open_sidecar(side, fingerprint, n, restart)
    covered = np.zeros(n, dtype=bool)
    for a, b in done:
        covered[a:b] = True
    todo = np.flatnonzero(~covered)
    task_seconds = []
    parts = {}
    for (a, b), path in done.items():
        try:
            parts[(a, b)] = _unpack(path)
        except (OSError, ValueError, KeyError):    # unreadable: solve those rows again
            covered[a:b] = False
    todo = np.flatnonzero(~covered)
    resumed = n - todo.size
    if todo.size:
        eng = choose_engine(engine, workers, scheduler, cases=int(todo.size), points=points)
        with eng:
            size = (auto_chunk(int(todo.size), eng.workers, estimated_solve_seconds(points)) if chunk_size is None
                    else check_int("chunk_size", chunk_size, low=1))
            bounds = chunk_bounds(todo, size)
            tasks = [ChunkTask(tuple(cases[a:b]), solve_options, True, profiles, on_error, tuple(invalid[a:b]))
                     for a, b in bounds]
            _start_sidecar(side, fingerprint, n)

            def keep(i, output):
                a, b = bounds[i]
                from ..io.atomic import write_atomic

                write_atomic(os.path.join(side, f"rows-{a}-{b}.npz"), _pack(output.value))
                parts[(a, b)] = output.value
                task_seconds.append(output.seconds)

            run_tasks(eng, tasks, progress=progress, sizes=[b - a for a, b in bounds], on_done=keep)
    records = concat_records([parts[k] for k in sorted(parts)])
    attrs = {"varied": " ".join(design.names), "design": json.dumps(design.to_dict()), "config": config.text,
             "config_file": config.source, "points": points, "profiles": profiles, "fingerprint": fingerprint,
             "invalid": int(sum(1 for c in cases if c is None))}
    ds = records_to_dataset(records, {name: table[name] for name in design.names}, attrs)
    data = bytes(ds.to_netcdf(engine="scipy"))
    if before_write is not None:
        before_write()
    from ..io.atomic import write_atomic

    if os.path.exists(out) and not force:      # appeared while we solved: still never clobbered
        raise InputError(f"output {out} exists (written meanwhile); finished chunks are kept in {side}")
    write_atomic(out, data)
    shutil.rmtree(side, ignore_errors=True)
    return SweepRun(dataset=ds, out=out, cases=n, resumed=resumed, solved=int(todo.size),
                    failed=int(ds.attrs["failed"]), invalid=int(ds.attrs["invalid"]), task_seconds=task_seconds,
                    elapsed=time.perf_counter() - t0)


def _start_sidecar(side: str, fingerprint: str, n: int) -> None:
    from .. import __version__
    from ..io.atomic import write_atomic

    try:
        os.mkdir(side)
    except FileExistsError:
        pass
    except OSError as exc:
        raise OSError(exc.errno or errno.EIO, exc.strerror or "cannot create the sidecar folder", side) from None
    manifest = {"fingerprint": fingerprint, "cases": n, "ngflow_version": __version__, "format": _FORMAT,
                "note": "finished chunks of an ngflow sweep; rerun the same command to resume"}
    write_atomic(os.path.join(side, _MANIFEST), json.dumps(manifest, indent=1) + "\n")


def open_result(path):
    """Read a sweep result (NetCDF) into memory as an :class:`xarray.Dataset`."""
    import xarray as xr

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"sweep result {path}: no such file")
    try:
        with xr.open_dataset(path, engine="scipy") as ds:
            return ds.load()
    except (ValueError, TypeError, OSError) as exc:
        raise InputError(f"sweep result {path}: not a NetCDF file written by ngflow sweep ({exc})") from None
