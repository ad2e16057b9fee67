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
largest measured velocity. Homogeneous mu-I pairs contribute ``sqrt(W w) (mu_s + b I - mu_data) / sigma``.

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

Reference: Kamrin & Koval, PRL 108, 178301 (2012): one parameter set, fitted to DEM data, for all geometries.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..io.datasets import MuIDataset, ProfileDataset
from ..errors import ConvergenceError, InputError, check_bool, check_choice, check_int, check_real
from ..rheology import Material, get_material
from ..solvers import solve

__all__ = ["PARAMETERS", "DEFAULT_BOUNDS", "FitOptions", "ParameterEstimate", "DatasetFit",
           "CalibrationResult", "fit", "predict_profile", "fit_mesh", "load_fit_config"]

log = logging.getLogger(__name__)

#: The material parameters a fit may free.
PARAMETERS = ("mu_s", "b", "A", "alpha")
#: Default bounds of the material parameters.
DEFAULT_BOUNDS = {"mu_s": (0.01, 2.0), "b": (0.01, 20.0), "A": (1e-3, 10.0), "alpha": (0.05, 3.0)}
#: Default bounds of a fitted boundary velocity, as multiples of the wall's own speed (slip: at most 1).
BOUNDARY_VELOCITY_BOUNDS = (0.05, 1.0)
#: Residual of a row whose solve failed (a factor e**30 off): steep, finite, and logged.
_FAILED_RESIDUAL = 30.0


@dataclass(frozen=True)
class FitOptions:
    """Options of :func:`fit`.

    Parameters
    ----------
    points : int
        Mesh nodes per solve (>= 50; 300-500 gives velocities to about 1e-5).
    residual : {"log", "linear"}
        Residual form (see the module docstring).
    velocity_floor : float
        Floor of the log residuals as a fraction of the smallest included measured velocity, in (0, 1).
    absolute_sigma : bool
        Take the given uncertainties as absolute (covariance ``(J^T J)^-1``) instead of scaling by ``s**2``.
    local_fit : bool
        Also fit the local law (A -> 0) for comparison.
    local_parameters : tuple of str, optional
        Free parameters of the local fit (subset of mu_s, b); default those of ``parameters`` among them.
    max_nfev : int
        Limit on residual evaluations of each optimisation (>= 1).
    starts : int
        Number of starting points (>= 1): the given values, then points of a Halton sequence in the box of
        ``ln`` bounds; the lowest cost wins. Profiles with a floor (the local law) or few features can have
        several minima.
    undetermined_rtol : float
        Relative standard error above which a parameter is reported as not determined (> 0).
    progress : bool
        Show a tqdm progress bar on stderr (only when it is a terminal).
    ftol, xtol : float
        Tolerances passed to :func:`scipy.optimize.least_squares`.
    """

    points: int = 400
    residual: str = "log"
    velocity_floor: float = 1e-3
    absolute_sigma: bool = False
    local_fit: bool = True
    local_parameters: tuple | None = None
    max_nfev: int = 400
    starts: int = 1
    undetermined_rtol: float = 0.5
    progress: bool = True
    ftol: float = 1e-10
    xtol: float = 1e-10

    def __post_init__(self):
        check_int("points", self.points, low=50)
        check_choice("residual", self.residual, ("log", "linear"))
        check_real("velocity_floor", self.velocity_floor, low=0.0, high=1.0)
        check_int("max_nfev", self.max_nfev, low=1)
        check_int("starts", self.starts, low=1)
        for name in ("absolute_sigma", "local_fit", "progress"):
            check_bool(name, getattr(self, name))
        check_real("undetermined_rtol", self.undetermined_rtol, low=0.0)
        check_real("ftol", self.ftol, low=0.0, high=1.0)
        check_real("xtol", self.xtol, low=0.0, high=1.0)
        if self.local_parameters is not None:
            if isinstance(self.local_parameters, str) or not isinstance(self.local_parameters, (list, tuple)):
                raise InputError(f"local_parameters must be a list (a subset of mu_s, b), got "
                                 f"{self.local_parameters!r}")
            lp = tuple(self.local_parameters)
            for p in lp:
                check_choice("local_parameters entry", p, ("mu_s", "b"))
            object.__setattr__(self, "local_parameters", lp)


@dataclass
class ParameterEstimate:
    """A fitted value with its standard error and whether the data determines it."""

    name: str
    value: float
    stderr: float
    initial: float
    bounds: tuple
    determined: bool
    note: str = ""

    @property
    def relative_stderr(self) -> float:
        return self.stderr / abs(self.value) if self.value else math.inf

    def to_dict(self) -> dict:
        return {"value": self.value, "stderr": _jf(self.stderr), "relative_stderr": _jf(self.relative_stderr),
                "initial": self.initial, "bounds": list(self.bounds), "determined": self.determined,
                "note": self.note}


