"""Plots of a calibration: measured velocity profiles against the fitted nonlocal model and the fitted local
law (log velocity axis), and the mu-I locus with the fitted local law ``mu = mu_s + b I``.

Nothing here fits or solves; everything is read from a :class:`~ngflow.analysis.calibration.CalibrationResult`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["plot_profile_fit", "plot_profiles", "plot_mu_i_fit", "plot_cross_validation"]

_VUNIT = {"model": "v (model units)", "wall": "v / V_wall", "centre": "v / v(0)"}


def _axis_label(geometry: str) -> str:
    """The coordinate's long name, from the geometry's case class (``"x/d"`` for an unknown one)."""
    from ..errors import InputError
    from ..io.datasets import geometry_class

    try:
        return geometry_class(geometry).axis_label
    except InputError:
        return "x/d"


def _figure(n, size=(4.6, 3.6)):
    # a Figure object, not pyplot: no backend is chosen and no global figure state is touched
    from matplotlib.figure import Figure

    cols = min(n, 3)
    rows = int(math.ceil(n / cols))
    fig = Figure(figsize=(size[0] * cols, size[1] * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:n])


def plot_profile_fit(result, name: str, ax=None, geometry: str | None = None, velocity_unit: str | None = None):
    """One dataset: data (filled: fitted, open: excluded), nonlocal fit and local fit, on a log velocity axis.

    Parameters
    ----------
    result : CalibrationResult
    name : str
        The dataset's name.
    ax : matplotlib Axes, optional
    geometry, velocity_unit : str, optional
        For the axis labels (from the dataset summary in the report when omitted).

    Returns
    -------
    matplotlib Axes
    """
    d = result._dataset(name)
    if ax is None:
        _, (ax,) = _figure(1)
    t = d.table
    inc = np.asarray(t["included"], bool)
    x, v = np.asarray(t["x"]), np.asarray(t["velocity_data"])
    pos = v > 0
    ax.semilogy(x[inc & pos], v[inc & pos], "o", color="k", ms=4, label="data (fitted)")
    if np.any(~inc & pos):
        ax.semilogy(x[~inc & pos], v[~inc & pos], "o", mfc="none", color="0.5", ms=4, label="data (excluded)")
    c = d.curve
    if c:
        order = np.argsort(c["x"])
        vm = np.asarray(c["velocity_model"])[order]
        keep = vm > 0
        ax.semilogy(np.asarray(c["x"])[order][keep], vm[keep], "-", color="C0", lw=1.8,
                    label=_param_label("nonlocal fit", result))
        if "velocity_local" in c:
            xl = np.asarray(c.get("x_local", c["x"]))
            ol = np.argsort(xl)
            vl = np.asarray(c["velocity_local"])[ol]
            kl = vl > 0
            ax.semilogy(xl[ol][kl], vl[kl], "--", color="C3", lw=1.5,
                        label=_param_label("local law fit", result.local))
    lo = np.min(v[pos]) if np.any(pos) else 1e-6
    hi = np.max(v[pos]) if np.any(pos) else 1.0
    ax.set_ylim(lo / 5.0, hi * 3.0)
    ax.set_xlabel(_axis_label(geometry or d.summary.get("geometry", "")))
    ax.set_ylabel(_VUNIT.get(velocity_unit or d.summary.get("velocity_unit", ""), "v"))
    ax.set_title(f"{d.name}: rms residual {d.rms:.3g}"
                 + (f" (local {result.local._dataset(name).rms:.3g})" if result.local is not None else ""),
                 fontsize=9)
    ax.legend(fontsize=7, loc="best")
    return ax


def _param_label(prefix, res):
    if res is None:
        return prefix
    free = [f"{k}={p.value:.3g}" for k, p in res.parameters.items()]
    held = [f"{k}={v:.3g} fixed" for k, v in res.fixed.items()]   # a legend without them hides half the model
    text = ", ".join(free + held)
    return f"{prefix} ({text})" if text else prefix


def plot_profiles(result):
    """Every profile dataset of ``result`` in its own panel; returns the figure."""
    names = [d.name for d in result.datasets if d.kind == "profile"]
    fig, axes = _figure(max(len(names), 1))
    for ax, n in zip(axes, names):
        plot_profile_fit(result, n, ax=ax)
    fig.tight_layout()
    return fig


def plot_mu_i_fit(result, ax=None):
    """The mu-I locus: measured pairs, the model's locus in each fitted profile, and the fitted local laws.

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, (ax,) = _figure(1, size=(5.0, 3.8))
    imax, imin = 0.0, math.inf
    for k, d in enumerate(result.datasets):
        if d.kind == "mu_I":
            t = d.table
            inc = np.asarray(t["included"], bool)
            i, mu = np.asarray(t["inertial_number"]), np.asarray(t["mu_data"])
            ax.plot(i[inc], mu[inc], "s", color="k", ms=4, label=f"{d.name} (data)")
            if np.any(~inc):
                ax.plot(i[~inc], mu[~inc], "s", mfc="none", color="0.5", ms=4, label=f"{d.name} (excluded)")
            imax = max(imax, float(np.max(i)))
        elif d.curve and "inertial_number" in d.curve:
            i = np.asarray(d.curve["inertial_number"])
            mu = np.asarray(d.curve["mu"])
            keep = i > 0
            ax.semilogx(i[keep], mu[keep], "-", color=f"C{k % 10}", lw=1.2, alpha=0.8,
                        label=f"{d.name}: nonlocal model locus")
            imax = max(imax, float(np.max(i)))
            if np.any(keep):
                imin = min(imin, float(np.min(i[keep])))
    imax = imax or 1.0
    low = imin if math.isfinite(imin) else imax * 1e-3
    grid = np.geomspace(max(low, imax * 1e-12), imax * 1.2, 200)
    m = result.material
    ax.plot(grid, m.mu_s + m.b * grid, "-", color="C0", lw=2.0,
            label=f"local law, nonlocal fit: mu_s={m.mu_s:.3g}, b={m.b:.3g}")
    if result.local is not None:
        ml = result.local.material
        ax.plot(grid, ml.mu_s + ml.b * grid, "--", color="C3", lw=1.5,
                label=f"local law fit: mu_s={ml.mu_s:.3g}, b={ml.b:.3g}")
    if any(d.kind == "profile" for d in result.datasets):
        ax.set_xscale("log")
    ax.set_xlabel("inertial number I")
    ax.set_ylabel("mu")
    ax.legend(fontsize=7, loc="best")
    return ax


