"""``ngflow dem run CASE.toml`` (a LAMMPS DEM case from grains to datasets) and ``ngflow dem calibrate
CAMPAIGN.toml`` (every case of a campaign, then one joint fit of the model to their datasets).

Runs the case (:mod:`ngflow.dem.run`: chunks of ``lmp`` until the time series is steady, then averaging
with dumps), coarse-grains the dumps (:mod:`ngflow.dem.coarse`) and writes the output folder whole or not
at all: ``profile.csv/.toml`` (and ``mu_I.csv/.toml`` for homogeneous shear), which ``ngflow fit`` reads,
``profiles.csv`` with every field and its error, ``series.csv`` and ``summary.json``. Exit status 1 when
the run reached ``run.max_time`` without a steady state (the datasets are still written, flagged).

A campaign file::

    cases = ["planar.toml", "chute.toml"]   # DEM case files, relative to this file
    [fit]                                   # a fit configuration without [[dataset]] (docs/calibration.md)
    material = "kk2012-disks"
    parameters = ["mu_s", "b", "A"]

``calibrate`` runs each case into ``DIR/runs/<name>`` and writes its datasets to ``DIR/data/<name>`` (a case
whose data folder exists is not run again; a run folder left by an interrupted campaign is resumed), then
writes ``DIR/fit.toml`` (the ``[fit]`` keys and one ``[[dataset]]`` per dataset) and runs ``ngflow fit`` on
it into ``DIR/fit``. Exit status 1 if a case was not steady or the fit did not converge.
"""

from __future__ import annotations

import os

from ..errors import InputError
from . import check_not_interrupted, int_in

__all__ = ["add_parser", "run_and_write", "load_campaign"]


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
    r.add_argument("--ranks", type=int_in("--ranks", 1, 4096), default=1,
                   help="MPI ranks per LAMMPS run (mpiexec -n)")
    r.add_argument("--lmp", metavar="PATH", help="the lmp executable (default: beside Python, else on PATH)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.set_defaults(run=_run)
    c = dsub.add_parser("calibrate", help="run every case of CAMPAIGN.toml, then fit the model to all datasets",
                        description="Run the DEM cases a campaign lists (each resumed or skipped if done) and fit "
                                    "the model jointly to their datasets with the campaign's [fit] table (the "
                                    "keys of a fit configuration, docs/calibration.md, without [[dataset]]).")
    c.add_argument("campaign", metavar="CAMPAIGN", help="campaign file (TOML): cases = [...] and [fit]")
    c.add_argument("--out", metavar="DIR", help="campaign folder (default: <CAMPAIGN stem>-campaign); holds "
                                                "runs/, data/, fit.toml and fit/")
    c.add_argument("--ranks", type=int_in("--ranks", 1, 4096), default=1,
                   help="MPI ranks per LAMMPS run (mpiexec -n)")
    c.add_argument("--lmp", metavar="PATH", help="the lmp executable (default: beside Python, else on PATH)")
    c.add_argument("--no-plots", action="store_true", help="skip the fit's PNG plots")
    c.add_argument("--quiet", action="store_true", help="no progress lines")
    c.set_defaults(run=_calibrate)


def _run(args) -> int:
    from ..dem.cases import load_case

    case = load_case(args.case)
    stem = os.path.splitext(os.path.basename(args.case))[0]
    out = args.out or f"{stem}-dem"
    run_dir = args.dir or f"{stem}-run"
    if os.path.isdir(out) and os.listdir(out) and not args.force:
        raise InputError(f"--out {out} exists and is not empty; choose another folder or pass --force")

    progress = _progress_printer(args.quiet)

    summary = run_and_write(case, run_dir, out, lmp=args.lmp, ranks=args.ranks, resume=args.resume,
                            force=args.force, progress=progress, before_swap=check_not_interrupted,
                            case_file=args.case)
    print(f"wrote {len(summary['files'])} files to {out}: {', '.join(summary['files'])}")
    print(summary["steady"]["reason"] if summary["steady"] else "no steady-state test was made")
    return 0 if summary["steady"].get("steady") else 1


def _progress_printer(quiet: bool):
    """Progress on stderr: one line per chunk; on a terminal also the running chunk's percentage in place."""
    import sys

    tty = sys.stderr.isatty()
    shown = {"pct": None}

    def progress(message, fraction=None):
        if quiet:
            return
        if fraction is None:
            if shown["pct"] is not None:
                print(file=sys.stderr)
                shown["pct"] = None
            print(message, file=sys.stderr, flush=True)
        elif tty:
            pct = int(100 * fraction)
            if pct != shown["pct"]:
                shown["pct"] = pct
                print(f"\r{message}: {pct:3d} %", end="", file=sys.stderr, flush=True)

    return progress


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
    from ..dem.pipeline import coarse_grain_case, write_profile_datasets
    from ..dem.run import read_series, run_case
    from ..io.atomic import write_folder
    from ..io.tables import write_csv

    record = run_case(case, run_dir, lmp=lmp, ranks=ranks, resume=resume, progress=progress)
    frames = [os.path.join(record.folder, name) for name in record.dumps]     # read one file at a time
    profiles = coarse_grain_case(case, frames)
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
                   **({"radius": case.radius} if case.geometry == "annular" else {"length": case.length}),
                   **({"width": case.width} if case.dimension == 3 else {}), "dimension": case.dimension,
                   "wall_scale": case.wall_scale,
                   "tangential_ratio": case.tangential_ratio, "diameter_range": list(case.diameter_range),
                   "timestep": case.timestep},
        "units": ("d = mean grain diameter, m = mass of a disk of diameter d, P = wall pressure; time sqrt(m/P)"
                  if case.dimension == 2 else "d = mean grain diameter, rho_s = solid density, P = wall pressure "
                  "(a stress); time sqrt(rho_s d^2/P), velocity sqrt(P/rho_s)"),
        "averaging": {"start": record.average_start, "end": record.average_end,
                      "frames": profiles.scalars["frames"], "blocks": case.average_blocks,
                      "bin_width": profiles.scalars["bin_width"]},
        "steady": bool(steady.get("steady", False)),
        "steady_test": steady.get("reason", "none"),
    }
    tmp = tempfile.mkdtemp(prefix=".ngflow-dem-", dir=os.path.dirname(os.path.abspath(out)) or ".")
    try:
        write_profile_datasets(profiles, case, tmp, provenance)
        series = read_series(record.folder, chunks=len(record.chunks))
        write_csv(os.path.join(tmp, "series.csv"), series,
                  [f"# {case.name}: time series (ngflow.dem.run), time in sqrt(m/P), stresses in P"])
        summary = {"case": case.name, "steady": steady, "settle_time": record.settle_time,
                   "average": [record.average_start, record.average_end],
                   "lammps_version": record.lammps_version, "chunks": record.chunks,
                   "atom_steps_per_second": float(np.median(rates)) if rates else None,
                   "scalars": profiles.scalars}
        files = {}
        for name in sorted(os.listdir(tmp)):
            with open(os.path.join(tmp, name), "rb") as fh:
                files[name] = fh.read()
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