@dataclass
class DatasetFit:
    """Per-dataset outcome: residual summary and the table of data vs model.

    ``table`` holds columns of equal length (data rows); ``curve`` the model on its mesh, for plots.
    """

    name: str
    kind: str
    rows_used: int
    rms: float
    chi2: float
    fit_weight: float
    boundary_velocity: float | None
    table: dict
    curve: dict
    summary: dict

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "rows_used": self.rows_used, "rms_residual": _jf(self.rms),
                "chi2": _jf(self.chi2), "fit_weight": self.fit_weight,
                "boundary_velocity": _jf(self.boundary_velocity), **self.summary}


@dataclass
class CalibrationResult:
    """The outcome of :func:`fit`.

    Attributes
    ----------
    parameters : dict of str -> ParameterEstimate
        The fitted material parameters.
    nuisance : dict of str -> ParameterEstimate
        Fitted per-dataset quantities (``"<dataset>:boundary_velocity"``).
    fixed : dict of str -> float
        Material parameters held at their given values.
    material : Material
        The fitted material.
    names : list of str
        Order of the rows and columns of ``correlation`` (fitted parameters, then nuisance).
    correlation : ndarray, shape (n, n)
        Correlations of the fitted ``ln p`` (NaN where undetermined).
    datasets : list of DatasetFit
    cost : float
        ``sum r**2 / 2`` at the optimum.
    residual_variance : float
        ``s**2 = sum r**2 / (m - n)``.
    rows : int
        Residuals ``m``.
    condition_number : float
        Of the Jacobian in ``ln p`` at the optimum (inf if singular).
    success : bool
    message : str
    nfev : int
    elapsed : float
        Wall-clock seconds of this fit (without the local fit).
    model : str
        ``"nonlocal"`` or ``"local"``.
    local : CalibrationResult or None
        The local law's fit to the same data.
    """

    parameters: dict
    nuisance: dict
    fixed: dict
    material: Material
    names: list
    correlation: np.ndarray
    datasets: list
    cost: float
    residual_variance: float
    rows: int
    condition_number: float
    success: bool
    message: str
    nfev: int
    elapsed: float
    model: str = "nonlocal"
    options: dict = field(default_factory=dict)
    local: "CalibrationResult | None" = None

    def raise_for_status(self) -> "CalibrationResult":
        """Raise :class:`~ngflow.errors.ConvergenceError` (with ``message``) unless the fit succeeded."""
        if not self.success:
            raise ConvergenceError(f"{self.model} fit failed: {self.message}")
        return self

    @property
    def undetermined(self) -> list:
        """Names of the fitted quantities the data does not determine."""
        return [n for n, p in {**self.parameters, **self.nuisance}.items() if not p.determined]

    def to_dict(self) -> dict:
        out = {
            "model": self.model,
            "success": self.success,
            "message": self.message,
            "parameters": {k: v.to_dict() for k, v in self.parameters.items()},
            "nuisance": {k: v.to_dict() for k, v in self.nuisance.items()},
            "fixed": self.fixed,
            "undetermined": self.undetermined,
            "material": self.material.to_dict(),
            "correlation": {"names": self.names,
                            "matrix": [[_jf(c) for c in row] for row in np.atleast_2d(self.correlation)]},
            "cost": _jf(self.cost),
            "residual_variance": _jf(self.residual_variance),
            "rms_residual": _jf(math.sqrt(2.0 * self.cost / self.rows) if self.rows else None),
            "rows": self.rows,
            "condition_number": _jf(self.condition_number),
            "nfev": self.nfev,
            "elapsed_seconds": self.elapsed,
            "datasets": [d.to_dict() for d in self.datasets],
            "options": self.options,
        }
        if self.local is not None:
            out["local_law"] = self.local.to_dict()
        return out

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    def summary(self) -> str:
        """A few lines for a terminal (the CLI prints it; the library never does)."""
        lines = [f"{self.model} fit: {'converged' if self.success else 'NOT converged'} ({self.message}); "
                 f"{self.nfev} evaluations, {self.elapsed:.2f} s, rms residual "
                 f"{math.sqrt(2 * self.cost / max(self.rows, 1)):.4g} over {self.rows} rows"]
        for name, p in {**self.parameters, **self.nuisance}.items():
            flag = "" if p.determined else f"   NOT DETERMINED: {p.note}"
            lines.append(f"  {name:<28s} {p.value:.6g} +- {p.stderr:.3g}{flag}")
        for name, value in self.fixed.items():
            lines.append(f"  {name:<28s} {value:.6g} (fixed)")
        for d in self.datasets:
            lines.append(f"  dataset {d.name}: {d.rows_used} rows, rms residual {d.rms:.4g}")
            conv = d.summary.get("description", {}).get("conversion") if self.model == "nonlocal" else None
            if conv:
                lines += [f"    units: {step}" for step in conv["steps"]]
        if self.local is not None:
            lines.append("local law (A -> 0) for comparison:")
            lines += ["  " + ln for ln in self.local.summary().splitlines()]
        return "\n".join(lines)

    def table_csv(self, name: str) -> str:
        """The data-vs-model table of dataset ``name`` as CSV text (``#`` header lines)."""
        d = self._dataset(name)
        return _csv(d.table, [f"# ngflow fit: dataset {d.name} ({d.kind}); data vs fitted nonlocal model vs "
                              "fitted local law", "# included: 1 if the row entered the fit"])

    def curve_csv(self, name: str) -> str:
        """The fitted model (and local law) on the solver mesh for dataset ``name``, as CSV text."""
        d = self._dataset(name)
        return _csv(d.curve, [f"# ngflow fit: dataset {d.name}: model curves on the solver mesh"])

    def _dataset(self, name):
        for d in self.datasets:
            if d.name == name:
                return d
        raise InputError(f"no dataset named {name!r}; have {', '.join(d.name for d in self.datasets)}")


