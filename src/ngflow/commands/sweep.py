"""``ngflow sweep CONFIG.toml``: solve a design of cases into one NetCDF file; ``ngflow sweep plot RESULT.nc``.

The result is written whole, once every case is done; finished chunks are kept in ``RESULT.nc.partial``
meanwhile, so an interrupted sweep (Ctrl-C: "ngflow: interrupted", status 130) resumes where it stopped
when run again. Exit status 1 when any case failed (the failures are in the file, with status and message).
See docs/sweeps.md.
"""

from __future__ import annotations

import os
import sys

from ..errors import InputError
from . import check_not_interrupted, int_in

__all__ = ["add_parser"]

_ENGINES = ("auto", "serial", "process", "dask")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep", help="solve a grid / random / Latin-hypercube design of cases into one NetCDF file",
        description="ngflow sweep CONFIG.toml [options]: solve every case of a design (docs/sweeps.md) on "
                    "this process, a process pool or a Dask cluster, and write one NetCDF file. "
                    "ngflow sweep plot RESULT.nc --x P1 --y P2 --var SCALAR: plot a scalar of a result.")
    p.add_argument("config", metavar="CONFIG | plot", help="the sweep configuration (TOML), or 'plot'")
    p.add_argument("result", metavar="RESULT.nc", nargs="?", help="(plot) the sweep result to plot")
    p.add_argument("--out", metavar="FILE", help="output: the NetCDF result (default <CONFIG stem>.nc), or the "
                                                 "plot's PNG (default <RESULT stem>-<VAR>.png)")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    run = p.add_argument_group("running a sweep")
    run.add_argument("--engine", choices=_ENGINES, default="auto",
                     help="where the solves run (default auto: a process pool of --workers when the solves "
                          "it takes off this process pay for its start-up, dask with --scheduler)")
    run.add_argument("--workers", type=int_in("workers", 1, 4096), metavar="N",
                     help="worker processes of the pool or of a local Dask cluster (default: the CPUs available)")
    run.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://host:8786); needs the dask "
                                                           "extra (pip install 'ngflow[dask]')")
    run.add_argument("--chunk-size", type=int_in("chunk-size", 1, 10_000_000), metavar="N",
                     help="cases per task (default: tasks of 50-250 ms by a cost estimate)")
    run.add_argument("--points", type=int_in("points", 5, 200_000), metavar="N",
                     help="mesh nodes per solve (default: the configuration's, else 2000)")
    run.add_argument("--profiles", type=int_in("profiles", 0, 100_000), metavar="N",
                     help="also store every profile on N nodes of a common normalised grid (default: the "
                          "configuration's, else 0)")
    run.add_argument("--restart", action="store_true", help="discard the finished chunks of an earlier run")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    plot = p.add_argument_group("plotting a result (ngflow sweep plot RESULT.nc ...)")
    plot.add_argument("--x", metavar="P1", help="parameter on the horizontal axis")
    plot.add_argument("--y", metavar="P2", help="parameter on the vertical axis")
    plot.add_argument("--var", metavar="SCALAR", help="the scalar shown in colour (mu_wall, wall_shear_stress, ...)")
    plot.add_argument("--where", metavar="NAME=VALUE", action="append", default=[],
                      help="keep the cases with this parameter value (repeatable), for designs varying more "
                           "than two parameters")
    plot.add_argument("--log-x", action="store_true", help="logarithmic horizontal axis")
    plot.add_argument("--log-y", action="store_true", help="logarithmic vertical axis")
    plot.add_argument("--log-color", action="store_true", help="logarithmic colour scale")
    p.set_defaults(run=_run)


_RUN_ONLY = ("engine", "workers", "scheduler", "chunk_size", "points", "profiles", "restart", "no_progress")
_PLOT_ONLY = ("x", "y", "var", "where", "log_x", "log_y", "log_color")


def _given(args, name) -> bool:
    value = getattr(args, name)
    return value not in (None, False, [], "auto")


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _run(args) -> int:
    if args.config == "plot":
        for name in _RUN_ONLY:
            if _given(args, name):
                raise InputError(f"{_flag(name)} is for running a sweep, not for plot")
        return _plot(args)
    if args.result is not None:
        raise InputError(f"unexpected argument {args.result!r} (ngflow sweep CONFIG.toml [options], or "
                         f"ngflow sweep plot RESULT.nc ...)")
    for name in _PLOT_ONLY:
        if _given(args, name):
            raise InputError(f"{_flag(name)} is for ngflow sweep plot RESULT.nc, not for running a sweep")
    return _sweep(args)


