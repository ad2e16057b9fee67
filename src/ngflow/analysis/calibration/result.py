"""What a fit returns: estimates with their standard errors, per-dataset tables, and the whole result."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from ...errors import ConvergenceError, InputError
from ...io.tables import write_csv
from ...rheology import Material

__all__ = ["ParameterEstimate", "DatasetFit", "CalibrationResult"]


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
    """The outcome of :func:`~ngflow.analysis.calibration.fit`.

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
            "rms_by_kind": {k: _jf(v) for k, v in self.rms_by_kind().items()},
            "tension": self.tension(),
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

    def rms_by_kind(self) -> dict:
        """The rms residual of each kind of row apart: ``"profile"`` (log velocity or deficit, per their
        forms), ``"mu_I"`` (standardised friction); the overall rms mixes unlike quantities."""
        out = {}
        for kind in ("profile", "mu_I"):
            chi2 = sum(d.chi2 for d in self.datasets if d.kind == kind)
            rows = sum(d.rows_used for d in self.datasets if d.kind == kind)
            if rows:
                out[kind] = math.sqrt(chi2 / rows)
        return out

    def tension(self) -> dict:
        """Datasets whose residuals exceed what their noise allows at 3 sigma, with each dataset's ``z`` and
        ``chi2`` per degree of freedom (see ``DatasetFit.summary["tension"]``)."""
        per = {d.name: d.summary.get("tension", {}) for d in self.datasets}
        return {"in_tension": [n for n, t in per.items() if t.get("in_tension")],
                "z": {n: t.get("z") for n, t in per.items()},
                "chi2_per_dof": {n: t.get("chi2_per_dof") for n, t in per.items()}}

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    def summary(self) -> str:
        """A few lines for a terminal (the CLI prints it; the library never does)."""
        by_kind = ", ".join(f"{'velocity profiles' if k == 'profile' else 'mu-I (standardised)'} {v:.4g}"
                            for k, v in self.rms_by_kind().items())
        lines = [f"{self.model} fit: {'converged' if self.success else 'NOT converged'} ({self.message}); "
                 f"{self.nfev} evaluations, {self.elapsed:.2f} s, {self.rows} rows; rms residual: {by_kind}"]
        for name, p in {**self.parameters, **self.nuisance}.items():
            flag = "" if p.determined else f"   NOT DETERMINED: {p.note}"
            lines.append(f"  {name:<28s} {p.value:.6g} +- {p.stderr:.3g}{flag}")
        for name, value in self.fixed.items():
            lines.append(f"  {name:<28s} {value:.6g} (fixed)")
        for d in self.datasets:
            line = f"  dataset {d.name}: {d.rows_used} rows, rms residual {d.rms:.4g}"
            if d.summary.get("static_rows"):
                flowing = d.summary.get("rms_log_flowing")
                line += (f" ({d.summary['static_rows']} rows static in the model; rms ln v over the flowing "
                         f"ones {flowing:.4g})" if flowing is not None else
                         f" ({d.summary['static_rows']} rows static in the model)")
            t = d.summary.get("tension", {})
            if t.get("chi2_per_dof") is not None:
                line += f"; chi2/dof {t['chi2_per_dof']:.3g}, z {t['z']:.2g}"
                if t.get("in_tension"):
                    line += "  IN TENSION (> 3 sigma)"
            lines.append(line)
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
        return write_csv(None, d.table, [f"# ngflow fit: dataset {d.name} ({d.kind}); data vs fitted nonlocal "
                                         "model vs fitted local law", "# included: 1 if the row entered the fit"],
                         digits=10)

    def curve_csv(self, name: str) -> str:
        """The fitted model (and local law) on the solver mesh for dataset ``name``, as CSV text."""
        d = self._dataset(name)
        return write_csv(None, d.curve, [f"# ngflow fit: dataset {d.name}: model curves on the solver mesh"],
                         digits=10)

    def _dataset(self, name):
        for d in self.datasets:
            if d.name == name:
                return d
        raise InputError(f"no dataset named {name!r}; have {', '.join(d.name for d in self.datasets)}")



def _jf(v):
    """A float for JSON: None for None, NaN and infinities."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None
