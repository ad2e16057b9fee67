"""ngflow: the nonlocal granular fluidity model of dense granular flow (Kamrin & Koval, PRL 2012).

>>> import ngflow
>>> res = ngflow.solve(ngflow.AnnularShear(radius=50, wall_speed=2.5))
>>> round(res.scalars["mu_wall"], 4)  # doctest: +SKIP

The public names below are loaded on first use (PEP 562), so ``import ngflow`` and ``ngflow --help`` stay
fast: a name's module is imported only when the name is touched.
"""

from __future__ import annotations

from ._lazy import lazy_namespace

__version__ = "0.1.0"

#: public name -> the module (relative to this package) that defines it
_EXPORTS = {
    **dict.fromkeys(("Material", "MATERIALS", "get_material", "inertial_number", "local_friction",
                     "local_inertial_number", "local_fluidity", "cooperativity_length",
                     "inverse_squared_cooperativity_length"), ".rheology"),
    **dict.fromkeys(("FlowCase", "FluidityBC", "AnnularShear", "PlanarShear", "VerticalChute", "StressField",
                     "InclinedLayer", "GEOMETRIES", "register_geometry"), ".cases"),
    **dict.fromkeys(("solve", "solve_steady", "solve_local", "METHODS"), ".solvers"),
    "solve_many": ".sweep.batch",
    "solve_fluidity": ".numerics",
    "SteadyResult": ".results",
    **dict.fromkeys(("infer_locus", "locus_from_result", "fit_log_profile", "LocusResult"), ".analysis.locus"),
    **dict.fromkeys(("ProfileDataset", "MuIDataset"), ".io.datasets"),
    "read_dataset": ".io.spec",
    **dict.fromkeys(("fit", "FitOptions", "CalibrationResult", "load_fit_config"), ".analysis.calibration"),
    "compute_paper": ".reproduction.paper",
    "single_threaded_blas": "._threads",
    **dict.fromkeys(("NgflowError", "InputError", "ConvergenceError"), ".errors"),
}

__all__ = [*_EXPORTS, "__version__"]


__getattr__, __dir__ = lazy_namespace(__name__, _EXPORTS)