def _sweep(args) -> int:
    from ..sweep.design import load_sweep_config
    from ..sweep.run import run_sweep, sidecar_path

    cfg = load_sweep_config(args.config)
    out = args.out or os.path.splitext(os.path.basename(args.config))[0] + ".nc"
    engine = "dask" if args.scheduler and args.engine == "auto" else args.engine
    if args.scheduler and engine != "dask":
        raise InputError(f"--scheduler is for --engine dask, not {engine}")
    if engine == "serial" and args.workers not in (None, 1):
        raise InputError("--workers applies to the process and dask engines")
    side = sidecar_path(out)
    try:
        res = run_sweep(cfg, out, engine=engine, workers=args.workers, scheduler=args.scheduler,
                        chunk_size=args.chunk_size, points=args.points, profiles=args.profiles, force=args.force,
                        restart=args.restart, progress=not args.no_progress, before_write=check_not_interrupted)
    except KeyboardInterrupt:
        _kept_note(side)
        raise
    except Exception as exc:
        from concurrent.futures.process import BrokenProcessPool

        if isinstance(exc, BrokenProcessPool):
            print(f"ngflow: error: a worker process died ({exc}); finished chunks are kept in {side}, "
                  f"rerun to resume", file=sys.stderr)
            return 1
        raise
    print(_summary(res))
    return 0 if res.failed == 0 else 1


def _kept_note(side: str) -> None:
    try:
        kept = [n for n in os.listdir(side) if n.startswith("rows-")] if os.path.isdir(side) else []
        if kept:
            print(f"ngflow: {len(kept)} finished chunks kept in {side}; run the same command again to resume",
                  file=sys.stderr)
    except OSError:
        pass


def _summary(res) -> str:
    import collections

    import numpy as np

    ds = res.dataset
    lines = [f"wrote {res.out}: {res.cases} cases of {ds.attrs.get('varied', '')} "
             f"({res.cases - res.failed} succeeded, {res.failed} failed) in {res.elapsed:.2f} s"]
    if res.resumed:
        lines.append(f"  {res.resumed} cases taken from the finished chunks of an earlier run, {res.solved} solved now")
    if res.failed:
        status = np.asarray(ds["status"].values)[~np.asarray(ds["success"].values, dtype=bool)]
        counts = collections.Counter(int(s) for s in status)
        messages = np.asarray(ds["message"].values)[~np.asarray(ds["success"].values, dtype=bool)]
        first = {}
        for s, m in zip(status, messages):
            first.setdefault(int(s), str(m))
        for s, k in sorted(counts.items()):
            lines.append(f"  FAILED status {s}: {k} cases, e.g. {first[s]}")
        lines.append("  (failed cases are in the file with success = 0, their status and message; their "
                     "scalars are NaN)")
    return "\n".join(lines)


def _plot(args) -> int:
    import io

    from ..io.atomic import write_atomic
    from ..plotting.sweep import plot_sweep
    from ..sweep.run import open_result

    if args.result is None:
        raise InputError("ngflow sweep plot needs the result file: ngflow sweep plot RESULT.nc --x P1 --y P2 "
                         "--var SCALAR")
    for flag, value in (("--x", args.x), ("--y", args.y), ("--var", args.var)):
        if not value:
            raise InputError(f"ngflow sweep plot needs {flag}")
    where = {}
    for item in args.where:
        name, sep, text = item.partition("=")
        try:
            value = float(text)
        except ValueError:
            value = None
        if not sep or not name or value is None:
            raise InputError(f"--where must be NAME=VALUE with a number VALUE, got {item!r}")
        where[name.strip()] = value
    out = args.out or f"{os.path.splitext(os.path.basename(args.result))[0]}-{args.var}.png"
    ds = open_result(args.result)
    import matplotlib.pyplot as plt

    ax = plot_sweep(ds, args.x, args.y, args.var, logx=args.log_x, logy=args.log_y, logc=args.log_color,
                    where=where)
    ax.figure.tight_layout()
    buf = io.BytesIO()
    ax.figure.savefig(buf, format="png", dpi=120)
    plt.close(ax.figure)
    if os.path.exists(out) and not args.force:
        raise InputError(f"--out {out} exists; choose another name or pass --force")
    check_not_interrupted()
    write_atomic(out, buf.getvalue())
    print(f"wrote {out}")
    return 0
