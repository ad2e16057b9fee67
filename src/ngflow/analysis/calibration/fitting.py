"""The fit: checks of the inputs, the optimisation (one or many starts), the local-law comparison and the
assembly of the result."""

from __future__ import annotations

import dataclasses
import logging
import math
import sys
import time
import warnings
from typing import Sequence

import numpy as np

from ... import defaults
from ...errors import InputError, check_choice, check_real
from ...io.datasets import MuIDataset, ProfileDataset
from ...rheology import Material, get_material
from .model import _interp_profile
from .options import PARAMETERS, FitOptions, check_bounds
from .problem import Evaluations, Problem, covariance, jacobian, starting_points
from .result import CalibrationResult, DatasetFit, ParameterEstimate

__all__ = ["fit", "merge_local"]

log = logging.getLogger(__name__)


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
        The material parameters to fit, a subset of ``("mu_s", "b", "A", "alpha", "A_below")`` (``A_below``
        for ``xi_form = "split"`` only; may be empty when only boundary velocities are fitted).
    material : Material or str, optional
        Starting values and fixed parameters (default: ``"kk2012-disks"``); its ``xi_form`` and ``model``
        choose the model form. Its grain scale must be the model's unit (``d``, ``mass`` or ``density`` 1).
    initial : dict, optional
        Starting values overriding the material's, by parameter name.
    bounds : dict, optional
        ``name -> (low, high)`` for material parameters (defaults :data:`DEFAULT_BOUNDS`),
        ``"boundary_velocity" -> (low, high)`` as multiples of each wall's own speed and
        ``"fixed_wall_velocity"`` as multiples of the largest measured speed.
    options : FitOptions, optional
        Numerical options; keyword arguments (``points=...``, ``progress=False``) are accepted instead.

    Returns
    -------
    CalibrationResult
        Best values, standard errors, correlations, per-dataset residuals and tables, and ``local`` (the local
        law fitted to the same data) unless ``local_fit`` is False.

    Raises
    ------
    InputError
        For a bad dataset, parameter, bound or material (naming it), a grain scale other than the model's
        unit, or a model that cannot be evaluated at the starting parameters. Warns (``UserWarning``) when
        mu-I rows without uncertainties are fitted with profiles.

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
    base = get_material(defaults.MATERIAL if material is None else material)
    initial = dict(initial or {})
    for k in initial:
        check_choice("initial key", k, PARAMETERS)
    if initial:
        base = dataclasses.replace(base, **{k: check_real(f"initial.{k}", v, low=0.0) for k, v in initial.items()})
    bounds = check_bounds(bounds or {})
    _check_grain_scale(base)
    if any(isinstance(d, ProfileDataset) for d in datasets):
        for d in datasets:
            if isinstance(d, MuIDataset) and np.all(d.sigma == 1.0):
                warnings.warn(f"dataset {d.name}: mu-I rows without columns.mu_error get sigma = 1, so their "
                              "residuals (mu differences ~0.01) carry almost no weight beside the profiles' "
                              "log-velocity residuals; give mu_error (and velocity uncertainties) or a fit_weight",
                              UserWarning, stacklevel=2)
    for d in datasets:
        conv = getattr(d, "conversion", None)
        if conv is not None and conv.dimension != base.dimension:
            raise InputError(f"dataset {d.name} was converted from dimensional data as {conv.dimension}D but the "
                             f"material is {base.dimension}D; read it with dimension={base.dimension}")
    if "A_below" in parameters and base.xi_form != "split":
        raise InputError(f'parameters: A_below belongs to xi_form = "split"; the material has xi_form = '
                         f'{base.xi_form!r}')
    if all(isinstance(d, MuIDataset) for d in datasets) and set(parameters) & {"A", "alpha", "A_below"}:
        raise InputError("mu-I data (homogeneous shear) cannot determine A or alpha: add velocity profiles "
                         "or fit only mu_s and b")
    main = _run(datasets, base, parameters, bounds, options, "nonlocal")
    if options.local_fit and any(isinstance(d, ProfileDataset) for d in datasets):
        local_params = (list(options.local_parameters) if options.local_parameters is not None
                        else [p for p in parameters if p in ("mu_s", "b")])
        main.local = _run(datasets, base, local_params, bounds, options, "local")
        merge_local(main)
    return main


