"""``ngflow paper``: every model curve of Kamrin & Koval (2012), figures 2 and 3, as CSV, PNG, JSON and Markdown."""

from __future__ import annotations

import os
import time

from ..errors import InputError
from ..solvers import DEFAULT_POINTS

DEFAULT_OUT = "paper-figures"


def add_parser(sub) -> None:
    p = sub.add_parser("paper", help="reproduce figures 2 and 3 of Kamrin & Koval (2012)",
                       description="Compute every model curve of Kamrin & Koval, PRL 108, 178301 (2012), figures 2 "
                                   "and 3, and write one CSV and one PNG per panel, summary.json and report.md. "
                                   "All files are written only after everything has been computed and drawn.")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"output folder, created if missing (default {DEFAULT_OUT})")
    p.add_argument("--with-local", action="store_true",
                   help="also draw the local mu(I) prediction in every velocity panel (plugs with zero flow)")
    p.add_argument("--points", type=int, default=DEFAULT_POINTS,
                   help=f"mesh nodes per solve (integer in [50, 200000], default {DEFAULT_POINTS})")
    p.set_defaults(run=_run)


def _run(args) -> int:
    from ..reproduction.paper import compute_paper
    from ..io.atomic import write_files
    from ..plotting.figures import render_paper_figures

    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InputError(f"--out must be a folder; {args.out!r} is a file")
    data = compute_paper(points=args.points, with_local=args.with_local)
    start = time.perf_counter()
    pngs = render_paper_figures(data)
    plotting = time.perf_counter() - start
    files = data.text_files()
    files.update(pngs)
    start = time.perf_counter()
    paths = write_files(args.out, files)
    writing = time.perf_counter() - start
    print(f"ngflow paper: Kamrin & Koval (2012) figures 2-3, {args.points} points per solve"
          f"{', with the local law' if args.with_local else ''}")
    print(f"  computation {data.seconds:.3f} s (all curves), plotting {plotting:.3f} s, writing {writing:.3f} s")
    for row in data.summary["checks"]["xi_round_trip"]:
        print(f"  fig3d round trip, {row['case']}: max |xi^2/xi^2_eq4 - 1| = {row['max_relative_error']:.2e} "
              f"over {row['points']} points, mu in [{row['mu_min']:.3f}, {row['mu_max']:.3f}]")
    print(f"  wrote {len(paths)} files to {args.out}/:")
    for path in paths:
        print(f"    {os.path.basename(path)}")
    return 0
