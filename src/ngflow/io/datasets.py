"""Measured data for calibration: velocity profiles and homogeneous mu-I pairs, read from CSV + TOML.

Format
------
A dataset is a CSV table (any number of leading ``#`` comment lines, for provenance, then one header row of
column names, then numbers) described by a TOML table: a *sidecar* file next to it (``profile.toml`` for
``profile.csv``), or the same keys inline in a fit configuration (see ``docs/data-format.md``). The keys::

    kind = "profile"               # or "mu_I" (homogeneous pairs: columns inertial_number, mu)
    file = "profile.csv"           # relative to the TOML file
    name = "annular-R25"           # optional label (default: the file's stem)
    fit_weight = 1.0               # multiplies this dataset's squared residuals in a joint fit

    [geometry]                     # type and parameters, lengths in d unless [units] is given
    type = "annular"               # annular (radius) | planar (height, weight | weight_ratio)
    radius = 25                    #  | chute (width, weight | weight_ratio)
    wall_speed = 2.5               #  | stress_field (a, b, metric, fixed_end, optional wall_speed)

    [columns]                      # CSV column names; only position and velocity are required
    position = "x"                 # velocity, velocity_error (absolute), velocity_relative_error,
    velocity = "v"                 # mu, pressure, packing_fraction, weight (per point)

    [position]
    unit = "d"                     # d | R | H | W (fraction of the geometry's length) | m, cm, mm, um
    origin = "model"               # model | annular: axis, inner_wall | planar: moving_wall, fixed_wall
                                   #  | chute: centre, wall
    [velocity]
    unit = "model"                 # model | wall (v / V_wall) | centre (v / v(0)) | m/s, cm/s, mm/s
    boundary_velocity = "wall"     # "wall" | a number (velocity unit above) | "fit"
    relative_error = 0.02          # instead of an error column (default: unweighted, 1)

    [stress]
    source = "ideal"               # ideal (the geometry's formula) | measured (columns mu, pressure)
    exclude_walls = 0.0            # measured stress bins within this many d of a wall are not used

    [exclude]                      # rows left out of the fit (they stay in the exported table)
    walls = 0.0                    # within this many d of either wall; or driven_wall / fixed_wall
    min_velocity = 0.0             # creep slower than this (velocity unit above) is left out
    range = [lo, hi]               # keep only model coordinates in [lo, hi]

    [units]                        # only for dimensional data; numbers are SI, strings carry a unit
    grain_diameter = "2 mm"
    wall_pressure = "1600 Pa"      # N/m for 2D
    density = "2500 kg/m^3"        # 3D solid density (or grain_mass = "..." for 2D disks)
    gravity = "9.81 m/s^2"         # with packing_fraction or bulk_density, gives the weight w_g
    packing_fraction = 0.6

Model coordinates are those of :mod:`ngflow.geometries`: annular ``x = r/d``, planar ``x = y/d`` the depth below
the moving wall, chute ``x/d`` from the centre line. Velocities are in ``d sqrt(P_wall/m)`` (2D) or
``sqrt(P_wall/rho_s)`` (3D). Dimensional data is converted with the scales reported in
:class:`Conversion`: lengths by ``d``, velocities by ``d sqrt(P_wall/m)`` (2D) or ``sqrt(P_wall/rho_s)`` (3D),
and the weight ``w_g = 4 m g phi / (pi d P_wall)`` (2D, the paper's definition) or
``w_g = phi rho_s g d / P_wall`` (3D).

Reference: Kamrin & Koval, PRL 108, 178301 (2012): boundary values use the velocity of the material next to
the driving wall, not the wall's own.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import logging
import math
import os
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ..errors import InputError, check_choice, check_int, check_real
from ..cases import AnnularShear, FlowCase, FluidityBC, PlanarShear, StressField, VerticalChute
from ..rheology import Material

__all__ = [
    "Conversion",
    "ProfileDataset",
    "MuIDataset",
    "read_dataset",
    "dataset_from_spec",
    "parse_quantity",
    "read_table",
]

log = logging.getLogger(__name__)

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

_GEOMETRY_LENGTH = {"annular": "R", "planar": "H", "chute": "W"}
_ORIGINS = {
    "annular": ("model", "axis", "inner_wall"),
    "planar": ("model", "moving_wall", "fixed_wall"),
    "chute": ("model", "centre", "wall"),
    "stress_field": ("model",),
}
_PROFILE_COLUMNS = ("position", "velocity", "velocity_error", "velocity_relative_error", "mu", "pressure",
                    "packing_fraction", "weight")
_MUI_COLUMNS = ("inertial_number", "mu", "mu_error", "weight")


# ---------------------------------------------------------------------------------------------------------
# units
# ---------------------------------------------------------------------------------------------------------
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
        _check_keys(spec, ("grain_diameter", "wall_pressure", "density", "grain_mass", "gravity",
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


# ---------------------------------------------------------------------------------------------------------
# tables
# ---------------------------------------------------------------------------------------------------------
def read_table(path) -> dict[str, np.ndarray]:
    """Read a numeric CSV: leading ``#`` lines are comments, then a header row, then numbers.

    Returns a dict of column name -> float array. Empty cells are NaN. Raises :class:`InputError` naming the
    file, line and column for anything else.
    """
    path = os.fspath(path)
    text = read_text(path, "data file")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{path}: no header row (only comments or empty)")
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header) or any(not h for h in header):
        raise InputError(f"{path}: the header row must name every column once, got {rows[0]!r}")
    if len(rows) < 2:
        raise InputError(f"{path}: no data rows")
    cols: dict[str, list[float]] = {h: [] for h in header}
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(f"{path}: data row {i - 1} has {len(row)} fields, the header has {len(header)}")
        for h, cell in zip(header, row):
            cell = cell.strip()
            if cell == "":
                cols[h].append(math.nan)
                continue
            try:
                cols[h].append(float(cell))
            except ValueError:
                raise InputError(f"{path}: data row {i - 1}, column {h!r}: not a number: {cell!r}") from None
    return {h: np.asarray(v, dtype=float) for h, v in cols.items()}


def read_text(path, what: str) -> str:
    """The text of a UTF-8 file (a leading byte-order mark is dropped); a missing file or bytes that are not
    UTF-8 are an :class:`InputError` naming ``what``, the file and the line."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        raise InputError(f"{what} not found: {path}") from None
    except IsADirectoryError:
        raise InputError(f"{what} {path} is a folder, not a file") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise InputError(f"{path}: line {line} is not valid UTF-8 text (byte {data[exc.start]:#04x}); save the "
                         "file as UTF-8") from None


