"""The result of a transient run: fields on the nodes at the saved times, time series, status, exports."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .base import FieldResult

__all__ = ["TransientResult", "TRANSIENT_FIELDS", "SERIES"]

#: Fields, each of shape (n_time, n_x), with units in the flow's dimensionless system.
TRANSIENT_FIELDS = {
    "x": "d",
    "velocity": "d/t_i",
    "shear_stress": "P_ref",
    "mu": "-",
    "pressure": "P_ref",
    "fluidity": "1/t_i",
    "local_fluidity": "1/t_i",
    "shear_rate": "1/t_i",
}

#: Time series (shape (n_time,)) kept beside the fields.
SERIES = {
    "wall_shear_stress": "P_ref",
    "drive_velocity": "d/t_i",
    "drive_stress": "P_ref",
    "max_fluidity": "1/t_i",
}


@dataclass
class TransientResult(FieldResult):
    """Fields of a transient run at its saved times.

    Attributes
    ----------
    case : FlowCase
        The case integrated.
    time : ndarray, shape (n_time,)
        Saved times (units of the inertial time ``t_i``; ``t0`` of the material is in the same units).
    x : ndarray, shape (n_x,)
        The coordinate (mirrored for a mirrored case, as in a steady result).
    velocity, shear_stress, mu, pressure, fluidity, local_fluidity, shear_rate : ndarray, shape (n_time, n_x)
        ``shear_rate`` is the plastic rate ``mu g`` (signed with the stress); ``local_fluidity`` is
        ``g_loc(|mu|, P)``; ``pressure`` is the (static) normal stress.
    series : dict of ndarray, shape (n_time,)
        ``wall_shear_stress`` (at the case's wall), ``drive_velocity`` (at the driven end, the centre of a
        chute, the surface of an incline), ``drive_stress`` (the stress ratio ``S(t)`` of the stress field) and
        ``max_fluidity``.
    scalars : dict
        The last saved values of the series, ``t_final``, step statistics.
    success, status, message, niter, residual
        ``niter`` counts accepted steps; ``residual`` is the last weighted Newton update.
    """

    case: Any
    time: np.ndarray
    x: np.ndarray
    velocity: np.ndarray
    shear_stress: np.ndarray
    mu: np.ndarray
    pressure: np.ndarray
    fluidity: np.ndarray
    local_fluidity: np.ndarray
    shear_rate: np.ndarray
    series: dict
    scalars: dict
    success: bool
    status: int
    message: str
    niter: int
    residual: float
    extra: dict = field(default_factory=dict)

    FIELDS: ClassVar[dict] = TRANSIENT_FIELDS
    COORDINATE: ClassVar[str] = "x"

    def final(self) -> dict:
        """The fields at the last saved time (coordinate included), as a dict of 1D arrays."""
        out = {"x": self.x}
        for name in self.FIELDS:
            if name != "x":
                out[name] = getattr(self, name)[-1]
        return out

    def to_xarray(self):
        """Fields on ``(time, x)`` plus the time series on ``time`` (units in ``units`` attributes)."""
        ds = super().to_xarray()
        for name, units in SERIES.items():
            if name in self.series:
                ds[name] = ("time", np.asarray(self.series[name]), {"units": units})
        ds["time"].attrs["units"] = "t_i"
        ds.attrs["parameters"] = json.dumps(self.case.parameters(), default=str)
        ds.attrs["material"] = json.dumps(self.case.material.to_dict())
        return ds

    def to_netcdf(self, path) -> None:
        """Write :meth:`to_xarray` as NetCDF (scipy engine, no netCDF4 needed), whole or not at all."""
        from ..io.atomic import write_atomic

        write_atomic(path, self.to_xarray().to_netcdf(engine="scipy"))

    def to_csv(self, path) -> None:
        """Write one row per (time, node) as CSV, with ``#`` header lines (case, status, units); atomic."""
        from ..io.atomic import write_atomic

        case = self.case
        head = [f"# ngflow transient run: {case.name} {json.dumps(case.parameters(), default=str)}",
                f"# material: {json.dumps(case.material.to_dict())}",
                f"# success: {self.success}; {self.message}",
                "# units: time [t_i]; " + "; ".join(f"{k} [{u}]" for k, u in self.FIELDS.items())]
        names = ["time", *self.FIELDS]
        nt, nx = len(self.time), len(self.x)
        cols = [np.repeat(self.time, nx), np.tile(self.x, nt)]
        cols += [np.asarray(getattr(self, k)).ravel() for k in self.FIELDS if k != "x"]
        table = np.column_stack(cols)
        body = "\n".join(",".join(f"{v:.17g}" for v in row) for row in table)
        write_atomic(path, "\n".join(head) + "\n" + ",".join(names) + "\n" + body + "\n")
