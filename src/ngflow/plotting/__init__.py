"""Plotting with matplotlib (an optional dependency: ``pip install ngflow[plot]``). Nothing here solves."""

from .calibration import plot_mu_i_fit, plot_profile_fit, plot_profiles
from .figures import plot_panel, render_paper_figures
from .profiles import plot_velocity

__all__ = ["plot_velocity", "plot_panel", "render_paper_figures", "plot_profile_fit", "plot_profiles",
           "plot_mu_i_fit"]
