"""The result of a field solve: the fluidity on the mesh, the law's fields, scalars, status and exports."""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _ngsolve_ops  # noqa: F401  (first: NGSolve, or what to install; the law's ops)
import ngsolve

from ..errors import InputError, check_int
from ..results.base import FieldResult

__all__ = ["FluidityResult", "FIELD_UNITS", "write_vtu", "evaluate_at", "l2_difference"]

#: Fields at the vertices (besides the coordinates), with their units in the paper's dimensionless system.
FIELD_UNITS = {
    "mu": "-",
    "pressure": "P_wall",
    "fluidity": "1/t_i",
    "local_fluidity": "1/t_i",
    "shear_rate": "1/t_i",
    "inverse_xi_squared": "1/d**2",
}


@dataclass
class FluidityResult(FieldResult):
    """The fluidity field ``g`` solving ``lap(g) = k (g - g_loc)`` on a mesh, and what came with it.

    Attributes
    ----------
    problem : FluidityProblem
        The problem solved (``case`` is the same object, for the shared result face).
    mesh : ngsolve.Mesh
        The finest mesh (the solver's own copy, refined and curved).
    order : int
        Polynomial order of the elements.
    gridfunction : ngsolve.GridFunction
        ``g`` in the H1 space of that order: evaluate it anywhere (``result.evaluate``) or use it in further
        coefficient functions (the shear rate ``mu g``, a coupled solve).
    coefficients : dict
        ``mu``, ``pressure``, ``local_fluidity``, ``inverse_xi_squared`` as coefficient functions.
    conditions : dict
        Boundary name -> the :class:`~ngflow.FluidityBC` applied there (unlisted ones included).
    success, status, message, niter, residual
        Status (:data:`ngflow.fem.fluidity.MESSAGES`), conjugate-gradient iterations and the final residual
        over the free dofs relative to the initial one.
    scalars : dict
        ``ndof``, ``vertices``, ``elements``, ``max_fluidity`` (over the vertices), ``mean_fluidity``
        (``int w g / int w``) and ``measure`` (``int w``: area, volume, or the meridian integral of ``r``).
    extra : dict
        ``timings`` (seconds: mesh, refine, assemble, solve), the preconditioner and the refinements.

    Vertex arrays (``fluidity``, ``mu``, ..., the coordinates ``x, y[, z]`` or ``r, z``) are computed on first
    use, so a large solve pays for them only if they are read; :attr:`FIELDS` names them with their units.
    """

    problem: Any
    mesh: ngsolve.Mesh
    order: int
    gridfunction: ngsolve.GridFunction
    coefficients: dict
    conditions: dict
    success: bool
    status: int
    message: str
    niter: int
    residual: float
    extra: dict = field(default_factory=dict)

    COORDINATE = "vertex"

    @property
    def case(self):
        return self.problem

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        if self.problem.coordinates == "axisymmetric":
            return ("r", "z")
        return ("x", "y", "z")[: self.mesh.dim]

    @property
    def FIELDS(self) -> dict:   # noqa: N802  (the shared result face names it so)
        coords = dict.fromkeys(self.coordinate_names, "d")
        return {"vertex": "-", **coords, **FIELD_UNITS}

    # -- fields --------------------------------------------------------------------------------------

    def coefficient(self, name: str):
        """A field as a coefficient function: ``fluidity`` (the grid function), ``shear_rate`` (``mu g``) or
        one of :attr:`coefficients`."""
        if name == "fluidity":
            return self.gridfunction
        if name == "shear_rate":
            return self.coefficients["mu"] * self.gridfunction
        if name in self.coefficients:
            return self.coefficients[name]
        raise InputError(f"field must be one of {', '.join(map(repr, FIELD_UNITS))}, got {name!r}")

    @functools.cached_property
    def points(self) -> np.ndarray:
        """Vertex coordinates, shape ``(n_vertices, dim)``."""
        return np.array(self.mesh.ngmesh.Coordinates()[:, : self.mesh.dim], dtype=float)

    @functools.cached_property
    def _vertex_values(self) -> dict:
        values = {}
        nv = self.mesh.nv
        # H1 numbers the vertex dofs first, so g's vertex values are read, not interpolated
        values["fluidity"] = np.array(self.gridfunction.vec.FV().NumPy()[:nv])
        probe = ngsolve.GridFunction(ngsolve.H1(self.mesh, order=1))
        for name in ("mu", "pressure", "local_fluidity", "inverse_xi_squared"):
            probe.Interpolate(self.coefficients[name])
            values[name] = np.array(probe.vec.FV().NumPy())
        values["shear_rate"] = values["mu"] * values["fluidity"]
        return values

    def __getattr__(self, name):
        # vertex arrays by field name (a dataclass field or property is found before this is called)
        if name.startswith("_") or name in ("problem", "mesh"):
            raise AttributeError(name)
        if name in FIELD_UNITS:
            return self._vertex_values[name]
        if name in self.coordinate_names:
            return self.points[:, self.coordinate_names.index(name)]
        if name == "vertex":
            return np.arange(self.mesh.nv)
        raise AttributeError(f"{type(self).__name__!s} has no attribute {name!r}")

    @functools.cached_property
    def scalars(self) -> dict:
        w = self.problem.radial_weight()
        w = ngsolve.CoefficientFunction(1.0) if w is None else w
        measure = ngsolve.Integrate(w, self.mesh)
        vertex_g = self.gridfunction.vec.FV().NumPy()[: self.mesh.nv]   # read, not interpolated (see below)
        return {"ndof": int(self.gridfunction.space.ndof), "vertices": int(self.mesh.nv),
                "elements": int(self.mesh.ne), "max_fluidity": float(np.max(vertex_g)),
                "mean_fluidity": float(ngsolve.Integrate(w * self.gridfunction, self.mesh) / measure),
                "measure": float(measure)}

    def evaluate(self, points, field: str = "fluidity") -> np.ndarray:
        """A field at given points, shape ``(n, dim)`` (or ``(dim,)`` for one point); points must lie in the
        mesh."""
        return evaluate_at(self.mesh, self.coefficient(field), points)

    def compare(self, reference, order: int | None = None) -> dict:
        """Norms of ``g - reference`` over the domain, by quadrature on the finest mesh.

        ``||e||_2 = (int w e**2)**(1/2)``, ``w = 1`` or ``r`` (axisymmetric), with a rule exact to degree
        ``order`` (default ``2 p + 2``) on each (curved) simplex.

        Parameters
        ----------
        reference : callable
            NumPy function of the coordinate arrays (``(x, y)``, ``(r, z)`` or ``(x, y, z)``, each shape
            ``(n,)``) returning the reference fluidity, shape ``(n,)`` (e.g. a spline of a 1D solution).
        order : int, optional
            Degree of the quadrature rule.

        Returns
        -------
        dict
            ``l2`` (``||e||_2``), ``relative_l2`` (``||e||_2 / ||reference||_2``) and ``max`` (largest
            ``|e|`` at the quadrature points).
        """
        return l2_difference(self.mesh, self.gridfunction, reference, 2 * self.order + 2 if order is None else
                             int(order), self.problem.coordinates == "axisymmetric")

    # -- exports -------------------------------------------------------------------------------------

    def to_vtu(self, path, subdivision: int | None = None) -> None:
        """Write the fields as a VTU file (ParaView), whole or not at all (:func:`write_vtu`);
        ``subdivision`` defaults to ``order - 1``, so that a P2 field is drawn with its curvature."""
        sub = max(self.order - 1, 0) if subdivision is None else subdivision
        write_vtu(path, self.mesh, {n: self.coefficient(n) for n in FIELD_UNITS}, sub)