def _table(spec: dict, key: str, where: str | None = None) -> dict:
    """``spec[key]`` as a (copied) dict, ``{}`` when absent; anything but a table is an :class:`InputError`."""
    value = spec.get(key, {})
    if not isinstance(value, dict):
        name = where or key
        raise InputError(f"{name} must be a table ([{name}] with its keys), got {type(value).__name__} "
                         f"{value!r}")
    return dict(value)


def _check_keys(spec: dict, allowed, where: str) -> None:
    if not isinstance(spec, dict):
        raise InputError(f"{where} must be a table, got {type(spec).__name__}")
    unknown = sorted(set(spec) - set(allowed))
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(allowed)}")


def _column(table: dict, name: str, field_name: str, path: str, required: bool) -> np.ndarray | None:
    if name is None:
        if required:
            raise InputError(f"columns.{field_name} is required")
        return None
    if name not in table:
        raise InputError(f"{path}: columns.{field_name} names column {name!r}, not in the file "
                         f"(columns: {', '.join(table)})")
    values = table[name]
    if not np.all(np.isfinite(values)):
        bad = int(np.flatnonzero(~np.isfinite(values))[0]) + 1
        raise InputError(f"{path}: column {name!r} ({field_name}) has a missing or non-finite value in data "
                         f"row {bad}")
    return values


# ---------------------------------------------------------------------------------------------------------
# a flow case with sampled (measured) stresses
# ---------------------------------------------------------------------------------------------------------
class _Interpolant:
    """PCHIP through samples, continued linearly from the end samples out to the walls (clipped at ``low``)."""

    def __init__(self, x, y, low=-np.inf):
        self.low = low
        from scipy.interpolate import PchipInterpolator

        self.x = np.asarray(x, dtype=float)
        self.y = np.asarray(y, dtype=float)
        self.f = PchipInterpolator(self.x, self.y, extrapolate=False)
        self.slope_lo = (self.y[1] - self.y[0]) / (self.x[1] - self.x[0])
        self.slope_hi = (self.y[-1] - self.y[-2]) / (self.x[-1] - self.x[-2])

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        out = np.asarray(self.f(x), dtype=float)
        lo, hi = x < self.x[0], x > self.x[-1]
        out = np.where(lo, self.y[0] + self.slope_lo * (x - self.x[0]), out)
        return np.maximum(np.where(hi, self.y[-1] + self.slope_hi * (x - self.x[-1]), out), self.low)


