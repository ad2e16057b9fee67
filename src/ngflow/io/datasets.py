"""The data model of calibration: measured velocity profiles and homogeneous mu-I pairs, in model units.

A :class:`ProfileDataset` holds a measured steady profile ready to compare with a solve: model coordinates,
velocities, uncertainties, which rows are fitted and why the others are not, and the flow it was measured in.
The flow's facts (its interval, mirror symmetry, wall fields, how a case is built) are read from the case
class registered in :data:`ngflow.cases.GEOMETRIES` under the dataset's ``geometry`` (``"stress_field"`` and
``"stress-field"`` name the same class). A :class:`MuIDataset` holds pairs ``(I, mu)``.

Reading and writing the file format (CSV + TOML sidecar) is :mod:`ngflow.io.spec` (its functions are also
in :mod:`ngflow.io`); :class:`Conversion`, :func:`parse_quantity`, :func:`read_table` and ``tomllib`` stay
importable from here.

Reference: Kamrin & Koval, PRL 108, 178301 (2012): boundary values use the velocity of the material next to
the driving wall, not the wall's own.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np

from ..cases import GEOMETRIES, FlowCase, StressField
from ..errors import InputError, check_choice, check_real
from ..rheology import Material
from .tables import read_table
from .toml import tomllib
from .units import Conversion, parse_quantity

__all__ = [
    "Conversion",
    "ProfileDataset",
    "MuIDataset",
    "parse_quantity",
    "read_table",
    "geometry_class",
    "geometry_types",
    "tomllib",
]

# ---------------------------------------------------------------------------------------------------------
# the flow a dataset was measured in
# ---------------------------------------------------------------------------------------------------------
def geometry_types() -> tuple[str, ...]:
    """The dataset spelling of every registered flow case (``"stress_field"`` for ``"stress-field"``)."""
    return tuple(name.replace("-", "_") for name in GEOMETRIES)


def geometry_class(name: str) -> type:
    """The case class registered under a dataset's ``geometry.type`` (``-`` or ``_`` alike).

    Raises
    ------
    InputError
        Naming ``geometry.type`` and the registered types.
    """
    if isinstance(name, str):
        for key in (name, name.replace("_", "-")):
            if key in GEOMETRIES:
                return GEOMETRIES[key]
    return check_choice("geometry.type", name, geometry_types())   # raises: not a registered type


@dataclass(frozen=True)
class MeasuredFields:
    """What only a dataset needs to know about a case class, beyond the class's own facts.

    Attributes
    ----------
    measured : tuple of str
        Case fields a dataset fills from its measured columns (so the case needs ``stress.source = "measured"``).
    renamed : dict of str -> str
        ``[geometry]`` key -> case field, where the file format's name differs from the field's.
    choices : dict of str -> tuple
        Allowed values of the case's text fields.
    """

    measured: tuple = ()
    renamed: dict = field(default_factory=dict)
    choices: dict = field(default_factory=dict)


#: Per case class: only the dataset-specific facts; everything else is read from the class.
DATASET_FACTS = {
    StressField: MeasuredFields(measured=("mu", "pressure_field"), renamed={"metric": "geometry_metric"},
                                choices={"geometry_metric": ("cartesian", "polar"), "fixed_end": ("a", "b")}),
}


def dataset_facts(cls) -> MeasuredFields:
    """The :class:`MeasuredFields` of a case class (empty for a class that needs none)."""
    return DATASET_FACTS.get(cls, MeasuredFields())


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
def _row_defaults(dataset, n: int) -> None:
    """Check the per-row columns every dataset has and fill their defaults: the weight of the dataset,
    errors and weights (1 per row), and the inclusion mask (every row fitted)."""
    object.__setattr__(dataset, "fit_weight", check_real("fit_weight", dataset.fit_weight, low=0.0))
    for attr in ("sigma", "point_weight"):
        value = getattr(dataset, attr)
        arr = np.ones(n) if value is None else np.asarray(value, float)
        if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise InputError(f"{attr} must be finite and > 0 for every row")
        object.__setattr__(dataset, attr, arr)
    if dataset.included is None:
        object.__setattr__(dataset, "included", np.ones(n, dtype=bool))
        object.__setattr__(dataset, "exclusion", ("",) * n)


@dataclass(frozen=True, eq=False)
class ProfileDataset:
    """A measured steady velocity profile in the model's dimensionless units, ready to compare with a solve.

    Attributes
    ----------
    name : str
    geometry : str
        A registered flow case (:func:`geometry_types`: ``"annular"``, ``"planar"``, ``"chute"``,
        ``"stress_field"``, ...); normalised to its dataset spelling.
    parameters : dict
        Dimensionless geometry parameters, by the ``[geometry]`` keys: the case class's fields (``radius``;
        ``height``, ``weight``; ``width``, ``weight``; or ``a``, ``b``, ``metric``, ``fixed_end``) and
        ``wall_speed`` where the flow is driven by a wall.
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
    boundary_velocity : "wall" or float or "fit" or "measured"
        Speed of the material next to the driving wall, in ``velocity_unit``; ``"wall"`` means the wall's own,
        ``"measured"`` the velocity of the row nearest that wall (replaced by that number on construction).
    boundary_velocity_error : float or None
        Standard uncertainty of a prescribed or measured ``boundary_velocity`` (velocity unit): the boundary
        velocity is then fitted, with the prior residual ``(u - u_given) / error`` added to the fit.
    fixed_wall_velocity : float or "fit" or "measured"
        Slip speed of the material next to the fixed wall (the chute: next to both walls), in
        ``velocity_unit``; 0 (default) is no slip. The model profile is the sheared one plus this speed carried
        rigidly (a constant in Cartesian flows, ``u r / r_fixed`` in polar ones).
    fixed_wall_velocity_error : float or None
        As ``boundary_velocity_error``, for ``fixed_wall_velocity``.
    residual : {None, "log", "linear", "deficit"}
        This dataset's residual form (None: the fit's ``FitOptions.residual``). ``"deficit"`` (mirrored flows,
        the chute) compares ``ln(delta + f)`` with ``delta = 1 - v / v_cen`` the relative velocity deficit from
        the centre line (the paper's Fig. 3c).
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
    bc : tuple
        Fluidity conditions at the interval's ends ``a`` and ``b`` (``"local"``, ``"zero_flux"``, a value).
    provenance : dict
        Where the data came from (the sidecar's ``[provenance]`` table), carried to reports and written back.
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
    provenance: dict = field(default_factory=dict)
    boundary_velocity_error: float | None = None
    fixed_wall_velocity: Any = 0.0
    fixed_wall_velocity_error: float | None = None
    residual: str | None = None

    kind: ClassVar[str] = "profile"

    def __post_init__(self):
        cls = geometry_class(self.geometry)
        object.__setattr__(self, "geometry", cls.name.replace("-", "_"))
        check_choice("velocity.unit", self.velocity_unit, ("model", "wall", "centre"))
        check_choice("stress.source", self.stress_source, ("ideal", "measured"))
        x = np.asarray(self.x, dtype=float)
        v = np.asarray(self.velocity, dtype=float)
        if x.ndim != 1 or x.shape != v.shape or x.size < 1:
            raise InputError("position and velocity must be 1D columns of the same length >= 1")
        n = x.size
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "velocity", v)
        _row_defaults(self, n)
        a, b = self.interval()
        if not b > a:
            raise InputError(f"{self.name}: the geometry's interval needs b > a, got a = {a:g}, b = {b:g}")
        tol = 1e-9 * max(1.0, abs(a), abs(b))
        outside = (x < a - tol) | (x > b + tol)
        if np.any(outside):
            i = int(np.flatnonzero(outside)[0])
            raise InputError(f"{self.name}: position {x[i]:g} (row {i + 1}) lies outside the geometry's "
                             f"interval [{a:g}, {b:g}] in d; check position.unit and position.origin")
        object.__setattr__(self, "x", np.clip(x, a, b))
        if self.velocity_unit == "wall" and "wall_speed" not in self.parameters:
            raise InputError("velocity.unit = 'wall' needs a wall-driven geometry with geometry.wall_speed")
        if self.velocity_unit == "centre" and not cls.mirrored:
            raise InputError("velocity.unit = 'centre' is for a flow symmetric about its centre line, as the chute "
                             f"(velocity over the centre-line value); {self.geometry} is not")
        to_driven, to_fixed = self.wall_distance()
        bv = self.boundary_velocity
        if bv != "wall" and "wall_speed" not in self.parameters:
            raise InputError("velocity.boundary_velocity applies to wall-driven flows (geometry.wall_speed); "
                             f"{self.geometry} without a wall speed has no driving wall (a slip at its walls "
                             "is velocity.fixed_wall_velocity)")
        if bv == "measured":
            bv = float(v[int(np.argmin(to_driven))])
        if not (isinstance(bv, str) and bv in ("wall", "fit")):
            bv = check_real("velocity.boundary_velocity", bv, low=0.0)
        object.__setattr__(self, "boundary_velocity", bv)
        fv = self.fixed_wall_velocity
        if fv == "measured":
            fv = float(v[int(np.argmin(to_fixed))])
        if not (isinstance(fv, str) and fv == "fit"):
            fv = check_real("velocity.fixed_wall_velocity", fv, low=0.0, low_open=False)
        object.__setattr__(self, "fixed_wall_velocity", fv)
        for name, value in (("boundary_velocity", bv), ("fixed_wall_velocity", fv)):
            err = getattr(self, f"{name}_error")
            if err is None:
                continue
            err = check_real(f"velocity.{name}_error", err, low=0.0)
            object.__setattr__(self, f"{name}_error", err)
            if isinstance(value, str):
                raise InputError(f"velocity.{name}_error is the uncertainty of a given or measured "
                                 f"velocity.{name}; it cannot go with {value!r}")
            if not value > 0:
                raise InputError(f"velocity.{name} = {value:g} with an uncertainty is fitted in ln u: it "
                                 "must be > 0")
        if cls.mirrored and tuple(self.bc)[0] != "local":
            raise InputError(f"walls.driven (bc[0] = {tuple(self.bc)[0]!r}) does not apply to {self.geometry}: it "
                             "has no driving wall; its walls take walls.fixed (bc[1])")
        if self.residual is not None:
            check_choice("velocity.residual", self.residual, ("log", "linear", "deficit"))
            if self.residual == "deficit" and not cls.mirrored:
                raise InputError("velocity.residual = 'deficit' (1 - v / v_cen, the velocity deficit from the "
                                 f"centre line) is for flows symmetric about a centre line, as the chute; "
                                 f"{self.geometry} has none: use 'log' or 'linear'")
        if self.stress_source == "measured" and self.mu is None:
            raise InputError("stress.source = 'measured' needs columns.mu (and optionally columns.pressure)")
        if dataset_facts(cls).measured and self.stress_source != "measured":
            raise InputError(f"geometry.type = {self.geometry!r} needs the measured stress: columns.mu and "
                             "stress.source = 'measured'")

    # -- geometry -----------------------------------------------------------------------------------------
    @property
    def case_class(self) -> type:
        """The flow case class of :attr:`geometry` (from :data:`ngflow.cases.GEOMETRIES`)."""
        return geometry_class(self.geometry)

    def case_fields(self) -> dict:
        """:attr:`parameters` by the case class's field names (``metric`` -> ``geometry_metric``)."""
        renamed = dataset_facts(self.case_class).renamed
        return {renamed.get(k, k): v for k, v in self.parameters.items()}

    def interval(self) -> tuple[float, float]:
        """The measured interval in d: the case's own ``interval()`` for these parameters, unfolded for a flow
        solved on half of its width (the chute: ``[-W/2, W/2]``)."""
        cls = self.case_class
        # interval() reads only the case's fields: evaluated on the parameters, no material (or case) needed
        try:
            a, b = cls.interval(SimpleNamespace(**self.case_fields()))
        except AttributeError as exc:
            raise InputError(f"{self.name}: the {self.geometry} geometry needs the parameter "
                             f"{exc.name or exc}") from None
        return (2.0 * a - b, b) if cls.mirrored else (a, b)

    def wall_distance(self) -> tuple[np.ndarray, np.ndarray]:
        """Distance in d of each row from the driving wall and from the fixed wall (both walls: chute)."""
        a, b = self.interval()
        da, db = self.x - a, b - self.x
        if self.case_class.mirrored:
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
        """True when the driving wall's boundary velocity is a fitted quantity ("fit", or given with an error)."""
        return self.driven and (self.boundary_velocity == "fit" or self.boundary_velocity_error is not None)

    @property
    def fits_fixed_wall_velocity(self) -> bool:
        """True when the fixed wall's slip speed is fitted ("fit", or given with an error)."""
        return self.fixed_wall_velocity == "fit" or self.fixed_wall_velocity_error is not None

    def fixed_end(self) -> str:
        """``"a"`` or ``"b"``: the end of the solved interval where the velocity is zero (the fixed wall): the
        ``fixed_end`` parameter where the case has one, else the end opposite the class's ``drive_end``."""
        if "fixed_end" in self.parameters:
            return self.parameters["fixed_end"]
        drive = getattr(self.case_class, "drive_end", "a")
        return "a" if drive == "b" else "b"

    def fixed_position(self) -> float:
        """The model coordinate of the fixed wall on the solved interval (the chute's: ``W/2``)."""
        a, b = self.interval()
        return a if self.fixed_end() == "a" else b

    def rigid_factor(self, x) -> np.ndarray:
        """``factor(x) / factor(x_fixed)``: the profile of a speed 1 at the fixed wall carried rigidly (1 in
        Cartesian flows, ``r / r_fixed`` in polar ones)."""
        x = np.asarray(x, dtype=float)
        metric = self.parameters.get("metric", getattr(self.case_class, "metric", "cartesian"))
        if metric == "polar":
            return np.abs(x) / abs(self.fixed_position())
        return np.ones_like(x)

    def nominal_boundary_velocity(self) -> float:
        """The wall's own speed in the dataset's velocity unit (1 for ``"wall"``)."""
        return 1.0 if self.velocity_unit == "wall" else float(self.parameters["wall_speed"])

    def velocity_scale(self) -> float:
        """Model units per unit of :attr:`velocity_unit` for ``"model"`` and ``"wall"`` (1 or the wall speed)."""
        return float(self.parameters["wall_speed"]) if self.velocity_unit == "wall" else 1.0

    def model_wall_speed(self, boundary_velocity: float | None = None, fixed_velocity: float | None = None) -> float:
        """The wall speed the model is driven with: the material's boundary velocity less the fixed wall's slip
        carried rigidly to the driving wall, in model units."""
        bv = self.boundary_velocity if boundary_velocity is None else boundary_velocity
        if bv == "wall":
            speed = float(self.parameters["wall_speed"])
        elif bv == "fit":
            raise InputError(f"{self.name}: the boundary velocity is fitted; pass its value")
        else:
            speed = float(bv) * self.velocity_scale()
        u = self.fixed_wall_velocity if fixed_velocity is None else fixed_velocity
        if u == "fit":
            raise InputError(f"{self.name}: the fixed wall's velocity is fitted; pass its value")
        if u:
            a, b = self.interval()
            drive = b if self.fixed_end() == "a" else a
            speed -= float(u) * self.velocity_scale() * float(self.rigid_factor(np.array([drive]))[0])
            if not speed > 0:
                raise InputError(f"{self.name}: the fixed wall's slip ({float(u):g}) reaches the boundary "
                                 "velocity of the driving wall: nothing is left to shear")
        return speed

    def case(self, material: Material, boundary_velocity: float | None = None,
             fixed_velocity: float | None = None) -> FlowCase:
        """The flow case for ``material`` (and a boundary velocity, if it is fitted).

        With the ideal stress, the dataset's own case class built from :attr:`parameters`, its wall fields
        (``wall_fields``, at ``a`` and ``b``; a mirrored case has one, at ``b``) set from :attr:`bc`. With the
        measured stress, a :class:`~ngflow.cases.StressField` through the measured ``mu(x)``, ``P(x)`` on the
        same interval (a mirrored flow on its half, with a symmetry condition on the centre line), driven by
        the same wall speed.
        """
        cls = self.case_class
        fields = self.case_fields()
        if self.driven:
            fields["wall_speed"] = self.model_wall_speed(boundary_velocity, fixed_velocity)
        bc_a, bc_b = self.bc
        if self.stress_source == "measured":
            mu_f, p_f = self.stress_interpolants()
            a, b = self.interval()
            if cls.mirrored:
                a, bc_a = 0.0, "symmetry"
            metric = fields.get("geometry_metric", cls.metric if isinstance(cls.metric, str) else "cartesian")
            return StressField(a=a, b=b, mu=mu_f, pressure_field=p_f, wall_speed=fields.get("wall_speed"),
                               geometry_metric=metric, fixed_end=fields.get("fixed_end", "b"),
                               material=material, bc_a=bc_a, bc_b=bc_b)
        walls = (bc_a, bc_b)[-len(cls.wall_fields):] if cls.wall_fields else ()
        return cls(**fields, **dict(zip(cls.wall_fields, walls)), material=material)

    def stress_interpolants(self):
        """Measured ``mu(x)`` and ``P(x)`` through the rows of ``stress_mask``; the chute's folded to ``|x|``."""
        mask = self.stress_mask if self.stress_mask is not None else np.ones(self.x.size, bool)
        x = self.x[mask]
        mu = self.mu[mask]
        p = np.ones_like(mu) if self.pressure is None else self.pressure[mask]
        if self.case_class.mirrored:
            x = np.abs(x)
        order = np.argsort(x, kind="stable")
        x, mu, p = x[order], mu[order], p[order]
        # positions equal to within rounding (a folded chute's -x and x written to 15 digits) are one sample:
        # kept apart, their 1e-15 spacing makes the interpolant's slopes blow up
        scale = max(1.0, float(np.max(np.abs(x)))) if x.size else 1.0
        new_group = np.diff(x, prepend=-np.inf) > 1e-9 * scale   # (an empty selection has no group at all)
        inv = np.cumsum(new_group) - 1
        distinct = int(new_group.sum())
        if distinct < 4:
            raise InputError(f"{self.name}: the measured stress needs >= 4 distinct positions away from the "
                             f"walls (stress.exclude_walls), got {distinct}")
        ux = np.bincount(inv, weights=x) / np.bincount(inv)
        mu_u = np.bincount(inv, weights=mu) / np.bincount(inv)
        p_u = np.bincount(inv, weights=p) / np.bincount(inv)
        # the pressure is continued linearly to the walls, but never below half its smallest measured value:
        # the line through two noisy end bins (0.91 then 1.31 at 1 d apart in a DEM shear) reached -0.11 at
        # the wall, and the solve then refused the dataset (a pressure must be > 0)
        p_floor = 0.5 * float(np.min(p_u)) if np.min(p_u) > 0 else -np.inf
        return _Interpolant(ux, mu_u, low=0.0), _Interpolant(ux, p_u, low=p_floor)

    def to_dict(self) -> dict:
        """A summary (not the table), for reports."""
        return {"name": self.name, "kind": self.kind, "geometry": self.geometry, "parameters": self.parameters,
                "velocity_unit": self.velocity_unit, "rows": int(self.x.size),
                "included": int(np.count_nonzero(self.included)),
                "excluded": {r: int(sum(1 for e in self.exclusion if e == r)) for r in sorted(set(self.exclusion))
                             if r},
                "boundary_velocity": self.boundary_velocity,
                "boundary_velocity_error": self.boundary_velocity_error,
                "fixed_wall_velocity": self.fixed_wall_velocity,
                "fixed_wall_velocity_error": self.fixed_wall_velocity_error,
                "residual": self.residual, "stress": self.stress_source,
                "fit_weight": self.fit_weight, "source": self.source, "provenance": self.provenance,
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
    point_weight, included, exclusion, fit_weight, source, provenance
        As for :class:`ProfileDataset`.
    conversion : Conversion or None
        The grain scale (mean diameter, mean mass or density) of dimensional data (columns ``shear_rate`` and
        ``pressure``), which gave ``I``.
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
    provenance: dict = field(default_factory=dict)
    conversion: Conversion | None = None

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
        _row_defaults(self, i.size)

    def to_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "rows": int(self.mu.size),
                "included": int(np.count_nonzero(self.included)), "fit_weight": self.fit_weight,
                "source": self.source, "provenance": self.provenance,
                "conversion": None if self.conversion is None else self.conversion.to_dict()}


