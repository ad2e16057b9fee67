"""``mpiexec -n N ngflow fem-mpi CASE.toml``: a fluidity case file solved on MPI ranks.

The case file is that of ``ngflow fem`` (:mod:`ngflow.fem.case_file`, docs/fem.md), ``kind = "fluidity"``
(the coupled flow has no MPI path). Every rank reads it and calls :func:`ngflow.solve` with
``comm=MPI.COMM_WORLD`` (:func:`ngflow.fem.fluidity.solve_fluidity_fem`: rank 0 meshes and distributes,
the others hold the parts). Rank 0 alone prints and writes the output folder, whole or not at all
(:func:`ngflow.io.atomic.write_folder`): ``scalars.json`` (scalars, status, CG iterations, residual,
timings, options, the number of ranks), ``scalars.csv`` and ``case.toml``. No VTU, plots or vertex table:
under MPI the fields are split over the ranks and are not gathered (docs/fem-mpi.md).

    mpiexec -n 3 ngflow fem-mpi CASE.toml [--out DIR] [--force]
    mpiexec -n 3 python -m ngflow.commands.fem_mpi CASE.toml      # the same, without the console script

Exit status, the same on every rank: 0 solved, 1 not converged (files written, with the status), 2 bad
input (one line on stderr from rank 0, ``ngflow fem-mpi: error: CASE.toml: <key>: <what is wrong>``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from ..errors import InputError
from . import check_out_folder, out_not_empty
from .fem import plain, scalar_rows

__all__ = ["add_parser", "main", "summary"]

PROG = "ngflow fem-mpi"


def _arguments(parser) -> None:
    parser.add_argument("case", metavar="CASE", help="finite-element case file (TOML, kind = 'fluidity')")
    parser.add_argument("--out", metavar="DIR", help="output folder (default: the case's output.folder, relative "
                                                     "to the case file, else <CASE stem>-fem-mpi here)")
    parser.add_argument("--force", action="store_true", help="replace DIR if it exists and is not empty")


def add_parser(sub) -> None:
    p = sub.add_parser("fem-mpi", help="solve a fluidity case file on MPI ranks (under mpiexec -n N; needs "
                                       "ngflow[fem,mpi])",
                       description="Solve a finite-element fluidity case file (kind = 'fluidity') on the ranks "
                                   "of mpiexec: rank 0 meshes and distributes, and writes the scalars; see "
                                   "docs/fem-mpi.md.")
    _arguments(p)
    p.set_defaults(run=lambda args: _guarded(args))


def summary(result, case, ranks: int) -> dict:
    """The plain-data summary of a solved case (what ``scalars.json`` holds)."""
    return {"case": os.path.basename(case.path), "kind": case.kind, "label": case.problem.label,
            "ranks": int(ranks), "success": bool(result.success), "status": int(result.status),
            "message": result.message, "niter": int(result.niter), "residual": plain(result.residual),
            "preconditioner": result.extra["preconditioner"],
            "scalars": {k: plain(v) for k, v in result.scalars.items()},
            "timings": {k: plain(v) for k, v in result.extra.get("timings", {}).items()},
            "options": dict(case.options),
            "fields": "not written: under MPI the fields are split over the ranks (docs/fem-mpi.md)"}


def main(argv=None) -> int:
    """``python -m ngflow.commands.fem_mpi``: run on every rank; return the exit status (the same on every
    rank)."""
    parser = argparse.ArgumentParser(prog=f"mpiexec -n N python -m {__name__}", description=__doc__.splitlines()[0])
    _arguments(parser)
    return _guarded(parser.parse_args(argv))


def _guarded(args) -> int:
    """:func:`_main` on every rank. An unexpected exception on one rank aborts every rank (``MPI_Abort``,
    after its traceback): the others would otherwise wait for it in a collective call forever."""
    from mpi4py import MPI

    try:
        return _main(args, MPI)
    except (Exception, KeyboardInterrupt):
        import traceback

        traceback.print_exc()
        sys.stderr.flush()
        MPI.COMM_WORLD.Abort(1)
        raise   # not reached


def _main(args, MPI) -> int:
    from ..fem.mpi import ranks as _ranks

    comm = MPI.COMM_WORLD
    ranks = _ranks(comm)
    try:
        case, out = _prepare(args, ranks)
        import ngflow

        try:
            result = ngflow.solve(case.problem, comm=comm, **case.options)
        except InputError as exc:   # everything the solve reads came from the case file
            raise InputError(f"{args.case}: {exc}") from None
        doc = summary(result, case, ranks.size)   # collective (the scalars are reduced): every rank
        message = None
        if ranks.rank == 0:
            message = _write(out, case, doc, args.force)
        ranks.raise_first(message)
    except InputError as exc:
        if ranks.rank == 0:
            print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    if ranks.rank == 0:
        for name, value in doc["scalars"].items():
            print(f"{name} = {value}")
        print(f"status {result.status}: {result.message} ({result.niter} CG iterations, {ranks.size} ranks)")
        print(f"wrote 3 files to {out}", flush=True)
    return 0 if result.success else 1


def _prepare(args, ranks):
    from ..fem.case_file import load_case

    case = load_case(args.case)
    if case.kind != "fluidity":
        raise InputError(f"{args.case}: kind must be 'fluidity' under MPI (the coupled flow, kind = 'flow', has "
                         f"no MPI path; run it with ngflow fem)")
    out = args.out
    if out is None:
        folder = case.output.get("folder")
        stem = os.path.splitext(os.path.basename(args.case))[0]
        out = os.path.join(os.path.dirname(os.path.abspath(args.case)), folder) if folder else f"{stem}-fem-mpi"
    message = None
    if ranks.rank == 0:
        try:
            check_out_folder(out, args.force)
        except InputError as exc:
            message = str(exc)
    ranks.raise_first(message)
    return case, out


def _write(out, case, doc, force) -> str | None:
    """Write the folder (rank 0); the error's message if it cannot be."""
    from ..io.atomic import write_folder

    files = {"case.toml": case.text, "scalars.json": json.dumps(doc, indent=2) + "\n",
             "scalars.csv": scalar_rows(doc["scalars"], doc["success"], doc["status"], doc["niter"],
                                        doc["residual"])}
    try:
        write_folder(os.path.abspath(out), files, replace=force)
    except FileExistsError:
        return str(out_not_empty(out))
    except OSError as exc:
        return f"--out {out}: {exc}"
    return None


if __name__ == "__main__":
    sys.exit(main())
