"""The optimiser's problem: the residual vector of all datasets as a function of the fitted ln-parameters,
and the statistics at the optimum (Jacobian, covariance, determined or not)."""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...io.datasets import MuIDataset, ProfileDataset
from ...rheology import Material
from .model import (centre_velocity, failure_reason, fit_mesh, mu_i_residual, predict_profile, profile_residual,
                    residual_form)

__all__ = ["Problem", "Evaluations", "FAILED_RESIDUAL", "starting_points", "jacobian", "covariance"]

log = logging.getLogger(__name__)

#: Residual of a row whose solve failed (a factor e**30 off): steep, finite, and logged.
FAILED_RESIDUAL = 30.0


@dataclass(frozen=True)
class Problem:
    """The residual vector of all datasets as a function of the fitted ln-parameters ``theta``.

    Plain data (datasets, the starting material, names, options), so that it pickles and can be evaluated in
    another process; what changes during a fit (the fixed meshes, the count of evaluations, a progress bar) is
    kept by the caller (:class:`Evaluations`).

    Attributes
    ----------
    datasets : tuple of ProfileDataset or MuIDataset
    base : Material
        Starting values and the parameters held fixed.
    names : tuple of str
        The fitted material parameters, the first entries of ``theta``.
    nuisance : tuple of (int, str)
        ``(dataset index, "drive" or "fixed")`` of every fitted boundary velocity (of the driving wall, or the
        slip at the fixed wall), the last entries of ``theta``; one given with an uncertainty adds the prior
        residual ``(u - u_given) / error`` at the end of the vector.
    options : FitOptions
    model : {"nonlocal", "local"}
    """

    datasets: tuple
    base: Material
    names: tuple
    nuisance: tuple
    options: object
    model: str = "nonlocal"

    @property
    def floors(self) -> tuple:
        """Per dataset: the floor of the log residuals (``velocity_floor`` times the smallest used speed)."""
        out = []
        for ds in self.datasets:
            if isinstance(ds, ProfileDataset) and self.residual(ds) == "deficit":
                out.append(self.options.velocity_floor)   # deficits are relative already
                continue
            used = ds.velocity[ds.included] if isinstance(ds, ProfileDataset) else np.zeros(0)
            out.append(self.options.velocity_floor * float(np.min(used)) if used.size else 0.0)
        return tuple(out)

    def residual(self, ds) -> str:
        """The residual form of profile ``ds`` (its own, else the options')."""
        return residual_form(ds, self.options.residual)

    @property
    def priors(self) -> tuple:
        """``(position in theta, given value, uncertainty)`` of every fitted boundary velocity given with an
        uncertainty (the measured wall-adjacent bin, say)."""
        out = []
        for j, (k, which) in enumerate(self.nuisance):
            ds = self.datasets[k]
            attr = "boundary_velocity" if which == "drive" else "fixed_wall_velocity"
            err = getattr(ds, f"{attr}_error")
            if err is not None:
                out.append((len(self.names) + j, float(getattr(ds, attr)), err))
        return tuple(out)

    @property
    def rows(self) -> int:
        """Length of the residual vector: the included rows of every dataset, then the priors."""
        return sum(int(np.count_nonzero(ds.included)) for ds in self.datasets) + len(self.priors)

    def material(self, theta) -> Material:
        """The material at ``theta`` (fitted parameters are ``exp`` of their entries)."""
        values = {n: float(math.exp(t)) for n, t in zip(self.names, theta[:len(self.names)])}
        return dataclasses.replace(self.base, **values)

    def boundary_velocities(self, theta) -> dict:
        """``(dataset index, "drive" or "fixed")`` -> fitted boundary velocity at ``theta``."""
        tail = theta[len(self.names):]
        return {key: float(math.exp(t)) for key, t in zip(self.nuisance, tail)}

    def mesh(self, k: int) -> np.ndarray | None:
        """The fixed mesh of profile dataset ``k`` for the nonlocal model (None for the local law, which
        uses its own, also fixed); raises :class:`InputError` when the case cannot be built at ``base``."""
        ds = self.datasets[k]
        if self.model != "nonlocal" or not isinstance(ds, ProfileDataset):
            return None
        bv = ds.nominal_boundary_velocity() if ds.fits_boundary_velocity else None
        return fit_mesh(ds.case(self.base, bv, 0.0), self.options.points)

    def evaluate(self, theta, meshes: dict | None = None, keep: bool = False):
        """Residuals at ``theta``, and with ``keep`` per dataset ``(prediction, solve, boundary velocity,
        failure reason or None, extras)`` (extras: ``fixed_wall_velocity``, ``centre_velocity``).

        ``meshes`` (dataset index -> mesh) holds the fixed meshes across calls; a missing one is made by
        :meth:`mesh` and stored in it.
        """
        meshes = {} if meshes is None else meshes
        try:
            mat = self.material(theta)
        except InputError as exc:
            failed = [(None, None, None, f"no material: {exc}", {})] * len(self.datasets)
            return np.full(self.rows, FAILED_RESIDUAL), (failed if keep else None)
        bvs = self.boundary_velocities(theta)
        floors = self.floors
        parts, kept = [], []
        for k, ds in enumerate(self.datasets):
            if isinstance(ds, MuIDataset):
                pred, r = mu_i_residual(ds, mat)
                parts.append(r)
                kept.append((pred, None, None, None, {}))
                continue
            v, res, reason, extra = None, None, None, {}
            bv, fv = bvs.get((k, "drive")), bvs.get((k, "fixed"))
            try:
                if k not in meshes:
                    meshes[k] = self.mesh(k)
                v, res, scale = predict_profile(ds, mat, bv, self.options.points, mesh=meshes[k],
                                                model=self.model, fixed_velocity=fv)
                reason = failure_reason(res)
            except InputError as exc:
                reason = f"no model for these parameters: {exc}"
            if reason is not None:
                log.info("dataset %s: %s model not evaluated at %s: %s", ds.name, self.model, mat, reason)
                parts.append(np.full(int(np.count_nonzero(ds.included)), FAILED_RESIDUAL))
                kept.append((None, res, None, reason, {}))
                continue
            centre = centre_velocity(ds, res, scale, fv) if ds.case_class.mirrored else None
            r = profile_residual(ds, v, floors[k], self.residual(ds), centre=centre)
            parts.append(r)
            extra = {"fixed_wall_velocity": fv if fv is not None else ds.fixed_wall_velocity,
                     "centre_velocity": centre}
            kept.append((v, res, bv, None, extra))
        for j, given, err in self.priors:
            parts.append(np.array([(math.exp(theta[j]) - given) / err]))
        out = np.concatenate(parts) if parts else np.zeros(0)
        if not np.all(np.isfinite(out)):
            out = np.where(np.isfinite(out), out, FAILED_RESIDUAL)
        return (out, kept) if keep else (out, None)