# ---------------------------------------------------------------------------------------------------------
# predictions
# ---------------------------------------------------------------------------------------------------------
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
    from ..numerics.mesh import clustered_mesh

    a, b = case.interval()
    ends = tuple(None if bc.kind == "symmetry" else 0.05 for bc in case.boundary_conditions())
    return clustered_mesh(a, b, points, ends[0], ends[1])


def predict_profile(dataset: ProfileDataset, material: Material, boundary_velocity: float | None = None,
                    points: int = 400, initial_stress: float | None = None, mesh: np.ndarray | None = None,
                    model: str = "nonlocal"):
    """Solve the dataset's flow for ``material`` and return the model velocity at its rows.

    ``mesh`` (nodes of the solved interval, e.g. from :func:`fit_mesh`) replaces the solver's own mesh;
    ``initial_stress`` warm-starts a wall-speed drive (both for the nonlocal model only). ``model`` is
    ``"nonlocal"`` (:func:`ngflow.solvers.solve_steady`) or ``"local"`` (the local law alone,
    :func:`ngflow.solvers.solve_local`, on its own wall-clustered mesh of ``points`` nodes).

    Returns
    -------
    v : ndarray, shape (n,)
        Model velocity at ``dataset.x``, in the dataset's velocity unit (over the wall speed for ``"wall"``,
        over the centre-line velocity for ``"centre"``).
    result : SteadyResult
        The solve (its ``velocity`` in model units).
    scale : float
        The divisor taking model units to the dataset's unit.
    """
    check_choice("model", model, tuple(_METHODS))
    case = dataset.case(material, boundary_velocity)
    opts = {}
    if model == "nonlocal":
        if initial_stress is not None and initial_stress > case.yield_stress() * (1.0 + 1e-12) \
                and case.drive().kind == "speed":
            opts["initial_stress"] = initial_stress
        if mesh is not None:
            opts["mesh"] = mesh
    res = solve(case, method=_METHODS[model], points=points, **opts)
    if not res.success:
        return None, res, math.nan
    xm = res.x
    x = dataset.x
    if xm[0] >= 0.0 and dataset.geometry == "chute":  # a half-chute (measured stress): fold
        x = np.abs(x)
    v = _interp_profile(xm, res.velocity, x)
    if dataset.velocity_unit == "wall":
        scale = float(dataset.parameters["wall_speed"])
    elif dataset.velocity_unit == "centre":
        scale = float(_interp_profile(xm, res.velocity, np.array([0.0]))[0])
    else:
        scale = 1.0
    return v / scale, res, scale


#: The solver of each model, a key of :data:`ngflow.solvers.METHODS`.
_METHODS = {"nonlocal": "steady-1d", "local": "local-1d"}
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


