"""Profiles of a single result."""

from __future__ import annotations

import numpy as np


def plot_velocity(result, ax=None, log: bool = True, relative: bool = False, **kwargs):
    """Velocity against the case coordinate (log velocity axis by default); returns the axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 3.5))
    v = np.asarray(result.velocity)
    if relative:
        ref = np.max(np.abs(v))
        v = v / ref
    case = result.case
    kwargs.setdefault("label", case.name)
    if log:
        mask = v > 0
        ax.semilogy(result.x[mask], v[mask], **kwargs)
    else:
        ax.plot(result.x, v, **kwargs)
    ax.set_xlabel(case.coordinate_label)
    ax.set_ylabel(f"{case.velocity_label}{' / max' if relative else ''}")
    return ax
