"""Units of dimensional data and their conversion to the model's: ``d``, ``P_wall`` and the inertial velocity.

Dimensional data is converted with the scales reported in :class:`Conversion`: lengths by ``d``, velocities by
``d sqrt(P_wall/m)`` (2D) or ``sqrt(P_wall/rho_s)`` (3D), and the weight ``w_g = 4 m g phi / (pi d P_wall)``
(2D, the paper's definition) or ``w_g = phi rho_s g d / P_wall`` (3D). Every step is recorded in
:attr:`Conversion.steps`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from ..errors import InputError, check_choice, check_real
from .toml import check_keys

__all__ = ["UNITS", "parse_quantity", "Conversion"]

#: Units understood in dimensional quantities, by physical kind: name -> factor to SI.
UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "micron": 1e-6},
    "velocity": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3},
    "pressure": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "N/m^2": 1.0},
    "line_pressure": {"N/m": 1.0, "mN/m": 1e-3},
    "density": {"kg/m^3": 1.0, "g/cm^3": 1e3},
    "mass": {"kg": 1.0, "g": 1e-3, "mg": 1e-6},
    "acceleration": {"m/s^2": 1.0},
}



def parse_quantity(value, kind: str, name: str) -> float:
    """A dimensional quantity in SI: a number (already SI) or a string ``"<number> <unit>"``.

    Parameters
    ----------
    value : float or str
        ``2e-3`` or ``"2 mm"``.
    kind : str
        A key of :data:`UNITS` (``"length"``, ``"velocity"``, ``"pressure"``, ...).
    name : str
        The field, for the error message.

    Returns
    -------
    float
        The value in SI units (> 0).
    """
    table = UNITS[kind]
    if isinstance(value, str):
        parts = value.strip().split(None, 1)
        if len(parts) != 2:
            raise InputError(f"{name} must be a number (SI) or '<number> <unit>' with a unit among "
                             f"{', '.join(table)}; got {value!r}")
        number, unit = parts
        unit = unit.replace(" ", "").replace("**", "^")
        if unit not in table:
            raise InputError(f"{name}: unknown {kind} unit {unit!r}; use one of {', '.join(table)}")
        try:
            number = float(number)
        except ValueError:
            raise InputError(f"{name} must be '<number> <unit>', got {value!r}") from None
        return check_real(name, number, low=0.0) * table[unit]
    return check_real(name, value, low=0.0)


@dataclass
class Conversion:
    """Scales taking dimensional data to the model's units, and the record of what was converted.

    Attributes
    ----------
    dimension : {2, 3}
    grain_diameter : float
        ``d`` [m], the length unit.
    wall_pressure : float
        ``P_wall`` [Pa in 3D, N/m in 2D], the stress unit.
    density, grain_mass : float or None
        Solid density [kg/m^3] (3D) or grain mass [kg] (2D).
    velocity_scale : float
        [m/s]: ``sqrt(P_wall/rho_s)`` (3D) or ``d sqrt(P_wall/m)`` (2D).
    time_scale : float
        Inertial time [s]: ``d sqrt(rho_s/P_wall)`` (3D) or ``sqrt(m/P_wall)`` (2D).
    weight : float or None
        Normalised weight density ``w_g`` from gravity, if gravity was given.
    steps : list of str
        Human-readable record of every conversion made (``"radius: 0.05 m -> 25 d"``).
    """

    dimension: int
    grain_diameter: float
    wall_pressure: float
    density: float | None
    grain_mass: float | None
    velocity_scale: float
    time_scale: float
    weight: float | None = None
    steps: list = field(default_factory=list)

    @classmethod
    def from_spec(cls, spec: dict, dimension: int) -> "Conversion":
        """Build from a ``[units]`` table; ``dimension`` decides density (3D) or grain mass (2D)."""
        check_keys(spec, ("grain_diameter", "wall_pressure", "density", "grain_mass", "gravity",
                           "packing_fraction", "bulk_density"), "units")
        check_choice("dimension", dimension, (2, 3))
        for key in ("grain_diameter", "wall_pressure"):
            if key not in spec:
                raise InputError(f"units.{key} is required for dimensional data")
        d = parse_quantity(spec["grain_diameter"], "length", "units.grain_diameter")
        steps = [f"grain diameter d = {d:.6g} m (length unit)"]
        gravity = (parse_quantity(spec["gravity"], "acceleration", "units.gravity")
                   if "gravity" in spec else None)
        phi = (check_real("units.packing_fraction", spec["packing_fraction"], low=0.0, high=1.0,
                          high_open=False) if "packing_fraction" in spec else None)
        weight = None
        if dimension == 3:
            if "grain_mass" in spec:
                raise InputError("units.grain_mass is for 2D disks; give units.density for 3D spheres")
            if "density" not in spec:
                raise InputError("units.density (solid density of the grains) is required for 3D data")
            p = parse_quantity(spec["wall_pressure"], "pressure", "units.wall_pressure")
            rho = parse_quantity(spec["density"], "density", "units.density")
            u0 = math.sqrt(p / rho)
            t0 = d * math.sqrt(rho / p)
            steps += [f"wall pressure P_wall = {p:.6g} Pa (stress unit)",
                      f"solid density rho_s = {rho:.6g} kg/m^3",
                      f"velocity unit sqrt(P_wall/rho_s) = {u0:.6g} m/s, time unit d sqrt(rho_s/P_wall) = "
                      f"{t0:.6g} s"]
            mass = None
            if gravity is not None:
                if "bulk_density" in spec:
                    bulk = parse_quantity(spec["bulk_density"], "density", "units.bulk_density")
                elif phi is not None:
                    bulk = phi * rho
                else:
                    raise InputError("units.gravity needs units.packing_fraction or units.bulk_density "
                                     "to give the weight w_g")
                weight = bulk * gravity * d / p
                steps.append(f"weight w_g = rho_bulk g d / P_wall = {bulk:.6g} * {gravity:.6g} * {d:.6g} / "
                             f"{p:.6g} = {weight:.6g}")
        else:
            if "density" in spec:
                raise InputError("units.density is for 3D spheres; give units.grain_mass for 2D disks")
            if "grain_mass" not in spec:
                raise InputError("units.grain_mass (mean mass of a disk) is required for 2D data")
            p = parse_quantity(spec["wall_pressure"], "line_pressure", "units.wall_pressure")
            mass = parse_quantity(spec["grain_mass"], "mass", "units.grain_mass")
            rho = None
            u0 = d * math.sqrt(p / mass)
            t0 = math.sqrt(mass / p)
            steps += [f"wall pressure P_wall = {p:.6g} N/m (stress unit, 2D)",
                      f"grain mass m = {mass:.6g} kg",
                      f"velocity unit d sqrt(P_wall/m) = {u0:.6g} m/s, time unit sqrt(m/P_wall) = {t0:.6g} s"]
            if gravity is not None:
                if phi is None:
                    raise InputError("units.gravity needs units.packing_fraction to give the weight w_g in 2D")
                weight = 4.0 * mass * gravity * phi / (p * math.pi * d)
                steps.append(f"weight w_g = 4 m g phi / (P_wall pi d) = {weight:.6g}")
        return cls(dimension=dimension, grain_diameter=d, wall_pressure=p, density=rho, grain_mass=mass,
                   velocity_scale=u0, time_scale=t0, weight=weight, steps=list(steps))

    def length(self, value, name: str) -> float:
        """A length in grain diameters, from a number already in d or a string with a length unit."""
        return self._scaled(value, name, "length", self.grain_diameter, "d")

    def speed(self, value, name: str) -> float:
        """A speed in model units, from a number already dimensionless or a string with a velocity unit."""
        return self._scaled(value, name, "velocity", self.velocity_scale, "(model velocity units)")

    def _scaled(self, value, name: str, kind: str, scale: float, unit: str) -> float:
        if isinstance(value, str):
            out = parse_quantity(value, kind, name) / scale
            self._log(f"{name}: {value} -> {out:.6g} {unit}")
            return out
        return check_real(name, value, low=0.0)

    def _log(self, line: str) -> None:
        self.steps.append(line)

    def to_dict(self) -> dict:
        """Plain data, for the JSON report."""
        out = dataclasses.asdict(self)
        out["steps"] = list(self.steps)
        return out