# ---------------------------------------------------------------------------------------------------------
# the problem
# ---------------------------------------------------------------------------------------------------------
class _Problem:
    """Residual vector of all datasets as a function of the fitted ln-parameters."""

    def __init__(self, datasets, base: Material, names, nuisance, options: FitOptions, model: str):
        self.datasets = datasets
        self.base = base
        self.names = list(names)
        self.nuisance = list(nuisance)      # dataset indices with a fitted boundary velocity
        self.options = options
        self.model = model
        self.meshes: dict[int, np.ndarray] = {}
        self.nfev = 0
        self.bar = None
        self.floors = []
        for ds in datasets:
            if isinstance(ds, ProfileDataset):
                used = ds.velocity[ds.included]
                self.floors.append(options.velocity_floor * float(np.min(used)) if used.size else 0.0)
            else:
                self.floors.append(0.0)

    def material(self, theta) -> Material:
        values = {n: float(math.exp(t)) for n, t in zip(self.names, theta[:len(self.names)])}
        return dataclasses.replace(self.base, **values)

    def boundary_velocities(self, theta) -> dict:
        tail = theta[len(self.names):]
        return {k: float(math.exp(t)) for k, t in zip(self.nuisance, tail)}

    def evaluate(self, theta, keep: bool = False):
        """Residuals (and, with ``keep``, the predictions for the report)."""
        self.nfev += 1
        if self.bar is not None:
            self.bar.update(1)
        try:
            mat = self.material(theta)
        except InputError as exc:
            return self._failed(), ([(None, None, None, f"no material: {exc}")] * len(self.datasets)
                                    if keep else None)
        bvs = self.boundary_velocities(theta)
        parts, kept = [], []
        for k, ds in enumerate(self.datasets):
            if isinstance(ds, MuIDataset):
                pred = mat.mu_s + mat.b * ds.inertial_number
                r = np.sqrt(ds.fit_weight * ds.point_weight) * (pred - ds.mu) / ds.sigma
                parts.append(r[ds.included])
                kept.append((pred, None, None, None))
                continue
            v, res, reason = None, None, None
            try:
                if self.model == "nonlocal" and k not in self.meshes:
                    self.meshes[k] = fit_mesh(ds.case(self.base, self._any_bv(ds, bvs.get(k))),
                                              self.options.points)
                v, res, _ = predict_profile(ds, mat, bvs.get(k), self.options.points, mesh=self.meshes.get(k),
                                            model=self.model)
                reason = failure_reason(res)
            except InputError as exc:
                reason = f"no model for these parameters: {exc}"
            if reason is not None:
                log.info("dataset %s: %s model not evaluated at %s: %s", ds.name, self.model, mat, reason)
                parts.append(np.full(int(np.count_nonzero(ds.included)), _FAILED_RESIDUAL))
                kept.append((None, res, None, reason))
                continue
            r = self._profile_residual(ds, v, self.floors[k])
            parts.append(r[ds.included])
            kept.append((v, res, bvs.get(k), None))
        out = np.concatenate(parts) if parts else np.zeros(0)
        if not np.all(np.isfinite(out)):
            out = np.where(np.isfinite(out), out, _FAILED_RESIDUAL)
        return (out, kept) if keep else (out, None)

    @staticmethod
    def _any_bv(ds, bv):
        return ds.nominal_boundary_velocity() if ds.fits_boundary_velocity and bv is None else bv

    def _profile_residual(self, ds, v, floor):
        w = np.sqrt(ds.fit_weight * ds.point_weight)
        if self.options.residual == "log":
            return w * (np.log(np.maximum(v, 0.0) + floor) - np.log(ds.velocity + floor)) / ds.sigma
        given = not np.all(ds.sigma == 1.0)
        scale = ds.sigma * np.abs(ds.velocity) if given else float(np.max(np.abs(ds.velocity)))
        return w * (v - ds.velocity) / scale

    def _failed(self):
        n = sum(int(np.count_nonzero(ds.included)) for ds in self.datasets)
        return np.full(n, _FAILED_RESIDUAL)


def _starting_points(theta0, lo, hi, n):
    """The given start, then ``n - 1`` points of a Halton sequence filling the box of ln-bounds."""
    points = [theta0]
    if n > 1:
        from scipy.stats import qmc

        u = qmc.Halton(d=theta0.size, scramble=False).random(n)[1:]
        inner = lo + (hi - lo) * (0.02 + 0.96 * u)
        points += list(inner)
    return points


def _jacobian(problem: _Problem, theta, lo, hi, step=1e-4):
    """Central differences in ln p (one-sided at a bound)."""
    r0, _ = problem.evaluate(theta)
    jac = np.empty((r0.size, theta.size))
    for j in range(theta.size):
        h = step
        tp, tm = theta.copy(), theta.copy()
        up, down = min(theta[j] + h, hi[j]), max(theta[j] - h, lo[j])
        tp[j], tm[j] = up, down
        rp, _ = problem.evaluate(tp)
        rm, _ = problem.evaluate(tm)
        jac[:, j] = (rp - rm) / (up - down)
    return r0, jac


def _covariance(jac, s2, names, values, lo, hi, theta, rtol):
    """Standard errors of ``p``, correlations of ``ln p`` and a determined flag per parameter."""
    n = jac.shape[1]
    if n == 0:
        return np.zeros(0), np.zeros((0, 0)), [], math.nan
    u, sv, vt = np.linalg.svd(jac, full_matrices=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    tiny = sv <= max(jac.shape) * np.finfo(float).eps * 1e4 * (sv[0] if sv[0] > 0 else 1.0)
    notes = [""] * n
    if np.any(tiny):
        null = np.abs(vt[tiny]).max(axis=0)
        for j in range(n):
            if null[j] > 0.1:
                notes[j] = "J^T J is singular in this direction: the data does not constrain it"
    inv_sv2 = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, sv) ** 2)
    cov = (vt.T * inv_sv2) @ vt * s2
    var = np.diag(cov).copy()
    err_log = np.sqrt(np.maximum(var, 0.0))
    for j in range(n):
        if notes[j]:
            err_log[j] = math.inf
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(err_log, err_log)
    corr[~np.isfinite(corr)] = np.nan
    np.fill_diagonal(corr, [1.0 if math.isfinite(e) else np.nan for e in err_log])
    stderr = np.asarray(values) * err_log
    for j in range(n):
        if notes[j]:
            continue
        span = hi[j] - lo[j]
        if min(theta[j] - lo[j], hi[j] - theta[j]) <= 1e-6 * max(1.0, span):
            notes[j] = "ended on a bound: the standard error is not meaningful"
        elif err_log[j] > rtol:
            notes[j] = (f"relative standard error {err_log[j]:.2g} exceeds {rtol:g}: the data hardly "
                        "constrains it")
    return stderr, corr, notes, cond


