"""The model side of a fit: a dataset's flow solved for a material, the prediction at the data's rows, and why
a solve gives no prediction."""

from __future__ import annotations

import math

import numpy as np

from ...defaults import FIT_POINTS, WALL_SPACING
from ...errors import check_choice
from ...io.datasets import MuIDataset, ProfileDataset
from ...rheology import Material
from ...solvers import solve

__all__ = ["predict_profile", "fit_mesh", "failure_reason", "profile_residual", "mu_i_residual", "STATIC",
           "MODELS", "centre_velocity", "residual_form"]

#: The solver of each model, a key of :data:`ngflow.solvers.METHODS`: the nonlocal model, and the local
#: law alone (eq. 1; the limit A -> 0) for comparison.
MODELS = {"nonlocal": "steady-1d", "local": "local-1d"}
#: Why a profile gave no usable prediction when the solve "succeeded" with no flow anywhere.
STATIC = "the model is static for these parameters (no flow anywhere: the friction stays below mu_s)"


def failure_reason(result) -> str | None:
    """Why a solve gives no model profile to compare with flowing data (None when it does)."""
    if result is None:
        return "no solution"
    if not result.success:
        return result.message
    if not np.any(np.asarray(result.velocity) > 0):
        return STATIC
    return None


def _interp_profile(x_mesh, v_mesh, x):
    """Velocity at ``x``: linear in ``ln v`` between positive nodes (exact for exponential creep), else in v."""
    x_mesh = np.asarray(x_mesh)
    v_mesh = np.asarray(v_mesh)
    j = np.clip(np.searchsorted(x_mesh, x, side="right") - 1, 0, x_mesh.size - 2)
    x0, x1 = x_mesh[j], x_mesh[j + 1]
    v0, v1 = v_mesh[j], v_mesh[j + 1]
    t = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
    lin = v0 + t * (v1 - v0)
    pos = (v0 > 0) & (v1 > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        lg = np.exp(np.log(np.where(pos, v0, 1.0)) * (1 - t) + np.log(np.where(pos, v1, 1.0)) * t)
    return np.where(pos, lg, lin)


def fit_mesh(case, points: int) -> np.ndarray:
    """A wall-clustered mesh of the case's interval that does not depend on the material parameters.

    A fit keeps one mesh per dataset, so that the discretisation error (about 1e-5 at 400 nodes) is a smooth
    function of the parameters and finite-difference Jacobians stay clean; the solver's own default mesh is
    clustered where ``mu`` crosses ``mu_s``, which moves with the parameters and with a warm start.
    """
    from ...numerics.mesh import clustered_mesh

    a, b = case.interval()
    ends = tuple(None if bc.kind == "symmetry" else WALL_SPACING for bc in case.boundary_conditions())
    return clustered_mesh(a, b, points, ends[0], ends[1])


def predict_profile(dataset: ProfileDataset, material: Material, boundary_velocity: float | None = None,
                    points: int = FIT_POINTS, initial_stress: float | None = None, mesh: np.ndarray | None = None,
                    model: str = "nonlocal", fixed_velocity: float | None = None):
    """Solve the dataset's flow for ``material`` and return the model velocity at its rows.

    ``mesh`` (nodes of the solved interval, e.g. from :func:`fit_mesh`) replaces the solver's own mesh;
    ``initial_stress`` warm-starts a wall-speed drive (both for the nonlocal model only). ``model`` is
    ``"nonlocal"`` (the material's own solver: :func:`ngflow.solvers.solve_steady`, or
    :func:`ngflow.solvers.solve_dynamic` for ``model="dynamic"`` materials) or ``"local"`` (the local law
    alone, :func:`ngflow.solvers.solve_local`, on its own wall-clustered mesh of ``points`` nodes).
    ``boundary_velocity`` and ``fixed_velocity`` replace the dataset's own (fitted values); the fixed wall's
    slip ``u`` is carried rigidly, ``v = v_sheared + u * factor(x) / factor(x_fixed)``.

    Returns
    -------
    v : ndarray, shape (n,)
        Model velocity at ``dataset.x``, in the dataset's velocity unit (over the wall speed for ``"wall"``,
        over the centre-line velocity for ``"centre"``).
    result : SteadyResult
        The solve (its ``velocity`` in model units, without the fixed wall's slip).
    scale : float
        The divisor taking model units to the dataset's unit.
    """
    check_choice("model", model, tuple(MODELS))
    u = dataset.fixed_wall_velocity if fixed_velocity is None else fixed_velocity
    u = float(u) if u != "fit" else 0.0
    centre_unit = dataset.velocity_unit == "centre"
    case = dataset.case(material, boundary_velocity, u)
    opts = {}
    method = MODELS[model]
    if model == "nonlocal":
        if material.model == "dynamic" or getattr(case, "solver", None) == "dynamic-1d":
            method = "dynamic-1d"   # the dynamic form's steady states, or a case solved only that way
        elif initial_stress is not None and initial_stress > case.yield_stress() * (1.0 + 1e-12) \
                and case.drive().kind == "speed":
            opts["initial_stress"] = initial_stress
        if mesh is not None:
            opts["mesh"] = mesh
    res = solve(case, method=method, points=points, **opts)
    if not res.success:
        return None, res, math.nan
    xm = res.x
    x = dataset.x
    if dataset.case_class.mirrored and not res.case.mirrored:   # solved on the half (measured stress): fold
        x = np.abs(x)
    v = _interp_profile(xm, res.velocity, x)
    if centre_unit:
        v0 = float(_interp_profile(xm, res.velocity, np.array([0.0]))[0])
        # u is in units of the slipping flow's own centre speed v0 + U: U = u v0 / (1 - u)
        slip = u * v0 / (1.0 - u) if u < 1.0 else math.inf
        scale = v0 + slip
    else:
        slip = u * dataset.velocity_scale()
        scale = float(dataset.parameters["wall_speed"]) if dataset.velocity_unit == "wall" else 1.0
    if slip:
        v = v + slip * dataset.rigid_factor(dataset.x)
    return v / scale, res, scale


def centre_velocity(dataset: ProfileDataset, result, scale: float, fixed_velocity: float | None = None) -> float:
    """The model's centre-line velocity in the dataset's unit (1 for ``"centre"``), slip included."""
    v0 = float(_interp_profile(result.x, result.velocity, np.array([0.0]))[0])
    if dataset.velocity_unit == "centre":
        return 1.0
    u = dataset.fixed_wall_velocity if fixed_velocity is None else fixed_velocity
    u = float(u) if u != "fit" else 0.0
    return (v0 + u * dataset.velocity_scale()) / scale


def residual_form(ds: ProfileDataset, default: str) -> str:
    """The residual form of a profile: its own ``residual``, else the fit's."""
    return ds.residual or default


def profile_residual(ds: ProfileDataset, v, floor: float, residual: str = "log", centre: float | None = None):
    """Residuals of the included rows of a profile for model velocities ``v`` (see
    :mod:`ngflow.analysis.calibration`).

    ``"log"``: ``sqrt(W w) (ln(v + f) - ln(v_data + f)) / sigma``; ``"linear"``: the velocity difference over
    ``sigma v_data`` (or over the largest measured speed when no uncertainty is given); ``"deficit"``:
    ``sqrt(W w) (ln(delta + f_d) - ln(delta_data + f_d)) / s`` with ``delta = 1 - v / centre`` (``centre``
    the model's centre-line velocity in the data's unit), ``f_d`` the relative noise of the data (the median
    ``sigma``; ``velocity_floor`` without uncertainties) and ``s = sigma (v_data / centre) / (delta_data +
    f_d)``, the propagated uncertainty of ``ln(delta_data + f_d)`` (1 without uncertainties). Logarithms are
    taken of the included rows only. Returns an array of the included rows' residuals.
    """
    inc = ds.included
    w = np.sqrt(ds.fit_weight * ds.point_weight[inc])
    vd, vm, sig = ds.velocity[inc], np.asarray(v)[inc], ds.sigma[inc]
    if residual == "log":
        return w * (np.log(np.maximum(vm, 0.0) + floor) - np.log(vd + floor)) / sig
    if residual == "deficit":
        given = not np.all(ds.sigma == 1.0)
        f = float(np.median(sig)) if given else floor
        dm = 1.0 - vm / centre
        dd = 1.0 - vd / centre
        # a noisy plug bin can sit above the centre speed (dd < 0): kept finite at half the floor
        arg_d = np.maximum(dd + f, 0.5 * f)
        s = sig * (vd / centre) / arg_d if given else np.ones_like(dd)
        return w * (np.log(np.maximum(dm + f, 0.5 * f)) - np.log(arg_d)) / s
    given = not np.all(ds.sigma == 1.0)
    scale = sig * np.abs(vd) if given else float(np.max(np.abs(ds.velocity)))
    return w * (vm - vd) / scale


def mu_i_residual(ds: MuIDataset, material: Material):
    """The local law's friction ``mu_s + b I`` at every row of ``ds``, and the residuals
    ``sqrt(W w) (mu_s + b I - mu) / sigma`` of its included rows."""
    pred = material.mu_s + material.b * ds.inertial_number
    return pred, (np.sqrt(ds.fit_weight * ds.point_weight) * (pred - ds.mu) / ds.sigma)[ds.included]
