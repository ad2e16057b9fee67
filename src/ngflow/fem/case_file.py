"""Finite-element case files (TOML) for ``ngflow fem CASE.toml``: the problem, its solve options, the output.

A case file holds plain data; :func:`load_case` turns it into a :class:`~ngflow.fem.FluidityProblem` (a given
stress field, ``kind = "fluidity"``) or a :class:`~ngflow.fem.FlowProblem` (the coupled flow,
``kind = "flow"``) and the keyword options of :func:`ngflow.solve`. Every bad key or value raises
:class:`~ngflow.errors.InputError` naming the file and the key. The format (docs/fem.md, "Case files")::

    kind = "flow"                     # or "fluidity"
    label = "annular cell"            # optional
    material = "kk2012-disks"         # a preset, or a table: {preset = "kk2012-disks", A = 0.5}

    [geometry]                        # a shape of ngflow.fem.geometry and its parameters
    shape = "annulus"
    inner_radius = 10.0
    outer_radius = 20.0

    [flow]                            # kind = "flow": driven_wall, pressure, body_force, default_fluidity
    driven_wall = "inner"             # optional: without it the body force and tractions drive the flow

    [boundary.inner]                  # kind = "flow": one table per boundary (periodic sides excepted)
    velocity = ["-0.25 * y / sqrt(x*x + y*y)", "0.25 * x / sqrt(x*x + y*y)"]
    fluidity = "local"
    [boundary.outer]
    velocity = [0.0, 0.0]

    [solve]                           # options of ngflow.solve for this kind
    order = 3
    maxh = 1.5

    [output]                          # folder (default <CASE stem>-fem), subdivision, plots
    plots = true

With ``kind = "fluidity"`` the stress field is in ``[fluidity]`` (``mu``, ``pressure``, ``coordinates``,
``default_boundary``) and ``[boundary]`` maps names to fluidity conditions (``inner = "local"``). Fields
and velocity components are numbers or expressions in the coordinates ``x, y`` (``z`` in 3D; ``r, z`` on an
axisymmetric meridian plane) with ``+ - * / **``, the constants ``pi`` and ``e`` and the functions
``sqrt exp log sin cos tan atan2 hypot abs min max``; a free velocity component is ``"free"``.
"""

from __future__ import annotations

import ast
import inspect
import math
import os
from dataclasses import dataclass, field
from typing import Any

from . import _ngsolve_ops  # noqa: F401  (first: NGSolve, or what to install; the law's ops)
import ngsolve

from .. import defaults
from ..errors import InputError, check_choice
from ..io.toml import check_keys, load_toml, material_from_table, table
from . import geometry as _geometry

__all__ = ["FemCase", "load_case", "expression", "KINDS", "SOLVE_KEYS"]

#: problem kinds of a case file
KINDS = ("fluidity", "flow")
#: the keys of [solve] for each kind: the options of its solver (checked there)
SOLVE_KEYS = {
    "fluidity": ("order", "maxh", "refinements", "preconditioner", "tol", "maxiter", "quadrature_bonus", "threads"),
    "flow": ("order", "maxh", "refinements", "tol", "maxiter", "regularisation"),
}
_TOP_KEYS = ("kind", "label", "material", "geometry", "fluidity", "flow", "boundary", "solve", "output")
_OUTPUT_KEYS = ("folder", "subdivision", "plots")
_FLUIDITY_KEYS = ("mu", "pressure", "coordinates", "default_boundary")
_FLOW_KEYS = ("driven_wall", "pressure", "body_force", "default_fluidity")
_WALL_KEYS = ("velocity", "pressure", "traction", "fluidity", "symmetry")
_FREE = "free"


@dataclass(frozen=True)
class FemCase:
    """A case file read: the problem, the options of :func:`ngflow.solve`, the output settings, the file."""

    kind: str
    problem: Any
    options: dict
    output: dict
    path: str
    text: str = field(repr=False, default="")