# ---------------------------------------------------------------------------------------------------------
# the fit
# ---------------------------------------------------------------------------------------------------------
def fit(datasets: "Sequence[ProfileDataset | MuIDataset] | ProfileDataset | MuIDataset",
        parameters: Sequence[str] = ("A", "alpha"), material: "Material | str | None" = None, *,
        initial: dict | None = None, bounds: dict | None = None, options: FitOptions | None = None,
        **option_kwargs) -> CalibrationResult:
    """Fit material parameters of the nonlocal model to one or many datasets jointly.

    Minimises ``sum_k sum_i r_ki**2`` (residuals in the module docstring: log velocity for profiles, friction
    for mu-I pairs) over the chosen subset of ``(mu_s, b, A, alpha)`` and every fitted boundary velocity.

    Parameters
    ----------
    datasets : ProfileDataset or MuIDataset, or a sequence of them
        The data (see :mod:`ngflow.datasets`); each dataset's ``fit_weight`` weighs it in the joint fit.
    parameters : sequence of str
        The material parameters to fit, a subset of ``("mu_s", "b", "A", "alpha")`` (may be empty when only
        boundary velocities are fitted).
    material : Material or str, optional
        Starting values and fixed parameters (default: ``"kk2012-disks"``).
    initial : dict, optional
        Starting values overriding the material's, by parameter name.
    bounds : dict, optional
        ``name -> (low, high)`` for material parameters (defaults :data:`DEFAULT_BOUNDS`), and
        ``"boundary_velocity" -> (low, high)`` as multiples of each wall's own speed.
    options : FitOptions, optional
        Numerical options; keyword arguments (``points=...``, ``progress=False``) are accepted instead.

    Returns
    -------
    CalibrationResult
        Best values, standard errors, correlations, per-dataset residuals and tables, and ``local`` (the local
        law fitted to the same data) unless ``local_fit`` is False.

    References
    ----------
    Kamrin & Koval, PRL 108, 178301 (2012).
    """
    if options is None:
        options = FitOptions(**option_kwargs)
    elif option_kwargs:
        options = dataclasses.replace(options, **option_kwargs)
    if isinstance(datasets, (ProfileDataset, MuIDataset)):
        datasets = [datasets]
    datasets = list(datasets)
    if not datasets:
        raise InputError("datasets must hold at least one dataset")
    names = [d.name for d in datasets]
    if len(set(names)) != len(names):
        raise InputError(f"dataset names must be unique, got {names}")
    for d in datasets:
        if not isinstance(d, (ProfileDataset, MuIDataset)):
            raise InputError(f"datasets must be ProfileDataset or MuIDataset, got {type(d).__name__}")
        if not np.any(d.included):
            raise InputError(f"dataset {d.name}: no rows left after the exclusions")
    parameters = list(parameters)
    for p in parameters:
        check_choice("parameters entry", p, PARAMETERS)
    if len(set(parameters)) != len(parameters):
        raise InputError(f"parameters must not repeat, got {parameters}")
    base = get_material("kk2012-disks" if material is None else material)
    initial = dict(initial or {})
    for k in initial:
        check_choice("initial key", k, PARAMETERS)
    if initial:
        base = dataclasses.replace(base, **{k: check_real(f"initial.{k}", v, low=0.0) for k, v in initial.items()})
    bounds = _check_bounds(bounds or {})
    for d in datasets:
        conv = getattr(d, "conversion", None)
        if conv is not None and conv.dimension != base.dimension:
            raise InputError(f"dataset {d.name} was converted from dimensional data as {conv.dimension}D but the "
                             f"material is {base.dimension}D; read it with dimension={base.dimension}")
    if all(isinstance(d, MuIDataset) for d in datasets) and set(parameters) & {"A", "alpha"}:
        raise InputError("mu-I data (homogeneous shear) cannot determine A or alpha: add velocity profiles "
                         "or fit only mu_s and b")
    main = _run(datasets, base, parameters, bounds, options, "nonlocal")
    if options.local_fit and any(isinstance(d, ProfileDataset) for d in datasets):
        local_params = (list(options.local_parameters) if options.local_parameters is not None
                        else [p for p in parameters if p in ("mu_s", "b")])
        main.local = _run(datasets, base, local_params, bounds, options, "local")
        merge_local(main)
    return main


