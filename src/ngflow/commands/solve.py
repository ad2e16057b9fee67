"""``ngflow solve GEOMETRY ...``: one steady solve, printed as a summary or as JSON."""

from __future__ import annotations

import json
import time

from ..cases import AnnularShear, PlanarShear, VerticalChute
from ..rheology import MATERIALS
from ..solvers import DEFAULT_POINTS, solve

_HELP = {
    "annular": "annular (Couette) shear, R <= r <= 2R, inner wall driven",
    "planar": "planar shear with gravity, depth y below the moving top wall",
    "chute": "vertical chute between rough walls, driven by gravity",
}


def add_parser(sub) -> None:
    p = sub.add_parser("solve", help="solve one steady flow of the paper's geometries",
                       description="Solve one steady flow in the paper's dimensionless units "
                                   "(lengths in d, stresses in P_wall, velocities in d sqrt(P_wall/m)).")
    geo = p.add_subparsers(dest="geometry", metavar="GEOMETRY", parser_class=type(p))
    geo.required = True
    for name, cls in (("annular", AnnularShear), ("planar", PlanarShear), ("chute", VerticalChute)):
        g = geo.add_parser(name, help=_HELP[name], description=f"{_HELP[name]}.")
        if name == "annular":
            g.add_argument("--radius", type=float, required=True, help="inner radius R/d (> 0)")
        elif name == "planar":
            g.add_argument("--height", type=float, required=True, help="cell height H/d (> 0)")
            g.add_argument("--weight", type=float, default=0.0, help="normalised weight density w_g (>= 0)")
        else:
            g.add_argument("--width", type=float, required=True, help="chute width W/d (> 0)")
            g.add_argument("--weight", type=float, required=True, help="normalised weight density w_g (> 0)")
        if name != "chute":
            drive = g.add_mutually_exclusive_group(required=True)
            drive.add_argument("--wall-speed", type=float, help="driving wall speed (> 0)")
            drive.add_argument("--wall-stress", type=float, help="driving wall shear stress S/P_wall (> mu_s)")
        g.add_argument("--material", default="kk2012-disks", choices=sorted(MATERIALS),
                       help="material preset (default kk2012-disks)")
        g.add_argument("--points", type=int, default=DEFAULT_POINTS,
                       help=f"mesh nodes on the solved interval (>= 5, default {DEFAULT_POINTS})")
        g.add_argument("--csv", metavar="FILE", help="write the profile as CSV to FILE")
        g.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
        g.set_defaults(run=_run, case_class=cls)


def _case(args):
    cls = args.case_class
    if cls is AnnularShear:
        return AnnularShear(radius=args.radius, wall_speed=args.wall_speed, wall_stress=args.wall_stress,
                            material=args.material)
    if cls is PlanarShear:
        return PlanarShear(height=args.height, weight=args.weight, wall_speed=args.wall_speed,
                           wall_stress=args.wall_stress, material=args.material)
    return VerticalChute(width=args.width, weight=args.weight, material=args.material)


def _run(args) -> int:
    case = _case(args)
    start = time.perf_counter()
    res = solve(case, points=args.points)
    elapsed = time.perf_counter() - start
    if args.csv:
        res.to_csv(args.csv)
    if args.json:
        print(json.dumps(res.to_dict()))
    else:
        print(_summary(res, elapsed, args.csv))
    return 0 if res.success else 1


def _summary(res, elapsed: float, csv) -> str:
    case = res.case
    params = ", ".join(f"{k}={v}" for k, v in case.parameters().items() if v is not None)
    lines = [f"{case.name}: {case.material.name or 'custom material'} ({params})",
             f"  {res.message}" if res.success else f"  FAILED: {res.message}",
             f"  iterations {res.niter}, drive residual {res.residual:.2e}, {len(res.x)} nodes, "
             f"{elapsed * 1e3:.2f} ms"]
    sc = res.scalars
    if sc["mu_wall"] is not None:
        lines.append(f"  mu at the wall        {sc['mu_wall']:.12g}")
        lines.append(f"  wall shear stress S   {sc['wall_shear_stress']:.12g}  (P_wall)")
        excess = sc["mu_wall"] - case.material.mu_s
        note = ("  (rate-independent regime: mu_wall -> mu_s, the profile scales with the drive)"
                if excess < 1e-3 * case.material.mu_s else "")
        lines.append(f"  mu_wall - mu_s        {excess:.6g}{note}")
    if sc["center_velocity"] is not None:
        lines.append(f"  centre velocity       {sc['center_velocity']:.12g}")
    if csv:
        lines.append(f"  profile written to {csv}")
    return "\n".join(lines)