# ---------------------------------------------------------------------------------------------------------
# datasets
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ProfileDataset:
    """A measured steady velocity profile in the model's dimensionless units, ready to compare with a solve.

    Attributes
    ----------
    name : str
    geometry : {"annular", "planar", "chute", "stress_field"}
    parameters : dict
        Dimensionless geometry parameters (``radius``; ``height``, ``weight``; ``width``, ``weight``; or
        ``a``, ``b``, ``metric``, ``fixed_end``) and ``wall_speed`` where the flow is driven by a wall.
    x : ndarray, shape (n,)
        Model coordinate of every row (see the module docstring).
    velocity : ndarray, shape (n,)
        Measured velocity, in the unit ``velocity_unit`` (``"model"``, ``"wall"`` or ``"centre"``).
    velocity_unit : str
    sigma : ndarray, shape (n,)
        Uncertainty of ``ln v`` (relative velocity error); ones when none was given.
    point_weight : ndarray, shape (n,)
        Multiplies each squared residual (default ones).
    included : ndarray of bool, shape (n,)
        Rows used in the fit, after the exclusion rules; ``exclusion`` gives the reason for the others.
    exclusion : tuple of str
        ``""`` for included rows, else why the row was left out.
    boundary_velocity : "wall" or float or "fit"
        Speed of the material next to the driving wall, in ``velocity_unit``; ``"wall"`` means the wall's own.
    stress_source : {"ideal", "measured"}
    mu, pressure, packing_fraction : ndarray or None
        Measured columns, when given (``pressure`` in ``P_wall`` units).
    stress_mask : ndarray of bool or None
        Rows whose measured stress is used (the others touch a wall).
    fit_weight : float
        Multiplies the dataset's squared residuals in a joint fit.
    conversion : Conversion or None
        Present when the data was dimensional.
    source : str
        The file read.
    """

    name: str
    geometry: str
    parameters: dict
    x: np.ndarray
    velocity: np.ndarray
    velocity_unit: str = "model"
    sigma: np.ndarray | None = None
    point_weight: np.ndarray | None = None
    included: np.ndarray | None = None
    exclusion: tuple = ()
    boundary_velocity: Any = "wall"
    stress_source: str = "ideal"
    mu: np.ndarray | None = None
    pressure: np.ndarray | None = None
    packing_fraction: np.ndarray | None = None
    stress_mask: np.ndarray | None = None
    fit_weight: float = 1.0
    conversion: Conversion | None = None
    source: str = ""
    bc: tuple = ("local", "local")

    kind: ClassVar[str] = "profile"

    def __post_init__(self):
        check_choice("geometry.type", self.geometry, tuple(_ORIGINS))
        check_choice("velocity.unit", self.velocity_unit, ("model", "wall", "centre"))
        check_choice("stress.source", self.stress_source, ("ideal", "measured"))
        x = np.asarray(self.x, dtype=float)
        v = np.asarray(self.velocity, dtype=float)
        if x.ndim != 1 or x.shape != v.shape or x.size < 1:
            raise InputError("position and velocity must be 1D columns of the same length >= 1")
        n = x.size
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "velocity", v)
        object.__setattr__(self, "fit_weight", check_real("fit_weight", self.fit_weight, low=0.0))
        for attr, default in (("sigma", 1.0), ("point_weight", 1.0)):
            arr = np.full(n, default) if getattr(self, attr) is None else np.asarray(getattr(self, attr), float)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise InputError(f"{attr} must be finite and > 0 for every row")
            object.__setattr__(self, attr, arr)
        if self.included is None:
            object.__setattr__(self, "included", np.ones(n, dtype=bool))
            object.__setattr__(self, "exclusion", ("",) * n)
        a, b = self.interval()
        tol = 1e-9 * max(1.0, abs(a), abs(b))
        outside = (x < a - tol) | (x > b + tol)
        if np.any(outside):
            i = int(np.flatnonzero(outside)[0])
            raise InputError(f"{self.name}: position {x[i]:g} (row {i + 1}) lies outside the geometry's "
                             f"interval [{a:g}, {b:g}] in d; check position.unit and position.origin")
        object.__setattr__(self, "x", np.clip(x, a, b))
        if self.velocity_unit == "wall" and "wall_speed" not in self.parameters:
            raise InputError("velocity.unit = 'wall' needs a wall-driven geometry with geometry.wall_speed")
        if self.velocity_unit == "centre" and self.geometry != "chute":
            raise InputError("velocity.unit = 'centre' is for the chute (velocity over the centre-line value)")
        bv = self.boundary_velocity
        if not (isinstance(bv, str) and bv in ("wall", "fit")):
            bv = check_real("velocity.boundary_velocity", bv, low=0.0)
            object.__setattr__(self, "boundary_velocity", bv)
        if bv != "wall" and "wall_speed" not in self.parameters:
            raise InputError("velocity.boundary_velocity applies to wall-driven flows (geometry.wall_speed); "
                             f"{self.geometry} without a wall speed has no driving wall")
        if self.stress_source == "measured" and self.mu is None:
            raise InputError("stress.source = 'measured' needs columns.mu (and optionally columns.pressure)")
        if self.geometry == "stress_field" and self.stress_source != "measured":
            raise InputError("geometry.type = 'stress_field' needs the measured stress: columns.mu and "
                             "stress.source = 'measured'")

    # -- geometry -----------------------------------------------------------------------------------------
    def interval(self) -> tuple[float, float]:
        """The model's interval in d (the chute's full width)."""
        p = self.parameters
        if self.geometry == "annular":
            return (p["radius"], 2.0 * p["radius"])
        if self.geometry == "planar":
            return (0.0, p["height"])
        if self.geometry == "chute":
            return (-p["width"] / 2.0, p["width"] / 2.0)
        return (p["a"], p["b"])

    def wall_distance(self) -> tuple[np.ndarray, np.ndarray]:
        """Distance in d of each row from the driving wall and from the fixed wall (both walls: chute)."""
        a, b = self.interval()
        da, db = self.x - a, b - self.x
        if self.geometry == "chute":
            near = np.minimum(da, db)
            return near, near
        fixed_b = self.parameters.get("fixed_end", "b") == "b"
        return (da, db) if fixed_b else (db, da)

    @property
    def driven(self) -> bool:
        """True when a wall speed drives the flow (so a boundary velocity applies)."""
        return "wall_speed" in self.parameters

    @property
    def fits_boundary_velocity(self) -> bool:
        return self.boundary_velocity == "fit"

    def nominal_boundary_velocity(self) -> float:
        """The wall's own speed in the dataset's velocity unit (1 for ``"wall"``)."""
        return 1.0 if self.velocity_unit == "wall" else float(self.parameters["wall_speed"])

    def model_wall_speed(self, boundary_velocity: float | None = None) -> float:
        """The wall speed the model is driven with: the material's boundary velocity, in model units."""
        bv = self.boundary_velocity if boundary_velocity is None else boundary_velocity
        if bv == "wall":
            return float(self.parameters["wall_speed"])
        if bv == "fit":
            raise InputError(f"{self.name}: the boundary velocity is fitted; pass its value")
        scale = float(self.parameters["wall_speed"]) if self.velocity_unit == "wall" else 1.0
        return float(bv) * scale

    def case(self, material: Material, boundary_velocity: float | None = None) -> FlowCase:
        """The flow case for ``material`` (and a boundary velocity, if it is fitted)."""
        p = self.parameters
        bc_a, bc_b = self.bc
        speed = self.model_wall_speed(boundary_velocity) if self.driven else None
        if self.stress_source == "measured":
            mu_f, p_f = self.stress_interpolants()
            a, b = self.interval()
            metric = "polar" if self.geometry == "annular" else p.get("metric", "cartesian")
            if self.geometry == "chute":
                return StressField(a=0.0, b=b, mu=mu_f, pressure_field=p_f, bc_a="symmetry", bc_b=bc_b,
                                   fixed_end="b", material=material)
            fixed = p.get("fixed_end", "b")
            if speed is None:
                return StressField(a=a, b=b, mu=mu_f, pressure_field=p_f, geometry_metric=metric,
                                   bc_a=bc_a, bc_b=bc_b, fixed_end=fixed, material=material)
            return StressField(a=a, b=b, mu=mu_f, pressure_field=p_f, wall_speed=speed, geometry_metric=metric,
                               fixed_end=fixed, material=material, bc_a=bc_a, bc_b=bc_b)
        if self.geometry == "annular":
            return AnnularShear(radius=p["radius"], wall_speed=speed, material=material,
                                inner_wall=bc_a, outer_wall=bc_b)
        if self.geometry == "planar":
            return PlanarShear(height=p["height"], weight=p["weight"], wall_speed=speed, material=material,
                               top_wall=bc_a, bottom_wall=bc_b)
        return VerticalChute(width=p["width"], weight=p["weight"], material=material, wall=bc_b)

    def stress_interpolants(self):
        """Measured ``mu(x)`` and ``P(x)`` through the rows of ``stress_mask``; the chute's folded to ``|x|``."""
        mask = self.stress_mask if self.stress_mask is not None else np.ones(self.x.size, bool)
        x = self.x[mask]
        mu = self.mu[mask]
        p = np.ones_like(mu) if self.pressure is None else self.pressure[mask]
        if self.geometry == "chute":
            x = np.abs(x)
        order = np.argsort(x, kind="stable")
        x, mu, p = x[order], mu[order], p[order]
        ux, inv = np.unique(x, return_inverse=True)
        if ux.size < 4:
            raise InputError(f"{self.name}: the measured stress needs >= 4 distinct positions away from the "
                             f"walls (stress.exclude_walls), got {ux.size}")
        mu_u = np.bincount(inv, weights=mu) / np.bincount(inv)
        p_u = np.bincount(inv, weights=p) / np.bincount(inv)
        return _Interpolant(ux, mu_u, low=0.0), _Interpolant(ux, p_u)

    def to_dict(self) -> dict:
        """A summary (not the table), for reports."""
        return {"name": self.name, "kind": self.kind, "geometry": self.geometry, "parameters": self.parameters,
                "velocity_unit": self.velocity_unit, "rows": int(self.x.size),
                "included": int(np.count_nonzero(self.included)),
                "excluded": {r: int(sum(1 for e in self.exclusion if e == r)) for r in sorted(set(self.exclusion))
                             if r},
                "boundary_velocity": self.boundary_velocity, "stress": self.stress_source,
                "fit_weight": self.fit_weight, "source": self.source,
                "conversion": None if self.conversion is None else self.conversion.to_dict()}


