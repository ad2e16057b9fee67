"""Planar shear with gravity between a moving top wall and a fixed bottom wall."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import defaults
from ..rheology import Material
from .base import (FlowCase, FluidityBC, _check_drive, _check_size, _check_weight, _parse_bcs,
                   _resolve_material, _sheared_drive, register_geometry)

__all__ = ["PlanarShear"]


@register_geometry
@dataclass(frozen=True)
class PlanarShear(FlowCase):
    """Planar shear with gravity, depth ``0 <= y <= H`` below the moving top wall.

    ``mu(y) = S / (1 + w y)``, ``P(y) = 1 + w y`` (``w`` the normalised weight density ``w_g``); the bottom
    wall ``y = H`` is fixed.

    Parameters
    ----------
    height : float
        Cell height ``H/d``, in [1, 1e5].
    weight : float
        Normalised weight density ``w_g = 4 m G nu / (P_wall pi d)``, in [0, 1].
    wall_speed, wall_stress : float
        Exactly one: top-wall speed in [1e-12, 1e4] or top-wall shear stress ``S / P_wall`` in [0, 1e4]
        (at or below mu_s the material is static).
    material, top_wall, bottom_wall
        As for :class:`AnnularShear`.
    """

    height: float
    weight: float = 0.0
    wall_speed: float | None = None
    wall_stress: float | None = None
    material: Material | str = defaults.MATERIAL
    top_wall: FluidityBC | str | float = "local"
    bottom_wall: FluidityBC | str | float = "local"

    name: ClassVar[str] = "planar"
    summary: ClassVar[str] = "planar shear with gravity, depth y below the moving top wall"
    axis_label: ClassVar[str] = "depth y/d below the moving wall"
    size_parameter: ClassVar[str] = "height"
    size_symbol: ClassVar[str] = "H"
    origins: ClassVar[tuple] = ("model", "moving_wall", "fixed_wall")
    wall_fields: ClassVar[tuple] = ("top_wall", "bottom_wall")
    parameter_help: ClassVar[dict] = {"height": "cell height H/d (> 0)",
                                      "weight": "normalised weight density w_g (>= 0)"}
    metric: ClassVar[str] = "cartesian"
    coordinate_label: ClassVar[str] = "y/d"
    velocity_label: ClassVar[str] = "v_x"

    def __post_init__(self):
        object.__setattr__(self, "height", _check_size("height", self.height))
        object.__setattr__(self, "weight", _check_weight(self.weight))
        _resolve_material(self)
        _parse_bcs(self, "top_wall", "bottom_wall")
        _check_drive(self, self.material.mu_s)

    @classmethod
    def _from_origin(cls, x, origin, parameters):
        return parameters["height"] - x if origin == "fixed_wall" else x

    def interval(self):
        return (0.0, self.height)

    def friction_shape(self, x):
        return 1.0 / (1.0 + self.weight * np.asarray(x, dtype=float))

    def pressure(self, x):
        return 1.0 + self.weight * np.asarray(x, dtype=float)

    def drive(self):
        return _sheared_drive(self)

    def boundary_conditions(self):
        return (self.top_wall, self.bottom_wall)

    def yield_positions(self, s):
        # S / (1 + w y) = mu_s; uniform friction without gravity crosses nowhere
        return ((s / self.material.mu_s - 1.0) / self.weight,) if self.weight > 0.0 else ()

    def yield_stress(self):
        return self.material.mu_s
