"""Any 1D steady flow whose stress field is known: prescribed (or measured) mu(x), P(x)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .. import defaults
from ..errors import InputError, check_choice, check_real
from ..rheology import Material
from .base import (POSITION_MAX, SPEED_RANGE, Drive, FlowCase, FluidityBC, Kinematics, _check_size, _parse_bcs,
                   _resolve_material, register_geometry)

__all__ = ["StressField"]


class _Constant:
    """A constant field (a class, not a lambda, so that the case pickles)."""

    def __init__(self, value: float):
        self.value = value

    def __call__(self, x):
        return np.full(np.shape(x), self.value)


class _Checked:
    """A user's field function, its values broadcast to the shape of ``x`` or refused by name."""

    def __init__(self, func, name: str):
        self.func, self.name = func, name

    def __call__(self, x):
        try:
            values = np.asarray(self.func(x), dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{self.name} must return real numbers for an array of positions: {exc}") from None
        try:
            return np.broadcast_to(values, np.shape(x)).copy()
        except ValueError:
            raise InputError(f"{self.name} must return one value per position (shape {np.shape(x)}) or a "
                             f"scalar; it returned shape {values.shape}") from None


def _field(spec, name):
    """A callable x -> values from a callable, a constant, or sampled ``(x, values)`` arrays (cubic spline)."""
    if callable(spec):
        return _Checked(spec, name)
    if isinstance(spec, tuple) and len(spec) == 2:
        from scipy.interpolate import CubicSpline

        xs, ys = (np.asarray(v, dtype=float) for v in spec)
        if xs.ndim != 1 or xs.shape != ys.shape or xs.size < 4 or not np.all(np.diff(xs) > 0):
            raise InputError(f"{name} samples must be two 1D arrays of equal length >= 4 with increasing x")
        if not np.all(np.isfinite(ys)):
            raise InputError(f"{name} samples must be finite")
        return CubicSpline(xs, ys)
    return _Constant(check_real(name, spec))


@register_geometry
@dataclass(frozen=True)
class StressField(FlowCase):
    """A prescribed stress field ``mu(x)``, ``P(x)`` on ``[a, b]``: any 1D steady flow whose stresses are known.

    Parameters
    ----------
    a, b : float
        The interval in grain diameters (``a < b``, ``b - a`` in [1, 1e5], ``|a|, |b| <= 1e6``; ``a > 0`` for
        the polar metric).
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
    material: Material | str = defaults.MATERIAL
    wall_speed: float | None = None

    name: ClassVar[str] = "stress-field"
    summary: ClassVar[str] = "a prescribed (or measured) stress field mu(x), P(x) on [a, b]"
    wall_fields: ClassVar[tuple] = ("bc_a", "bc_b")
    metric = property(lambda self: self.geometry_metric)
    drive_end = property(lambda self: "a" if self.fixed_end == "b" else "b")
    wall_end = property(lambda self: self.drive_end)

    def __post_init__(self):
        a = check_real("a", self.a, low=-POSITION_MAX, high=POSITION_MAX, low_open=False, high_open=False)
        b = check_real("b", self.b, low=-POSITION_MAX, high=POSITION_MAX, low_open=False, high_open=False)
        if not b > a:
            raise InputError(f"the interval needs b > a, got a = {a:g}, b = {b:g}")
        _check_size("the interval length b - a", b - a)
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
            object.__setattr__(self, "wall_speed", check_real("wall_speed", self.wall_speed, low=SPEED_RANGE[0],
                                                              high=SPEED_RANGE[1], low_open=False, high_open=False))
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
