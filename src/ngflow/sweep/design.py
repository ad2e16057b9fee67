"""Designs of a sweep: a grid, random or Latin-hypercube sample over case and material parameters.

A :class:`Design` names a geometry (a key of :data:`ngflow.cases.GEOMETRIES`), the case parameters held
fixed (the material among them: a preset or a :class:`~ngflow.Material`), and the varied
:class:`Parameter` s. A varied parameter is any field of the case class (``radius``, ``wall_speed``,
``weight``, a wall's fluidity value, ...) or, written ``material.<field>``, any numeric field of the material
(``material.A``, ``material.mu_s``, ...): each design point's material is
``dataclasses.replace(material, **{field: value})``.

* ``"grid"``: the Cartesian product of each parameter's ``values`` (or ``num`` points from ``low`` to
  ``high``, evenly spaced in the parameter or in its logarithm), the last parameter varying fastest.
* ``"random"``: ``samples`` independent uniform draws in ``[low, high]`` (or in ``[ln low, ln high]``),
  from :func:`numpy.random.default_rng` seeded with ``seed``.
* ``"lhs"``: a Latin hypercube of ``samples`` points (:class:`scipy.stats.qmc.LatinHypercube`, seeded),
  mapped the same way: every parameter's range is cut into ``samples`` strata, each hit once.

:func:`load_sweep_config` reads a design and the solve options from TOML (``ngflow sweep CONFIG.toml``; the
format is in ``docs/sweeps.md``); every error names the file and the field.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..errors import InputError, check_choice, check_int, check_real
from ..io.toml import material_from_table

__all__ = ["Parameter", "Design", "SweepConfig", "load_sweep_config", "DESIGNS", "MATERIAL_PARAMETERS"]

#: Design kinds.
DESIGNS = ("grid", "random", "lhs")
#: Material fields a design may vary (as ``material.<name>``).
MATERIAL_PARAMETERS = ("mu_s", "b", "A", "alpha", "d", "mass", "density")
#: A design larger than this is refused (a typo in ``num`` should not start a year of solves).
MAX_POINTS = 10_000_000
_MATERIAL = "material."


@dataclass(frozen=True)
class Parameter:
    """One varied parameter: explicit ``values`` (grid designs), or a range ``[low, high]`` sampled
    linearly or in the logarithm (``scale = "log"``), with ``num`` points in a grid design."""

    name: str
    low: float | None = None
    high: float | None = None
    scale: str = "linear"
    num: int | None = None
    values: tuple | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"a parameter name must be a non-empty string, got {self.name!r}")
        where = self.where
        check_choice(f"{where}.scale", self.scale, ("linear", "log"))
        if self.values is not None:
            if self.low is not None or self.high is not None or self.num is not None:
                raise InputError(f"{self.where}: give either values or low/high (with num for a grid), not both")
            values = self.values
            if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or len(values) == 0:
                raise InputError(f"{self.where}.values must be a non-empty list of numbers, got {values!r}")
            vals = tuple(check_real(f"{self.where}.values[{i}]", v) for i, v in enumerate(values))
            if len(set(vals)) != len(vals):
                raise InputError(f"{self.where}.values must not repeat, got {list(vals)}")
            object.__setattr__(self, "values", vals)
            return
        if self.low is None or self.high is None:
            raise InputError(f"{self.where}: give values = [...] or both low and high")
        low = check_real(f"{self.where}.low", self.low)
        high = check_real(f"{self.where}.high", self.high)
        if not high > low:
            raise InputError(f"{self.where}.high must be > low = {low:g}, got {high:g}")
        if self.scale == "log" and low <= 0.0:
            raise InputError(f"{self.where}.low must be > 0 for scale = 'log', got {low:g}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        if self.num is not None:
            object.__setattr__(self, "num", check_int(f"{self.where}.num", self.num, low=1, high=MAX_POINTS))

    @property
    def where(self) -> str:
        """How messages name the parameter (as in a configuration: ``parameters.radius``)."""
        return f"parameters.{self.name}"

    @property
    def is_material(self) -> bool:
        return self.name.startswith(_MATERIAL)

    def grid_values(self) -> np.ndarray:
        """The values of a grid design."""
        if self.values is not None:
            return np.array(self.values, dtype=float)
        if self.num is None:
            raise InputError(f"{self.where}: a grid design needs values = [...] or num (points from low to high)")
        if self.num == 1:
            return np.array([self.low])
        if self.scale == "log":
            return np.exp(np.linspace(math.log(self.low), math.log(self.high), self.num))
        return np.linspace(self.low, self.high, self.num)

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map points of ``[0, 1)`` to the range (linearly, or in the logarithm)."""
        if self.values is not None:
            raise InputError(f"{self.where}: values applies to grid designs; a random or lhs design needs low "
                             f"and high")
        if self.num is not None:
            raise InputError(f"{self.where}: num applies to grid designs (random and lhs take samples)")
        if self.scale == "log":
            lo, hi = math.log(self.low), math.log(self.high)
            return np.exp(lo + (hi - lo) * u)
        return self.low + (self.high - self.low) * u

    def to_dict(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None and k != "name"}