@dataclass(frozen=True, eq=False)
class MuIDataset:
    """Homogeneous steady shear data: pairs ``(I, mu)`` to compare with the local law ``mu = mu_s + b I``.

    Attributes
    ----------
    name : str
    inertial_number, mu : ndarray, shape (n,)
    sigma : ndarray, shape (n,)
        Uncertainty of ``mu`` (ones when none was given).
    point_weight, included, exclusion, fit_weight, source
        As for :class:`ProfileDataset`.
    """

    name: str
    inertial_number: np.ndarray
    mu: np.ndarray
    sigma: np.ndarray | None = None
    point_weight: np.ndarray | None = None
    included: np.ndarray | None = None
    exclusion: tuple = ()
    fit_weight: float = 1.0
    source: str = ""

    kind: ClassVar[str] = "mu_I"

    def __post_init__(self):
        i = np.asarray(self.inertial_number, float)
        mu = np.asarray(self.mu, float)
        if i.ndim != 1 or i.shape != mu.shape or i.size < 1:
            raise InputError("inertial_number and mu must be 1D columns of the same length >= 1")
        if np.any(i < 0):
            raise InputError(f"{self.name}: inertial_number must be >= 0")
        object.__setattr__(self, "inertial_number", i)
        object.__setattr__(self, "mu", mu)
        object.__setattr__(self, "fit_weight", check_real("fit_weight", self.fit_weight, low=0.0))
        n = i.size
        for attr in ("sigma", "point_weight"):
            arr = np.ones(n) if getattr(self, attr) is None else np.asarray(getattr(self, attr), float)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise InputError(f"{attr} must be finite and > 0 for every row")
            object.__setattr__(self, attr, arr)
        if self.included is None:
            object.__setattr__(self, "included", np.ones(n, dtype=bool))
            object.__setattr__(self, "exclusion", ("",) * n)

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "rows": int(self.mu.size),
                "included": int(np.count_nonzero(self.included)), "fit_weight": self.fit_weight,
                "source": self.source}


