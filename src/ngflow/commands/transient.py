"""``ngflow transient GEOMETRY ...``: a flow that starts (and stops), integrated in time.

The geometries and their parameter flags come from the case registry as for ``ngflow solve`` (read only when
``transient`` is parsed). The drive is the case's own (wall speed, wall stress, or gravity), optionally ramped
up smoothly (``--ramp``, for wall drives) and stopped at a time (``--stop-at``). The run prints a summary;
``--netcdf`` (xarray, scipy engine) and ``--csv`` write the saved fields whole, only when the run succeeds
unless ``--write-failed``.
"""

from __future__ import annotations

from . import check_not_interrupted, int_in
from ._cases import add_geometries, case_from_args, defer


def add_parser(sub) -> None:
    p = sub.add_parser("transient", help="integrate a flow in time (start-up, cessation)",
                       description="Integrate momentum, elastic relaxation and the material's fluidity equation "
                                   "in time (units: lengths d, stresses the reference pressure, times t_i).")
    defer(p, lambda parser: add_geometries(parser, _add_options, description="; integrated in time",
                                           drive_required=False, material_help="; its model and t0 give the "
                                           "fluidity equation"))


def _add_options(g, cls, drives) -> None:
    from ..solvers.transient import DEFAULT_POINTS, DENSITY, SHEAR_MODULUS

    g.add_argument("--t-end", type=float, required=True, metavar="T", help="final time (> 0, units of t_i)")
    g.add_argument("--points", type=int_in("points", 5, 100_000), default=DEFAULT_POINTS,
                   help=f"mesh nodes (integer in [5, 100000], default {DEFAULT_POINTS})")
    g.add_argument("--initial", choices=("rest", "steady"), default="rest",
                   help="start at rest (default) or from the steady state of the drive")
    g.add_argument("--seed", type=float, default=0.0,
                   help="fluidity at rest (>= 0; the dynamic form needs > 0 between g = 0 walls)")
    if drives:
        g.add_argument("--ramp", type=float, default=0.0, metavar="TIME",
                       help="reach the wall drive smoothly, 1 - exp(-(t/TIME)^2) (default 0: at once)")
    g.add_argument("--stop-at", type=float, default=None, metavar="TIME",
                   help="stop the drive (wall speed or stress to 0, or gravity off) at this time")
    g.add_argument("--save-every", type=float, default=None, metavar="DT", help="save the fields every DT")
    g.add_argument("--steady-tol", type=float, default=None, metavar="TOL",
                   help="stop once every relative rate |dy/dt|/max|y| is below TOL")
    g.add_argument("--rtol", type=float, default=1e-5, help="local error tolerance (default 1e-5)")
    g.add_argument("--density", type=float, default=DENSITY, help=f"bulk density (default {DENSITY:g})")
    g.add_argument("--shear-modulus", type=float, default=SHEAR_MODULUS,
                   help=f"elastic shear modulus G >> P (default {SHEAR_MODULUS:g})")
    g.add_argument("--netcdf", metavar="FILE", help="write the saved fields as NetCDF to FILE")
    g.add_argument("--csv", metavar="FILE", help="write the saved fields as CSV (one row per time and node)")
    g.add_argument("--plot", metavar="FILE", help="draw the velocity in space and time as PNG to FILE")
    g.add_argument("--no-progress", action="store_true", help="no progress bar (shown on a terminal only)")
    g.add_argument("--write-failed", action="store_true", help="write the files even when the run fails")
    g.set_defaults(run=_run, case_class=cls)


def _run(args) -> int:
    import time

    from ..solvers.transient import Schedule, solve_transient

    case = case_from_args(args)
    drive = case.drive()
    options = {}
    if drive.kind == "prescribed":
        if args.stop_at is not None:
            options["body_force"] = Schedule(1.0, 0.0, args.stop_at)
    else:
        schedule = Schedule(drive.value, args.ramp, args.stop_at)
        options["wall_speed" if drive.kind == "speed" else "wall_stress"] = schedule
    observers, bar = _progress(args)
    save_every = args.save_every
    if save_every is None and args.plot:
        save_every = args.t_end / 100.0   # a space-time picture needs the fields between the ends
    start = time.perf_counter()
    try:
        res = solve_transient(case, args.t_end, points=args.points, initial=args.initial, seed=args.seed,
                              save_every=save_every, stop_when_steady=args.steady_tol, rtol=args.rtol,
                              density=args.density, shear_modulus=args.shear_modulus, observers=observers,
                              **options)
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - start
    written = []
    if res.success or args.write_failed:
        if args.netcdf:
            check_not_interrupted()
            res.to_netcdf(args.netcdf)
            written.append(args.netcdf)
        if args.csv:
            check_not_interrupted()
            res.to_csv(args.csv)
            written.append(args.csv)
        if args.plot:
            from ..io.atomic import write_atomic
            from ..plotting.dynamics import plot_space_time, png

            data = png(plot_space_time(res))
            check_not_interrupted()
            write_atomic(args.plot, data)
            written.append(args.plot)
    print(_summary(res, elapsed, written, [f for f in (args.netcdf, args.csv, args.plot) if f and f not in written]))
    return 0 if res.success else 1


def _progress(args):
    """A tqdm bar over simulated time on a terminal (stderr), fed by a Progress observer; none otherwise."""
    import sys

    if args.no_progress or not sys.stderr.isatty():
        return (), None
    from tqdm import tqdm

    from ..solvers.transient import Progress

    bar = tqdm(total=args.t_end, unit="t_i", desc="ngflow transient", file=sys.stderr,
               bar_format="{desc}: {percentage:3.0f}% |{bar}| t = {n:.4g}/{total:.4g} [{elapsed}<{remaining}]")

    def update(t, state):
        bar.update(min(t, args.t_end) - bar.n)

    return (Progress(update, every=args.t_end / 200.0),), bar


def _summary(res, elapsed, written, skipped) -> str:
    case, sc = res.case, res.scalars
    params = ", ".join(f"{k}={v}" for k, v in case.parameters().items() if v is not None)
    lines = [f"{case.name} (transient): {case.material.name or 'custom material'}, model {case.material.model} "
             f"({params})",
             f"  {res.message}" if res.success else f"  FAILED: {res.message}",
             f"  t = {sc['t_final']:.6g}: {sc['steps']} steps ({sc['rejected_steps']} rejected), "
             f"{sc['newton_iterations']} Newton iterations, {len(res.x)} nodes, {len(res.time)} saved times, "
             f"{elapsed:.2f} s",
             f"  wall shear stress     {sc['wall_shear_stress']:.10g}",
             f"  drive-end velocity    {sc['drive_velocity']:.10g}",
             f"  largest fluidity      {sc['max_fluidity']:.10g}"]
    for path in written:
        lines.append(f"  fields written to {path}")
    for path in skipped:
        lines.append(f"  nothing written to {path}: the run failed (--write-failed writes it)")
    return "\n".join(lines)