@dataclass(frozen=True)
class Design:
    """What a sweep solves: a geometry, fixed case parameters and a design over varied parameters.

    Parameters
    ----------
    geometry : str
        A key of :data:`ngflow.cases.GEOMETRIES` (``"annular"``, ``"planar"``, ``"chute"``).
    parameters : sequence of Parameter
        The varied parameters (case fields, or ``material.<field>``).
    kind : {"grid", "random", "lhs"}
    samples : int, optional
        Design points of a random or lhs design (>= 1).
    seed : int
        Seed of a random or lhs design (>= 0).
    fixed : dict
        Case parameters held fixed; ``material`` a preset name or a :class:`~ngflow.Material`.
    """

    geometry: str
    parameters: tuple
    kind: str = "grid"
    samples: int | None = None
    seed: int = 0
    fixed: dict = field(default_factory=dict)

    def __post_init__(self):
        from ..cases import GEOMETRIES
        from ..rheology import get_material

        check_choice("geometry", self.geometry, tuple(GEOMETRIES))
        check_choice("design", self.kind, DESIGNS)
        params = tuple(self.parameters)
        if not params:
            raise InputError("a design needs at least one varied parameter")
        for p in params:
            if not isinstance(p, Parameter):
                raise InputError(f"parameters must be Parameter objects, got {type(p).__name__}")
        names = [p.name for p in params]
        if len(set(names)) != len(names):
            raise InputError(f"parameters must not repeat, got {names}")
        object.__setattr__(self, "parameters", params)
        fields = self.case_fields()
        fixed = dict(self.fixed)
        for name in fixed:
            if name not in fields:
                raise InputError(f"fixed.{name} is not a parameter of {self.geometry}; its parameters are "
                                 f"{', '.join(sorted(fields))}")
        fixed["material"] = get_material(fixed.get("material", defaults.MATERIAL))
        object.__setattr__(self, "fixed", fixed)
        for p in params:
            if p.is_material:
                sub = p.name[len(_MATERIAL):]
                check_choice(f"parameters: {p.name!r} names a material field that", sub, MATERIAL_PARAMETERS)
            elif p.name not in fields or p.name == "material":
                allowed = sorted(f for f in fields if f != "material")
                raise InputError(f"parameters: {p.name!r} is not a parameter of {self.geometry}; vary one of "
                                 f"{', '.join(allowed)} or material.<{'|'.join(MATERIAL_PARAMETERS)}>")
            elif p.name in self.fixed:
                raise InputError(f"parameters: {p.name!r} is both fixed and varied")
        if self.kind == "grid":
            if self.samples is not None:
                raise InputError("samples applies to random and lhs designs (a grid's size is its values)")
            n = 1
            for p in params:
                n *= len(p.grid_values())
            if n > MAX_POINTS:
                raise InputError(f"the grid has {n} points, more than {MAX_POINTS}")
        else:
            object.__setattr__(self, "samples", check_int("samples", self.samples, low=1, high=MAX_POINTS))
            object.__setattr__(self, "seed", check_int("seed", self.seed, low=0))
            for p in params:
                p.from_unit(np.zeros(1))    # values / num are grid-only: refused here, by name

    def case_fields(self) -> set:
        from ..cases import GEOMETRIES

        return {f.name for f in dataclasses.fields(GEOMETRIES[self.geometry])}

    @property
    def names(self) -> list:
        return [p.name for p in self.parameters]

    def table(self) -> dict:
        """The design points: parameter name -> array of shape ``(n,)``."""
        params = self.parameters
        if self.kind == "grid":
            axes = [p.grid_values() for p in params]
            mesh = np.meshgrid(*axes, indexing="ij")
            return {p.name: m.ravel() for p, m in zip(params, mesh)}
        if self.kind == "random":
            u = np.random.default_rng(self.seed).random((self.samples, len(params)))
        else:
            from scipy.stats import qmc

            try:
                sampler = qmc.LatinHypercube(d=len(params), rng=self.seed)
            except TypeError:   # scipy < 1.15 names it seed
                sampler = qmc.LatinHypercube(d=len(params), seed=self.seed)
            u = sampler.random(self.samples)
        return {p.name: p.from_unit(u[:, k]) for k, p in enumerate(params)}

    def __len__(self) -> int:
        if self.kind == "grid":
            return int(np.prod([len(p.grid_values()) for p in self.parameters]))
        return int(self.samples)

    def cases(self, table: dict | None = None) -> tuple[list, list]:
        """Build each design point's case. Returns ``(cases, invalid)``: ``cases[i]`` is None where the
        point's parameters were refused, ``invalid[i]`` then the reason (else ``""``)."""
        from ..cases import GEOMETRIES

        cls = GEOMETRIES[self.geometry]
        table = self.table() if table is None else table
        n = len(next(iter(table.values())))
        base = self.fixed["material"]
        fixed = {k: v for k, v in self.fixed.items() if k != "material"}
        case_names = [p.name for p in self.parameters if not p.is_material]
        mat_names = [p.name for p in self.parameters if p.is_material]
        cases, invalid = [], []
        for i in range(n):
            try:
                mat = base
                if mat_names:
                    mat = dataclasses.replace(base, **{m[len(_MATERIAL):]: float(table[m][i]) for m in mat_names})
                kwargs = {**fixed, **{c: float(table[c][i]) for c in case_names}, "material": mat}
                cases.append(cls(**kwargs))
                invalid.append("")
            except InputError as exc:
                cases.append(None)
                invalid.append(" ".join(str(exc).split()))
        return cases, invalid

    def to_dict(self) -> dict:
        """Plain data (for the result's attributes)."""
        fixed = {k: (v.to_dict() if k == "material" else v) for k, v in self.fixed.items()}
        return {"geometry": self.geometry, "design": self.kind, "samples": self.samples, "seed": self.seed,
                "fixed": fixed, "parameters": {p.name: p.to_dict() for p in self.parameters}}


