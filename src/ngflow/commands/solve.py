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

POINTS_RANGE = (5, 200_000)
_DRIVES = {"wall_speed": "driving wall speed (> 0)",
           "wall_stress": "driving wall shear stress S/P_wall (> mu_s)"}
_PREFIX = "case__"     # namespace attributes of the case's own parameters (never clash with the options)


def add_parser(sub) -> None:
    p = sub.add_parser("solve", help="solve one steady flow of the paper's geometries",
                       description="Solve one steady flow in the paper's dimensionless units "
                                   "(lengths in d, stresses in P_wall, velocities in d sqrt(P_wall/m)).")
    _defer(p, _add_geometries)


def _defer(parser, populate) -> None:
    """Make ``parser`` call ``populate(parser)`` once, just before it first parses or formats help."""
    base = type(parser)

    class _Deferred(base):
        def _populate(self):
            todo = self.__dict__.pop("_ngflow_populate", None)
            if todo is not None:
                todo(self)

        def parse_known_args(self, *args, **kwargs):
            self._populate()
            return super().parse_known_args(*args, **kwargs)

        def _parse_known_args2(self, *args, **kwargs):    # newer argparse may enter here
            self._populate()
            return super()._parse_known_args2(*args, **kwargs)

        def format_help(self):
            self._populate()
            return super().format_help()

        def format_usage(self):
            self._populate()
            return super().format_usage()

    _Deferred.__name__ = base.__name__
    _Deferred.plain_class = base
    parser.__class__ = _Deferred
    parser._ngflow_populate = populate


def offered(cls) -> bool:
    """Whether a case class can be given entirely by flags (its required fields are all parameters)."""
    import dataclasses

    if not dataclasses.is_dataclass(cls) or not cls.parameter_help:
        return False
    for f in dataclasses.fields(cls):
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if required and f.name not in cls.parameter_help and f.name not in _DRIVES:
            return False
    return True


def _add_geometries(p) -> None:
    from ..cases import GEOMETRIES

    geo = p.add_subparsers(dest="geometry", metavar="GEOMETRY", parser_class=getattr(type(p), "plain_class", type(p)))
    geo.required = True
    for name, cls in GEOMETRIES.items():
        if offered(cls):
            _add_geometry(geo, name, cls)


def _add_geometry(geo, name, cls) -> None:
    import dataclasses

    from ..rheology import MATERIALS

    summary = cls.summary or name
    g = geo.add_parser(name, help=summary, description=f"{summary}.")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for field_name, text in cls.parameter_help.items():
        f = fields[field_name]
        if f.default is not dataclasses.MISSING:
            kwargs = {"default": f.default}
        elif f.default_factory is not dataclasses.MISSING:
            kwargs = {"default": f.default_factory()}
        else:
            kwargs = {"required": True}
        g.add_argument(_flag(field_name), type=float, dest=_PREFIX + field_name, metavar=field_name.upper(),
                       help=text, **kwargs)
    drives = [d for d in _DRIVES if d in fields]
    if len(drives) == 2:
        group = g.add_mutually_exclusive_group(required=True)
    else:
        group = g
    for d in drives:
        required = len(drives) == 1 and fields[d].default is dataclasses.MISSING
        group.add_argument(_flag(d), type=float, dest=_PREFIX + d, metavar=d.split("_")[1].upper(),
                           help=_DRIVES[d], **({"required": True} if required else {}))
    if "material" in fields:
        g.add_argument("--material", default=defaults.MATERIAL, choices=sorted(MATERIALS),
                       help=f"material preset (default {defaults.MATERIAL})")
    low, high = POINTS_RANGE
    g.add_argument("--points", type=int_in("points", low, high), default=defaults.POINTS,
                   help=f"mesh nodes on the solved interval (integer in [{low}, {high}], default {defaults.POINTS})")
    g.add_argument("--csv", metavar="FILE", help="write the profile as CSV to FILE (only if the solve "
                                                 "succeeds, unless --write-failed)")
    g.add_argument("--write-failed", action="store_true",
                   help="write --csv even when the solve does not converge (its header says so)")
    g.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    g.set_defaults(run=_run, case_class=cls)


def _flag(field_name: str) -> str:
    return "--" + field_name.replace("_", "-")


def case_from_args(args):
    """The case the parsed ``args`` describe."""
    params = {k[len(_PREFIX):]: v for k, v in vars(args).items() if k.startswith(_PREFIX)}
    if getattr(args, "material", None) is not None:
        params["material"] = args.material
    return args.case_class(**params)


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
