"""Flow down an inclined plane: a layer of thickness H on a rough base, its surface free."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import InputError, check_real
from ..rheology import Material
from .base import Drive, FlowCase, FluidityBC, Kinematics, _check_size, _parse_bcs, _resolve_material, register_geometry

__all__ = ["InclinedLayer"]


@register_geometry
@dataclass(frozen=True)
class InclinedLayer(FlowCase):
    """A layer ``0 <= z <= H`` on a plane inclined at ``theta``: ``mu = tan(theta)``, ``P = cos(theta) (H - z)``.

    Lengths in ``d``, stresses in ``rho_b g d`` (``rho_b`` the bulk density), so the shear stress is
    ``sin(theta) (H - z)`` and the pressure vanishes at the free surface ``z = H``; velocities in
    ``d / t_i`` with ``t_i`` the inertial time at that stress unit. The base ``z = 0`` does not move.

    With the dynamic form (the default material) and ``g = 0`` at the base, zero flux at the surface (Kamrin &
    Henann 2015), ``g = 0`` is a steady state at every ``H`` and the layer flows only for ``H > H_stop``, where
    the smallest eigenvalue of ``-A**2 d**2 g'' - (tan(theta) - mu_s) g`` crosses zero:
    ``H_stop = (pi/2) A d / sqrt(tan(theta) - mu_s)`` (:mod:`ngflow.analysis.threshold`). Thick layers tend to
    the Bagnold profile ``u ~ H**1.5 - (H - z)**1.5`` of the local law.

    Parameters
    ----------
    thickness : float
        Layer thickness ``H/d``, in [1, 1e5].
    angle : float
        Inclination ``theta`` in degrees, with ``atan(mu_s) < theta < 90`` (at or below ``atan(mu_s)`` no
        layer flows in either model form).
    material : str or Material
        Preset name or material (default ``"glass-beads-dynamic"``: Henann & Kamrin's glass beads in the
        dynamic form).
    base, surface : FluidityBC or str or float
        Fluidity conditions at the base and at the free surface: ``0.0`` (``g = 0``, default at the base),
        ``"zero_flux"`` (default at the surface), or any other :class:`FluidityBC`.
    """

    thickness: float
    angle: float
    material: Material | str = "glass-beads-dynamic"
    base: FluidityBC | str | float = 0.0
    surface: FluidityBC | str | float = "zero_flux"

    name: ClassVar[str] = "incline"
    solver: ClassVar[str] = "dynamic-1d"
    summary: ClassVar[str] = "flow down an inclined plane, free surface at z = H (either model form)"
    axis_label: ClassVar[str] = "height z/d above the base"
    size_parameter: ClassVar[str] = "thickness"
    size_symbol: ClassVar[str] = "H"
    origins: ClassVar[tuple] = ("model", "base", "surface")
    wall_fields: ClassVar[tuple] = ("base", "surface")
    parameter_help: ClassVar[dict] = {"thickness": "layer thickness H/d (in [1, 1e5])",
                                      "angle": "inclination theta in degrees (atan(mu_s) < theta < 90)"}
    metric: ClassVar[str] = "cartesian"
    drive_end: ClassVar[str] = "b"
    wall_end: ClassVar[str] = "a"
    coordinate_label: ClassVar[str] = "z/d"
    velocity_label: ClassVar[str] = "u"

    def __post_init__(self):
        object.__setattr__(self, "thickness", _check_size("thickness", self.thickness))
        _resolve_material(self)
        low = math.degrees(math.atan(self.material.mu_s))
        angle = check_real("angle", self.angle, low=0.0, high=90.0)
        if angle <= low:
            raise InputError(f"angle must exceed atan(mu_s) = {low:.6g} degrees for {self.material.name or 'the'} "
                             f"material (mu_s = {self.material.mu_s:g}), below which no layer flows; got {angle:g}")
        object.__setattr__(self, "angle", angle)
        _parse_bcs(self, "base", "surface")

    @classmethod
    def _from_origin(cls, x, origin, parameters):
        return parameters["thickness"] - x if origin == "surface" else x

    @property
    def slope(self) -> float:
        """``tan(theta)``: the friction everywhere in the layer."""
        return math.tan(math.radians(self.angle))

    def interval(self):
        return (0.0, self.thickness)

    def friction_shape(self, x):
        return np.full(np.shape(x), self.slope)

    def pressure(self, x):
        depth = self.thickness - np.asarray(x, dtype=float)
        return math.cos(math.radians(self.angle)) * np.maximum(depth, 0.0)

    def drive(self):
        return Drive("prescribed", 1.0)

    def boundary_conditions(self):
        return (self.base, self.surface)

    @property
    def kinematics(self) -> Kinematics:
        return Kinematics(fixed_end="a")

    def yield_positions(self, s: float):
        return ()

    def yield_stress(self):
        return self.material.mu_s / self.slope

    def bagnold_velocity(self, z):
        """The local law's profile, ``u = (2/3) (tan(theta) - mu_s) sqrt(cos(theta)) / (b t_1) [H**1.5 - (H - z)**1.5]``
        (``t_1`` the inertial time at unit pressure), which thick layers approach."""
        from ..rheology import inertial_time

        mat = self.material.dimensionless()
        z = np.asarray(z, dtype=float)
        rate = (self.slope - mat.mu_s) * math.sqrt(math.cos(math.radians(self.angle))) / (
            mat.b * float(inertial_time(1.0, mat)))
        return (2.0 / 3.0) * rate * (self.thickness ** 1.5 - np.maximum(self.thickness - z, 0.0) ** 1.5)
