"""Vertical chute flow between two fixed rough walls, driven by gravity."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import defaults
from ..errors import check_real
from ..rheology import Material
from .base import (WEIGHT_MAX, Drive, FlowCase, FluidityBC, _check_size, _parse_bcs, _resolve_material,
                   register_geometry)

__all__ = ["VerticalChute"]


@register_geometry
@dataclass(frozen=True)
class VerticalChute(FlowCase):
    """Vertical chute of width ``W`` between rough walls: ``mu(x) = w |x|``, ``P = P_wall``, ``v(+-W/2) = 0``.

    Solved on the half ``0 <= x <= W/2`` with a symmetry condition on the centre line, then mirrored.

    Parameters
    ----------
    width : float
        Chute width ``W/d``, in [1, 1e5].
    weight : float
        Normalised weight density ``w_g``, in (0, 1]; with ``w_g W / 2 <= mu_s`` the wall friction does not
        exceed yield and the chute is static (solved exactly: ``g = v = 0``).
    material, wall
        As for :class:`AnnularShear` (``wall`` applies to both walls).
    """

    width: float
    weight: float
    material: Material | str = defaults.MATERIAL
    wall: FluidityBC | str | float = "local"

    name: ClassVar[str] = "chute"
    summary: ClassVar[str] = "vertical chute between rough walls, driven by gravity"
    axis_label: ClassVar[str] = "x/d from the centre line"
    size_parameter: ClassVar[str] = "width"
    size_symbol: ClassVar[str] = "W"
    origins: ClassVar[tuple] = ("model", "centre", "wall")
    wall_fields: ClassVar[tuple] = ("wall",)
    parameter_help: ClassVar[dict] = {"width": "chute width W/d (> 0)",
                                      "weight": "normalised weight density w_g (> 0)"}
    metric: ClassVar[str] = "cartesian"
    drive_end: ClassVar[str] = "a"
    wall_end: ClassVar[str] = "b"
    mirrored: ClassVar[bool] = True
    coordinate_label: ClassVar[str] = "x/d"
    velocity_label: ClassVar[str] = "v_down"

    def __post_init__(self):
        object.__setattr__(self, "width", _check_size("width", self.width))
        # weight 0 would leave no drive at all (and no yield stress): refused; any positive one is valid
        object.__setattr__(self, "weight", check_real("weight", self.weight, low=0.0, high=WEIGHT_MAX,
                                                      high_open=False))
        _resolve_material(self)
        _parse_bcs(self, "wall")
        # w_g W / 2 <= mu_s is valid: the chute is static, an answer the solver returns (issue 7)

    @classmethod
    def _from_origin(cls, x, origin, parameters):
        return x - parameters["width"] / 2.0 if origin == "wall" else x

    def interval(self):
        return (0.0, self.width / 2.0)

    def friction_shape(self, x):
        return self.weight * np.abs(np.asarray(x, dtype=float))

    def pressure(self, x):
        return np.ones_like(np.asarray(x, dtype=float))

    def drive(self):
        return Drive("prescribed", 1.0)

    def boundary_conditions(self):
        return (FluidityBC("symmetry"), self.wall)

    def yield_positions(self, s):
        # S w |x| = mu_s
        return (self.material.mu_s / (s * self.weight),)

    def yield_stress(self):
        return self.material.mu_s / (self.weight * self.width / 2.0)