def _check_grain_scale(material) -> None:
    """Model units are per mean grain: ``d``, the mean grain mass (2D) or the solid density (3D) are 1.

    The flow cases solve with :meth:`Material.dimensionless` (lengths in the mean diameter, velocities in
    ``d sqrt(P/m)`` or ``sqrt(P/rho_s)``), so any other value would be dropped without effect on the model;
    the grain scale of the data belongs to the dataset's ``[units]`` (``grain_diameter``, ``grain_mass`` or
    ``density``: for polydisperse grains their means).
    """
    scale = {"d": material.d, ("mass" if material.dimension == 2 else "density"):
             material.mass if material.dimension == 2 else material.density}
    for key, value in scale.items():
        if value != 1.0:
            raise InputError(f"material.{key} = {value:g}: a fit works in model units per mean grain (d = 1 and "
                             f"{'m' if key == 'mass' else 'rho_s' if key == 'density' else 'd'} = 1), where this "
                             f"value would be ignored; leave {key} at 1 and give the grains' mean "
                             "diameter and mean mass (2D: units.grain_mass) or solid density (3D: units.density) "
                             "in the dataset's [units] table")


def _run(datasets, base, parameters, bounds, options, model) -> CalibrationResult:
    from scipy.optimize import least_squares
    from tqdm.auto import tqdm

    nuisance = [(k, "drive") for k, d in enumerate(datasets)
                if isinstance(d, ProfileDataset) and d.fits_boundary_velocity]
    nuisance += [(k, "fixed") for k, d in enumerate(datasets)
                 if isinstance(d, ProfileDataset) and d.fits_fixed_wall_velocity]
    problem = Problem(tuple(datasets), base, tuple(parameters), tuple(nuisance), options, model)
    lo, hi, theta0, initial = [], [], [], []
    for p in parameters:
        b0, b1 = bounds[p]
        v0 = float(getattr(base, p))
        if not b0 <= v0 <= b1:
            raise InputError(f"the starting value of {p} ({v0:g}) lies outside its bounds [{b0:g}, {b1:g}]")
        lo.append(math.log(b0)), hi.append(math.log(b1)), theta0.append(math.log(v0)), initial.append(v0)
    for k, which in nuisance:
        ds = datasets[k]
        if which == "drive":
            nominal = ds.nominal_boundary_velocity()
            b0, b1 = (f * nominal for f in bounds["boundary_velocity"])
            given = ds.boundary_velocity
        else:
            nominal = float(np.max(ds.velocity[ds.included]))
            b0, b1 = (f * nominal for f in bounds["fixed_wall_velocity"])
            given = ds.fixed_wall_velocity
            if isinstance(given, str):   # "fit": start from the wall-adjacent bin
                given = float(ds.velocity[int(np.argmin(ds.wall_distance()[1]))])
        if not isinstance(given, str) and getattr(
                ds, "boundary_velocity_error" if which == "drive" else "fixed_wall_velocity_error") is not None:
            b0, b1 = min(b0, 0.5 * given), max(b1, 2.0 * given)   # a prior's value always lies inside
        lo.append(math.log(b0)), hi.append(math.log(b1))
        v0 = min(max(given if not isinstance(given, str) else nominal, b0), b1)
        theta0.append(math.log(v0)), initial.append(v0)
    lo, hi, theta0 = np.array(lo), np.array(hi), np.array(theta0)
    # a start on a bound (e.g. a boundary velocity at the wall's own speed) can stall the trust region there
    theta0 = np.clip(theta0, lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo)) if theta0.size else theta0
    start = time.perf_counter()
    evaluate = Evaluations(problem)
    failed = _unevaluated(datasets, evaluate(theta0, keep=True)[1])
    if failed and model == "nonlocal":
        raise InputError(f"the {model} model cannot be evaluated at the starting parameters "
                         f"({_describe(problem.material(theta0), parameters)}): {failed}")
    show = options.progress and _is_tty()
    evaluate.bar = tqdm(total=None, desc=f"{model} fit", unit="eval", disable=not show, leave=False,
                       file=sys.stderr)
    try:
        if failed:   # the local-law comparison: reported as failed, not fitted
            theta, success, message = theta0, False, f"not fitted: at the starting parameters {failed}"
            r0 = evaluate(theta0)[0]
            jac = np.zeros((r0.size, theta0.size))
        elif theta0.size:
            best, costs = None, []
            for t0 in starting_points(theta0, lo, hi, options.starts):
                opt = least_squares(lambda t: evaluate(t)[0], t0, bounds=(lo, hi), method="trf",
                                    x_scale=1.0, diff_step=1e-6, ftol=options.ftol, xtol=options.xtol,
                                    gtol=1e-12, max_nfev=options.max_nfev)
                costs.append(float(opt.cost))
                if best is None or opt.cost < best.cost:
                    best = opt
            theta, success, message = best.x, bool(best.status > 0), str(best.message)
            if options.starts > 1:
                spread = sum(1 for c in costs if c > best.cost * (1 + 1e-6) + 1e-12)
                message += f" (best of {options.starts} starts; {spread} ended at a higher cost)"
            r0, jac = jacobian(evaluate, theta, lo, hi)
        else:
            theta, success, message = theta0, True, "no free parameters: the model evaluated as given"
            r0, jac = evaluate(theta0)[0], np.zeros((0, 0))
        _, kept = evaluate(theta, keep=True)
        late = _unevaluated(datasets, kept)
        if late and not failed:
            success = False
            message = f"the {model} model cannot be evaluated at the result: {late} (optimiser: {message})"
    finally:
        evaluate.bar.close()
        evaluate.bar = None
    elapsed = time.perf_counter() - start
    m, n = r0.size, theta.size
    cost = 0.5 * float(r0 @ r0)
    s2 = 1.0 if options.absolute_sigma else (2.0 * cost / (m - n) if m > n else math.inf)
    values = [math.exp(t) for t in theta]
    all_names = list(parameters) + [f"{datasets[k].name}:{'boundary' if w == 'drive' else 'fixed_wall'}_velocity"
                                    for k, w in nuisance]
    if n:
        stderr, corr, notes, cond = covariance(jac.reshape(m, n), s2, all_names, values, lo, hi, theta,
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
             if p not in parameters and getattr(mat, p) is not None}
    fits = _dataset_fits(datasets, kept, mat, r0, problem)
    _tension(fits, s2, options.absolute_sigma, m, n)
    name = f"{base.name}-fitted" if base.name else "fitted"
    return CalibrationResult(
        parameters={k: v for k, v in ests.items() if k in parameters},
        nuisance={k: v for k, v in ests.items() if k not in parameters},
        fixed=fixed, material=dataclasses.replace(mat, name=name if model == "nonlocal" else f"{name}-local"),
        names=all_names, correlation=corr, datasets=fits, cost=cost,
        residual_variance=s2 if not options.absolute_sigma else 2.0 * cost / max(m - n, 1), rows=m,
        condition_number=cond, success=success, message=message, nfev=evaluate.count, elapsed=elapsed,
        model=model, options=dataclasses.asdict(options))


