"""Plotting with matplotlib (an optional dependency: ``pip install ngflow[plot]``). Nothing here solves."""

from .profiles import plot_velocity

__all__ = ["plot_velocity"]