# ---------------------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------------------
_TOP_KEYS = ("kind", "file", "name", "fit_weight", "dimension", "geometry", "columns", "position", "velocity",
             "stress", "exclude", "units", "walls", "path")


def load_toml(path, what: str) -> dict:
    """Read a TOML file; a missing or malformed file is an :class:`InputError` naming ``what`` and the path."""
    text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None


def read_dataset(path, dimension: int | None = None, overrides: dict | None = None):
    """Read a dataset from its TOML sidecar (or from the CSV, finding ``<stem>.toml`` beside it).

    Parameters
    ----------
    path : str or path-like
        The ``.toml`` sidecar, or the ``.csv`` file with a sidecar of the same stem.
    dimension : {2, 3}, optional
        The material's dimension, needed only to convert dimensional data (default: the sidecar's
        ``dimension`` key).
    overrides : dict, optional
        Keys that replace the sidecar's (tables are merged one level deep), e.g. from a fit configuration.

    Returns
    -------
    ProfileDataset or MuIDataset
    """
    path = os.fspath(path)
    if path.endswith(".csv"):
        path = path[:-4] + ".toml"
    spec = load_toml(path, "dataset description")
    for key, value in (overrides or {}).items():
        if isinstance(value, dict) and isinstance(spec.get(key), dict):
            spec[key] = {**spec[key], **value}
        else:
            spec[key] = value
    try:
        return dataset_from_spec(spec, base_dir=os.path.dirname(os.path.abspath(path)), dimension=dimension)
    except InputError as exc:
        if overrides:   # the caller names the keys it overrode and this file together
            raise
        raise InputError(f"{path}: {exc}") from None


def dataset_from_spec(spec: dict, base_dir: str = ".", dimension: int | None = None):
    """Build a dataset from a parsed TOML table (the keys of the module docstring).

    ``path`` (a sidecar to start from, its keys overridden by the others) is accepted too, as in a fit
    configuration's ``[[dataset]]`` entries. Relative file names are taken from ``base_dir``.
    """
    _check_keys(spec, _TOP_KEYS, "dataset")
    if "dimension" in spec:
        check_int("dimension", spec["dimension"], low=2, high=3)
    if "path" in spec:
        rest = {k: v for k, v in spec.items() if k != "path"}
        sidecar = os.path.join(base_dir, _file_name(spec, "path"))
        return read_dataset(sidecar, dimension=dimension, overrides=rest)
    kind = spec.get("kind", "profile")
    check_choice("kind", kind, ("profile", "mu_I"))
    if "file" not in spec:
        raise InputError("dataset: 'file' (the CSV table) is required")
    file = os.path.join(base_dir, _file_name(spec, "file"))
    name = str(spec.get("name", os.path.splitext(os.path.basename(file))[0]))
    columns = _table(spec, "columns")
    for key, column in columns.items():
        if not isinstance(column, str):
            raise InputError(f"columns.{key} must be the name of a CSV column (a string), got {column!r}")
    table = read_table(file)
    fit_weight = spec.get("fit_weight", 1.0)
    if kind == "mu_I":
        return _mu_i_dataset(spec, table, columns, name, file, fit_weight)
    return _profile_dataset(spec, table, columns, name, file, fit_weight, dimension)