def _unevaluated(datasets, kept) -> str:
    """``"dataset <name>: <reason>; ..."`` for every dataset the model could not be evaluated on ("" if none)."""
    return "; ".join(f"dataset {ds.name}{f' ({ds.source})' if ds.source else ''}: {item[3]}"
                     for ds, item in zip(datasets, kept) if item[3])


def _describe(material, names) -> str:
    return ", ".join(f"{n} = {getattr(material, n):.6g}" for n in PARAMETERS if n in names) or "as given"


def _dataset_fits(datasets, kept, mat, r0, problem=None):
    """One :class:`DatasetFit` per dataset: residual summary, data-vs-model table and model curve."""
    out, pos = [], 0
    for k, (ds, (pred, res, bv, _, extra)) in enumerate(zip(datasets, kept)):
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
                                  {"sigma_given": bool(not np.all(ds.sigma == 1.0))}))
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
            u = extra.get("fixed_wall_velocity", 0.0) if pred is not None else 0.0
            u = 0.0 if isinstance(u, str) else float(u)
            slip = 0.0
            if u and ds.velocity_unit == "centre":
                v0 = float(_interp_profile(res.x, res.velocity, np.array([0.0]))[0])
                slip = u * v0 / (1.0 - u) if u < 1.0 else math.inf
                scale = v0 + slip
            elif u:
                slip = u * ds.velocity_scale()
            curve_x = res.x
            if ds.case_class.mirrored and not res.case.mirrored:   # the measured-stress half: unfold
                curve_x = np.concatenate([-res.x[:0:-1], res.x])
                fields = {k: np.concatenate([f[:0:-1], f]) for k, f in
                          (("v", res.velocity), ("mu", res.mu), ("p", res.pressure), ("i", res.inertial_number))}
            else:
                fields = {"v": res.velocity, "mu": res.mu, "p": res.pressure, "i": res.inertial_number}
            v_curve = (fields["v"] + slip * ds.rigid_factor(curve_x)) / scale
            curve = {"x": curve_x, "velocity_model": v_curve, "mu": fields["mu"], "pressure": fields["p"],
                     "inertial_number": fields["i"]}
            summary = {"wall_shear_stress": res.scalars.get("wall_shear_stress"),
                       "mu_wall": res.scalars.get("mu_wall")}
            if ds.case_class.mirrored:
                # in model units, slip included; the solver's own scalar is None for a measured-stress
                # (StressField) solve, so it is read from the profile here
                v0 = float(_interp_profile(res.x, res.velocity, np.array([0.0]))[0])
                summary["center_velocity"] = v0 + slip
            if ds.fits_fixed_wall_velocity or u:
                summary["fixed_wall_velocity"] = u
        if pred is not None:
            inc = ds.included
            flowing = inc & (np.asarray(pred) > 0)
            w = np.sqrt(ds.fit_weight * ds.point_weight)
            lr = (w * (np.log(np.where(flowing, pred, 1.0)) - np.log(np.where(flowing, ds.velocity, 1.0)))
                  / ds.sigma)[flowing]
            # floor-independent: rms of ln v over the rows the model has flowing, and the count it leaves static
            summary["rms_log_flowing"] = float(np.sqrt(np.mean(lr ** 2))) if lr.size else None
            summary["static_rows"] = int(np.count_nonzero(inc & ~(np.asarray(pred) > 0)))
            summary["residual_form"] = problem.residual(ds) if problem is not None else None
        bv_out = bv if bv is not None else (ds.model_wall_speed() / (ds.parameters["wall_speed"]
                                                                      if ds.velocity_unit == "wall" else 1.0)
                                            if ds.driven else None)
        summary.update(geometry=ds.geometry, velocity_unit=ds.velocity_unit,
                       excluded_rows=int(ds.included.size - used), description=ds.to_dict())
        out.append(DatasetFit(ds.name, ds.kind, used, rms, float(r @ r), ds.fit_weight, bv_out, table, curve,
                              summary))
    return out


