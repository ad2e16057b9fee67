"""Annular (Couette) shear between a driven inner wall r = R and a fixed outer wall r = 2R."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import defaults
from ..rheology import Material
from .base import (FlowCase, FluidityBC, _check_drive, _check_size, _parse_bcs, _resolve_material,
                   _sheared_drive, register_geometry)

__all__ = ["AnnularShear"]


@register_geometry
@dataclass(frozen=True)
class AnnularShear(FlowCase):
    """Annular (Couette) shear, ``R <= r <= 2R``: ``tau = S (R/r)**2``, ``P = P_wall``, inner wall driven.

    Parameters
    ----------
    radius : float
        Inner radius ``R/d``, in [1, 1e5] (:data:`~ngflow.cases.base.SIZE_RANGE`).
    wall_speed, wall_stress : float
        Exactly one: inner-wall speed ``V_wall / (d sqrt(P_wall/m))`` in [1e-12, 1e4], or inner-wall shear
        stress ``S / P_wall`` in [0, 1e4] (at or below mu_s the material is static: ``g = v = 0``).
    material : str or Material
        Preset name or material (default ``"kk2012-disks"``).
    inner_wall, outer_wall : FluidityBC or str or float
        Fluidity conditions (default ``"local"``, the rough wall ``g = g_loc``).
    """

    radius: float
    wall_speed: float | None = None
    wall_stress: float | None = None
    material: Material | str = defaults.MATERIAL
    inner_wall: FluidityBC | str | float = "local"
    outer_wall: FluidityBC | str | float = "local"

    name: ClassVar[str] = "annular"
    summary: ClassVar[str] = "annular (Couette) shear, R <= r <= 2R, inner wall driven"
    axis_label: ClassVar[str] = "r/d"
    size_parameter: ClassVar[str] = "radius"
    size_symbol: ClassVar[str] = "R"
    origins: ClassVar[tuple] = ("model", "axis", "inner_wall")
    wall_fields: ClassVar[tuple] = ("inner_wall", "outer_wall")
    parameter_help: ClassVar[dict] = {"radius": "inner radius R/d (> 0)"}
    metric: ClassVar[str] = "polar"
    coordinate_label: ClassVar[str] = "r/d"
    velocity_label: ClassVar[str] = "v_theta"

    def __post_init__(self):
        object.__setattr__(self, "radius", _check_size("radius", self.radius))
        _resolve_material(self)
        _parse_bcs(self, "inner_wall", "outer_wall")
        _check_drive(self, self.material.mu_s)

    @classmethod
    def _from_origin(cls, x, origin, parameters):
        return x + parameters["radius"] if origin == "inner_wall" else x

    def interval(self):
        return (self.radius, 2.0 * self.radius)

    def friction_shape(self, x):
        return (self.radius / np.asarray(x, dtype=float)) ** 2

    def pressure(self, x):
        return np.ones_like(np.asarray(x, dtype=float))

    def drive(self):
        return _sheared_drive(self)

    def boundary_conditions(self):
        return (self.inner_wall, self.outer_wall)

    def yield_positions(self, s):
        # S (R/r)**2 = mu_s
        return (self.radius * (s / self.material.mu_s) ** 0.5,)

    def yield_stress(self):
        return self.material.mu_s
