"""Model selection by prediction: every model form fitted with the same machinery, each inhomogeneous dataset
predicted by a fit that never saw it (leave one dataset out), and the information criteria of the full fits.

The forms (:data:`FORMS`), each a variant of the starting material:

* ``"kk2012"``: ``xi = A d ((1 + H(mu_s - mu)) / |mu - mu_s|)**alpha`` (eq. 4 of the paper, factor 2 below yield);
* ``"hk2013"``: ``xi = A d / |mu - mu_s|**alpha`` (symmetric; with ``alpha = 1/2`` Henann & Kamrin 2013);
* ``"split"``: ``A`` above yield and ``A_below`` below it (``A_below`` fitted too);
* ``"dynamic"``: the steady states of Henann & Kamrin's dynamic form (``model = "dynamic"``, solved by
  :func:`ngflow.solvers.solve_dynamic`; ``alpha`` plays no part and is not fitted).

For each form: the fit to every dataset (its cost ``C = sum r**2 / 2`` over ``m`` residuals with ``k`` fitted
quantities) gives ``AIC = m ln(2C/m) + 2k`` and ``BIC = m ln(2C/m) + k ln m`` (Gaussian residuals of unknown
common variance; the constant is the same for every form fitted to the same rows, so differences are what
count). Then for each profile dataset ``j``: the fit without ``j`` gives a material, and ``j`` is predicted with
it, only its own per-dataset quantities (fitted boundary velocities) refitted; the prediction error is the
rms of its residuals in its own form (``ln v`` or the deficit's log), unweighted (``sigma = 1``). Forms are
ranked by the mean prediction error over the held-out datasets.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

import numpy as np

from ... import defaults
from ...errors import InputError, check_choice
from ...io.datasets import MuIDataset, ProfileDataset
from ...rheology import get_material

__all__ = ["FORMS", "CV_METHODS", "CrossValidation", "cross_validate", "form_material"]

#: The model forms a cross-validation compares.
FORMS = ("kk2012", "hk2013", "split", "dynamic")
#: The cross-validation schemes (``cross_validate`` in a fit configuration).
CV_METHODS = ("leave-one-dataset-out",)


def form_material(base, form: str):
    """``base`` in model form ``form`` (``"split"`` starts ``A_below`` at the kk2012 form's value below
    yield, ``A 2**alpha``, unless ``base`` has one)."""
    check_choice("forms entry", form, FORMS)
    base = get_material(base)
    common = {"model": "kk2012", "A_below": None}
    if form == "split":
        below = base.A_below if base.A_below is not None else base.A * 2.0 ** base.alpha
        return dataclasses.replace(base, xi_form="split", model="kk2012", A_below=min(below, 9.0))
    if form == "dynamic":
        return dataclasses.replace(base, model="dynamic", A_below=None,
                                   xi_form=base.xi_form if base.xi_form != "split" else "hk2013")
    return dataclasses.replace(base, xi_form=form, **common)


def form_parameters(parameters, form: str) -> list:
    """The fitted parameters of ``form``: ``parameters`` less ``alpha`` (dynamic) or plus ``A_below`` (split)."""
    out = [p for p in parameters if p != "A_below"]
    if form == "dynamic":
        out = [p for p in out if p != "alpha"]
    if form == "split" and "A" in out:
        out.append("A_below")
    return out


@dataclass
class CrossValidation:
    """The outcome of :func:`cross_validate`.

    Attributes
    ----------
    method : str
    forms : dict of str -> dict
        Per form: ``parameters`` (fitted values), ``aic``, ``bic``, ``cost``, ``rows``, ``fitted`` (k),
        ``success``, ``mean_prediction_rms`` and ``rank`` (1 = best predictor).
    predictions : list of dict
        One row per (form, held-out dataset): ``form``, ``dataset``, ``residual_form``, ``prediction_rms``,
        ``rows``, ``success``, ``note``.
    elapsed : float
        Wall-clock seconds.
    """

    method: str
    forms: dict
    predictions: list
    elapsed: float = 0.0
    results: dict = field(default_factory=dict, repr=False)

    def ranking(self) -> list:
        """Form names, best predictor first."""
        return sorted(self.forms, key=lambda f: self.forms[f]["rank"])

    def to_dict(self) -> dict:
        return {"method": self.method, "ranking": self.ranking(), "forms": _clean(self.forms),
                "predictions": _clean(self.predictions), "elapsed_seconds": self.elapsed}

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    def table_csv(self) -> str:
        """One row per (form, held-out dataset), with the form's AIC, BIC and rank, as CSV text."""
        lines = [f"# ngflow cross-validation ({self.method}): prediction error of each held-out dataset by each "
                 "model form", "form,dataset,prediction_rms,rows,aic,bic,rank"]

        def num(v):
            return "" if v is None or not math.isfinite(v) else f"{v:.10g}"

        for r in self.predictions:
            f = self.forms[r["form"]]
            lines.append(",".join([r["form"], _csv_text(r["dataset"]), num(r["prediction_rms"]), str(r["rows"]),
                                   num(f["aic"]), num(f["bic"]), str(f["rank"])]))
        return "\n".join(lines) + "\n"

    def summary(self) -> str:
        lines = [f"cross-validation ({self.method}), {self.elapsed:.1f} s; forms ranked by mean prediction rms:"]
        for f in self.ranking():
            r = self.forms[f]
            lines.append(f"  {r['rank']}. {f:<8s} prediction rms {_fmt(r['mean_prediction_rms'])}, AIC "
                         f"{_fmt(r['aic'])}, BIC {_fmt(r['bic'])} ({r['fitted']} fitted)")
        return "\n".join(lines)

    def plot(self, ax=None):
        """Bars of the mean prediction error per form (best first), each held-out dataset as a dot."""
        from ...plotting.calibration import plot_cross_validation

        return plot_cross_validation(self, ax=ax)


