"""What a fit may free and how it runs: the material parameters, their default bounds and :class:`FitOptions`."""

from __future__ import annotations

from dataclasses import dataclass

from ...defaults import FIT_POINTS
from ...errors import InputError, check_bool, check_choice, check_int, check_real

__all__ = ["PARAMETERS", "DEFAULT_BOUNDS", "BOUNDARY_VELOCITY_BOUNDS", "FIXED_WALL_VELOCITY_BOUNDS", "FitOptions",
           "check_bounds"]

#: The material parameters a fit may free.
PARAMETERS = ("mu_s", "b", "A", "alpha", "A_below")
#: Default bounds of the material parameters (``A_below``: the ``"split"`` form's amplitude below yield).
DEFAULT_BOUNDS = {"mu_s": (0.01, 2.0), "b": (0.01, 20.0), "A": (1e-3, 10.0), "alpha": (0.05, 3.0),
                  "A_below": (1e-3, 10.0)}
#: Default bounds of a fitted boundary velocity, as multiples of the wall's own speed (slip: at most 1).
BOUNDARY_VELOCITY_BOUNDS = (0.05, 1.0)
#: Default bounds of a fitted slip at the fixed wall (the chute's walls), as multiples of the largest
#: included measured velocity.
FIXED_WALL_VELOCITY_BOUNDS = (1e-6, 1.0)
#: Names of the per-dataset quantities a fit may free, with bounds keys of their own.
NUISANCE_BOUNDS = ("boundary_velocity", "fixed_wall_velocity")


@dataclass(frozen=True)
class FitOptions:
    """Options of :func:`~ngflow.analysis.calibration.fit`.

    Parameters
    ----------
    points : int
        Mesh nodes per solve (>= 50; 300-500 gives velocities to about 1e-5).
    residual : {"log", "linear"}
        Residual form (see :mod:`ngflow.analysis.calibration`) of every profile that does not choose its own
        (``ProfileDataset.residual``, which may also be ``"deficit"`` for a chute).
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

    points: int = FIT_POINTS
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



def check_bounds(bounds: dict) -> dict:
    """The bounds of every fitted quantity: :data:`DEFAULT_BOUNDS` and :data:`BOUNDARY_VELOCITY_BOUNDS`, with
    ``bounds`` (``name -> [low, high]``, ``0 < low < high``) replacing them.

    Raises
    ------
    InputError
        Naming the bound for an unknown name or a bad pair.
    """
    out = dict(DEFAULT_BOUNDS)
    out["boundary_velocity"] = BOUNDARY_VELOCITY_BOUNDS
    out["fixed_wall_velocity"] = FIXED_WALL_VELOCITY_BOUNDS
    for k, v in bounds.items():
        check_choice("bounds key", k, PARAMETERS + NUISANCE_BOUNDS)
        if not (isinstance(v, (list, tuple)) and len(v) == 2):
            raise InputError(f"bounds.{k} must be [low, high], got {v!r}")
        lo = check_real(f"bounds.{k}[0]", v[0], low=0.0)
        hi = check_real(f"bounds.{k}[1]", v[1], low=0.0)
        if not hi > lo:
            raise InputError(f"bounds.{k} needs high > low, got {v!r}")
        out[k] = (lo, hi)
    return out


