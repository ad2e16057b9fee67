"""A scalar of a sweep result over two of its parameters (needs matplotlib, imported when called)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["plot_sweep", "select"]


def _case_names(ds, numeric: bool = True) -> list:
    names = []
    for name in list(ds.coords) + list(ds.data_vars):
        v = ds[name]
        if v.dims == ("case",) and name != "case" and (not numeric or np.issubdtype(v.dtype, np.number)):
            names.append(name)
    return names


def select(ds, where: dict):
    """The rows of ``ds`` where each ``name`` equals ``value`` (to within 1e-9 relative; the nearest value
    present is taken, so a printed value selects its rows)."""
    keep = np.ones(ds.sizes["case"], dtype=bool)
    for name, value in where.items():
        if name not in _case_names(ds):
            raise InputError(f"--where {name}: not a parameter of the result; choose from "
                             f"{', '.join(_case_names(ds))}")
        col = np.asarray(ds[name].values, dtype=float)
        present = np.unique(col[np.isfinite(col)])
        if present.size == 0:
            raise InputError(f"--where {name}: no values")
        nearest = present[np.argmin(np.abs(present - value))]
        if abs(nearest - value) > 1e-9 * max(1.0, abs(value)) + 1e-3 * np.ptp(present) / max(present.size, 1):
            raise InputError(f"--where {name}={value:g}: the result has no such value; it has "
                             f"{', '.join(f'{p:.6g}' for p in present[:12])}{' ...' if present.size > 12 else ''}")
        keep &= col == nearest
    return ds.isel(case=np.flatnonzero(keep))


def plot_sweep(ds, x: str, y: str, var: str, *, ax=None, logx: bool = False, logy: bool = False,
               logc: bool = False, where: dict | None = None):
    """Plot the scalar ``var`` of a sweep result over the parameters ``x`` and ``y``.

    A full grid in ``(x, y)`` is drawn as cells (``pcolormesh``); any other design as points coloured by
    ``var``. Cases that failed are drawn as grey crosses and counted in the legend, never coloured.
    ``where`` (``name -> value``) selects a slice of a design that varies more than ``x`` and ``y``.

    Returns
    -------
    matplotlib.axes.Axes
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    numeric = _case_names(ds)
    for flag, name in (("--x", x), ("--y", y)):
        if name not in numeric:
            raise InputError(f"{flag} {name}: not a parameter of the result; choose from {', '.join(numeric)}")
    if var not in numeric or var in ds.coords:
        scalars = [n for n in numeric if n in ds.data_vars and n not in ("success", "status", "niter")]
        raise InputError(f"--var {var}: not a scalar of the result; choose from {', '.join(scalars)}")
    if where:
        ds = select(ds, where)
    if ds.sizes["case"] == 0:
        raise InputError("no cases to plot (the --where selection is empty)")
    xv = np.asarray(ds[x].values, dtype=float)
    yv = np.asarray(ds[y].values, dtype=float)
    cv = np.asarray(ds[var].values, dtype=float)
    ok = np.asarray(ds["success"].values, dtype=bool) & np.isfinite(cv) if "success" in ds else np.isfinite(cv)
    if logc and np.any(ok & (cv <= 0)):
        raise InputError(f"--log-color: {var} has values <= 0")
    pairs = np.unique(np.column_stack([xv, yv]), axis=0)
    if pairs.shape[0] < xv.size:
        others = [n for n in ds.attrs.get("varied", "").split() if n not in (x, y)]
        raise InputError(f"several cases share each ({x}, {y}): the design varies more parameters"
                         f"{' (' + ', '.join(others) + ')' if others else ''}; pick a slice with --where NAME=VALUE")
    if ax is None:
        _, ax = plt.subplots(figsize=(6.0, 4.6))
    finite = cv[ok]
    norm = None
    if finite.size and logc:
        norm = LogNorm(vmin=finite.min(), vmax=finite.max())
    ux, uy = np.unique(xv), np.unique(yv)
    if ux.size * uy.size == xv.size and ux.size > 1 and uy.size > 1:
        grid = np.full((uy.size, ux.size), np.nan)
        grid[np.searchsorted(uy, yv[ok]), np.searchsorted(ux, xv[ok])] = cv[ok]
        mappable = ax.pcolormesh(_edges(ux, logx), _edges(uy, logy), np.ma.masked_invalid(grid), norm=norm,
                                 shading="flat")
    else:
        mappable = ax.scatter(xv[ok], yv[ok], c=cv[ok], s=14, norm=norm)
    if np.any(~ok):
        ax.scatter(xv[~ok], yv[~ok], marker="x", color="0.5", s=18, label=f"failed ({int(np.count_nonzero(~ok))})")
        ax.legend(loc="best", fontsize="small")
    ax.figure.colorbar(mappable, ax=ax, label=_label(ds, var))
    ax.set_xscale("log" if logx else "linear")
    ax.set_yscale("log" if logy else "linear")
    ax.set_xlabel(_label(ds, x))
    ax.set_ylabel(_label(ds, y))
    title = f"{var} over {x} and {y}"
    if where:
        title += " (" + ", ".join(f"{k} = {v:g}" for k, v in where.items()) + ")"
    ax.set_title(title, fontsize="medium")
    return ax


def _label(ds, name) -> str:
    units = ds[name].attrs.get("units")
    return f"{name} [{units}]" if units else name


def _edges(values: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around sorted centres (midpoints; in the logarithm on a log axis)."""
    v = np.log(values) if log else values
    mid = 0.5 * (v[1:] + v[:-1])
    edges = np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
    return np.exp(edges) if log else edges
