"""``ngflow dem run CASE.toml [--dir RUN] [--out DIR]``: a LAMMPS DEM case from grains to datasets.

Runs the case (:mod:`ngflow.dem.run`: chunks of ``lmp`` until the time series is steady, then averaging
with dumps), coarse-grains the dumps (:mod:`ngflow.dem.coarse`) and writes the output folder whole or not
at all: ``profile.csv/.toml`` (and ``mu_I.csv/.toml`` for homogeneous shear), which ``ngflow fit`` reads,
``profiles.csv`` with every field and its error, ``series.csv`` and ``summary.json``. Exit status 1 when
the run reached ``run.max_time`` without a steady state (the datasets are still written, flagged).
"""

from __future__ import annotations

import os

from ..errors import InputError
from . import check_not_interrupted

__all__ = ["add_parser", "run_and_write"]


def add_parser(sub) -> None:
    p = sub.add_parser("dem", help="run a LAMMPS DEM case and coarse-grain it into datasets",
                       description="Discrete-element simulations (LAMMPS, optional extra 'dem') turned into "
                                   "ngflow datasets; see docs/dem.md.")
    dsub = p.add_subparsers(dest="dem_command", metavar="ACTION")
    dsub.required = True
    r = dsub.add_parser("run", help="run CASE.toml to steady state, average, write datasets",
                        description="Run a DEM case (TOML, see docs/dem.md) end to end.")
    r.add_argument("case", metavar="CASE", help="DEM case file (TOML)")
    r.add_argument("--dir", metavar="RUN", help="run folder for LAMMPS files (default: <CASE stem>-run)")
    r.add_argument("--out", metavar="DIR", help="output folder (default: <CASE stem>-dem)")
    r.add_argument("--resume", action="store_true", help="go on with an existing run folder")
    r.add_argument("--force", action="store_true", help="replace DIR if it exists and is not empty")
    r.add_argument("--ranks", type=int, default=1, help="MPI ranks per LAMMPS run (mpiexec -n)")
    r.add_argument("--lmp", metavar="PATH", help="the lmp executable (default: beside Python, else on PATH)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.set_defaults(run=_run)


def _run(args) -> int:
    import sys

    from ..dem.cases import load_case

    case = load_case(args.case)
    stem = os.path.splitext(os.path.basename(args.case))[0]
    out = args.out or f"{stem}-dem"
    run_dir = args.dir or f"{stem}-run"
    if args.ranks < 1:
        raise InputError(f"--ranks must be an integer >= 1, got {args.ranks}")
    if os.path.isdir(out) and os.listdir(out) and not args.force:
        raise InputError(f"--out {out} exists and is not empty; choose another folder or pass --force")

    def progress(message, fraction=None):
        if args.quiet or fraction is not None:
            return
        print(message, file=sys.stderr, flush=True)

    summary = run_and_write(case, run_dir, out, lmp=args.lmp, ranks=args.ranks, resume=args.resume,
                            force=args.force, progress=progress, before_swap=check_not_interrupted,
                            case_file=args.case)
    print(f"wrote {len(summary['files'])} files to {out}: {', '.join(summary['files'])}")
    print(summary["steady"]["reason"] if summary["steady"] else "no steady-state test was made")
    return 0 if summary["steady"].get("steady") else 1


def run_and_write(case, run_dir, out, *, lmp=None, ranks=1, resume=False, force=False, progress=None,
                  before_swap=None, case_file=None) -> dict:
    """Run ``case`` in ``run_dir`` and write its datasets to folder ``out`` whole; return the summary.

    Parameters
    ----------
    case : ngflow.dem.cases.DemCase
    run_dir, out : str
        The LAMMPS run folder and the output folder (:func:`ngflow.io.atomic.write_folder`: replaced only
        with ``force``).
    lmp, ranks, resume, progress
        As for :func:`ngflow.dem.run.run_case`.
    before_swap : callable, optional
        Called just before the output folder is swapped in.
    case_file : str, optional
        The case file's name, for the provenance.
    """
    import json
    import shutil
    import tempfile

    import numpy as np

    from ..dem.cases import case_to_toml
    from ..dem.coarse import coarse_grain, read_dump, write_profile_datasets
    from ..dem.run import read_series, run_case
    from ..io.atomic import write_folder
    from ..io.tables import write_csv

    record = run_case(case, run_dir, lmp=lmp, ranks=ranks, resume=resume, progress=progress)
    frames = []
    for name in record.dumps:
        frames.extend(read_dump(os.path.join(record.folder, name)))
    profiles = coarse_grain(frames, case.flow_axis, bin_width=case.bin_width, blocks=case.average_blocks,
                            pressure_unit=case.wall_pressure)
    steady = record.steady or {}
    rates = [c["atom_steps_per_second"] for c in record.chunks if c.get("atom_steps_per_second")]
    provenance = {
        "source": "ngflow.dem: LAMMPS DEM, coarse-grained (ngflow.dem.coarse)",
        "lammps_version": record.lammps_version or "unknown",
        "case_file": os.path.abspath(case_file) if case_file else "",
        "case": case.name, "geometry": case.geometry, "seed": case.seed, "grains": case.grains,
        "inputs": {"friction": case.friction, "restitution": case.restitution,
                   "stiffness_ratio": case.stiffness_ratio, "contact_model": case.contact_model,
                   "wall_pressure": case.wall_pressure, "wall_speed": case.wall_speed, "gravity": case.gravity,
                   "length": case.length, "diameter_range": list(case.diameter_range),
                   "timestep": case.timestep},
        "units": "d = mean grain diameter, m = mass of a disk of diameter d, P = wall pressure; time sqrt(m/P)",
        "averaging": {"start": record.average_start, "end": record.average_end,
                      "frames": profiles.scalars["frames"], "blocks": case.average_blocks,
                      "bin_width": profiles.scalars["bin_width"]},
        "steady": bool(steady.get("steady", False)),
        "steady_test": steady.get("reason", "none"),
    }
    tmp = tempfile.mkdtemp(prefix=".ngflow-dem-", dir=os.path.dirname(os.path.abspath(out)) or ".")
    try:
        write_profile_datasets(profiles, case, tmp, provenance)
        series = read_series(record.folder)
        write_csv(os.path.join(tmp, "series.csv"), series,
                  [f"# {case.name}: time series (ngflow.dem.run), time in sqrt(m/P), stresses in P"])
        summary = {"case": case.name, "steady": steady, "settle_time": record.settle_time,
                   "average": [record.average_start, record.average_end],
                   "lammps_version": record.lammps_version, "chunks": record.chunks,
                   "atom_steps_per_second": float(np.median(rates)) if rates else None,
                   "scalars": profiles.scalars}
        files = {name: open(os.path.join(tmp, name), "rb").read() for name in sorted(os.listdir(tmp))}
        files["summary.json"] = json.dumps(summary, indent=1, default=float) + "\n"
        files["case.toml"] = case_to_toml(case)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    try:
        write_folder(os.path.abspath(out), files, replace=force, before_swap=before_swap)
    except FileExistsError:
        raise InputError(f"--out {out} exists and is not empty; choose another folder or pass --force") from None
    summary["files"] = list(files)
    return summary