def _file_name(spec: dict, key: str) -> str:
    value = spec[key]
    if not isinstance(value, str) or not value:
        raise InputError(f"{key} must be a file name (a string), got {value!r}")
    return value


def _mu_i_dataset(spec, table, columns, name, file, fit_weight):
    _check_keys(columns, _MUI_COLUMNS, "columns")
    for key in ("geometry", "position", "velocity", "stress", "units"):
        if key in spec:
            raise InputError(f"dataset {name}: [{key}] does not apply to kind = 'mu_I'")
    i = _column(table, columns.get("inertial_number", "I"), "inertial_number", file, True)
    mu = _column(table, columns.get("mu", "mu"), "mu", file, True)
    sigma = _column(table, columns.get("mu_error"), "mu_error", file, False)
    weight = _column(table, columns.get("weight"), "weight", file, False)
    excl = _table(spec, "exclude")
    _check_keys(excl, ("range",), "exclude")
    reasons = [""] * i.size
    if "range" in excl:
        lo, hi = _range(excl["range"], "exclude.range")
        for k in np.flatnonzero((i < lo) | (i > hi)):
            reasons[k] = "outside exclude.range"
    included = np.array([r == "" for r in reasons])
    return MuIDataset(name=name, inertial_number=i, mu=mu, sigma=sigma, point_weight=weight, included=included,
                      exclusion=tuple(reasons), fit_weight=fit_weight, source=file)


def _range(value, name):
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        raise InputError(f"{name} must be [low, high], got {value!r}")
    lo, hi = check_real(f"{name}[0]", value[0]), check_real(f"{name}[1]", value[1])
    if not hi > lo:
        raise InputError(f"{name} needs high > low, got {value!r}")
    return lo, hi


_GEOMETRY_KEYS = {
    "annular": ("type", "radius", "wall_speed"),
    "planar": ("type", "height", "weight", "weight_ratio", "wall_speed"),
    "chute": ("type", "width", "weight", "weight_ratio"),
    "stress_field": ("type", "a", "b", "metric", "fixed_end", "wall_speed"),
}


def _geometry(spec: dict, conv: Conversion | None) -> dict:
    if "type" not in spec:
        raise InputError("geometry.type is required: one of " + ", ".join(_GEOMETRY_KEYS))
    kind = spec["type"]
    check_choice("geometry.type", kind, tuple(_GEOMETRY_KEYS))
    _check_keys(spec, _GEOMETRY_KEYS[kind], f"geometry ({kind})")

    def length(key):
        if key not in spec:
            raise InputError(f"geometry.{key} is required for {kind}")
        if conv is not None:
            return conv.length(spec[key], f"geometry.{key}")
        if isinstance(spec[key], str):
            raise InputError(f"geometry.{key} = {spec[key]!r} has a unit but the dataset has no [units] table")
        return check_real(f"geometry.{key}", spec[key], low=0.0)

    out: dict[str, Any] = {}
    if kind == "annular":
        out["radius"] = length("radius")
    elif kind in ("planar", "chute"):
        key = "height" if kind == "planar" else "width"
        out[key] = length(key)
        given = [k for k in ("weight", "weight_ratio") if k in spec]
        if len(given) > 1:
            raise InputError("give one of geometry.weight (w_g) or geometry.weight_ratio (w_g * length)")
        if given == ["weight"]:
            out["weight"] = check_real("geometry.weight", spec["weight"], low=0.0, low_open=kind == "chute")
        elif given == ["weight_ratio"]:
            ratio = check_real("geometry.weight_ratio", spec["weight_ratio"], low=0.0)
            out["weight"] = ratio / out[key]
        elif conv is not None and conv.weight is not None:
            out["weight"] = conv.weight
        elif kind == "planar":
            out["weight"] = 0.0
        else:
            raise InputError("geometry.weight (or weight_ratio, or units.gravity) is required for the chute")
    else:
        out["a"] = check_real("geometry.a", spec.get("a"))
        out["b"] = check_real("geometry.b", spec.get("b"))
        if not out["b"] > out["a"]:
            raise InputError(f"geometry.b must exceed geometry.a, got a = {out['a']:g}, b = {out['b']:g}")
        out["metric"] = spec.get("metric", "cartesian")
        check_choice("geometry.metric", out["metric"], ("cartesian", "polar"))
        out["fixed_end"] = spec.get("fixed_end", "b")
        check_choice("geometry.fixed_end", out["fixed_end"], ("a", "b"))
    if "wall_speed" in spec:
        if conv is not None:
            out["wall_speed"] = conv.speed(spec["wall_speed"], "geometry.wall_speed")
        elif isinstance(spec["wall_speed"], str):
            raise InputError("geometry.wall_speed has a unit but the dataset has no [units] table")
        else:
            out["wall_speed"] = check_real("geometry.wall_speed", spec["wall_speed"], low=0.0)
    elif kind in ("annular", "planar"):
        raise InputError(f"geometry.wall_speed is required for {kind}")
    return out