def load_case(path) -> FemCase:
    """Read a finite-element case file (TOML; the module docstring gives the format).

    Raises
    ------
    InputError
        ``"<path>: <key>: ..."`` for a missing file, invalid TOML, an unknown key or a bad value.
    """
    path = os.fspath(path)
    spec = load_toml(path, "finite-element case file")
    try:
        return _build(spec, path)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def _build(spec, path) -> FemCase:
    check_keys(spec, _TOP_KEYS, "case file")
    if "kind" not in spec:
        raise InputError(f"kind must be given, one of {', '.join(map(repr, KINDS))}")
    kind = check_choice("kind", spec["kind"], KINDS)
    other = "flow" if kind == "fluidity" else "fluidity"
    if other in spec:
        raise InputError(f"[{other}] is for kind = {other!r}; this case is kind = {kind!r}")
    label = spec.get("label", "")
    if not isinstance(label, str):
        raise InputError(f"label must be a string, got {label!r}")
    material = material_from_table(spec.get("material", defaults.MATERIAL))
    geometry_spec = table(spec, "geometry")
    geometry = _geometry_from(geometry_spec)
    boundary = table(spec, "boundary")
    if kind == "fluidity":
        problem = _fluidity_problem(table(spec, "fluidity"), boundary, geometry, material, label)
    else:
        problem = _flow_problem(table(spec, "flow"), boundary, geometry, material, label)
    options = table(spec, "solve")
    check_keys(options, SOLVE_KEYS[kind], "solve")
    output = table(spec, "output")
    check_keys(output, _OUTPUT_KEYS, "output")
    if "folder" in output and not (isinstance(output["folder"], str) and output["folder"]):
        raise InputError(f"output.folder must be a non-empty string, got {output['folder']!r}")
    if "plots" in output and not isinstance(output["plots"], bool):
        raise InputError(f"output.plots must be true or false, got {output['plots']!r}")
    if "subdivision" in output and not (isinstance(output["subdivision"], int) and not isinstance(
            output["subdivision"], bool) and 0 <= output["subdivision"] <= 4):
        raise InputError(f"output.subdivision must be an integer in [0, 4], got {output['subdivision']!r}")
    with open(path, encoding="utf-8-sig") as fh:
        text = fh.read()
    return FemCase(kind=kind, problem=problem, options=options, output=output, path=path, text=text)


def _geometry_from(spec):
    if "shape" not in spec:
        raise InputError(f"geometry.shape must be given, one of {', '.join(map(repr, _geometry.SHAPES))}")
    shape = check_choice("geometry.shape", spec.pop("shape"), tuple(_geometry.SHAPES))
    make = _geometry.SHAPES[shape]
    parameters = list(inspect.signature(make).parameters)
    check_keys(spec, parameters, f"geometry (shape {shape!r})")
    try:
        return make(**spec)
    except InputError as exc:
        raise InputError(f"geometry: {exc}") from None
    except TypeError as exc:   # a parameter without a default left out
        raise InputError(f"geometry (shape {shape!r}) needs {', '.join(parameters)}: {exc}") from None


def _fluidity_problem(spec, boundary, geometry, material, label):
    from .problem import FluidityProblem

    check_keys(spec, _FLUIDITY_KEYS, "fluidity")
    if "mu" not in spec:
        raise InputError("fluidity.mu must be given (a number or an expression in the coordinates)")
    coordinates = spec.get("coordinates", "cartesian")
    names = ("r", "z") if coordinates == "axisymmetric" else ("x", "y", "z")
    fields = {name: _field(spec[name], f"fluidity.{name}", names) for name in ("mu", "pressure") if name in spec}
    for name, value in boundary.items():
        if isinstance(value, dict):
            raise InputError(f"boundary.{name} must be a fluidity condition ('local', 'zero_flux', 'symmetry' or "
                             "a value >= 0) for kind = 'fluidity', not a table")
    extra = {"default_boundary": spec["default_boundary"]} if "default_boundary" in spec else {}
    try:
        return FluidityProblem(geometry, material=material, boundary=boundary, coordinates=coordinates,
                               label=label, **fields, **extra)
    except InputError as exc:
        raise InputError(f"fluidity: {exc}") from None


def _flow_problem(spec, boundary, geometry, material, label):
    from .flow import FlowBC, FlowProblem

    check_keys(spec, _FLOW_KEYS, "flow")
    names = ("x", "y")
    walls, fluidity = {}, {}
    for name, wall in boundary.items():
        where = f"boundary.{name}"
        if not isinstance(wall, dict):
            raise InputError(f"{where} must be a table ([{where}] with velocity, pressure, traction, fluidity) for "
                             f"kind = 'flow', got {wall!r}")
        check_keys(wall, _WALL_KEYS, where)
        if "symmetry" in wall:   # a mirror line of the flow: FlowBC(symmetry=True), nothing else given there
            if wall["symmetry"] is not True or set(wall) - {"symmetry"}:
                raise InputError(f"{where}.symmetry must be true, alone in its table (a mirror line takes no "
                                 f"velocity, pressure, traction or fluidity), got {dict(wall)!r}")
            walls[name] = FlowBC(symmetry=True)
            continue
        velocity = wall.get("velocity", [_FREE, _FREE])
        if not (isinstance(velocity, list) and len(velocity) == 2):
            raise InputError(f"{where}.velocity must be a list of two components (numbers, expressions or "
                             f"'free'), got {velocity!r}")
        components = tuple(None if c == _FREE else _field(c, f"{where}.velocity", names) for c in velocity)
        traction = wall.get("traction")
        if traction is not None:
            if not (isinstance(traction, list) and len(traction) == 2):
                raise InputError(f"{where}.traction must be a list of two components, got {traction!r}")
            traction = tuple(_field(c, f"{where}.traction", names) for c in traction)
        try:
            walls[name] = FlowBC(velocity=components, pressure=wall.get("pressure"), traction=traction)
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
        if "fluidity" in wall:
            fluidity[name] = wall["fluidity"]
    options = {}
    if "pressure" in spec:
        options["pressure"] = spec["pressure"]
    if "default_fluidity" in spec:
        options["default_fluidity"] = spec["default_fluidity"]
    if "body_force" in spec:
        force = spec["body_force"]
        if not (isinstance(force, list) and len(force) == 2):
            raise InputError(f"flow.body_force must be a list of two components, got {force!r}")
        options["body_force"] = tuple(_field(c, "flow.body_force", names) for c in force)
    try:
        # no driven_wall: a flow driven by its weight or the tractions alone (no wall stress reported)
        return FlowProblem(geometry, walls=walls, driven_wall=spec.get("driven_wall"), material=material,
                           fluidity=fluidity, label=label, **options)
    except InputError as exc:
        raise InputError(f"flow: {exc}") from None