def load_campaign(path) -> dict:
    """Read a campaign file: ``{"cases": [DemCase, ...], "fit": dict}``; :class:`InputError` names the key and
    the file (a case file's own errors name that file)."""
    from ..dem.cases import load_case
    from ..io.toml import check_keys, load_toml

    path = os.fspath(path)
    spec = load_toml(path, "DEM campaign")
    try:
        check_keys(spec, ("cases", "fit"), "DEM campaign")
        cases = spec.get("cases")
        if not isinstance(cases, list) or not cases or not all(isinstance(c, str) for c in cases):
            raise InputError(f"cases must be a non-empty list of case file names, got {cases!r}")
        fit = spec.get("fit", {})
        if not isinstance(fit, dict):
            raise InputError(f"fit must be a table (the keys of a fit configuration), got {fit!r}")
        if "dataset" in fit:
            raise InputError("fit.dataset: the campaign's datasets are its cases'; leave [[fit.dataset]] out")
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    base = os.path.dirname(os.path.abspath(path))
    loaded = [load_case(os.path.join(base, c)) for c in cases]
    names = [c.name for c in loaded]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"{path}: cases: two cases share the name {dup[0]!r}; each needs its own name")
    return {"cases": loaded, "fit": fit}


def _calibrate(args) -> int:
    import json
    import sys

    import argparse

    from . import fit as fit_command
    from ..io.atomic import write_atomic
    from ..io.toml import dump_toml

    campaign = load_campaign(args.campaign)
    stem = os.path.splitext(os.path.basename(args.campaign))[0]
    out = os.path.abspath(args.out or f"{stem}-campaign")
    for sub in ("runs", "data"):
        os.makedirs(os.path.join(out, sub), exist_ok=True)

    progress = _progress_printer(args.quiet)

    steady, datasets = True, []
    for case in campaign["cases"]:
        data = os.path.join(out, "data", case.name)
        run_dir = os.path.join(out, "runs", case.name)
        if os.path.isfile(os.path.join(data, "profile.toml")):
            progress(f"{case.name}: done before, datasets in {data}")
            with open(os.path.join(data, "summary.json"), encoding="utf-8") as fh:
                summary = json.load(fh)
        else:
            progress(f"{case.name}: running in {run_dir}")
            summary = run_and_write(case, run_dir, data, lmp=args.lmp, ranks=args.ranks,
                                    resume=os.path.isdir(run_dir) and bool(os.listdir(run_dir)),
                                    progress=progress, before_swap=check_not_interrupted)
        steady &= bool(summary.get("steady", {}).get("steady"))
        datasets += [{"path": os.path.join("data", case.name, name)} for name in ("profile.toml", "mu_I.toml")
                     if os.path.isfile(os.path.join(data, name))]
    fit_path = os.path.join(out, "fit.toml")
    # dump_toml writes tables, not arrays of them: the [[dataset]] entries (one key each) are added here
    entries = "".join(f"\n[[dataset]]\npath = {json.dumps(d['path'])}\n" for d in datasets)
    write_atomic(fit_path, f"# written by ngflow dem calibrate from {os.path.abspath(args.campaign)}\n"
                 + (dump_toml(campaign["fit"]) if campaign["fit"] else "") + entries)
    argv = ["fit", fit_path, "--out", os.path.join(out, "fit"), "--force", "--no-progress"]
    if args.no_plots:
        argv.append("--no-plots")
    # the fit command's own parser (a sibling command, not the whole CLI above this module)
    parser = argparse.ArgumentParser(prog="ngflow")
    fit_command.add_parser(parser.add_subparsers())
    fit_args = parser.parse_args(argv)
    code = int(fit_args.run(fit_args) or 0)
    if not steady:
        print("ngflow dem calibrate: at least one case was not steady (see its summary.json)", file=sys.stderr)
    return code or (0 if steady else 1)
