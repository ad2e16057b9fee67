"""Flow cases as data: each 1D flow's coordinate, metric, stress field, boundary conditions and drive.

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

from .errors import InputError, check_choice, check_real
from .rheology import Material, get_material

__all__ = [
    "FluidityBC",
    "Drive",
    "Kinematics",
    "FlowCase",
    "AnnularShear",
    "PlanarShear",
    "VerticalChute",
    "StressField",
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


class FlowCase(abc.ABC):
    """The interface a steady 1D solver consumes. Subclasses are frozen dataclasses.

    Attributes every subclass provides: ``name`` (registry key), ``metric`` (``"cartesian"`` or ``"polar"``),
    ``material`` (a :class:`~ngflow.rheology.Material`), ``drive_end`` (where the drive speed is measured),
    ``wall_end`` (the wall whose friction and stress are reported) and ``mirrored`` (the interval is half of
    a flow symmetric about ``a``; outputs are mirrored).
    """

    name: ClassVar[str]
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
        return Kinematics(fixed_end="b", polar=self.metric == "polar")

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


def _check_drive(case, yield_stress: float) -> None:
    speed, stress = case.wall_speed, case.wall_stress
    if (speed is None) == (stress is None):
        raise InputError("give exactly one of wall_speed (> 0) or wall_stress (> the yield stress)")
    if speed is not None:
        object.__setattr__(case, "wall_speed", check_real("wall_speed", speed, low=0.0))
    else:
        s = check_real("wall_stress", stress, low=0.0)
        if s <= yield_stress:
            raise InputError(f"wall_stress must exceed the yield stress {yield_stress:.6g} (mu_s * P_wall) "
                             f"for the material to flow; got {s:g}")
        object.__setattr__(case, "wall_stress", s)


def _sheared_drive(case) -> Drive:
    if case.wall_speed is not None:
        return Drive("speed", case.wall_speed)
    return Drive("stress", case.wall_stress)


def _resolve_material(case) -> None:
    object.__setattr__(case, "material", get_material(case.material))


def _parse_bcs(case, *names) -> None:
    for n in names:
        object.__setattr__(case, n, FluidityBC.parse(getattr(case, n)))


@register_geometry
@dataclass(frozen=True)
class AnnularShear(FlowCase):
    """Annular (Couette) shear, ``R <= r <= 2R``: ``tau = S (R/r)**2``, ``P = P_wall``, inner wall driven.

    Parameters
    ----------
    radius : float
        Inner radius ``R/d`` (> 0).
    wall_speed, wall_stress : float
        Exactly one: inner-wall speed ``V_wall / (d sqrt(P_wall/m))`` (> 0), or inner-wall shear stress
        ``S / P_wall`` (> mu_s).
    material : str or Material
        Preset name or material (default ``"kk2012-disks"``).
    inner_wall, outer_wall : FluidityBC or str or float
        Fluidity conditions (default ``"local"``, the rough wall ``g = g_loc``).
    """

    radius: float
    wall_speed: float | None = None
    wall_stress: float | None = None
    material: Material | str = "kk2012-disks"
    inner_wall: FluidityBC | str | float = "local"
    outer_wall: FluidityBC | str | float = "local"

    name: ClassVar[str] = "annular"
    metric: ClassVar[str] = "polar"
    coordinate_label: ClassVar[str] = "r/d"
    velocity_label: ClassVar[str] = "v_theta"

    def __post_init__(self):
        object.__setattr__(self, "radius", check_real("radius", self.radius, low=0.0))
        _resolve_material(self)
        _parse_bcs(self, "inner_wall", "outer_wall")
        _check_drive(self, self.material.mu_s)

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

    def yield_stress(self):
        return self.material.mu_s


@register_geometry
@dataclass(frozen=True)
class PlanarShear(FlowCase):
    """Planar shear with gravity, depth ``0 <= y <= H`` below the moving top wall.

    ``mu(y) = S / (1 + w y)``, ``P(y) = 1 + w y`` (``w`` the normalised weight density ``w_g``); the bottom
    wall ``y = H`` is fixed.

    Parameters
    ----------
    height : float
        Cell height ``H/d`` (> 0).
    weight : float
        Normalised weight density ``w_g = 4 m G nu / (P_wall pi d)`` (>= 0).
    wall_speed, wall_stress : float
        Exactly one: top-wall speed (> 0) or top-wall shear stress ``S / P_wall`` (> mu_s).
    material, top_wall, bottom_wall
        As for :class:`AnnularShear`.
    """

    height: float
    weight: float = 0.0
    wall_speed: float | None = None
    wall_stress: float | None = None
    material: Material | str = "kk2012-disks"
    top_wall: FluidityBC | str | float = "local"
    bottom_wall: FluidityBC | str | float = "local"

    name: ClassVar[str] = "planar"
    metric: ClassVar[str] = "cartesian"
    coordinate_label: ClassVar[str] = "y/d"
    velocity_label: ClassVar[str] = "v_x"

    def __post_init__(self):
        object.__setattr__(self, "height", check_real("height", self.height, low=0.0))
        object.__setattr__(self, "weight", check_real("weight", self.weight, low=0.0, low_open=False))
        _resolve_material(self)
        _parse_bcs(self, "top_wall", "bottom_wall")
        _check_drive(self, self.material.mu_s)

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

    def yield_stress(self):
        return self.material.mu_s


@register_geometry
@dataclass(frozen=True)
class VerticalChute(FlowCase):
    """Vertical chute of width ``W`` between rough walls: ``mu(x) = w |x|``, ``P = P_wall``, ``v(+-W/2) = 0``.

    Solved on the half ``0 <= x <= W/2`` with a symmetry condition on the centre line, then mirrored.

    Parameters
    ----------
    width : float
        Chute width ``W/d`` (> 0).
    weight : float
        Normalised weight density ``w_g`` (> 0, and ``w_g W / 2 > mu_s`` so that the wall friction exceeds
        yield; otherwise the material is static).
    material, wall
        As for :class:`AnnularShear` (``wall`` applies to both walls).
    """

    width: float
    weight: float
    material: Material | str = "kk2012-disks"
    wall: FluidityBC | str | float = "local"

    name: ClassVar[str] = "chute"
    metric: ClassVar[str] = "cartesian"
    drive_end: ClassVar[str] = "a"
    wall_end: ClassVar[str] = "b"
    mirrored: ClassVar[bool] = True
    coordinate_label: ClassVar[str] = "x/d"
    velocity_label: ClassVar[str] = "v_down"

    def __post_init__(self):
        object.__setattr__(self, "width", check_real("width", self.width, low=0.0))
        object.__setattr__(self, "weight", check_real("weight", self.weight, low=0.0))
        _resolve_material(self)
        _parse_bcs(self, "wall")
        mu_wall = self.weight * self.width / 2.0
        if mu_wall <= self.material.mu_s:
            need = 2.0 * self.material.mu_s / self.width
            raise InputError(f"weight must exceed 2 mu_s / width = {need:.6g} so that the wall friction "
                             f"weight*width/2 exceeds mu_s = {self.material.mu_s:g}; got weight {self.weight:g} "
                             f"(wall friction {mu_wall:.6g}: the chute would not flow)")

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

    def yield_stress(self):
        return self.material.mu_s / (self.weight * self.width / 2.0)


def _field(spec, name):
    """A callable x -> values from a callable, a constant, or sampled ``(x, values)`` arrays (cubic spline)."""
    if callable(spec):
        return spec
    if isinstance(spec, tuple) and len(spec) == 2:
        from scipy.interpolate import CubicSpline

        xs, ys = (np.asarray(v, dtype=float) for v in spec)
        if xs.ndim != 1 or xs.shape != ys.shape or xs.size < 4 or not np.all(np.diff(xs) > 0):
            raise InputError(f"{name} samples must be two 1D arrays of equal length >= 4 with increasing x")
        if not np.all(np.isfinite(ys)):
            raise InputError(f"{name} samples must be finite")
        return CubicSpline(xs, ys)
    value = check_real(name, spec)
    return lambda x: np.full(np.shape(x), value)


@register_geometry
@dataclass(frozen=True)
class StressField(FlowCase):
    """A prescribed stress field ``mu(x)``, ``P(x)`` on ``[a, b]``: any 1D steady flow whose stresses are known.

    Parameters
    ----------
    a, b : float
        The interval in grain diameters (``a < b``; ``a > 0`` for the polar metric).
    mu : callable or float or (x, values)
        Friction ``mu(x) >= 0``: a function, a constant, or samples (interpolated by a cubic spline).
    pressure : callable or float or (x, values)
        Pressure ``P(x) / P_ref > 0``, same forms (default 1).
    geometry_metric : {"cartesian", "polar"}
        Laplacian of the plane layer or of the annulus.
    bc_a, bc_b : FluidityBC or str or float
        Fluidity conditions (default ``"local"``).
    fixed_end : {"a", "b"}
        The end where the velocity is zero; the other end is where ``center_velocity``-like speed is read.
    wall_speed : float, optional
        If given (> 0), the flow is driven by the other end's speed and ``mu`` gives only the shape of the
        friction: ``mu(x) = S mu_given(x) / mu_given(x_drive)``, the level ``S`` found to match the speed (as a
        measured stress field whose level is uncertain). Otherwise ``mu`` is used as given.
    """

    a: float
    b: float
    mu: object
    pressure_field: object = 1.0
    geometry_metric: str = "cartesian"
    bc_a: FluidityBC | str | float = "local"
    bc_b: FluidityBC | str | float = "local"
    fixed_end: str = "b"
    material: Material | str = "kk2012-disks"
    wall_speed: float | None = None

    name: ClassVar[str] = "stress-field"
    metric = property(lambda self: self.geometry_metric)
    drive_end = property(lambda self: "a" if self.fixed_end == "b" else "b")
    wall_end = property(lambda self: self.drive_end)

    def __post_init__(self):
        a = check_real("a", self.a)
        b = check_real("b", self.b)
        if not b > a:
            raise InputError(f"the interval needs b > a, got a = {a:g}, b = {b:g}")
        check_choice("geometry_metric", self.geometry_metric, ("cartesian", "polar"))
        if self.geometry_metric == "polar" and a <= 0.0:
            raise InputError(f"a polar interval needs a > 0 (r/d of the inner wall), got a = {a:g}")
        check_choice("fixed_end", self.fixed_end, ("a", "b"))
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "_mu", _field(self.mu, "mu"))
        object.__setattr__(self, "_p", _field(self.pressure_field, "pressure_field"))
        _resolve_material(self)
        _parse_bcs(self, "bc_a", "bc_b")
        probe = np.linspace(a, b, 257)
        mu, p = self._mu(probe), self._p(probe)
        if not np.all(np.isfinite(mu)) or np.any(mu < 0):
            raise InputError("mu must be finite and >= 0 on [a, b]")
        if not np.all(np.isfinite(p)) or np.any(p <= 0):
            raise InputError("pressure_field must be finite and > 0 on [a, b]")
        scale = 1.0
        if self.wall_speed is not None:
            object.__setattr__(self, "wall_speed", check_real("wall_speed", self.wall_speed, low=0.0))
            scale = float(self._mu(np.array([a if self.drive_end == "a" else b]))[0])
            if not scale > 0:
                raise InputError("with a wall_speed drive, mu must be > 0 at the driving end")
        object.__setattr__(self, "_mu_scale", scale)

    def interval(self):
        return (self.a, self.b)

    def friction_shape(self, x):
        return np.asarray(self._mu(np.asarray(x, dtype=float)), dtype=float) / self._mu_scale

    def pressure(self, x):
        return np.asarray(self._p(np.asarray(x, dtype=float)), dtype=float)

    def drive(self):
        return Drive("prescribed", 1.0) if self.wall_speed is None else Drive("speed", self.wall_speed)

    def boundary_conditions(self):
        return (self.bc_a, self.bc_b)

    @property
    def kinematics(self) -> Kinematics:
        return Kinematics(fixed_end=self.fixed_end, polar=self.geometry_metric == "polar")

    def parameters(self) -> dict:
        return {"a": self.a, "b": self.b, "geometry_metric": self.geometry_metric, "fixed_end": self.fixed_end,
                "bc_a": self.bc_a.kind, "bc_b": self.bc_b.kind, "wall_speed": self.wall_speed}
