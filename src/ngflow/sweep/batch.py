"""Batched solves: many flow cases through one engine, as a list of results or one xarray Dataset.

:func:`solve_many` splits the cases into chunks (tasks of at least ~50 ms, :func:`~ngflow.sweep.engines.chunk_size`),
runs each chunk with :func:`ngflow.solve` on the chosen engine and puts the chunks back in order: the
output is the same, bit for bit, whichever engine ran it. With ``as_dataset=True`` each worker reduces its
results to *records* (the scalars, the status and, optionally, the profiles on a common normalised grid)
before sending them back, so a sweep ships a few hundred bytes per case instead of the full profiles.

Status codes are those of :data:`ngflow.errors.MESSAGES` (0 converged, 1 prescribed stress, 2-5 not
converged or no flow), plus two of a batch: :data:`STATUS_INVALID` (the case could not be built: its
parameters are outside the allowed range) and :data:`STATUS_RAISED` (the solver raised; with
``on_error="record"``). A failed case keeps ``success = False``, its status and message; its scalars and
profiles are NaN, never a number that could be mistaken for a solution.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..errors import InputError, check_choice, check_int

__all__ = ["solve_many", "records_to_dataset", "case_inputs", "STATUS_INVALID", "STATUS_RAISED",
           "STATUS_MEANINGS", "PROFILE_FIELDS"]

#: Status of a case whose parameters were refused when the case was built (a design point outside the
#: allowed range, e.g. a chute too light to flow).
STATUS_INVALID = -1
#: Status of a case whose solve raised an exception (recorded only with ``on_error="record"``).
STATUS_RAISED = -2
#: The fields of a profile, in the order of :data:`ngflow.results.steady.PROFILE_FIELDS` (x first).
PROFILE_FIELDS = ("x", "velocity", "mu", "pressure", "fluidity", "local_fluidity", "shear_rate",
                  "inertial_number")


def _status_meanings() -> dict:
    from ..errors import MESSAGES

    return {STATUS_INVALID: "invalid case: its parameters were refused when it was built",
            STATUS_RAISED: "the solver raised an exception (recorded with on_error='record')", **MESSAGES}


#: status code -> meaning, for the ``status`` variable of a dataset
STATUS_MEANINGS = _status_meanings()


# ---------------------------------------------------------------------------------------------------------
# the task a worker runs
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ChunkTask:
    """One task: solve ``cases`` (None stands for an invalid case, with its reason in ``invalid``)."""

    cases: tuple
    options: dict
    reduce: bool = True
    profiles: int = 0
    on_error: str = "raise"
    invalid: tuple = ()
    #: full results' profiles go through files of shared memory of this batch prefix (:mod:`._shared_memory`)
    profile_prefix: str | None = None


@dataclass(frozen=True)
class ChunkOutput:
    """What a task returns: results or records, the seconds it took and the worker that ran it."""

    value: object
    seconds: float
    pid: int
    started: float    # time.time() at the task's start, for time-to-first-result in the benchmark
    cpu_seconds: float = float("nan")   # CPU time of the thread that ran the task (below ``seconds``: cores shared)


def run_chunk(task: ChunkTask) -> ChunkOutput:
    """Solve every case of a task in order (the function each engine runs). With ``reduce`` each result is
    cut down to its record as soon as it is solved, so a chunk holds one full profile at a time."""
    from ..solvers import solve

    wall0, t0, cpu0 = time.time(), time.perf_counter(), time.thread_time()
    records = _Records(len(task.cases), task.profiles) if task.reduce else None
    writer = None
    if records is None and task.profile_prefix is not None:
        from ._shared_memory import ProfileWriter

        writer, slots = ProfileWriter(task.profile_prefix, len(task.cases)), []
    results = []
    for k, case in enumerate(task.cases):
        if case is None:
            r = ("invalid", task.invalid[k])
        else:
            try:
                r = solve(case, **task.options)
            except Exception as exc:    # noqa: BLE001 - recorded only when asked for
                if task.on_error == "raise":
                    raise
                r = ("raised", f"{type(exc).__name__}: {_one_line(exc)}")
        if records is not None:
            records.add(r)
            del r   # freed before the next solve, whose arrays then reuse its (cache-warm) memory
            continue
        r = _failed_result(case, r) if isinstance(r, tuple) else r
        if writer is not None:
            slots.append(writer.add(r))     # its profiles written and dropped: memory for the next solve
            r.case = None                   # the caller has it
        results.append(r)
    if records is not None:
        value = records.columns()
    elif writer is not None:
        from ._shared_memory import SharedChunk

        value = SharedChunk(writer.finish(), results, slots)
    else:
        value = results
    return ChunkOutput(value, time.perf_counter() - t0, os.getpid(), wall0, time.thread_time() - cpu0)


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


def _failed_result(case, failure):
    from ..results import SteadyResult

    kind, text = failure
    status = STATUS_INVALID if kind == "invalid" else STATUS_RAISED
    return SteadyResult.failed(case, np.empty(0), status, _failure_message(kind, text), 0)


def _failure_message(kind: str, text: str) -> str:
    return f"invalid case: {text}" if kind == "invalid" else f"the solver raised {text}"


class _Records:
    """Columns of ``m`` results (or ``(kind, reason)`` failures), added in order: scalars, status, optional
    profiles on ``profiles`` nodes of the normalised coordinate (linear interpolation of the solver's nodes).

    A result leaves one row (its status and its scalars' dict, small and kept as they are); the rows become
    columns once, in :meth:`columns`, so a solve is followed by no array writes but the profiles'."""

    def __init__(self, m: int, profiles: int):
        self.m, self.profiles = m, profiles
        # per result: success, status, niter, residual, message, its scalars if reported, the names it gives
        self.rows: list[tuple] = []
        self.grid = np.linspace(0.0, 1.0, profiles) if profiles else None
        self.prof = {f: np.full((m, profiles), np.nan) for f in PROFILE_FIELDS} if profiles else {}

    def add(self, r) -> None:
        if isinstance(r, tuple):
            kind, text = r
            status = STATUS_INVALID if kind == "invalid" else STATUS_RAISED
            self.rows.append((False, status, 0, np.nan, _failure_message(kind, text), None, ()))
            return
        i = len(self.rows)
        success = bool(r.success)
        # a failed solve's scalars are named (their columns exist) but never reported: its last iterate
        self.rows.append((success, int(r.status), int(r.niter), float(r.residual), str(r.message),
                          r.scalars if success else None, r.scalars))
        if self.profiles and success and len(r.x) >= 2:
            x = np.asarray(r.x, dtype=float)
            s = (x - x[0]) / (x[-1] - x[0])
            for f in PROFILE_FIELDS:
                self.prof[f][i] = np.interp(self.grid, s, np.asarray(getattr(r, f), dtype=float))

    def columns(self) -> dict:
        success, status, niter, residual, message, reported, named = list(zip(*self.rows)) or [()] * 7
        scalars, applicable = {}, []
        for name in dict.fromkeys(itertools.chain.from_iterable(named)):     # in order of first appearance
            values = [None if d is None else d.get(name) for d in reported]
            if values.count(None) < len(values):
                applicable.append(name)
            scalars[name] = np.array(values, dtype=float)      # (None, not reported, converts to NaN)
        return {"success": np.array(success, dtype=bool), "status": np.array(status, dtype=np.int32),
                "message": np.array(message, dtype=str), "niter": np.array(niter, dtype=np.int32),
                "residual": np.array(residual, dtype=float), "scalars": scalars, "applicable": sorted(applicable),
                "profiles": self.prof}


def _records(results, profiles: int) -> dict:
    """The records of a list of results (see :class:`_Records`)."""
    rec = _Records(len(results), profiles)
    for r in results:
        rec.add(r)
    return rec.columns()


def concat_records(parts: list) -> dict:
    """Join the records of consecutive chunks (in row order)."""
    if not parts:
        raise InputError("no records to join")
    names = []
    for p in parts:
        for name in p["scalars"]:
            if name not in names:
                names.append(name)
    out = {k: np.concatenate([p[k] for p in parts]) for k in ("success", "status", "niter", "residual")}
    out["message"] = np.concatenate([np.asarray(p["message"], dtype=str) for p in parts])
    out["scalars"] = {n: np.concatenate([p["scalars"].get(n, np.full(len(p["status"]), np.nan)) for p in parts])
                      for n in names}
    out["applicable"] = sorted(set().union(*(p["applicable"] for p in parts)))
    fields = parts[0]["profiles"].keys()
    out["profiles"] = {f: np.concatenate([p["profiles"][f] for p in parts]) for f in fields}
    return out


# ---------------------------------------------------------------------------------------------------------
# the dataset
# ---------------------------------------------------------------------------------------------------------
#: Types of a case parameter that become an input column (others, e.g. a stress field's samples, do not).
_SCALAR = (bool, int, float, str, np.integer, np.floating)
#: The usual types of a parameter, all scalar (a set: a case's parameters are checked at once against it).
_PLAIN = {type(None), bool, int, float, str, np.float64}
#: Types of a numeric column (bool excepted).
_NUMBER = (int, float, np.integer, np.floating)


def case_inputs(cases) -> dict:
    """The inputs of ``cases`` as columns (name -> array, one entry per case): ``geometry``, every scalar
    case parameter (a drive not given is NaN; a wall condition its kind or value, as text when they mix) and
    the material's fields as ``material.<field>`` (its preset name as ``material``). Columns are in the order
    the names first appear, case by case."""
    n = len(cases)
    # each case's cells as one row of values under its tuple of names; cases of one kind and material share
    # the names, so their rows are transposed into columns at once (not written cell by cell)
    layouts: dict[tuple, tuple[list, list]] = {}   # names -> (case indices, rows of values)
    materials = {}   # a material's names and values, read once per distinct (hashable, frozen) material
    for i, case in enumerate(cases):
        if case is None:
            continue
        params = case.parameters()
        if not set(map(type, params.values())) <= _PLAIN:   # (a rare case: only then filtered value by value)
            params = {k: v for k, v in params.items() if v is None or isinstance(v, _SCALAR)}
        mat = case.material
        mat_cells = materials.get(mat)
        if mat_cells is None:
            fields = [f.name for f in dataclasses.fields(mat) if f.name != "name"]
            mat_cells = materials[mat] = (("material", *(f"material.{f}" for f in fields)),
                                          (mat.name, *(getattr(mat, f) for f in fields)))
        names = ("geometry", *params, *mat_cells[0])
        layout = layouts.get(names)
        if layout is None:
            layout = layouts[names] = ([], [])
        layout[0].append(i)
        layout[1].append((case.name, *params.values(), *mat_cells[1]))
    columns: dict[str, object] = {}
    for names, (index, rows) in layouts.items():
        whole = len(index) == n      # the one layout, of every case: its columns are complete as they are
        for name, values in zip(names, zip(*rows)):
            if whole:
                columns[name] = values
                continue
            column = columns.get(name)
            if column is None:
                column = columns[name] = np.full(n, None, dtype=object)
            column[index] = values
    out = {}
    for name, values in columns.items():
        column = _column(values)
        if column is not None:      # (None: a parameter no case gives, e.g. the wall stress of speed drives)
            out[name] = column
    return out


def _column(values) -> np.ndarray | None:
    """A column of numbers as floats (NaN where absent), else as text ("" where absent); None if empty."""
    values = list(values)
    kinds = set(map(type, values))
    if kinds <= {type(None)}:
        return None
    if all(issubclass(t, _NUMBER) and not issubclass(t, bool) for t in kinds - {type(None)}):
        return np.array(values, dtype=float)    # (None converts to NaN)
    if kinds == {str}:
        return np.array(values, dtype=str)
    return np.array(["" if v is None else str(v) for v in values], dtype=str)


def records_to_dataset(records: dict, inputs: dict, attrs: dict | None = None):
    """One :class:`xarray.Dataset` on the dimension ``case``: the inputs as coordinates, the scalars, the
    status (``success``, ``status``, ``message``, ``niter``, ``residual``) and, when the records hold
    profiles, each profile field on the normalised coordinate ``s = (x - x_a)/(x_b - x_a)`` in ``[0, 1]``
    (``x`` itself is a variable of ``(case, s)``). Scalars a geometry does not define (the chute's centre
    velocity elsewhere) are left out; failed cases are NaN in every scalar and profile."""
    import xarray as xr

    from ..results.steady import PROFILE_FIELDS as UNITS

    n = len(records["status"])
    coords = {"case": ("case", np.arange(n, dtype=np.int32))}
    for name, values in inputs.items():
        values = np.asarray(values)
        if values.shape != (n,):
            raise InputError(f"input {name!r} has {values.shape[0] if values.ndim else 0} values for {n} cases")
        coords[name] = ("case", values)
    data = {}
    keep = records["applicable"] if np.any(records["success"]) else list(records["scalars"])
    for name in records["scalars"]:
        if name in keep:
            data[name] = ("case", records["scalars"][name], {"long_name": name, "note": "NaN where not success"})
    data["success"] = ("case", records["success"])
    meanings = "; ".join(f"{k}: {v}" for k, v in sorted(STATUS_MEANINGS.items()))
    data["status"] = ("case", records["status"], {"meanings": meanings})
    data["message"] = ("case", records["message"].astype(object))
    data["niter"] = ("case", records["niter"])
    data["residual"] = ("case", records["residual"], {"long_name": "relative mismatch of the driven speed"})
    profiles = records["profiles"]
    if profiles:
        p = next(iter(profiles.values())).shape[1]
        coords["s"] = ("s", np.linspace(0.0, 1.0, p), {"long_name": "(x - x_a) / (x_b - x_a)"})
        for f, values in profiles.items():
            data[f] = (("case", "s"), values, {"units": UNITS.get(f, "")})
    clash = set(coords) & set(data)
    if clash:
        raise InputError(f"input names clash with result variables: {sorted(clash)}")
    from .. import __version__

    all_attrs = {"ngflow_version": __version__, "cases": n, "failed": int(n - np.count_nonzero(records["success"]))}
    all_attrs.update(attrs or {})
    return xr.Dataset(data, coords=coords, attrs=all_attrs)


# ---------------------------------------------------------------------------------------------------------
# the entry point
# ---------------------------------------------------------------------------------------------------------
def solve_many(cases, *, points: int = defaults.POINTS, engine="auto", workers: int | None = None,
               chunk_size: int | None = None, scheduler=None, as_dataset: bool = False, profiles: int = 0,
               on_error: str = "raise", progress: bool = False, **options):
    """Solve many flow cases, on this process, a process pool or a Dask cluster.

    Each case is solved by :func:`ngflow.solve` (``points`` and ``options`` passed on), exactly as one by
    one: the output is the same, bit for bit, for every engine, worker count and chunk size.

    Parameters
    ----------
    cases : sequence of FlowCase
        The cases, in output order.
    points : int
        Mesh nodes per solve.
    engine : {"auto", "serial", "process", "dask"} or engine object
        Where the chunks run (:mod:`ngflow.sweep.engines`); ``"dask"`` needs the ``dask`` extra.
        ``"auto"`` (:func:`~ngflow.sweep.engines.choose_engine`): Dask when a ``scheduler`` is given; else
        a process pool of ``workers`` when the time it saves exceeds its start-up
        (:data:`~ngflow.sweep.engines.POOL_START_SECONDS`, ~0.2 s measured): the cases' estimated solve
        time (:func:`~ngflow.sweep.engines.estimated_solve_seconds` each) times ``1 - 1/p`` for ``p``
        solves at once, less what taking back full results costs (nothing with ``as_dataset``); else this
        process. On 2 CPUs at 2000 nodes: a pool from 1,740 cases with ``as_dataset``, from 4,445 for
        results (their profiles come back through shared memory, :mod:`ngflow.sweep._shared_memory`, on
        Linux; never where they are pickled: they then cost more to send back than the second worker saves).
    workers : int, optional
        Processes of the pool or workers of a local Dask cluster (default: the CPUs available).
    chunk_size : int, optional
        Cases per task (default: :func:`~ngflow.sweep.engines.chunk_size`, tasks of at least ~50 ms).
    scheduler : str or dask.distributed.Client, optional
        A Dask scheduler (implies ``engine="dask"``; default a local cluster).
    as_dataset : bool
        Return one :class:`xarray.Dataset` (:func:`records_to_dataset`) instead of the results.
    profiles : int
        With ``as_dataset``, nodes of the common normalised grid the profiles are interpolated on (linear
        interpolation of the solver's nodes; 0: scalars only).
    on_error : {"raise", "record"}
        An exception in a solve propagates (default), or is recorded as a failed case
        (status :data:`STATUS_RAISED`, the exception in ``message``).
    progress : bool
        A tqdm progress bar on stderr, shown only when stderr is a terminal.

    Returns
    -------
    list of SteadyResult, or xarray.Dataset
        One entry per case, in the order of ``cases``.

    Notes
    -----
    The pool ``engine="auto"`` starts does not import the caller's main module, so an unguarded script is
    not run again in its workers; ``auto`` stays in this process when a case (or its material) is of a class
    defined in ``__main__``, which workers could not unpickle without it. An explicit ``engine="process"``
    imports it, as any process pool started by ``forkserver`` or ``spawn`` does: a script using one calls
    ``solve_many`` under ``if __name__ == "__main__":``.
    """
    from .engines import choose_engine, estimated_solve_seconds
    from .engines import chunk_size as auto_chunk

    cases = list(cases)
    points = check_int("points", points, low=5)
    profiles = check_int("profiles", profiles, low=0, high=100_000)
    check_choice("on_error", on_error, ("raise", "record"))
    if profiles and not as_dataset:
        raise InputError("profiles applies with as_dataset=True (results carry their full profiles)")
    from ..cases.base import FlowCase

    for i, c in enumerate(cases):
        if not isinstance(c, FlowCase):
            raise InputError(f"cases[{i}] must be a FlowCase (e.g. ngflow.AnnularShear), got {type(c).__name__}")
    needs_main = any(type(c).__module__ == "__main__" or type(c.material).__module__ == "__main__" for c in cases)
    eng = choose_engine(engine, workers, scheduler, cases=len(cases), points=points, results=not as_dataset,
                        needs_main=needs_main)
    shared = not as_dataset and _shares_memory(eng)
    # the batch's files are removed after the engine has stopped (its own pool: once running tasks are done)
    with _segments(shared) as segments, eng:
        if chunk_size is not None:
            size = check_int("chunk_size", chunk_size, low=1)
        else:
            size = auto_chunk(len(cases), eng.workers, estimated_solve_seconds(points))
            if shared:      # files of at most ~SHARED_TASK_BYTES: a full /dev/shm is then unlikely
                size = min(size, max(1, SHARED_TASK_BYTES // (8 * len(PROFILE_FIELDS) * points)))
        bounds = [(i, min(len(cases), i + size)) for i in range(0, len(cases), size)]
        tasks = [ChunkTask(tuple(cases[a:b]), {"points": points, **options}, as_dataset, profiles, on_error,
                           profile_prefix=segments.prefix if shared else None) for a, b in bounds]
        on_done = None
        if shared:
            taken = [None] * len(tasks)

            def on_done(i, output):     # each chunk's profiles copied out (its file released) once back
                taken[i] = segments.take(output.value, cases[bounds[i][0]:bounds[i][1]])

        parts = run_tasks(eng, tasks, progress=progress, sizes=[b - a for a, b in bounds], on_done=on_done)
    if not as_dataset:
        return [r for part in (taken if shared else (p.value for p in parts)) for r in part]
    if not cases:
        raise InputError("as_dataset needs at least one case")
    records = concat_records([p.value for p in parts])
    return records_to_dataset(records, case_inputs(cases), {"points": points})


#: Profiles a task of shared results writes at most (its chunk size is cut to fit): 8 MB, 62 results of 2000
#: nodes, about 15 ms of solves. Larger tasks gained nothing measured; a container's /dev/shm may be 64 MB.
SHARED_TASK_BYTES = 8_000_000


def _shares_memory(engine) -> bool:
    """Whether full results come back from ``engine`` through shared memory (:mod:`._shared_memory`): a
    local process pool that allows it, on a machine that has it."""
    if not getattr(engine, "shared_memory", False):
        return False
    from ._shared_memory import available

    return available()


def _segments(shared: bool):
    if not shared:
        return contextlib.nullcontext()
    from ._shared_memory import Segments

    return Segments()


def run_tasks(engine, tasks, *, progress=False, sizes=None, on_done=None) -> list:
    """Run ``tasks`` on an entered engine; return their :class:`ChunkOutput` in task order.

    ``on_done(index, output)`` is called as each task finishes (e.g. to keep it on disk); ``sizes`` (cases
    per task) drive the progress bar.
    """
    out = [None] * len(tasks)
    bar = _progress_bar(sum(sizes) if sizes else len(tasks), progress)
    try:
        for i, output in engine.map_unordered(run_chunk, tasks):
            out[i] = output
            if on_done is not None:
                on_done(i, output)
            if bar is not None:
                bar.update(sizes[i] if sizes else 1)
    finally:
        if bar is not None:
            bar.close()
    return out


def _progress_bar(total: int, progress: bool):
    if not progress:
        return None
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):
        tty = False
    if not tty:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="case", file=sys.stderr, smoothing=0.1, dynamic_ncols=True)
