"""``ngflow threshold incline|chute|planar ...``: where flow starts, from the dynamic form's smallest eigenvalue.

``incline``: the stopping height ``H_stop`` at each angle, beside the closed form; ``chute``: the critical
weight density at each width; ``planar``: the critical wall friction at each height (with gravity ``--weight``).
Walls are ``zero`` (``g = 0``) or ``zero-flux``. The table is printed; ``--csv`` and ``--netcdf`` write it
whole (NetCDF through xarray's scipy engine). Solvers are imported when the command runs.
"""

from __future__ import annotations

from . import check_not_interrupted, int_in

_WALLS = {"zero": 0.0, "zero-flux": "zero_flux"}
_MATERIAL = "glass-beads-dynamic"


def add_parser(sub) -> None:
    p = sub.add_parser("threshold", help="flow thresholds of the dynamic form (H_stop, critical loads)",
                       description="Flow thresholds of the dynamic form: where the smallest eigenvalue of "
                                   "-A^2 d^2 lap g - (|mu| - mu_s) g crosses zero, with g = 0 or zero-flux walls.")
    geo = p.add_subparsers(dest="geometry", metavar="GEOMETRY", parser_class=type(p))
    geo.required = True
    inc = geo.add_parser("incline", help="stopping height H_stop(theta) of an inclined layer",
                         description="Stopping height H_stop(theta) of a layer on an incline (lengths in d), beside "
                                     "the closed form c A d / sqrt(tan theta - mu_s).")
    inc.add_argument("--angles", type=float, nargs="+", required=True, metavar="DEG",
                     help="inclinations in degrees (each above atan(mu_s))")
    inc.add_argument("--base", choices=sorted(_WALLS), default="zero", help="fluidity at the base (default zero)")
    inc.add_argument("--surface", choices=sorted(_WALLS), default="zero-flux",
                     help="fluidity at the free surface (default zero-flux)")
    chute = geo.add_parser("chute", help="critical weight density of a vertical chute",
                           description="Critical weight density w_c of a vertical chute (wall friction w_c W/2).")
    chute.add_argument("--widths", type=float, nargs="+", required=True, metavar="W", help="chute widths W/d")
    chute.add_argument("--wall", choices=sorted(_WALLS), default="zero", help="fluidity at the walls (default zero)")
    planar = geo.add_parser("planar", help="critical wall friction of a planar cell with gravity",
                            description="Critical wall friction S_c of planar shear, mu = S / (1 + w y).")
    planar.add_argument("--heights", type=float, nargs="+", required=True, metavar="H", help="cell heights H/d")
    planar.add_argument("--weight", type=float, default=0.0, help="normalised weight density w_g (>= 0, default 0)")
    planar.add_argument("--top-wall", choices=sorted(_WALLS), default="zero", help="moving wall (default zero)")
    planar.add_argument("--bottom-wall", choices=sorted(_WALLS), default="zero", help="fixed wall (default zero)")
    for g in (inc, chute, planar):
        g.add_argument("--material", default=_MATERIAL,
                       help=f"material preset (its mu_s and A; default {_MATERIAL})")
        g.add_argument("--points", type=int_in("points", 5, 100_000), default=400,
                       help="nodes of the coarser eigenvalue mesh (integer in [5, 100000], default 400)")
        g.add_argument("--csv", metavar="FILE", help="write the table as CSV to FILE")
        g.add_argument("--netcdf", metavar="FILE", help="write the table as NetCDF to FILE")
        g.add_argument("--plot", metavar="FILE", help="draw the threshold against the parameter as PNG to FILE")
        g.set_defaults(run=_run)


def _run(args) -> int:
    import time

    from ..analysis.threshold import threshold_curve
    from ..rheology import get_material

    material = get_material(args.material)
    start = time.perf_counter()
    if args.geometry == "incline":
        curve = threshold_curve("incline", args.angles, material=material, points=args.points,
                                base=_WALLS[args.base], surface=_WALLS[args.surface])
    elif args.geometry == "chute":
        curve = threshold_curve("chute", args.widths, material=material, points=args.points, wall=_WALLS[args.wall])
    else:
        curve = threshold_curve("planar", args.heights, material=material, points=args.points, weight=args.weight,
                                top_wall=_WALLS[args.top_wall], bottom_wall=_WALLS[args.bottom_wall])
    elapsed = time.perf_counter() - start
    print(_table(curve, material, elapsed))
    if args.csv:
        from ..io.atomic import write_atomic

        check_not_interrupted()
        write_atomic(args.csv, _csv(curve))
    if args.netcdf:
        from ..io.atomic import write_atomic

        check_not_interrupted()
        write_atomic(args.netcdf, curve.to_xarray().to_netcdf(engine="scipy"))
    if args.plot:
        from ..io.atomic import write_atomic
        from ..plotting.dynamics import plot_threshold_curve, png

        data = png(plot_threshold_curve(curve).figure)
        check_not_interrupted()
        write_atomic(args.plot, data)
    return 0


def _table(curve, material, elapsed) -> str:
    import numpy as np

    head = f"{curve.geometry}: {curve.critical_name} [{curve.critical_units}] against {curve.parameter} " \
           f"[{curve.parameter_units}], {material.name or 'custom material'} (mu_s = {material.mu_s:g}, " \
           f"A = {material.A:g}); {elapsed * 1e3:.1f} ms"
    has_formula = bool(np.any(np.isfinite(curve.formula)))
    lines = [head, f"  {curve.parameter:>12}  {curve.critical_name:>22}" + ("  closed form" if has_formula else "")]
    for p, c, f in zip(curve.values, curve.critical, curve.formula):
        row = f"  {p:12.6g}  {c:22.12g}"
        if has_formula:
            row += f"  {f:.12g}"
        lines.append(row)
    return "\n".join(lines)


def _csv(curve) -> str:
    names = [curve.parameter, curve.critical_name, f"{curve.critical_name}_formula"]
    head = [f"# ngflow threshold: {curve.geometry} {curve.attrs}",
            f"# units: {curve.parameter} [{curve.parameter_units}]; {curve.critical_name} [{curve.critical_units}]",
            ",".join(names)]
    rows = [f"{p:.17g},{c:.17g},{f:.17g}" for p, c, f in zip(curve.values, curve.critical, curve.formula)]
    return "\n".join(head + rows) + "\n"
