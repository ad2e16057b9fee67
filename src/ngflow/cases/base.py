"""The flow-case interface: each 1D flow's coordinate, metric, stress field, boundary conditions and drive.

A case never solves anything. It tells a solver, through the :class:`FlowCase` interface:

* the interval ``[a, b]`` it occupies (lengths in grain diameters) and its metric (Cartesian or polar);
* the stress field ``mu(x) = S * friction_shape(x)`` and ``P(x)``, with ``S`` the drive stress (wall shear
  stress in units of the wall pressure) that a wall-speed drive makes the solver find;
* the fluidity boundary condition at each end;
* the kinematics: ``v(x) = factor(x) * integral_x^{x_fixed} weight(s) gamma_dot(s) ds``.

Units are the paper's: lengths in ``d``, stresses in ``P_wall``, velocities in ``d sqrt(P_wall/m)`` (2D) or
``sqrt(P_wall/rho_s)`` (3D). Reference: Kamrin & Koval, PRL 108, 178301 (2012), figures 1-3.
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from ..errors import InputError, check_choice, check_real
from ..rheology import get_material

__all__ = [
    "FluidityBC",
    "Drive",
    "Kinematics",
    "FlowCase",
    "GEOMETRIES",
    "register_geometry",
]

BCKind = Literal["local", "value", "zero_flux", "symmetry"]


@dataclass(frozen=True)
class FluidityBC:
    """Fluidity boundary condition at one end of the interval.

    ``local``: ``g = g_loc(mu, P)`` (the paper's fully rough wall); ``value``: ``g = value``;
    ``zero_flux``: ``dg/dn = 0``; ``symmetry``: ``dg/dn = 0`` on a mirror plane of the flow.
    """

    kind: BCKind = "local"
    value: float | None = None

    def __post_init__(self):
        check_choice("boundary condition kind", self.kind, ("local", "value", "zero_flux", "symmetry"))
        if self.kind == "value":
            object.__setattr__(self, "value", check_real("boundary fluidity value", self.value, low=0.0,
                                                         low_open=False))
        elif self.value is not None:
            raise InputError(f"a {self.kind!r} boundary condition takes no value")

    @classmethod
    def parse(cls, spec) -> "FluidityBC":
        """Accept a FluidityBC, one of the kind names (``-`` or ``_``), or a number (a given value)."""
        if isinstance(spec, FluidityBC):
            return spec
        if isinstance(spec, str):
            return cls(kind=spec.replace("-", "_"))
        return cls(kind="value", value=spec)

    @property
    def is_dirichlet(self) -> bool:
        return self.kind in ("local", "value")


@dataclass(frozen=True)
class Drive:
    """How the flow is driven: a wall speed to match, a wall shear stress, or a prescribed stress field."""

    kind: Literal["speed", "stress", "prescribed"]
    value: float = 1.0


@dataclass(frozen=True)
class Kinematics:
    """``v(x) = factor(x) * integral_x^{x_fixed} weight(s) gamma_dot(s) ds``; the fixed wall is end ``fixed_end``."""

    fixed_end: Literal["a", "b"]
    polar: bool = False

    def weight(self, x):
        return 1.0 / x if self.polar else np.ones_like(x)

    def factor(self, x):
        return x if self.polar else np.ones_like(x)

    def speed_weights(self, x, quadrature, drive_end: str, weight=None, factor=None):
        """Weights ``w`` with the drive-end speed ``V = w @ gamma_dot`` on nodes ``x``: ``|factor(x_drive)|``
        times the quadrature weights times ``weight(x)`` (the whole interval lies between the walls; pass
        ``weight(x)`` and ``factor(x)`` if they are at hand)."""
        weight = self.weight(x) if weight is None else weight
        factor = self.factor(x) if factor is None else factor
        return self.speed_scale(factor, drive_end) * quadrature * weight

    @staticmethod
    def speed_scale(factor, drive_end: str) -> float:
        """``|factor(x_drive)|`` from ``factor(x)`` on the nodes: the speed weights are it times the
        quadrature weights times ``weight(x)``, in that order (the steady solver forms them so, compiled)."""
        return abs(float(factor[0 if drive_end == "a" else -1]))


#: The kinematics of a case fixed at b, Cartesian and polar: immutable, so shared (a frozen dataclass's
#: construction is ~1.5 us, once per solve otherwise).
_FIXED_AT_B = (Kinematics(fixed_end="b"), Kinematics(fixed_end="b", polar=True))


class FlowCase(abc.ABC):
    """The interface a steady 1D solver consumes. Subclasses are frozen dataclasses.

    Attributes every subclass provides: ``name`` (registry key), ``metric`` (``"cartesian"`` or ``"polar"``),
    ``material`` (a :class:`~ngflow.rheology.Material`), ``drive_end`` (where the drive speed is measured),
    ``wall_end`` (the wall whose friction and stress are reported) and ``mirrored`` (the interval is half of
    a flow symmetric about ``a``; outputs are mirrored).

    Facts the rest of the package reads from the class instead of repeating them (adding a flow is one
    file): ``summary`` (one line, for the CLI), ``coordinate_label`` / ``axis_label`` (short and long
    coordinate names), ``velocity_label``, ``size_parameter`` and ``size_symbol`` (the field giving the cell
    size and its symbol as a position unit, e.g. ``"radius"``, ``"R"``), ``origins`` (the names of the
    points a measured position may be counted from; see :meth:`model_position`), ``wall_fields`` (the
    fields holding the fluidity condition at ``a`` and ``b``) and ``parameter_help`` (field -> one line with
    its allowed range).
    """

    name: ClassVar[str]
    #: the registered method :func:`ngflow.solve` uses for this case by default
    solver: ClassVar[str] = "steady-1d"
    summary: ClassVar[str] = ""
    axis_label: ClassVar[str] = "x/d"
    size_parameter: ClassVar[str | None] = None
    size_symbol: ClassVar[str | None] = None
    origins: ClassVar[tuple[str, ...]] = ("model",)
    wall_fields: ClassVar[tuple[str, ...]] = ()
    parameter_help: ClassVar[dict] = {}
    metric: ClassVar[Literal["cartesian", "polar"]]
    drive_end: ClassVar[Literal["a", "b"]] = "a"
    wall_end: ClassVar[Literal["a", "b"]] = "a"
    mirrored: ClassVar[bool] = False
    coordinate_label: ClassVar[str] = "x/d"
    velocity_label: ClassVar[str] = "v"

    @abc.abstractmethod
    def interval(self) -> tuple[float, float]:
        """The solved interval ``(a, b)`` in grain diameters."""

    @abc.abstractmethod
    def friction_shape(self, x):
        """``mu(x) / S``: the friction per unit drive stress (shape of ``x``)."""

    @abc.abstractmethod
    def pressure(self, x):
        """``P(x) / P_wall`` (shape of ``x``)."""

    @abc.abstractmethod
    def drive(self) -> Drive:
        """The drive: wall speed to match, wall stress given, or the stress field prescribed (``S = 1``)."""

    @abc.abstractmethod
    def boundary_conditions(self) -> tuple[FluidityBC, FluidityBC]:
        """Fluidity conditions at ``a`` and at ``b``."""

    @property
    def kinematics(self) -> Kinematics:
        return _FIXED_AT_B[self.metric == "polar"]

    @classmethod
    def model_position(cls, x, origin: str, parameters: dict):
        """Map positions ``x`` (in d) counted from ``origin`` (one of :attr:`origins`) to the model
        coordinate, for a case with the given parameters (``origin = "model"``: unchanged)."""
        if origin not in cls.origins:
            names = ", ".join(repr(o) for o in cls.origins)
            raise InputError(f"position origin for {cls.name} must be one of {names}, got {origin!r}")
        return cls._from_origin(np.asarray(x, dtype=float), origin, parameters)

    @classmethod
    def _from_origin(cls, x, origin, parameters):
        return x

    def output_coordinate(self, x):
        """The coordinate reported to users (identity unless a case says otherwise)."""
        return x

    def parameters(self) -> dict:
        """The case's own parameters, for reports."""
        out = {}
        for f in dataclasses.fields(self):
            if f.name != "material":
                value = getattr(self, f.name)
                if isinstance(value, FluidityBC):
                    value = value.value if value.kind == "value" else value.kind
                out[f.name] = value
        return out

    def yield_positions(self, s: float):
        """Positions where ``s * friction_shape(x) = mu_s`` in closed form, or None if the case has none
        (the solver then finds them numerically)."""
        return None

    def yield_stress(self) -> float:
        """Drive stress ``S`` at which ``mu`` first reaches ``mu_s`` somewhere: ``mu_s / max friction_shape``."""
        a, b = self.interval()
        probe = np.linspace(a, b, 4097)
        return self.material.mu_s / float(np.max(self.friction_shape(probe)))


#: Registered flow cases by name; any FlowCase subclass can be added with :func:`register_geometry`.
GEOMETRIES: dict[str, type] = {}


def register_geometry(cls):
    """Class decorator: add a :class:`FlowCase` subclass to :data:`GEOMETRIES` under ``cls.name``."""
    if not (isinstance(cls, type) and issubclass(cls, FlowCase)):
        raise TypeError("register_geometry takes a FlowCase subclass")
    GEOMETRIES[cls.name] = cls
    return cls


#: Cell sizes (grain diameters) a case accepts: the solver's scalars are verified to 1e-8 against an
#: independent discretisation over this range (tests/test_accuracy_ranges.py); beyond it, refused by name.
SIZE_RANGE = (1.0, 1e5)
#: Wall speeds a case accepts (model units), verified likewise.
SPEED_RANGE = (1e-12, 1e4)
#: Largest wall shear stress (units of P_wall) and weight density a case accepts.
STRESS_MAX = 1e4
WEIGHT_MAX = 1.0
#: Largest |x| of a StressField interval: node rounding (ulp of |x|) stays far below the wall spacing.
POSITION_MAX = 1e6


def _check_size(name: str, value) -> float:
    """A cell size in :data:`SIZE_RANGE` (a 1e300 or 1e-300 d cell is refused, not divided by)."""
    return check_real(name, value, low=SIZE_RANGE[0], high=SIZE_RANGE[1], low_open=False, high_open=False)


def _check_weight(value, *, name: str = "weight") -> float:
    return check_real(name, value, low=0.0, high=WEIGHT_MAX, low_open=False, high_open=False)


def _check_drive(case, yield_stress: float) -> None:
    """Exactly one drive, in range. A wall stress at or below ``yield_stress`` is valid: the material is
    static, an answer the solver returns exactly (issue 7), not an input error."""
    speed, stress = case.wall_speed, case.wall_stress
    if (speed is None) == (stress is None):
        raise InputError(f"give exactly one of wall_speed (in [{SPEED_RANGE[0]:g}, {SPEED_RANGE[1]:g}]) or "
                         f"wall_stress (in [0, {STRESS_MAX:g}]; at or below the yield stress the material is static)")
    if speed is not None:
        object.__setattr__(case, "wall_speed", check_real("wall_speed", speed, low=SPEED_RANGE[0],
                                                          high=SPEED_RANGE[1], low_open=False, high_open=False))
    else:
        s = check_real("wall_stress", stress, low=0.0, high=STRESS_MAX, low_open=False, high_open=False)
        object.__setattr__(case, "wall_stress", s)


def _sheared_drive(case) -> Drive:
    if case.wall_speed is not None:
        return Drive("speed", case.wall_speed)
    return Drive("stress", case.wall_stress)


def _resolve_material(case) -> None:
    mat = get_material(case.material)
    scale = mat.mass if mat.dimension == 2 else mat.density
    if mat.d != 1.0 or scale != 1.0:
        # a case is in units of the mean grain; a grain scale here would be silently dropped by the solver
        which = "mass" if mat.dimension == 2 else "density"
        raise InputError(f"material: the flow cases are in units of the mean grain (d = 1, {which} = 1: lengths "
                         f"in d, speeds in d sqrt(P_wall/m)); got d = {mat.d:g}, {which} = {scale:g}. Convert "
                         f"lengths and speeds instead (ngflow.io converts dimensional datasets)")
    object.__setattr__(case, "material", mat)


def _parse_bcs(case, *names) -> None:
    for n in names:
        object.__setattr__(case, n, FluidityBC.parse(getattr(case, n)))
