"""ngflow: the nonlocal granular fluidity model of dense granular flow (Kamrin & Koval, PRL 2012).

>>> import ngflow
>>> res = ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=2.5))
>>> round(res.scalars["mu_wall"], 4)  # doctest: +SKIP
"""

from __future__ import annotations

from .errors import ConvergenceError, InputError, NgflowError
from .cases import (GEOMETRIES, AnnularShear, FlowCase, FluidityBC, PlanarShear, StressField,
                         VerticalChute,
                         register_geometry)
from .results import SteadyResult
from .rheology import (MATERIALS, Material, cooperativity_length, get_material, inertial_number,
                       inverse_squared_cooperativity_length, local_fluidity, local_friction,
                       local_inertial_number)
from .solvers import METHODS, solve, solve_fluidity, solve_local, solve_steady
from .analysis.locus import LocusResult, fit_log_profile, infer_locus, locus_from_result
from .analysis.calibration import CalibrationResult, FitOptions, fit, load_fit_config
from .io.datasets import MuIDataset, ProfileDataset, read_dataset
from .reproduction.paper import compute_paper

__version__ = "0.1.0"

__all__ = [
    "Material", "MATERIALS", "get_material",
    "inertial_number", "local_friction", "local_inertial_number", "local_fluidity",
    "cooperativity_length", "inverse_squared_cooperativity_length",
    "FlowCase", "FluidityBC", "AnnularShear", "PlanarShear", "VerticalChute", "StressField", "GEOMETRIES", "register_geometry",
    "solve", "solve_steady", "solve_local", "solve_fluidity", "METHODS", "SteadyResult",
    "infer_locus", "locus_from_result", "fit_log_profile", "LocusResult",
    "ProfileDataset", "MuIDataset", "read_dataset", "fit", "FitOptions", "CalibrationResult", "load_fit_config",
    "compute_paper",
    "NgflowError", "InputError", "ConvergenceError",
    "__version__",
]
