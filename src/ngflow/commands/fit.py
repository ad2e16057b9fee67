"""``ngflow fit CONFIG [--out DIR]``: calibrate the model from data; write a JSON report, CSVs and plots.

The output folder is written whole or not at all: everything goes to a temporary folder beside it, which is
renamed into place only when every file is written.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import tempfile

from ..analysis.calibration import fit, load_fit_config
from ..errors import InputError
from ..io.atomic import current_umask, write_files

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


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    plt.close(fig)
    return buf.getvalue()


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "dataset"


def write_outputs(result, out: str, plots: bool = True, force: bool = False) -> list[str]:
    """Write ``report.json``, ``<dataset>.csv``, ``<dataset>-curve.csv`` and the plots into folder ``out``.

    Whole or not at all: written to a temporary sibling folder, then renamed to ``out`` (an existing empty
    ``out`` is replaced; a non-empty one only with ``force``). Returns the file names written.
    """
    out = os.path.abspath(out)
    _check_out(out, force)
    files = {"report.json": result.to_json(indent=2) + "\n"}
    for d in result.datasets:
        base = _safe(d.name)
        files[f"{base}.csv"] = result.table_csv(d.name)
        if d.curve:
            files[f"{base}-curve.csv"] = result.curve_csv(d.name)
    if plots:
        from ..plotting.calibration import plot_mu_i_fit, plot_profiles

        if any(d.kind == "profile" for d in result.datasets):
            files["profiles.png"] = _png(plot_profiles(result))
        ax = plot_mu_i_fit(result)
        ax.figure.tight_layout()
        files["mu_I.png"] = _png(ax.figure)
    names = list(files)
    parent = os.path.dirname(out)
    tmp = tempfile.mkdtemp(prefix=".ngflow-fit-", dir=parent)
    try:
        write_files(tmp, files)
        os.chmod(tmp, 0o777 & ~current_umask())   # mkdtemp makes 0700
        old = None
        if os.path.isdir(out):   # replaced whole: no stale files from an earlier fit survive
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