def _profile_dataset(spec, table, columns, name, file, fit_weight, dimension):
    _check_keys(columns, _PROFILE_COLUMNS, "columns")
    dim = spec.get("dimension", dimension)
    conv = None
    if "units" in spec:
        if dim is None:
            raise InputError(f"dataset {name}: dimensional data ([units]) needs the dimension (2 or 3): set "
                             "'dimension' in the dataset or fit with a material")
        dim = check_int("dimension", dim, low=2, high=3)
        conv = Conversion.from_spec(_table(spec, "units"), dim)
    geo_spec = _table(spec, "geometry")
    geo = _geometry(geo_spec, conv)
    kind = geo_spec["type"]

    pos_spec = _table(spec, "position")
    _check_keys(pos_spec, ("unit", "origin"), "position")
    vel_spec = _table(spec, "velocity")
    _check_keys(vel_spec, ("unit", "boundary_velocity", "relative_error"), "velocity")
    stress_spec = _table(spec, "stress")
    _check_keys(stress_spec, ("source", "exclude_walls"), "stress")
    excl = _table(spec, "exclude")
    _check_keys(excl, ("walls", "driven_wall", "fixed_wall", "min_velocity", "range"), "exclude")
    walls = _table(spec, "walls")
    _check_keys(walls, ("driven", "fixed"), "walls")
    bc = tuple(_wall_condition(walls, key) for key in ("driven", "fixed"))

    raw_x = _column(table, columns.get("position", "x"), "position", file, True)
    raw_v = _column(table, columns.get("velocity", "v"), "velocity", file, True)
    x = _position(raw_x, pos_spec, kind, geo, conv)
    v, vunit = _velocity(raw_v, vel_spec.get("unit", "model"), conv)

    verr = _column(table, columns.get("velocity_error"), "velocity_error", file, False)
    vrel = _column(table, columns.get("velocity_relative_error"), "velocity_relative_error", file, False)
    if verr is not None and vrel is not None:
        raise InputError("give one of columns.velocity_error or columns.velocity_relative_error")
    if "relative_error" in vel_spec and (verr is not None or vrel is not None):
        raise InputError("give velocity.relative_error or an error column, not both")
    sigma = None
    if verr is not None:  # same unit as the velocity column, so the ratio is unit-free
        with np.errstate(divide="ignore", invalid="ignore"):
            sigma = np.abs(verr / raw_v)
    elif vrel is not None:
        sigma = np.abs(vrel)
    elif "relative_error" in vel_spec:
        sigma = np.full(v.size, check_real("velocity.relative_error", vel_spec["relative_error"], low=0.0))

    bv = vel_spec.get("boundary_velocity", "wall")
    if isinstance(bv, str) and bv not in ("wall", "fit"):
        if conv is None:
            raise InputError("velocity.boundary_velocity must be 'wall', 'fit' or a number, got " + repr(bv))
        bv = conv.speed(bv, "velocity.boundary_velocity")

    weight = _column(table, columns.get("weight"), "weight", file, False)
    mu = _column(table, columns.get("mu"), "mu", file, False)
    pressure = _column(table, columns.get("pressure"), "pressure", file, False)
    if pressure is not None and np.any(pressure <= 0):
        raise InputError(f"{file}: the pressure column must be > 0 (in P_wall units)")
    phi = _column(table, columns.get("packing_fraction"), "packing_fraction", file, False)
    source = stress_spec.get("source", "measured" if kind == "stress_field" else "ideal")

    params = dict(geo)
    draft = ProfileDataset(name=name, geometry=kind, parameters=params, x=x, velocity=v, velocity_unit=vunit,
                           mu=mu, pressure=pressure, stress_source=source, boundary_velocity=bv)
    to_driven, to_fixed = draft.wall_distance()

    # exclusion rules, in order; the first that applies is the reason reported
    reasons = [""] * x.size

    def drop(mask, why):
        for k in np.flatnonzero(mask):
            if not reasons[k]:
                reasons[k] = why

    drop(~(v > 0), "velocity <= 0 (no logarithm)")
    both = check_real("exclude.walls", excl.get("walls", 0.0), low=0.0, low_open=False)
    near_d = check_real("exclude.driven_wall", excl.get("driven_wall", both), low=0.0, low_open=False)
    near_f = check_real("exclude.fixed_wall", excl.get("fixed_wall", both), low=0.0, low_open=False)
    drop(to_driven < near_d, "near the driving wall")
    drop(to_fixed < near_f, "near the fixed wall")
    if "min_velocity" in excl:
        vmin = excl["min_velocity"]
        if isinstance(vmin, str):
            if conv is None:
                raise InputError("exclude.min_velocity has a unit but the dataset has no [units] table")
            vmin = conv.speed(vmin, "exclude.min_velocity")
        vmin = check_real("exclude.min_velocity", vmin, low=0.0, low_open=False)
        drop(v < vmin, "below exclude.min_velocity")
    if "range" in excl:
        lo, hi = _range(excl["range"], "exclude.range")
        drop((x < lo) | (x > hi), "outside exclude.range")
    included = np.array([r == "" for r in reasons])

    stress_mask = None
    if source == "measured":
        gap = check_real("stress.exclude_walls", stress_spec.get("exclude_walls", 0.0), low=0.0, low_open=False)
        stress_mask = (to_driven >= gap) & (to_fixed >= gap)
    if kind == "stress_field" and geo.get("fixed_end") == "a":
        bc = bc[::-1]
    if sigma is not None and np.any(~np.isfinite(sigma[included]) | (sigma[included] <= 0)):
        raise InputError(f"{file}: velocity uncertainties must be finite and > 0 on every included row")
    if sigma is not None:
        sigma = np.where(np.isfinite(sigma) & (sigma > 0), sigma, 1.0)
    return ProfileDataset(name=name, geometry=kind, parameters=params, x=x, velocity=v, velocity_unit=vunit,
                          sigma=sigma, point_weight=weight, included=included, exclusion=tuple(reasons),
                          boundary_velocity=bv, stress_source=source, mu=mu, pressure=pressure,
                          packing_fraction=phi, stress_mask=stress_mask, fit_weight=fit_weight,
                          conversion=conv, source=file, bc=bc)


