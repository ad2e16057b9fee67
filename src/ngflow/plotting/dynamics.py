"""Figures of flows that start and stop: a threshold against size or angle, and a transient run in space and time.

Drawn on :class:`matplotlib.figure.Figure` objects (no pyplot state, no backend chosen); :func:`png` turns a
figure into PNG bytes for an atomic write. Nothing here solves.
"""

from __future__ import annotations

import io

import numpy as np

__all__ = ["plot_threshold_curve", "plot_space_time", "plot_flow_rule", "png"]


def png(fig, dpi: int = 120) -> bytes:
    """The figure as PNG bytes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def plot_threshold_curve(curve, ax=None):
    """The critical value of a :class:`~ngflow.analysis.threshold.ThresholdCurve` against its parameter
    (``H_stop/d`` against the angle for an incline, as Pouliquen plots it; the critical weight or friction
    against the cell size for chutes and planar cells, as Liu & Henann do), the closed form dashed where one
    exists. Returns the axes; the first line holds exactly ``curve.values`` and ``curve.critical``."""
    if ax is None:
        from matplotlib.figure import Figure

        ax = Figure(figsize=(4.8, 3.6), layout="constrained").subplots()
    ax.plot(curve.values, curve.critical, "o-", label=f"{curve.critical_name} (eigenvalue test)")
    if np.any(np.isfinite(curve.formula)):
        ax.plot(curve.values, curve.formula, "k--", lw=1, label="closed form")
    ax.set_xlabel(f"{curve.parameter} [{curve.parameter_units}]")
    ax.set_ylabel(f"{curve.critical_name} [{curve.critical_units}]")
    if curve.geometry == "incline":
        ax.set_yscale("log")
    ax.set_title(f"flow threshold: {curve.geometry}")
    ax.legend(fontsize=8)
    return ax


def plot_space_time(result, field: str = "velocity", fig=None):
    """A transient run in space and time: ``field`` (default the velocity) over ``(x, t)`` on a colour map
    (log scale for positive fields spanning decades), and the wall shear stress and drive-end velocity
    against time below it. Returns the figure; the image holds exactly ``result.<field>``."""
    if fig is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 5.2), layout="constrained")
    top, bottom = fig.subplots(2, 1, height_ratios=(3, 1.4), sharex=True)
    t, x = np.asarray(result.time), np.asarray(result.x)
    values = np.asarray(getattr(result, field))
    norm = None
    positive = values[values > 0]
    if positive.size and np.all(values >= 0) and positive.max() / positive.min() > 1e3:
        from matplotlib.colors import LogNorm

        floor = max(positive.min(), positive.max() * 1e-12)
        norm = LogNorm(vmin=floor, vmax=positive.max())
        values = np.maximum(values, floor)
    mesh = top.pcolormesh(t, x, values.T, shading="nearest", norm=norm)
    fig.colorbar(mesh, ax=top, label=f"{field} [{result.FIELDS.get(field, '')}]")
    top.set_ylabel(f"{result.case.coordinate_label}")
    top.set_title(f"{result.case.name}: {field} in space and time")
    for name in ("wall_shear_stress", "drive_velocity"):
        if name in result.series:
            bottom.plot(t, result.series[name], label=name.replace("_", " "))
    bottom.set_xlabel("time [t_i]")
    bottom.legend(fontsize=8)
    return fig


def plot_flow_rule(rules: dict, beta: float | None = 0.136, ax=None):
    """Pouliquen's flow rule: ``u_mean / sqrt(g H)`` against ``H / H_stop``, one line per angle (``rules`` maps
    the angle in degrees to :func:`ngflow.analysis.threshold.flow_rule`'s output), with ``Fr = beta H/H_stop``
    dashed (``beta`` = 0.136 for glass beads; None for no line). Returns the axes; line ``k`` holds exactly the
    ``k``-th angle's ratios and Froude numbers."""
    if ax is None:
        from matplotlib.figure import Figure

        ax = Figure(figsize=(4.8, 3.6), layout="constrained").subplots()
    top = 0.0
    for angle, rule in rules.items():
        ax.plot(rule["ratio"], rule["froude"], "o-", ms=3, label=f"{angle:g} deg (H_stop {rule['h_stop']:.2f} d)")
        top = max(top, float(np.max(rule["ratio"])))
    if beta is not None:
        ratio = np.linspace(0.0, top, 2)
        ax.plot(ratio, beta * ratio, "k--", lw=1, label=f"Pouliquen: {beta:g} H/H_stop")
    ax.set_xlabel("H / H_stop")
    ax.set_ylabel("u_mean / sqrt(g H)")
    ax.set_title("flow rule of steady layers")
    ax.legend(fontsize=7)
    return ax
