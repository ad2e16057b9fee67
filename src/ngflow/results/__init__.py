"""Result objects: fields on the mesh, scalars, status and exports (CSV, JSON, pandas, xarray, plots)."""

from .steady import PROFILE_FIELDS, SteadyResult

__all__ = ["SteadyResult", "PROFILE_FIELDS"]


def __getattr__(name):
    # the writers moved to ngflow.io.atomic; old imports keep working with a warning
    if name in ("write_atomic", "write_files", "current_umask"):
        from .._deprecated import moved
        from ..io import atomic

        moved(f"ngflow.results.{name}", f"ngflow.io.atomic.{name}")
        return getattr(atomic, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