def vertex_attribute(result, name: str, own: tuple, axes: tuple, fields) -> np.ndarray:
    """The vertex array a field result offers as the attribute ``name`` (its ``__getattr__``): a coordinate
    (one of ``axes``, e.g. ``("x", "y")``), ``vertex`` (the indices), or one of ``fields`` interpolated to P1
    at the vertices; AttributeError otherwise, and for ``own`` (attributes set in ``__init__``, looked up here
    only while unpickling) and private names."""
    if name.startswith("_") or name in own:
        raise AttributeError(name)
    if name in axes:
        return np.array(result.mesh.ngmesh.Coordinates()[:, axes.index(name)])
    if name == "vertex":
        return np.arange(result.mesh.nv)
    if name in fields:
        probe = ngsolve.GridFunction(ngsolve.H1(result.mesh, order=1))
        probe.Interpolate(result.coefficient(name))
        return np.array(probe.vec.FV().NumPy())
    raise AttributeError(f"{type(result).__name__} has no attribute {name!r}")


def evaluate_at(mesh, cf, points) -> np.ndarray:
    """``cf`` at points of ``mesh``, shape ``(n, dim)`` (or ``(dim,)``); refused if a point is outside."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.ndim != 2 or pts.shape[1] != mesh.dim:
        raise InputError(f"points must have shape (n, {mesh.dim}), got {np.shape(points)}")
    mips = mesh(*pts.T)
    outside = np.flatnonzero(np.asarray(mips["nr"]).ravel() < 0)
    if outside.size:
        raise InputError(f"points must lie in the mesh; {outside.size} do not, the first {pts[outside[0]]}")
    values = np.asarray(cf(mips))
    return values.reshape(len(pts), -1)[:, 0] if cf.dim == 1 else values.reshape(len(pts), cf.dim)


def l2_difference(mesh, cf, reference, degree: int, axisymmetric: bool = False) -> dict:
    """``l2``, ``relative_l2`` and ``max`` of ``cf - reference`` by quadrature (degree ``degree``) on a simplicial
    mesh; ``reference`` is a NumPy function of the coordinate arrays; weight ``r = x`` if axisymmetric."""
    err, ref, weights = quadrature_difference(mesh, cf, reference, degree, axisymmetric)
    l2 = float(np.sqrt(np.sum(weights * err * err)))
    norm = float(np.sqrt(np.sum(weights * ref * ref)))
    return {"l2": l2, "relative_l2": l2 / norm if norm > 0 else float("inf"), "max": float(np.max(np.abs(err)))}


def quadrature_difference(mesh, cf, reference, degree: int, axisymmetric: bool = False):
    """``(cf - reference, reference, weights)`` at the quadrature points of the mesh's elements (of this
    process's part, on a distributed mesh, whose caller reduces the sums): the rule of
    :func:`l2_difference`."""
    kind = {2: ngsolve.ET.TRIG, 3: ngsolve.ET.TET}[mesh.dim]
    elements = mesh.ngmesh.Elements2D() if mesh.dim == 2 else mesh.ngmesh.Elements3D()
    if np.any(elements.NumPy()["type"] != int(kind)):
        raise InputError("compare needs a mesh of triangles (2D) or tetrahedra (3D)")
    rule = ngsolve.IntegrationRule(kind, degree)
    mips = mesh.MapToAllElements(rule, ngsolve.VOL)
    jac = np.abs(np.asarray(ngsolve.Det(ngsolve.specialcf.JacobianMatrix(mesh.dim))(mips)).ravel())
    weights = jac * np.tile(np.asarray(rule.weights), mesh.ne)
    coords = [np.asarray(c(mips)).ravel() for c in (ngsolve.x, ngsolve.y, ngsolve.z)[: mesh.dim]]
    if axisymmetric:
        weights = weights * coords[0]
    values = np.asarray(cf(mips)).ravel()
    ref = np.asarray(reference(*coords), dtype=float).ravel()
    if ref.shape != values.shape:
        raise InputError(f"reference must return one value per point (shape {values.shape}), got {ref.shape}")
    return values - ref, ref, weights


def write_vtu(path, mesh, fields: dict, subdivision: int = 0) -> None:
    """Write coefficient functions on ``mesh`` as one VTU file, whole or not at all.

    NGSolve's ``VTKOutput`` writes into a temporary folder beside ``path``; the file is then renamed into place
    (so a reader never sees half a file, and a failure leaves no file). ``subdivision`` bisects each element
    that many times for the output.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(2, "no such folder for the output file", path)
    if os.path.isdir(path):
        raise IsADirectoryError(21, "is a folder, not a file", path)
    subdivision = check_int("subdivision", subdivision, low=0)
    tmp = tempfile.mkdtemp(dir=folder, prefix=".tmp-vtu-")
    try:
        stem = os.path.join(tmp, "fields")
        ngsolve.VTKOutput(mesh, coefs=list(fields.values()), names=list(fields), filename=stem,
                          subdivision=subdivision).Do()
        os.replace(stem + ".vtu", path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