def _check_bounds(bounds: dict) -> dict:
    out = dict(DEFAULT_BOUNDS)
    out["boundary_velocity"] = BOUNDARY_VELOCITY_BOUNDS
    for k, v in bounds.items():
        check_choice("bounds key", k, PARAMETERS + ("boundary_velocity",))
        if not (isinstance(v, (list, tuple)) and len(v) == 2):
            raise InputError(f"bounds.{k} must be [low, high], got {v!r}")
        lo = check_real(f"bounds.{k}[0]", v[0], low=0.0)
        hi = check_real(f"bounds.{k}[1]", v[1], low=0.0)
        if not hi > lo:
            raise InputError(f"bounds.{k} needs high > low, got {v!r}")
        out[k] = (lo, hi)
    return out


def _run(datasets, base, parameters, bounds, options, model) -> CalibrationResult:
    from scipy.optimize import least_squares
    from tqdm.auto import tqdm

    nuisance = [k for k, d in enumerate(datasets) if isinstance(d, ProfileDataset) and d.fits_boundary_velocity]
    problem = _Problem(datasets, base, parameters, nuisance, options, model)
    lo, hi, theta0, initial = [], [], [], []
    for p in parameters:
        b0, b1 = bounds[p]
        v0 = float(getattr(base, p))
        if not b0 <= v0 <= b1:
            raise InputError(f"the starting value of {p} ({v0:g}) lies outside its bounds [{b0:g}, {b1:g}]")
        lo.append(math.log(b0)), hi.append(math.log(b1)), theta0.append(math.log(v0)), initial.append(v0)
    for k in nuisance:
        nominal = datasets[k].nominal_boundary_velocity()
        b0, b1 = (f * nominal for f in bounds["boundary_velocity"])
        lo.append(math.log(b0)), hi.append(math.log(b1))
        v0 = min(max(nominal, b0), b1)
        theta0.append(math.log(v0)), initial.append(v0)
    lo, hi, theta0 = np.array(lo), np.array(hi), np.array(theta0)
    # a start on a bound (e.g. a boundary velocity at the wall's own speed) can stall the trust region there
    theta0 = np.clip(theta0, lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)) if theta0.size else theta0
    start = time.perf_counter()
    failed = _unevaluated(datasets, problem.evaluate(theta0, keep=True)[1])
    if failed and model == "nonlocal":
        raise InputError(f"the {model} model cannot be evaluated at the starting parameters "
                         f"({_describe(problem.material(theta0), parameters)}): {failed}")
    show = options.progress and _is_tty()
    problem.bar = tqdm(total=None, desc=f"{model} fit", unit="eval", disable=not show, leave=False,
                       file=sys.stderr)
    try:
        if failed:   # the local-law comparison: reported as failed, not fitted
            theta, success, message = theta0, False, f"not fitted: at the starting parameters {failed}"
            r0 = problem.evaluate(theta0)[0]
            jac = np.zeros((r0.size, theta0.size))
        elif theta0.size:
            best, costs = None, []
            for t0 in _starting_points(theta0, lo, hi, options.starts):
                opt = least_squares(lambda t: problem.evaluate(t)[0], t0, bounds=(lo, hi), method="trf",
                                    x_scale=1.0, diff_step=1e-6, ftol=options.ftol, xtol=options.xtol,
                                    gtol=1e-12, max_nfev=options.max_nfev)
                costs.append(float(opt.cost))
                if best is None or opt.cost < best.cost:
                    best = opt
            theta, success, message = best.x, bool(best.status > 0), str(best.message)
            if options.starts > 1:
                spread = sum(1 for c in costs if c > best.cost * (1 + 1e-6) + 1e-12)
                message += f" (best of {options.starts} starts; {spread} ended at a higher cost)"
            r0, jac = _jacobian(problem, theta, lo, hi)
        else:
            theta, success, message = theta0, True, "no free parameters: the model evaluated as given"
            r0, jac = problem.evaluate(theta0)[0], np.zeros((0, 0))
        _, kept = problem.evaluate(theta, keep=True)
        late = _unevaluated(datasets, kept)
        if late and not failed:
            success = False
            message = f"the {model} model cannot be evaluated at the result: {late} (optimiser: {message})"
    finally:
        problem.bar.close()
        problem.bar = None
    elapsed = time.perf_counter() - start
    m, n = r0.size, theta.size
    cost = 0.5 * float(r0 @ r0)
    s2 = 1.0 if options.absolute_sigma else (2.0 * cost / (m - n) if m > n else math.inf)
    values = [math.exp(t) for t in theta]
    all_names = list(parameters) + [f"{datasets[k].name}:boundary_velocity" for k in nuisance]
    if n:
        stderr, corr, notes, cond = _covariance(jac.reshape(m, n), s2, all_names, values, lo, hi, theta,
                                                options.undetermined_rtol)
        if m <= n:
            notes = ["fewer residuals than fitted quantities"] * n
    else:
        stderr, corr, notes, cond = np.zeros(0), np.zeros((0, 0)), [], math.nan
    ests = {}
    for j, name in enumerate(all_names):
        ests[name] = ParameterEstimate(name=name, value=values[j], stderr=float(stderr[j]), initial=initial[j],
                                       bounds=(math.exp(lo[j]), math.exp(hi[j])), determined=not notes[j],
                                       note=notes[j])
        if notes[j]:
            log.info("%s fit: %s not determined: %s", model, name, notes[j])
    mat = problem.material(theta)
    # the local law has no A or alpha
    fixed = {p: float(getattr(mat, p)) for p in (PARAMETERS if model == "nonlocal" else ("mu_s", "b"))
             if p not in parameters}
    fits = _dataset_fits(datasets, problem, kept, mat, r0)
    name = f"{base.name}-fitted" if base.name else "fitted"
    return CalibrationResult(
        parameters={k: v for k, v in ests.items() if k in parameters},
        nuisance={k: v for k, v in ests.items() if k not in parameters},
        fixed=fixed, material=dataclasses.replace(mat, name=name if model == "nonlocal" else f"{name}-local"),
        names=all_names, correlation=corr, datasets=fits, cost=cost,
        residual_variance=s2 if not options.absolute_sigma else 2.0 * cost / max(m - n, 1), rows=m,
        condition_number=cond, success=success, message=message, nfev=problem.nfev, elapsed=elapsed,
        model=model, options=dataclasses.asdict(options))