def cross_validate(datasets, parameters=("A", "alpha"), material=None, *, forms=FORMS,
                   method: str = "leave-one-dataset-out", initial=None, bounds=None, options=None,
                   **option_kwargs) -> CrossValidation:
    """Rank model forms by how well a fit without each inhomogeneous dataset predicts it.

    Parameters
    ----------
    datasets : sequence of ProfileDataset or MuIDataset
        At least two; every profile is held out in turn (mu-I data is always kept: it is homogeneous).
    parameters : sequence of str
        Fitted material parameters of the ``"kk2012"`` form; the other forms adapt them
        (:func:`form_parameters`).
    material : Material or str, optional
        Starting values (default ``"kk2012-disks"``); each form is a variant of it (:func:`form_material`).
    forms : sequence of str
        Names among :data:`FORMS`.
    method : {"leave-one-dataset-out"}
    initial, bounds, options, **option_kwargs
        As for :func:`~ngflow.analysis.calibration.fit` (the local-law comparison is off).

    Returns
    -------
    CrossValidation
    """
    import time

    from .fitting import fit
    from .options import FitOptions

    check_choice("cross_validate", method, CV_METHODS)
    datasets = [datasets] if isinstance(datasets, (ProfileDataset, MuIDataset)) else list(datasets)
    held = [k for k, d in enumerate(datasets) if isinstance(d, ProfileDataset)]
    if len(datasets) < 2 or not held:
        raise InputError("cross-validation needs at least two datasets, one of them a velocity profile")
    forms = list(forms)
    if not forms:
        raise InputError(f"forms must name at least one of {', '.join(FORMS)}")
    for f in forms:
        check_choice("forms entry", f, FORMS)
    if options is None:
        options = FitOptions(**option_kwargs)
    elif option_kwargs:
        options = dataclasses.replace(options, **option_kwargs)
    options = dataclasses.replace(options, local_fit=False)
    base = get_material(defaults.MATERIAL if material is None else material)
    start = time.perf_counter()
    table, preds, results = {}, [], {}
    for form in forms:
        mat = form_material(base, form)
        params = form_parameters(parameters, form)
        init = {k: v for k, v in (initial or {}).items() if k in params}
        full = fit(datasets, params, mat, initial=init, bounds=bounds, options=options)
        results[form] = full
        m, k = full.rows, len(full.names)
        rss = 2.0 * full.cost
        aic = m * math.log(rss / m) + 2 * k if rss > 0 and m else math.nan
        bic = m * math.log(rss / m) + k * math.log(m) if rss > 0 and m else math.nan
        errors = []
        for j in held:
            rest = [d for i, d in enumerate(datasets) if i != j]
            row = {"form": form, "dataset": datasets[j].name, "residual_form": datasets[j].residual or options.residual,
                   "rows": int(np.count_nonzero(datasets[j].included)), "prediction_rms": None, "success": False,
                   "note": ""}
            if all(isinstance(d, MuIDataset) for d in rest) and set(params) - {"mu_s", "b"}:
                row["note"] = "the other datasets are mu-I pairs only: they cannot determine A or alpha"
                preds.append(row)
                continue
            try:
                without = fit(rest, params, mat, initial=init, bounds=bounds, options=options)
                plain = dataclasses.replace(datasets[j], sigma=None, point_weight=None, fit_weight=1.0)
                pred = fit(plain, [], without.material, bounds=bounds, options=options)
            except InputError as exc:
                row["note"] = f"not predicted: {exc}"
                preds.append(row)
                continue
            row.update(prediction_rms=pred.datasets[0].rms, success=bool(without.success and pred.success),
                       note="" if without.success else without.message)
            errors.append(pred.datasets[0].rms)
            preds.append(row)
        table[form] = {"parameters": {n: p.value for n, p in full.parameters.items()},
                       "material": full.material.to_dict(), "aic": aic, "bic": bic, "cost": full.cost,
                       "rows": m, "fitted": k, "success": full.success,
                       "mean_prediction_rms": float(np.mean(errors)) if errors else math.nan}
    order = sorted(table, key=lambda f: (not math.isfinite(table[f]["mean_prediction_rms"]),
                                         table[f]["mean_prediction_rms"]))
    for rank, f in enumerate(order, start=1):
        table[f]["rank"] = rank
    return CrossValidation(method=method, forms=table, predictions=preds, elapsed=time.perf_counter() - start,
                           results=results)


def _csv_text(text: str) -> str:
    """A CSV cell: quoted when it holds a comma or a quote."""
    return '"' + text.replace('"', '""') + '"' if ("," in text or '"' in text) else text


def _fmt(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.4g}"


def _clean(obj):
    """JSON-ready: NaN and infinities as None."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