def _tension(fits, s2, absolute_sigma, m, n) -> None:
    """Per dataset, in ``summary["tension"]``: the standardised residuals' mean and rms, ``chi2`` per degree of
    freedom and ``z = (chi2 / s_ref**2 - nu) / sqrt(2 nu)``, flagged ``in_tension`` above 3 (a dataset that
    the joint parameters fit worse than its own noise allows, at 3 sigma).

    ``nu = n_k (m - n) / m`` shares the fit's degrees of freedom among the datasets by their rows. The
    reference variance ``s_ref**2`` is 1 where the datasets carry uncertainties (or with ``absolute_sigma``):
    their own noise; otherwise the pooled ``s**2`` (datasets are then compared with each other only).
    """
    for d in fits:
        r = d.table["residual"][np.asarray(d.table["included"], bool)]
        r = r[np.isfinite(r)]
        given = absolute_sigma or ("sigma_log" in d.table and not np.all(np.asarray(d.table["sigma_log"]) == 1.0)) \
            or d.summary.get("sigma_given", False)
        ref = 1.0 if given or not math.isfinite(s2) or s2 <= 0 else s2
        nu = r.size * (m - n) / m if m > n else 0.0
        chi2 = float(r @ r)
        z = (chi2 / ref - nu) / math.sqrt(2.0 * nu) if nu > 0 else math.nan
        d.summary["tension"] = {
            "mean_standardised_residual": float(np.mean(r) / math.sqrt(ref)) if r.size else None,
            "rms_standardised_residual": float(np.sqrt(np.mean(r ** 2) / ref)) if r.size else None,
            "chi2": chi2, "dof": nu, "chi2_per_dof": chi2 / ref / nu if nu > 0 else None,
            "reference_variance": ref, "z": z if math.isfinite(z) else None,
            "in_tension": bool(math.isfinite(z) and z > 3.0)}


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


def _is_tty() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