def _unevaluated(datasets, kept) -> str:
    """``"dataset <name>: <reason>; ..."`` for every dataset the model could not be evaluated on ("" if none)."""
    return "; ".join(f"dataset {ds.name}{f' ({ds.source})' if ds.source else ''}: {item[3]}"
                     for ds, item in zip(datasets, kept) if item[3])


def _describe(material, names) -> str:
    return ", ".join(f"{n} = {getattr(material, n):.6g}" for n in PARAMETERS if n in names) or "as given"


def _dataset_fits(datasets, problem, kept, mat, r0):
    out, pos = [], 0
    for k, (ds, (pred, res, bv, _)) in enumerate(zip(datasets, kept)):
        used = int(np.count_nonzero(ds.included))
        r = r0[pos:pos + used]
        pos += used
        rms = float(np.sqrt(np.mean(r ** 2))) if used else math.nan
        full = np.full(ds.included.size, np.nan)
        if pred is not None:
            full_r = np.full(ds.included.size, np.nan)
            full_r[ds.included] = r
        else:
            full_r = full
        if isinstance(ds, MuIDataset):
            table = {"inertial_number": ds.inertial_number, "mu_data": ds.mu, "mu_model": pred,
                     "included": ds.included.astype(int), "residual": full_r}
            grid = np.linspace(0.0, float(np.max(ds.inertial_number)) * 1.1, 100)
            curve = {"inertial_number": grid, "mu_model": mat.mu_s + mat.b * grid}
            out.append(DatasetFit(ds.name, ds.kind, used, rms, float(r @ r), ds.fit_weight, None, table, curve,
                                  {}))
            continue
        table = {"x": ds.x, "velocity_data": ds.velocity,
                 "velocity_model": pred if pred is not None else full, "sigma_log": ds.sigma,
                 "included": ds.included.astype(int), "residual": full_r}
        curve, summary = {}, {}
        if res is not None:
            scale = 1.0
            if ds.velocity_unit == "wall":
                scale = float(ds.parameters["wall_speed"])
            elif ds.velocity_unit == "centre":
                scale = float(_interp_profile(res.x, res.velocity, np.array([0.0]))[0])
            curve = {"x": res.x, "velocity_model": res.velocity / scale, "mu": res.mu, "pressure": res.pressure,
                     "inertial_number": res.inertial_number}
            summary = {"wall_shear_stress": res.scalars.get("wall_shear_stress"),
                       "mu_wall": res.scalars.get("mu_wall")}
        bv_out = bv if bv is not None else (ds.model_wall_speed() / (ds.parameters["wall_speed"]
                                                                      if ds.velocity_unit == "wall" else 1.0)
                                            if ds.driven else None)
        summary.update(geometry=ds.geometry, velocity_unit=ds.velocity_unit,
                       excluded_rows=int(ds.included.size - used), description=ds.to_dict())
        out.append(DatasetFit(ds.name, ds.kind, used, rms, float(r @ r), ds.fit_weight, bv_out, table, curve,
                              summary))
    return out


def merge_local(result: CalibrationResult) -> None:
    """Add the local fit's predictions as ``*_local`` columns of each table (done by :func:`fit`)."""
    if result.local is None:
        return
    for d, dl in zip(result.datasets, result.local.datasets):
        key = "mu_model" if d.kind == "mu_I" else "velocity_model"
        d.table[key.replace("model", "local")] = dl.table[key]
        d.table["residual_local"] = dl.table["residual"]
        if dl.curve and key in dl.curve:
            xk = "inertial_number" if d.kind == "mu_I" else "x"
            if d.curve and np.array_equal(np.asarray(d.curve[xk]), np.asarray(dl.curve[xk])):
                d.curve[key.replace("model", "local")] = dl.curve[key]
            else:
                d.curve["x_local" if xk == "x" else "inertial_number_local"] = dl.curve[xk]
                d.curve[key.replace("model", "local")] = dl.curve[key]


