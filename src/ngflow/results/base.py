"""The base every result shares: fields on a grid (optionally over time), scalars, status, one export path.

A result of a 1D steady solve, of a transient run or (later) of a field solve on a mesh has the same
face: ``success``, ``status``, ``message``, ``niter``, ``residual``, a dict of ``scalars``, fields named in
the class's :attr:`FieldResult.FIELDS` table (name -> units), the coordinate named by ``COORDINATE``,
and, for time-dependent results, a ``time`` array (fields then have shape ``(n_time, n_x)``). Exports go
through :meth:`FieldResult.to_xarray` (NetCDF, CSV via pandas) and :meth:`FieldResult.to_dataframe`.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ..errors import ConvergenceError

__all__ = ["FieldResult"]


class FieldResult:
    """Mixin of the shared result behaviour; subclasses are dataclasses holding the fields as attributes."""

    #: field name -> units, in export order; the coordinate is one of them
    FIELDS: ClassVar[dict[str, str]] = {}
    #: the name of the coordinate field
    COORDINATE: ClassVar[str] = "x"

    @property
    def time_axis(self):
        """Times of a time-dependent result (shape ``(n_time,)``), or None for a steady one."""
        return getattr(self, "time", None)

    def raise_for_status(self):
        """Raise :class:`~ngflow.errors.ConvergenceError` unless the solve succeeded; return self."""
        if not self.success:
            raise ConvergenceError(self.message)
        return self

    def profile(self) -> dict[str, np.ndarray]:
        """The fields (coordinate first) as a dict of arrays, in :attr:`FIELDS` order."""
        return {name: getattr(self, name) for name in self.FIELDS}

    def to_dataframe(self):
        """The fields as a :class:`pandas.DataFrame`: one row per node (per node and time if transient)."""
        import pandas as pd

        if self.time_axis is None:
            return pd.DataFrame(self.profile())
        return self.to_xarray().to_dataframe().reset_index()

    def to_xarray(self):
        """The fields as an :class:`xarray.Dataset` on the coordinate (and ``time``), scalars and status as
        attributes, units in each variable's ``units`` attribute (needs xarray)."""
        import xarray as xr

        cols = self.profile()
        coord = self.COORDINATE
        x = cols.pop(coord)
        dims = (coord,) if self.time_axis is None else ("time", coord)
        data = {k: (dims, np.asarray(v), {"units": self.FIELDS[k]}) for k, v in cols.items()}
        coords = {coord: (coord, np.asarray(x), {"units": self.FIELDS[coord]})}
        if self.time_axis is not None:
            coords["time"] = ("time", np.asarray(self.time_axis))
        attrs = {k: (np.nan if v is None else v) for k, v in self.scalars.items()}
        attrs.update(geometry=self.case.name, success=int(self.success), status=int(self.status),
                     message=self.message)
        return xr.Dataset(data, coords=coords, attrs=attrs)