def plot_cross_validation(cv, ax=None):
    """Model forms ranked by their mean leave-one-dataset-out prediction error (bars, best left), each held-out
    dataset's error as a dot, AIC differences in the labels.

    Parameters
    ----------
    cv : CrossValidation
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
    """
    if ax is None:
        _, (ax,) = _figure(1, size=(5.0, 3.8))
    order = cv.ranking()
    aics = [cv.forms[f]["aic"] for f in order]
    finite = [a for a in aics if a is not None and math.isfinite(a)]
    best = min(finite) if finite else math.nan
    for i, f in enumerate(order):
        mean = cv.forms[f]["mean_prediction_rms"]
        ax.bar(i, mean if math.isfinite(mean) else 0.0, color=f"C{i % 10}", alpha=0.6)
        errs = [r["prediction_rms"] for r in cv.predictions if r["form"] == f and r["prediction_rms"] is not None]
        ax.plot([i] * len(errs), errs, "o", color="k", ms=3)
    labels = [f"{f}\ndAIC={a - best:.3g}" if a is not None and math.isfinite(a) else f for f, a in zip(order, aics)]
    ax.set_xticks(range(len(order)), labels, fontsize=8)
    ax.set_ylabel("held-out prediction rms")
    ax.set_title(f"{cv.method}: forms ranked by prediction", fontsize=9)
    return ax