_CONFIG_KEYS = ("material", "parameters", "initial", "bounds", "options", "dataset")
_MATERIAL_KEYS = ("preset", "mu_s", "b", "A", "alpha", "dimension", "xi_form", "density", "mass", "name")


def load_fit_config(path) -> dict:
    """Read a fit configuration (TOML) into the keyword arguments of :func:`fit`.

    Keys: ``material`` (a preset name, or a table with ``preset`` and any of mu_s, b, A, alpha, dimension,
    xi_form), ``parameters`` (list), ``[initial]``, ``[bounds]`` (``name = [low, high]``), ``[options]``
    (fields of :class:`FitOptions`; booleans are TOML booleans, counts integers) and one ``[[dataset]]`` table
    per dataset: ``path`` to a sidecar and/or the sidecar's own keys inline (see :mod:`ngflow.io.spec`).
    Relative paths are taken from the config's folder.

    Raises
    ------
    InputError
        For every unknown key or bad value, naming the file, the dataset (by its position) and the field.

    Returns
    -------
    dict
        ``datasets``, ``parameters``, ``material``, ``initial``, ``bounds``, ``options``.
    """
    import os

    from ..io.datasets import _check_keys, _table, dataset_from_spec, load_toml

    path = os.fspath(path)
    cfg = load_toml(path, "fit configuration")
    try:
        _check_keys(cfg, _CONFIG_KEYS, "fit configuration")
        material = _config_material(cfg.get("material", "kk2012-disks"))
        params = cfg.get("parameters", ["A", "alpha"])
        if not isinstance(params, list) or not all(isinstance(p, str) for p in params):
            raise InputError(f"parameters must be a list of names among {', '.join(PARAMETERS)}, got {params!r}")
        for p in params:
            check_choice("parameters entry", p, PARAMETERS)
        opt_spec = _table(cfg, "options")
        _check_keys(opt_spec, [f.name for f in dataclasses.fields(FitOptions)], "options")
        options = FitOptions(**{k: v for k, v in opt_spec.items()})
        initial = _table(cfg, "initial")
        _check_keys(initial, PARAMETERS, "initial")
        bounds = _table(cfg, "bounds")
        _check_keys(bounds, PARAMETERS + ("boundary_velocity",), "bounds")
        _check_bounds(bounds)
        entries = cfg.get("dataset")
        if not isinstance(entries, list) or not entries:
            raise InputError("the fit configuration needs at least one [[dataset]] table, got "
                             f"{'none' if entries is None else repr(entries)}")
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    base = os.path.dirname(os.path.abspath(path))
    datasets = []
    for k, entry in enumerate(entries, start=1):
        where = f"{path}: dataset {k}"
        if not isinstance(entry, dict):
            hint = f' (for a sidecar: [[dataset]] path = "{entry}")' if isinstance(entry, str) else ""
            raise InputError(f"{where} must be a table ([[dataset]] with its keys), got {entry!r}{hint}")
        if "path" in entry and isinstance(entry["path"], str):
            where += f" (path = {entry['path']!r} and the keys given here)"
        try:
            datasets.append(dataset_from_spec(dict(entry), base_dir=base, dimension=material.dimension))
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
    return {"datasets": datasets, "parameters": params, "material": material, "initial": initial,
            "bounds": bounds, "options": options}


def _config_material(spec) -> Material:
    """``material`` of a fit configuration: a preset name or a table (``preset`` and material fields)."""
    from ..io.datasets import _check_keys

    if isinstance(spec, str):
        return get_material(spec)
    if not isinstance(spec, dict):
        raise InputError(f"material must be a preset name or a table, got {spec!r}")
    _check_keys(spec, _MATERIAL_KEYS, "material")
    fields = {k: v for k, v in spec.items() if k != "preset"}
    if "preset" in spec:
        return dataclasses.replace(get_material(spec["preset"]), **fields)
    missing = [k for k in PARAMETERS if k not in fields]
    if missing:
        raise InputError(f"material: give a preset or all of mu_s, b, A, alpha (missing {missing})")
    return Material(**fields)


def _is_tty() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _csv(columns: dict, header: list) -> str:
    names = list(columns)
    arrays = [np.asarray(columns[k], dtype=float) for k in names]
    n = max((a.size for a in arrays), default=0)
    lines = header + [",".join(names)]
    for i in range(n):
        lines.append(",".join("" if i >= a.size or not np.isfinite(a[i]) else f"{a[i]:.10g}" for a in arrays))
    return "\n".join(lines) + "\n"


def _jf(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None
