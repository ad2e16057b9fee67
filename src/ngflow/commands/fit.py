"""``ngflow fit CONFIG [--out DIR]``: calibrate the model from data; write a JSON report, CSVs and plots.

The output folder is written whole or not at all: everything goes to a temporary folder beside it, which is
renamed into place only when every file is written.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile

from ..analysis.calibration import fit, load_fit_config
from ..errors import InputError
from ..results import write_atomic

__all__ = ["add_parser", "write_outputs"]


def add_parser(sub) -> None:
    p = sub.add_parser("fit", help="fit mu_s, b, A, alpha to velocity profiles and mu-I data",
                       description="Fit the nonlocal model's parameters to measured profiles (jointly across "
                                   "datasets) from a TOML configuration; see docs/calibration.md.")
    p.add_argument("config", metavar="CONFIG", help="fit configuration (TOML)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: <CONFIG stem>-fit in the current folder)")
    p.add_argument("--force", action="store_true", help="replace DIR if it exists and is not empty")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(run=_run)


def _run(args) -> int:
    cfg = load_fit_config(args.config)
    out = args.out or os.path.splitext(os.path.basename(args.config))[0] + "-fit"
    _check_out(out, args.force)
    options = cfg.pop("options")
    if args.no_progress:
        import dataclasses

        options = dataclasses.replace(options, progress=False)
    result = fit(options=options, **cfg)
    files = write_outputs(result, out, plots=not args.no_plots, force=args.force)
    print(result.summary())
    print(f"wrote {len(files)} files to {out}")
    return 0 if result.success else 1


def _check_out(out: str, force: bool) -> None:
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(f"--out {out} exists and is not a folder")
    if os.path.isdir(out) and os.listdir(out) and not force:
        raise InputError(f"--out {out} exists and is not empty; choose another folder or pass --force")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        raise InputError(f"--out {out}: the parent folder {parent} does not exist")


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "dataset"


def write_outputs(result, out: str, plots: bool = True, force: bool = False) -> list[str]:
    """Write ``report.json``, ``<dataset>.csv``, ``<dataset>-curve.csv`` and the plots into folder ``out``.

    Whole or not at all: written to a temporary sibling folder, then renamed to ``out`` (an existing empty
    ``out`` is replaced; a non-empty one only with ``force``). Returns the file names written.
    """
    out = os.path.abspath(out)
    _check_out(out, force)
    parent = os.path.dirname(out)
    tmp = tempfile.mkdtemp(prefix=".ngflow-fit-", dir=parent)
    names = []
    try:
        write_atomic(os.path.join(tmp, "report.json"), result.to_json(indent=2) + "\n")
        names.append("report.json")
        for d in result.datasets:
            base = _safe(d.name)
            write_atomic(os.path.join(tmp, f"{base}.csv"), result.table_csv(d.name))
            names.append(f"{base}.csv")
            if d.curve:
                write_atomic(os.path.join(tmp, f"{base}-curve.csv"), result.curve_csv(d.name))
                names.append(f"{base}-curve.csv")
        if plots:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            from ..plotting.calibration import plot_mu_i_fit, plot_profiles

            if any(d.kind == "profile" for d in result.datasets):
                fig = plot_profiles(result)
                fig.savefig(os.path.join(tmp, "profiles.png"), dpi=120)
                plt.close(fig)
                names.append("profiles.png")
            ax = plot_mu_i_fit(result)
            ax.figure.tight_layout()
            ax.figure.savefig(os.path.join(tmp, "mu_I.png"), dpi=120)
            plt.close(ax.figure)
            names.append("mu_I.png")
        old = None
        if os.path.isdir(out):
            old = tempfile.mkdtemp(prefix=".ngflow-old-", dir=parent)
            os.rmdir(old)
            os.rename(out, old)
        os.rename(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return names