def _field(value, where, names):
    if isinstance(value, bool):
        raise InputError(f"{where} must be a number or an expression, got {value!r}")
    if isinstance(value, (int, float)):
        if not math.isfinite(value):
            raise InputError(f"{where} must be finite, got {value!r}")
        return float(value)
    if isinstance(value, str):
        return expression(value, where, names)
    raise InputError(f"{where} must be a number or an expression in {', '.join(names)}, got {value!r}")


# -- expressions -----------------------------------------------------------------------------------------

def _abs(a):
    return ngsolve.IfPos(a, a, -a)


_FUNCTIONS = {
    "sqrt": (1, ngsolve.sqrt), "exp": (1, ngsolve.exp), "log": (1, ngsolve.log), "sin": (1, ngsolve.sin),
    "cos": (1, ngsolve.cos), "tan": (1, ngsolve.tan), "atan2": (2, ngsolve.atan2), "abs": (1, _abs),
    "hypot": (2, lambda a, b: ngsolve.sqrt(a * a + b * b)),
    "min": (2, lambda a, b: ngsolve.IfPos(a - b, b, a)), "max": (2, lambda a, b: ngsolve.IfPos(a - b, a, b)),
}
_CONSTANTS = {"pi": math.pi, "e": math.e}
_BINARY = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a ** b}


def expression(text: str, where: str, names=("x", "y", "z")):
    """An arithmetic expression in the coordinate names as an NGSolve coefficient function.

    ``names`` are bound to NGSolve's ``x, y, z`` in order (``("r", "z")`` names the meridian plane's
    ``x, y``). Only numbers, those names, ``pi``, ``e``, ``+ - * / **``, unary minus and the functions of the
    module docstring are allowed: the text is parsed, never evaluated by Python.

    Raises
    ------
    InputError
        Naming ``where`` and what is not allowed.
    """
    coords = dict(zip(names, (ngsolve.x, ngsolve.y, ngsolve.z)))
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise InputError(f"{where}: {text!r} is not an expression ({exc.msg})") from None

    def build(node):
        if isinstance(node, ast.Expression):
            return build(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id in coords:
                return coords[node.id]
            if node.id in _CONSTANTS:
                return _CONSTANTS[node.id]
            raise InputError(f"{where}: unknown name {node.id!r} in {text!r}; allowed: "
                             f"{', '.join([*coords, *_CONSTANTS])} and the functions {', '.join(_FUNCTIONS)}")
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return _BINARY[type(node.op)](build(node.left), build(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            value = build(node.operand)
            return -value if isinstance(node.op, ast.USub) else value
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and not node.keywords:
            name = node.func.id
            if name not in _FUNCTIONS:
                raise InputError(f"{where}: unknown function {name!r} in {text!r}; allowed: "
                                 f"{', '.join(_FUNCTIONS)}")
            arity, fn = _FUNCTIONS[name]
            if len(node.args) != arity:
                raise InputError(f"{where}: {name} takes {arity} argument(s) in {text!r}")
            args = [ngsolve.CoefficientFunction(a) if isinstance(a, float) else a for a in map(build, node.args)]
            return fn(*args)
        raise InputError(f"{where}: {ast.unparse(node)!r} is not allowed in {text!r} (numbers, "
                         f"{', '.join(coords)}, + - * / **, and the functions {', '.join(_FUNCTIONS)})")

    value = build(tree)
    return value if isinstance(value, ngsolve.CoefficientFunction) else ngsolve.CoefficientFunction(value)
