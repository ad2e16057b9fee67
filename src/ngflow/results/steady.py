"""Result objects: fields on the mesh, scalars, convergence information and exports."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..io.atomic import write_atomic
from .base import FieldResult

__all__ = ["SteadyResult", "PROFILE_FIELDS"]

#: Profile columns, in export order, with their units in the paper's dimensionless system.
PROFILE_FIELDS = {
    "x": "d",
    "velocity": "d/t_i (t_i = sqrt(m/P_wall) in 2D, d sqrt(rho_s/P_wall) in 3D)",
    "mu": "-",
    "pressure": "P_wall",
    "fluidity": "1/t_i",
    "local_fluidity": "1/t_i",
    "shear_rate": "1/t_i",
    "inertial_number": "-",
}


@dataclass
class SteadyResult(FieldResult):
    """The solution of a steady flow case.

    Attributes
    ----------
    case : FlowCase
        The case solved.
    x : ndarray, shape (n,)
        Coordinate in grain diameters (``r/d`` annular, depth ``y/d`` planar, ``x/d`` chute).
    velocity, mu, pressure, fluidity, local_fluidity, shear_rate, inertial_number : ndarray, shape (n,)
        Fields at the nodes (see :data:`PROFILE_FIELDS` for units).
    scalars : dict
        ``mu_wall``, ``wall_shear_stress`` (``S/P_wall``) and ``center_velocity`` (chute only, else None).
    success, status, message, niter, residual
        Convergence: ``residual`` is the relative mismatch of the driven wall speed (0 when not driven).
    """

    case: Any
    x: np.ndarray
    velocity: np.ndarray
    mu: np.ndarray
    pressure: np.ndarray
    fluidity: np.ndarray
    local_fluidity: np.ndarray
    shear_rate: np.ndarray
    inertial_number: np.ndarray
    scalars: dict
    success: bool
    status: int
    message: str
    niter: int
    residual: float
    extra: dict = field(default_factory=dict)

    FIELDS: ClassVar[dict] = PROFILE_FIELDS

    @classmethod
    def failed(cls, case, x, status, message, niter) -> "SteadyResult":
        """A result with no fields (all NaN is never returned silently: ``success`` is False)."""
        nan = np.full(x.shape, np.nan)
        return cls(case=case, x=x, velocity=nan, mu=nan, pressure=nan, fluidity=nan, local_fluidity=nan,
                   shear_rate=nan, inertial_number=nan,
                   scalars={"mu_wall": None, "wall_shear_stress": None, "center_velocity": None},
                   success=False, status=status, message=message, niter=niter, residual=float("nan"))

    def to_dict(self) -> dict:
        """Plain-data form (the CLI's ``--json`` object)."""
        case = self.case
        return {
            "geometry": case.name,
            "parameters": case.parameters(),
            "material": case.material.to_dict(),
            "success": bool(self.success),
            "message": self.message,
            "niter": int(self.niter),
            "residual": _json_float(self.residual),
            "scalars": {k: _json_float(v) for k, v in self.scalars.items()},
            "profile": {k: [_json_float(x) for x in v] for k, v in self.profile().items()},
        }

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    def to_csv(self, path) -> None:
        """Write the profile as CSV (header lines start with ``#``: case, scalars, units); atomic."""
        case = self.case
        lines = [f"# ngflow steady solution: {case.name} {json.dumps(case.parameters())}",
                 f"# material: {json.dumps(case.material.to_dict())}",
                 f"# success: {self.success}; {self.message}",
                 f"# scalars: {json.dumps({k: _json_float(v) for k, v in self.scalars.items()})}",
                 "# units: " + "; ".join(f"{k} [{u}]" for k, u in PROFILE_FIELDS.items())]
        cols = self.profile()
        lines.append(",".join(cols))
        table = np.column_stack(list(cols.values()))
        body = "\n".join(",".join(f"{v:.17g}" for v in row) for row in table)
        write_atomic(path, "\n".join(lines) + "\n" + body + "\n")

    def plot(self, ax=None, **kwargs):
        """Velocity profile on log axes (needs matplotlib); returns the axes."""
        from ..plotting import plot_velocity

        return plot_velocity(self, ax=ax, **kwargs)


def _json_float(v):
    if v is None:
        return None
    v = float(v)
    return v if np.isfinite(v) else None
