"""The fluidity problem on a 2D or 3D domain for a given stress field: a value object, as a 1D case is."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from typing import Any, ClassVar

from ._ngsolve_ops import as_coefficient, is_coefficient  # first: NGSolve, or what to install
import netgen.meshing
import ngsolve

from .. import defaults
from ..cases.base import FluidityBC
from ..errors import InputError, check_choice, check_real
from ..rheology import Material, get_material

__all__ = ["FluidityProblem", "COORDINATES"]

#: Coordinate systems of a field problem: Cartesian (planar 2D or 3D, from the mesh) or axisymmetric, on the
#: meridian plane of a 2D mesh with x = r >= 0 and y = z.
COORDINATES = ("cartesian", "axisymmetric")


def check_geometry(geometry) -> None:
    """Refuse anything but a netgen geometry, a netgen mesh or an ngsolve.Mesh, naming what was given."""
    if not (isinstance(geometry, (ngsolve.Mesh, netgen.meshing.Mesh))
            or callable(getattr(geometry, "GenerateMesh", None))):
        raise InputError("geometry must be a netgen geometry (e.g. ngflow.fem.geometry.annulus(10, 20)), "
                         f"a netgen mesh or an ngsolve.Mesh; got {type(geometry).__name__}")


def parse_conditions(name: str, table) -> dict:
    """``{boundary name: FluidityBC}`` from a dict of boundary names and conditions, refused by ``name``."""
    if not isinstance(table, dict):
        raise InputError(f"{name} must be a dict of boundary name -> condition, got {type(table).__name__}")
    parsed = {}
    for key, spec in table.items():
        if not isinstance(key, str) or not key:
            raise InputError(f"{name} names must be non-empty strings, got {key!r}")
        parsed[key] = _parse_bc(f"{name}[{key!r}]", spec)
    return parsed


@dataclass(frozen=True)
class FluidityProblem:
    """The steady nonlocal law ``xi**2 lap(g) = g - g_loc`` on a meshed domain for a given stress field.

    Written as ``lap(g) = k (g - g_loc)`` with ``k = 1/xi(mu)**2`` (finite, zero at ``mu = mu_s``) and
    ``g_loc = g_loc(mu, P)`` from :mod:`ngflow.rheology` (Kamrin & Koval 2012, eqs. 3-5), evaluated on
    NGSolve coefficient functions. In axisymmetric coordinates ``lap(g) = (1/r) d/dr (r dg/dr) + d2g/dz2``.

    Parameters
    ----------
    geometry : netgen geometry, netgen.meshing.Mesh or ngsolve.Mesh
        The domain, lengths in grain diameters: a geometry (meshed by the solver with ``maxh=``; see
        :mod:`ngflow.fem.geometry`) or a mesh. A given ``ngsolve.Mesh`` is used as it is when it is not
        refined (curvature included; so a stress field given as grid functions on it is valid) and copied
        when it is (the caller's mesh is never changed). 2D or 3D.
    mu : CoefficientFunction, callable or float
        Friction ``mu = |tau| / P >= 0``. A callable is called with the coordinate functions ``(x, y)`` in
        2D, ``(r, z)`` axisymmetric or ``(x, y, z)`` in 3D (NGSolve ``x, y, z``) and must return a
        coefficient function or a number.
    pressure : CoefficientFunction, callable or float
        Pressure ``P / P_ref > 0``, same forms (default 1).
    material : str or Material
        Preset name or material (default ``"kk2012-disks"``).
    boundary : dict
        Boundary name -> condition: ``"local"`` (``g = g_loc``, the paper's rough wall), a number ``>= 0``
        (``g`` given), ``"zero_flux"`` or ``"symmetry"`` (``dg/dn = 0``), or a :class:`~ngflow.FluidityBC`.
        Names must be boundaries of the mesh; unlisted boundaries get ``default_boundary``.
    default_boundary : str or float or FluidityBC
        The condition on every boundary not in ``boundary`` (default ``"zero_flux"``, the natural condition;
        on the axis ``r = 0`` of an axisymmetric domain it is the symmetry the axis needs).
    coordinates : {"cartesian", "axisymmetric"}
        ``"axisymmetric"`` takes a 2D mesh as the meridian plane (x = r >= 0, y = z); integrals carry ``r``.
    label : str
        A name for reports and exports.

    References
    ----------
    Kamrin & Koval, Phys. Rev. Lett. 108, 178301 (2012); Henann & Kamrin, PNAS 110, 6730 (2013) for field
    solves of the same law.
    """

    geometry: Any
    mu: Any
    pressure: Any = 1.0
    material: Material | str = defaults.MATERIAL
    boundary: dict = field(default_factory=dict)
    default_boundary: FluidityBC | str | float = "zero_flux"
    coordinates: str = "cartesian"
    label: str = ""

    #: the registered method of :func:`ngflow.solve` for this problem
    solver: ClassVar[str] = "fem-fluidity"
    name: ClassVar[str] = "fem-fluidity"

    def __post_init__(self):
        set_ = object.__setattr__
        check_geometry(self.geometry)
        for name in ("mu", "pressure"):
            _check_field(name, getattr(self, name))
        set_(self, "material", get_material(self.material))
        set_(self, "boundary", parse_conditions("boundary", self.boundary))
        set_(self, "default_boundary", _parse_bc("default_boundary", self.default_boundary))
        check_choice("coordinates", self.coordinates, COORDINATES)
        if not isinstance(self.label, str):
            raise InputError(f"label must be a string, got {self.label!r}")

    def parameters(self) -> dict:
        """Plain-data description, for reports (the stress field and the geometry are named, not dumped)."""
        return {"label": self.label, "coordinates": self.coordinates,
                "boundary": {k: _bc_text(v) for k, v in self.boundary.items()},
                "default_boundary": _bc_text(self.default_boundary)}

    # -- what the solver asks, once it has a mesh -------------------------------------------------------

    def conditions_on(self, mesh: ngsolve.Mesh) -> dict[str, FluidityBC]:
        """The condition on every boundary name of ``mesh``; unknown names in ``boundary`` are refused."""
        names = list(dict.fromkeys(mesh.GetBoundaries()))
        unknown = [k for k in self.boundary if k not in names]
        if unknown:
            raise InputError(f"boundary names {unknown} are not boundaries of the mesh; its boundaries are "
                             f"{names}")
        return {n: self.boundary.get(n, self.default_boundary) for n in names}

    def coordinate_functions(self, dim: int) -> tuple:
        """``(x, y)``, ``(r, z)`` (the same functions, named for the meridian plane) or ``(x, y, z)``."""
        return (ngsolve.x, ngsolve.y, ngsolve.z)[:dim]

    def fields(self, dim: int) -> tuple:
        """``(mu, P)`` as coefficient functions on a mesh of dimension ``dim``."""
        coords = self.coordinate_functions(dim)
        return tuple(_as_field(name, getattr(self, name), coords) for name in ("mu", "pressure"))

    def radial_weight(self):
        """The measure's weight: ``r`` (= x) axisymmetric; None (1) in Cartesian coordinates."""
        return ngsolve.x if self.coordinates == "axisymmetric" else None

    def replace(self, **changes) -> "FluidityProblem":
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


def _parse_bc(name, spec) -> FluidityBC:
    try:
        if isinstance(spec, (bool, bytes)) or not isinstance(spec, (FluidityBC, str, int, float)):
            raise InputError(f"got {spec!r}")
        return FluidityBC.parse(spec)
    except InputError as exc:
        raise InputError(f"{name} must be 'local', 'zero_flux', 'symmetry' or a fluidity value >= 0 ({exc})") \
            from None


def _bc_text(bc: FluidityBC):
    return bc.value if bc.kind == "value" else bc.kind


def _check_field(name, spec):
    if is_coefficient(spec) or callable(spec):
        return
    check_real(name, spec)


def _as_field(name, spec, coords):
    if is_coefficient(spec):
        return spec
    if callable(spec):
        try:
            value = spec(*coords)
        except Exception as exc:   # a user's function: say which field and how it is called
            raise InputError(f"{name} is called with the coordinate functions ({_names(len(coords))}) and must "
                             f"return a coefficient function or a number; it raised {exc!r}") from None
        if is_coefficient(value):
            return value
        try:
            return as_coefficient(check_real(name, value))
        except InputError:
            raise InputError(f"{name}({_names(len(coords))}) must return an NGSolve coefficient function or a "
                             f"number, got {type(value).__name__}") from None
    return as_coefficient(spec)


def _names(dim):
    return ", ".join(("x", "y", "z")[:dim])


def dirichlet_pattern(names) -> str:
    """A regular expression matching exactly the given boundary names (for ``H1(dirichlet=)``)."""
    return "|".join(f"^{re.escape(n)}$" for n in names)