def _wall_condition(walls: dict, key: str):
    """``walls.<key>`` checked now (a bad value would otherwise make every model solve fail in a fit)."""
    value = walls.get(key, "local")
    try:
        FluidityBC.parse(value)
    except InputError as exc:
        raise InputError(f"walls.{key} must be \"local\", \"zero_flux\" or a fluidity value >= 0: {exc}") from None
    return value


def _position(raw, spec, kind, geo, conv):
    """Data positions -> the model coordinate of the geometry, in d."""
    unit = spec.get("unit", "d")
    origin = spec.get("origin", "model")
    if not isinstance(unit, str):
        raise InputError(f"position.unit must be 'd', 'R', 'H', 'W' or one of {', '.join(UNITS['length'])}; "
                         f"got {unit!r}")
    check_choice(f"position.origin (for {kind})", origin, _ORIGINS[kind])
    geo_len = {"annular": geo.get("radius"), "planar": geo.get("height"), "chute": geo.get("width")}.get(kind)
    if unit == "d":
        x = raw.astype(float)
    elif unit in ("R", "H", "W"):
        if _GEOMETRY_LENGTH.get(kind) != unit:
            raise InputError(f"position.unit = {unit!r} does not apply to {kind}; use "
                             f"{_GEOMETRY_LENGTH.get(kind, 'd')!r}, 'd' or a length unit")
        x = raw * geo_len
    elif unit in UNITS["length"]:
        if conv is None:
            raise InputError(f"position.unit = {unit!r} is dimensional: the dataset needs a [units] table")
        x = raw * UNITS["length"][unit] / conv.grain_diameter
        conv._log(f"positions: {unit} / d ({conv.grain_diameter:.6g} m)")
    else:
        raise InputError(f"position.unit must be 'd', 'R', 'H', 'W' or one of {', '.join(UNITS['length'])}; "
                         f"got {unit!r}")
    if kind == "annular" and origin == "inner_wall":
        x = x + geo["radius"]
    elif kind == "planar" and origin == "fixed_wall":
        x = geo["height"] - x
    elif kind == "chute" and origin == "wall":
        x = x - geo["width"] / 2.0
    return x


def _velocity(raw, unit, conv):
    if not isinstance(unit, str):
        raise InputError(f"velocity.unit must be 'model', 'wall', 'centre' or one of "
                         f"{', '.join(UNITS['velocity'])}; got {unit!r}")
    if unit in ("model", "wall", "centre"):
        return raw.astype(float), unit
    if unit in UNITS["velocity"]:
        if conv is None:
            raise InputError(f"velocity.unit = {unit!r} is dimensional: the dataset needs a [units] table")
        conv._log(f"velocities: {unit} / {conv.velocity_scale:.6g} m/s")
        return raw * UNITS["velocity"][unit] / conv.velocity_scale, "model"
    raise InputError(f"velocity.unit must be 'model', 'wall', 'centre' or one of {', '.join(UNITS['velocity'])};"
                     f" got {unit!r}")
