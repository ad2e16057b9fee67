"""``ngflow fem CASE.toml [--out DIR]``: solve a finite-element case file; write VTU, PNG plots and scalars.

The case file (format: :mod:`ngflow.fem.case_file`, docs/fem.md) gives a fluidity problem for a given stress
field or a coupled flow, the options of the solve and the output. The output folder is written whole or not
at all (:func:`ngflow.io.atomic.write_folder`):

- ``fields.vtu``: velocity (flows), pressure, mu, inertial_number, fluidity, local_fluidity, xi (capped,
  see :mod:`ngflow.fem.export`), inverse_xi_squared, shear_rate, for ParaView;
- ``<field>.png``: one plot per field (2D meshes; ``speed.png`` for a flow's velocity);
- ``scalars.json`` (scalars, status, Newton or CG iterations, timings, options, the xi cap) and
  ``scalars.csv`` (name, value); ``vertices.csv`` (every field at the mesh's vertices); ``case.toml`` (the
  case file as read).

Progress goes to stderr, one line per Newton step of a coupled flow (``--quiet`` for none). Exit status 0
when the solve converged, 1 when it did not (the files are still written, with the status in
``scalars.json``), 2 for bad input (one line naming the file and the key).
"""

from __future__ import annotations

import os

from ..errors import InputError
from . import check_not_interrupted, check_out_folder, out_not_empty

__all__ = ["add_parser", "outputs", "plain", "scalar_rows"]


def add_parser(sub) -> None:
    p = sub.add_parser("fem", help="solve a finite-element case file (fluidity or coupled flow; needs NGSolve)",
                       description="Solve the nonlocal model on a mesh from a TOML case file (kind = 'fluidity' "
                                   "for a given stress field, 'flow' for the coupled flow) and write VTU, PNG "
                                   "plots and the scalars; see docs/fem.md.")
    p.add_argument("case", metavar="CASE", help="finite-element case file (TOML)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: the case's output.folder, relative to "
                                                "the case file, else <CASE stem>-fem in the current folder)")
    p.add_argument("--force", action="store_true", help="replace DIR if it exists and is not empty")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(run=_run)


def _run(args) -> int:
    import sys

    import ngflow
    from ..fem.case_file import load_case

    case = load_case(args.case)
    out = args.out
    if out is None:
        folder = case.output.get("folder")
        stem = os.path.splitext(os.path.basename(args.case))[0]
        out = os.path.join(os.path.dirname(os.path.abspath(args.case)), folder) if folder else f"{stem}-fem"
    check_out_folder(out, args.force)

    def say(text):
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    options = dict(case.options)
    if case.kind == "flow":
        say("fem flow: meshing, initial state from the Newtonian flow ...")

        def progress(step):
            say(f"newton {step.iteration:3d}: residual {step.residual:.3e}  damping {step.damping:g}  "
                f"eps {step.regularisation:.1e}")

        options["progress"] = progress
    else:
        say("fem fluidity: meshing, assembling, solving ...")
    try:
        result = ngflow.solve(case.problem, **options)
    except InputError as exc:   # everything the solve reads came from the case file
        raise InputError(f"{args.case}: {exc}") from None
    say(f"{case.kind}: {result.message} ({result.niter} {'Newton steps' if case.kind == 'flow' else 'CG iterations'})")
    plots = case.output.get("plots", True) and not args.no_plots
    files = outputs(result, case, plots=plots)
    from ..io.atomic import write_folder

    try:
        write_folder(os.path.abspath(out), files, replace=args.force, before_swap=check_not_interrupted)
    except FileExistsError:
        raise out_not_empty(out) from None
    for name, value in result.scalars.items():
        print(f"{name} = {value}")
    print(f"status {result.status}: {result.message}")
    print(f"wrote {len(files)} files to {out}")
    return 0 if result.success else 1


def outputs(result, case, plots: bool = True) -> dict:
    """File name -> content (str or bytes) of a solved case: VTU, plots, scalars, vertex table, the case."""
    import io
    import json
    import tempfile

    from .. import __version__
    from ..fem.export import write_fields_vtu, xi_cap

    has_fields = getattr(result, "state", True) is not None
    files = {"case.toml": case.text}
    summary = {"case": os.path.basename(case.path), "kind": case.kind, "label": getattr(case.problem, "label", ""),
               "success": bool(result.success), "status": int(result.status), "message": result.message,
               "niter": int(result.niter), "residual": plain(result.residual),
               "scalars": {k: plain(v) for k, v in result.scalars.items()},
               "timings": {k: plain(v) for k, v in result.extra.get("timings", {}).items()},
               "options": dict(case.options), "ngflow": __version__}
    if has_fields:
        with tempfile.TemporaryDirectory() as tmp:
            names = write_fields_vtu(result, os.path.join(tmp, "fields.vtu"), case.output.get("subdivision"))
            with open(os.path.join(tmp, "fields.vtu"), "rb") as fh:
                files["fields.vtu"] = fh.read()
        summary["fields"] = names
        summary["xi_cap"] = xi_cap(result.mesh)
        summary["xi_note"] = "xi is written as min(xi, xi_cap); inverse_xi_squared is exact (0 where mu = mu_s)"
        if hasattr(result, "regularisation"):
            summary["regularisation"] = plain(result.regularisation)
        files["vertices.csv"] = result.to_dataframe().to_csv(index=False)
        if plots and result.mesh.dim == 2:
            from ..fem.plots import field_figures

            for name, fig in field_figures(result).items():
                buf = io.BytesIO()
                fig.savefig(buf, format="png", dpi=110)
                files[f"{name}.png"] = buf.getvalue()
            summary["plots"] = [n for n in files if n.endswith(".png")]
        elif plots:
            summary["plots"] = "none: the plots are of 2D meshes; slice fields.vtu in ParaView"
    files["scalars.json"] = json.dumps(summary, indent=2) + "\n"
    files["scalars.csv"] = scalar_rows(summary["scalars"], result.success, result.status, result.niter,
                                       plain(result.residual))
    return files


def scalar_rows(scalars: dict, success, status, niter, residual) -> str:
    """``scalars.csv``: ``name,value`` rows of the scalars, then the solve's status (also ``ngflow fem-mpi``)."""
    rows = ["name,value"] + [f"{k},{'' if v is None else v}" for k, v in scalars.items()]
    rows += [f"success,{int(success)}", f"status,{status}", f"niter,{niter}", f"residual,{residual}"]
    return "\n".join(rows) + "\n"


def plain(value):
    """A JSON-safe scalar (NaN and infinities as None)."""
    import math

    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    value = float(value)
    return value if math.isfinite(value) else None
