"""Calibration: fit any subset of (mu_s, b, A, alpha) to velocity profiles and mu-I data, jointly.

Residuals
---------
For a velocity profile, row ``i`` of dataset ``k`` contributes (``"log"`` residuals, the default)::

    r_ki = sqrt(W_k w_ki) * (ln(v_model + f_k) - ln(v_data + f_k)) / sigma_ki

with ``W_k`` the dataset's ``fit_weight``, ``w_ki`` the row's weight, ``sigma_ki`` the relative uncertainty of the
velocity (1 when none was given) and ``f_k`` a floor, ``velocity_floor`` times the smallest included measured
velocity, which keeps the local law's zero velocity below yield finite (it then costs about
``ln(1/velocity_floor)`` per row) and changes a nonlocal residual by at most ``velocity_floor``. Log residuals
weigh every decade of a creep tail alike and make multiplicative (relative) noise uniform. ``"linear"``
residuals are ``(v_model - v_data) / (sigma v_data)`` when uncertainties are given, otherwise divided by the
largest measured velocity. Homogeneous mu-I pairs contribute ``sqrt(W w) (mu_s + b I - mu_data) / sigma``. A dataset may choose its own
form (``residual``); ``"deficit"``, for a chute, compares ``ln(delta + f)`` with ``delta = 1 - v/v_cen`` the
velocity deficit from the centre line (see :func:`~.model.profile_residual`). Fitted boundary velocities given
with an uncertainty add the prior residuals ``(u - u_given) / error`` at the end of the vector.

The parameters are fitted in ``ln p`` (all are positive) with :func:`scipy.optimize.least_squares` (trust-region
reflective, bounds respected). At the optimum the Jacobian ``J`` is recomputed by central differences and the
covariance of ``ln p`` is ``s**2 (J^T J)^-1`` with ``s**2 = sum r**2 / (m - n)`` (or 1 with
``absolute_sigma``); the standard error of ``p`` is ``p`` times that of ``ln p``. A parameter is reported as
*not determined* when ``J^T J`` is singular in its direction, when its relative standard error exceeds
``undetermined_rtol``, or when it ends on a bound.

The local law (eq. 1 alone, ``gamma_dot = I(mu)/t_i``: the limit ``A -> 0``, solved by
:func:`ngflow.solvers.solve_local`) is fitted to the same data, with the free parameters among mu_s and b, for
comparison.

A fit whose model cannot be evaluated is never reported as converged: a dataset the model cannot solve, or
finds static, at the starting parameters is an :class:`~ngflow.errors.InputError` before fitting (for the
local-law comparison, a failed ``local`` result); one that fails at the optimum makes the result
``success = False`` with the reason in ``message`` (``raise_for_status`` raises
:class:`~ngflow.errors.ConvergenceError`).

After the fit each dataset reports its standardised residuals, ``chi2`` per degree of freedom and whether it is
in tension with the others (``z > 3``); the rms of profiles and of mu-I rows are reported apart.

Model units are per mean grain (``d = m = rho_s = 1``): a material with another grain scale is refused; the
scale of dimensional data is its ``[units]``.

Modules: :mod:`~.options` (what may be fitted, :class:`FitOptions`, bounds), :mod:`~.model` (a dataset's flow
solved and predicted at its rows, the residuals), :mod:`~.problem` (the residual vector as plain, picklable
data; Jacobian and covariance), :mod:`~.fitting` (:func:`fit`), :mod:`~.result` (:class:`CalibrationResult`),
:mod:`~.config` (:func:`load_fit_config`) and :mod:`~.crossval` (:func:`cross_validate`: model forms ranked by
leave-one-dataset-out prediction, with AIC and BIC). Everything public is importable from this package.

Reference: Kamrin & Koval, PRL 108, 178301 (2012): one parameter set, fitted to DEM data, for all geometries.
"""

from __future__ import annotations

from .config import load_fit_config
from .crossval import FORMS, CrossValidation, cross_validate, form_material
from .fitting import fit, merge_local
from .model import STATIC, failure_reason, fit_mesh, predict_profile
from .options import BOUNDARY_VELOCITY_BOUNDS, DEFAULT_BOUNDS, PARAMETERS, FitOptions
from .result import CalibrationResult, DatasetFit, ParameterEstimate

__all__ = ["PARAMETERS", "DEFAULT_BOUNDS", "BOUNDARY_VELOCITY_BOUNDS", "FitOptions", "ParameterEstimate", "DatasetFit",
           "CalibrationResult", "fit", "predict_profile", "fit_mesh", "load_fit_config", "merge_local",
           "failure_reason", "STATIC", "FORMS", "CrossValidation", "cross_validate", "form_material"]