@dataclass(frozen=True)
class SweepConfig:
    """A design and the solve options of a sweep (:func:`load_sweep_config`)."""

    design: Design
    points: int = defaults.POINTS
    profiles: int = 0
    source: str = ""
    text: str = ""


_TOP_KEYS = ("geometry", "design", "samples", "seed", "points", "profiles", "fixed", "parameters")
_PARAM_KEYS = ("low", "high", "scale", "num", "values")
POINTS_RANGE = (5, 200_000)


def load_sweep_config(path) -> SweepConfig:
    """Read a sweep configuration (TOML): the design and the solve options.

    Raises
    ------
    InputError
        For a missing or malformed file and for every unknown key or bad value, naming the file and the
        field (``sweep.toml: parameters.radius.low must be a real number ...``).
    """
    from ..io.toml import tomllib
    from ..io.text import read_text

    path = os.fspath(path)
    text = read_text(path, "sweep configuration")   # names the file; UTF-8 with a BOM allowed
    try:
        cfg = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    try:
        return _config(cfg, path, text)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def _config(cfg: dict, path: str, text: str) -> SweepConfig:
    _check_keys(cfg, _TOP_KEYS, "the sweep configuration")
    if "geometry" not in cfg:
        raise InputError("geometry is missing (one of the registered flows, e.g. geometry = \"annular\")")
    geometry = cfg["geometry"]
    if not isinstance(geometry, str):
        raise InputError(f"geometry must be a string, got {geometry!r}")
    kind = cfg.get("design", "grid")
    fixed = _table(cfg, "fixed")
    if "material" in fixed:
        fixed["material"] = material_from_table(fixed["material"], "fixed.material")
    params_spec = _table(cfg, "parameters")
    if not params_spec:
        raise InputError("[parameters] is empty: vary at least one parameter ([parameters.radius] low/high ...)")
    params = []
    for name, spec in params_spec.items():
        if name == "material":
            if not isinstance(spec, dict) or not spec:
                raise InputError("parameters.material must hold tables, e.g. [parameters.material.A]")
            for sub, sub_spec in spec.items():
                params.append(_parameter(f"material.{sub}", sub_spec))
        else:
            params.append(_parameter(name, spec))
    for key in ("samples", "seed", "points", "profiles"):
        if key in cfg:
            check_int(key, cfg[key])
    design = Design(geometry=geometry, parameters=tuple(params), kind=kind, samples=cfg.get("samples"),
                    seed=cfg.get("seed", 0), fixed=fixed)
    points = check_int("points", cfg.get("points", defaults.POINTS), low=POINTS_RANGE[0], high=POINTS_RANGE[1])
    profiles = check_int("profiles", cfg.get("profiles", 0), low=0, high=100_000)
    return SweepConfig(design=design, points=points, profiles=profiles, source=path, text=text)


def _parameter(name: str, spec) -> Parameter:
    where = f"parameters.{name}"
    if isinstance(spec, list):      # radius = [10, 20] is shorthand for values
        spec = {"values": spec}
    if not isinstance(spec, dict):
        raise InputError(f"{where} must be a table (low, high, scale, num) or a list of values, got {spec!r}")
    _check_keys(spec, _PARAM_KEYS, where)
    if "num" in spec:
        check_int(f"{where}.num", spec["num"])
    return Parameter(name=name, **spec)


def _table(cfg: dict, key: str) -> dict:
    value = cfg.get(key, {})
    if not isinstance(value, dict):
        raise InputError(f"{key} must be a table ([{key}]), got {value!r}")
    return dict(value)


def _check_keys(spec: dict, allowed, where: str) -> None:
    for key in spec:
        if key not in allowed:
            raise InputError(f"unknown key {key!r} in {where}; allowed: {', '.join(allowed)}")
