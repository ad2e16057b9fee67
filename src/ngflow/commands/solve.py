"""``ngflow solve GEOMETRY ...``: one steady solve, printed as a summary or as JSON.

The geometries are the registered flow cases (:data:`ngflow.cases.GEOMETRIES`), each subcommand built from
its class's facts: ``summary`` (help line), ``parameter_help`` (one ``--flag`` per parameter, required when
the field has no default) and whether it has ``wall_speed`` / ``wall_stress`` fields (the drive flags).
A case with a required field that is not a parameter (e.g. ``StressField``'s stress field) is not offered.
Registering a case adds its subcommand; the registry is read (and :mod:`ngflow.cases` imported) only when
``solve`` is parsed, so ``ngflow --help`` stays fast.
"""

from __future__ import annotations

from .. import defaults
from . import check_not_interrupted, int_in
from ._cases import add_geometries, case_from_args, defer, offered  # noqa: F401 (offered: public)

POINTS_RANGE = (5, 200_000)


def add_parser(sub) -> None:
    p = sub.add_parser("solve", help="solve one steady flow of the paper's geometries",
                       description="Solve one steady flow in the paper's dimensionless units "
                                   "(lengths in d, stresses in P_wall, velocities in d sqrt(P_wall/m)).")
    defer(p, lambda parser: add_geometries(parser, _add_options))


def _add_options(g, cls, drives) -> None:
    low, high = POINTS_RANGE
    g.add_argument("--points", type=int_in("points", low, high), default=defaults.POINTS,
                   help=f"mesh nodes on the solved interval (integer in [{low}, {high}], default {defaults.POINTS})")
    g.add_argument("--csv", metavar="FILE", help="write the profile as CSV to FILE (only if the solve "
                                                 "succeeds, unless --write-failed)")
    g.add_argument("--write-failed", action="store_true",
                   help="write --csv even when the solve does not converge (its header says so)")
    g.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    g.set_defaults(run=_run, case_class=cls)


def _run(args) -> int:
    import json
    import time

    from ..solvers import solve

    case = case_from_args(args)
    start = time.perf_counter()
    res = solve(case, points=args.points)
    elapsed = time.perf_counter() - start
    written = None
    if args.csv and (res.success or args.write_failed):
        check_not_interrupted()
        res.to_csv(args.csv)
        written = args.csv
    if args.json:
        print(json.dumps(res.to_dict()))
    else:
        print(_summary(res, elapsed, args.csv, written))
    return 0 if res.success else 1


def _summary(res, elapsed: float, csv, written) -> str:
    case = res.case
    params = ", ".join(f"{k}={v}" for k, v in case.parameters().items() if v is not None)
    lines = [f"{case.name}: {case.material.name or 'custom material'} ({params})",
             f"  {res.message}" if res.success else f"  FAILED: {res.message}",
             f"  iterations {res.niter}, drive residual {res.residual:.2e}, {len(res.x)} nodes, "
             f"{elapsed * 1e3:.2f} ms"]
    sc = res.scalars
    if res.success and sc["mu_wall"] is not None:
        lines.append(f"  mu at the wall        {sc['mu_wall']:.12g}")
        lines.append(f"  wall shear stress S   {sc['wall_shear_stress']:.12g}  (P_wall)")
        excess = sc["mu_wall"] - case.material.mu_s
        note = ("  (rate-independent regime: mu_wall -> mu_s, the profile scales with the drive)"
                if 0.0 <= excess < 1e-3 * case.material.mu_s else "")
        lines.append(f"  mu_wall - mu_s        {excess:.6g}{note}")
    if res.success and sc["center_velocity"] is not None:
        lines.append(f"  centre velocity       {sc['center_velocity']:.12g}")
    if written:
        lines.append(f"  profile written to {written}" + ("" if res.success else " (not a solution: the "
                                                                               "solve did not converge)"))
    elif csv:
        lines.append(f"  no profile written to {csv}: the solve did not converge (--write-failed writes it)")
    return "\n".join(lines)