class Evaluations:
    """A :class:`Problem` being fitted: its fixed meshes, the number of evaluations and a progress bar.

    Calling it evaluates the problem (``(residuals, kept)``, as :meth:`Problem.evaluate`).
    """

    def __init__(self, problem: Problem, bar=None):
        self.problem = problem
        self.meshes: dict = {}
        self.count = 0
        self.bar = bar

    def __call__(self, theta, keep: bool = False):
        self.count += 1
        if self.bar is not None:
            self.bar.update(1)
        return self.problem.evaluate(theta, self.meshes, keep=keep)


def starting_points(theta0, lo, hi, n):
    """The given start, then ``n - 1`` points of a Halton sequence filling the box of ln-bounds."""
    points = [theta0]
    if n > 1:
        from scipy.stats import qmc

        u = qmc.Halton(d=theta0.size, scramble=False).random(n)[1:]
        inner = lo + (hi - lo) * (0.02 + 0.96 * u)
        points += list(inner)
    return points


def jacobian(evaluate, theta, lo, hi, step=1e-4):
    """Residuals at ``theta`` and their Jacobian by central differences in ln p (one-sided at a bound);
    ``evaluate(theta)`` returns ``(residuals, _)`` (an :class:`Evaluations`)."""
    r0, _ = evaluate(theta)
    jac = np.empty((r0.size, theta.size))
    for j in range(theta.size):
        h = step
        tp, tm = theta.copy(), theta.copy()
        up, down = min(theta[j] + h, hi[j]), max(theta[j] - h, lo[j])
        tp[j], tm[j] = up, down
        rp, _ = evaluate(tp)
        rm, _ = evaluate(tm)
        jac[:, j] = (rp - rm) / (up - down)
    return r0, jac


def covariance(jac, s2, names, values, lo, hi, theta, rtol):
    """Standard errors of ``p``, correlations of ``ln p``, a note per parameter (empty: determined) and the
    condition number, from the Jacobian ``jac`` in ln p and the residual variance ``s2``."""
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


