"""The dataset file format: a CSV table described by TOML keys, read into (and written from) the data model.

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
    velocity = "v"                 # mu, pressure (an empty cell: no stress measured in that bin),
                                   # packing_fraction, weight (per point), included (1 fitted, 0 left out)

    [position]
    unit = "d"                     # d | R | H | W (fraction of the geometry's length) | m, cm, mm, um
    origin = "model"               # model | annular: axis, inner_wall | planar: moving_wall, fixed_wall
                                   #  | chute: centre, wall
    [velocity]
    unit = "model"                 # model | wall (v / V_wall) | centre (v / v(0)) | m/s, cm/s, mm/s
    boundary_velocity = "wall"     # "wall" | a number (velocity unit above) | "fit" | "measured" (wall bin)
    boundary_velocity_error = 0.03 # optional: fitted with the prior (u - given) / error
    fixed_wall_velocity = 0.0      # slip at the fixed wall (chute: both walls): number | "fit" | "measured"
    fixed_wall_velocity_error = .. # as boundary_velocity_error
    residual = "deficit"           # optional: "log" | "linear" | "deficit" (chute: ln of 1 - v/v_cen)
    relative_error = 0.02          # instead of an error column (default: unweighted, 1)

    [stress]
    source = "ideal"               # ideal (the geometry's formula) | measured (columns mu, pressure)
    exclude_walls = 0.0            # measured stress bins within this many d of a wall are not used

    [exclude]                      # rows left out of the fit (they stay in the exported table)
    walls = 0.0                    # within this many d of either wall; or driven_wall / fixed_wall
    min_velocity = 0.0             # creep slower than this (velocity unit above) is left out (a chute: the
                                   # rows next to its walls, with a warning)
    min_deficit = 0.0              # chute: plug rows with 1 - v/v_max below this are left out
    range = [lo, hi]               # keep only model coordinates in [lo, hi]

    [walls]                        # fluidity conditions: driven, fixed (the chute: fixed only)

    [units]                        # only for dimensional data; numbers are SI, strings carry a unit
    grain_diameter = "2 mm"        # the mean diameter (model units are per mean grain)
    wall_pressure = "1600 Pa"      # N/m for 2D
    density = "2500 kg/m^3"        # 3D solid density (or grain_mass = "..." for 2D disks)
    gravity = "9.81 m/s^2"         # with packing_fraction or bulk_density, gives the weight w_g
    packing_fraction = 0.6

    [provenance]                   # free-form: where the data came from (kept on the dataset, in reports)
    source = "DEM, run 12"

Model coordinates are those of :mod:`ngflow.cases`: annular ``x = r/d``, planar ``x = y/d`` the depth below
the moving wall, chute ``x/d`` from the centre line. Velocities are in ``d sqrt(P_wall/m)`` (2D) or
``sqrt(P_wall/rho_s)`` (3D); dimensional data is converted by :class:`~ngflow.io.units.Conversion`. A ``mu``
column is ``|tau| / P``: negative values (a signed ``tau_xy / sigma_xx``) are taken in magnitude, with a warning.
``kind = "mu_I"`` accepts ``[units]`` with columns ``shear_rate`` (1/s) and ``pressure`` (Pa, N/m in 2D).

What a geometry takes is read from its case class (:data:`ngflow.cases.GEOMETRIES`): the ``[geometry]`` keys
are the class's fields (less the material, the wall conditions, which are ``[walls]``, and the fields filled
from measured columns), the position unit ``R``/``H``/``W`` is its ``size_symbol`` and the origins its
``origins`` (mapped by its ``model_position``). Only ``weight_ratio`` (``w_g`` times the size) and the weight
from ``units.gravity`` are the format's own, for a case with a ``weight`` field.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings

import numpy as np

from ..cases import GEOMETRIES, FluidityBC
from ..errors import InputError, check_choice, check_int, check_real
from .datasets import MuIDataset, ProfileDataset, dataset_facts, geometry_class, geometry_types
from .tables import read_table, write_csv
from .toml import check_keys, dump_toml, load_toml
from .toml import table as subtable
from .units import UNITS, Conversion, parse_quantity

__all__ = ["read_dataset", "dataset_from_spec", "write_dataset"]

_PROFILE_COLUMNS = ("position", "velocity", "velocity_error", "velocity_relative_error", "mu", "pressure",
                    "packing_fraction", "weight", "included")
_MUI_COLUMNS = ("inertial_number", "mu", "mu_error", "weight", "included")
_TOP_KEYS = ("kind", "file", "name", "fit_weight", "dimension", "geometry", "columns", "position", "velocity",
             "stress", "exclude", "units", "walls", "path", "provenance")
#: The reason given for a row whose ``included`` cell is 0.
_TABLE_EXCLUDED = "included = 0 in the table"


# ---------------------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------------------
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

    Raises
    ------
    InputError
        Naming the field, and this file (or, with ``overrides``, leaving the caller to name both).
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

    Parameters
    ----------
    spec : dict
        The keys; ``path`` (a sidecar to start from, its keys overridden by the others) is accepted too, as in
        a fit configuration's ``[[dataset]]`` entries.
    base_dir : str
        Folder of relative file names.
    dimension : {2, 3}, optional
        The material's dimension, for dimensional data (the spec's ``dimension`` key wins).

    Returns
    -------
    ProfileDataset or MuIDataset

    Raises
    ------
    InputError
        Naming the field for any unknown key, wrong type or out-of-range value, and the CSV file for a bad table.
    """
    check_keys(spec, _TOP_KEYS, "dataset")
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
    columns = subtable(spec, "columns")
    for key, column in columns.items():
        if not isinstance(column, str):
            raise InputError(f"columns.{key} must be the name of a CSV column (a string), got {column!r}")
    provenance = _plain(subtable(spec, "provenance"))
    table = read_table(file)
    fit_weight = spec.get("fit_weight", 1.0)
    if kind == "mu_I":
        ds = _mu_i_dataset(spec, table, columns, name, file, fit_weight, dimension)
    else:
        ds = _profile_dataset(spec, table, columns, name, file, fit_weight, dimension)
    return dataclasses.replace(ds, provenance=provenance) if provenance else ds


def _plain(value):
    """TOML values as JSON-ready data: dates and times as ISO 8601 text (for reports), the rest unchanged."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value.isoformat() if hasattr(value, "isoformat") else value


def _file_name(spec: dict, key: str) -> str:
    value = spec[key]
    if not isinstance(value, str) or not value:
        raise InputError(f"{key} must be a file name (a string), got {value!r}")
    return value


def _column(table: dict, name: str, field_name: str, path: str, required: bool,
            missing: bool = False) -> np.ndarray | None:
    """Column ``name`` of ``table`` (the role ``field_name``); empty cells are refused unless ``missing``."""
    if name is None:
        if required:
            raise InputError(f"columns.{field_name} is required")
        return None
    if name not in table:
        raise InputError(f"{path}: columns.{field_name} names column {name!r}, not in the file "
                         f"(columns: {', '.join(table)})")
    values = table[name]
    if missing:
        if np.any(np.isinf(values)):
            raise InputError(f"{path}: column {name!r} ({field_name}) has an infinite value")
    elif not np.all(np.isfinite(values)):
        bad = int(np.flatnonzero(~np.isfinite(values))[0]) + 1
        raise InputError(f"{path}: column {name!r} ({field_name}) has a missing or non-finite value in data "
                         f"row {bad}")
    return values


def _mu_i_dataset(spec, table, columns, name, file, fit_weight, dimension=None):
    check_keys(columns, _MUI_COLUMNS + ("shear_rate", "pressure"), "columns")
    for key in ("geometry", "position", "velocity", "stress"):
        if key in spec:
            raise InputError(f"dataset {name}: [{key}] does not apply to kind = 'mu_I'")
    conv = None
    if "shear_rate" in columns or "pressure" in columns:
        if "units" not in spec:
            raise InputError(f"dataset {name}: columns.shear_rate and columns.pressure are dimensional: they need "
                             "a [units] table (grain_diameter and units.density (3D) or units.grain_mass (2D))")
        if "inertial_number" in columns or not ("shear_rate" in columns and "pressure" in columns):
            raise InputError(f"dataset {name}: give columns.inertial_number, or both columns.shear_rate (1/s) and "
                             "columns.pressure (Pa; N/m in 2D)")
    if "units" in spec:
        dim = spec.get("dimension", dimension)
        if dim is None:
            raise InputError(f"dataset {name}: dimensional data ([units]) needs the dimension (2 or 3): set "
                             "'dimension' in the dataset or fit with a material")
        conv = _mu_i_conversion(subtable(spec, "units"), check_int("dimension", dim, low=2, high=3))
    if "shear_rate" in columns:
        rate = _column(table, columns["shear_rate"], "shear_rate", file, True)
        pressure = _column(table, columns["pressure"], "pressure", file, True)
        if np.any(pressure <= 0) or np.any(rate < 0):
            raise InputError(f"{file}: columns.pressure must be > 0 and columns.shear_rate >= 0 on every row")
        if conv.dimension == 3:
            i = rate * conv.grain_diameter * np.sqrt(conv.density / pressure)
            conv._log("inertial number I = shear_rate d sqrt(rho_s / P), d the mean diameter")
        else:
            i = rate * np.sqrt(conv.grain_mass / pressure)
            conv._log("inertial number I = shear_rate sqrt(m / P), m the mean disk mass")
    else:
        i = _column(table, columns.get("inertial_number", "I"), "inertial_number", file, True)
    mu = _column(table, columns.get("mu", "mu"), "mu", file, True)
    mu = _unsigned_mu(mu, columns.get("mu", "mu"), file)
    sigma = _column(table, columns.get("mu_error"), "mu_error", file, False)
    weight = _column(table, columns.get("weight"), "weight", file, False)
    excl = subtable(spec, "exclude")
    check_keys(excl, ("range",), "exclude")
    reasons = _table_exclusions(table, columns, file, i.size)
    if "range" in excl:
        lo, hi = _range(excl["range"], "exclude.range")
        for k in np.flatnonzero((i < lo) | (i > hi)):
            reasons[k] = reasons[k] or "outside exclude.range"
    included = np.array([r == "" for r in reasons])
    return MuIDataset(name=name, inertial_number=i, mu=mu, sigma=sigma, point_weight=weight, included=included,
                      exclusion=tuple(reasons), fit_weight=fit_weight, source=file, conversion=conv)


def _mu_i_conversion(units: dict, dim: int) -> Conversion:
    """The grain scale of dimensional mu-I data: the mean diameter and mean mass (2D) or solid density (3D);
    a wall pressure is not needed (each row has its own pressure)."""
    check_keys(units, ("grain_diameter", "density", "grain_mass", "wall_pressure"), "units")
    if "wall_pressure" in units:
        return Conversion.from_spec(units, dim)
    if "grain_diameter" not in units:
        raise InputError("units.grain_diameter (the mean grain diameter) is required for dimensional data")
    d = parse_quantity(units["grain_diameter"], "length", "units.grain_diameter")
    key, kind = ("density", "density") if dim == 3 else ("grain_mass", "mass")
    other = "grain_mass" if dim == 3 else "density"
    if other in units:
        raise InputError(f"units.{other} does not apply in {dim}D; give units.{key}")
    if key not in units:
        raise InputError(f"units.{key} ({'solid density' if dim == 3 else 'mean mass of a disk'}) is required for "
                         f"{dim}D data")
    value = parse_quantity(units[key], kind, f"units.{key}")
    steps = [f"grain diameter d = {d:.6g} m (mean)", f"{key} = {value:.6g} {'kg/m^3' if dim == 3 else 'kg'}"]
    return Conversion(dimension=dim, grain_diameter=d, wall_pressure=math.nan,
                      density=value if dim == 3 else None, grain_mass=value if dim == 2 else None,
                      velocity_scale=math.nan, time_scale=math.nan, steps=steps)


def _table_exclusions(table, columns, file, n) -> list:
    """One reason per row: ``""``, or :data:`_TABLE_EXCLUDED` where the ``included`` column is 0."""
    flags = _column(table, columns.get("included"), "included", file, False)
    if flags is None:
        return [""] * n
    if not np.all((flags == 0) | (flags == 1)):
        raise InputError(f"{file}: the included column ({columns['included']!r}) must hold 1 (fitted) or 0 "
                         "(left out) on every row")
    return [_TABLE_EXCLUDED if f == 0 else "" for f in flags]


def _range(value, name):
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        raise InputError(f"{name} must be [low, high], got {value!r}")
    lo, hi = check_real(f"{name}[0]", value[0]), check_real(f"{name}[1]", value[1])
    if not hi > lo:
        raise InputError(f"{name} needs high > low, got {value!r}")
    return lo, hi


def _geometry_keys(cls) -> dict:
    """``[geometry]`` key -> the case class's dataclass field, for a dataset of ``cls``.

    Every field but the material, the wall conditions (``[walls]``), a wall stress (a dataset gives the wall
    speed) and the fields filled from measured columns.
    """
    facts = dataset_facts(cls)
    skip = {"material", "wall_stress", *cls.wall_fields, *facts.measured}
    to_key = {v: k for k, v in facts.renamed.items()}
    return {to_key.get(f.name, f.name): f for f in dataclasses.fields(cls) if f.name not in skip}


def _geometry(spec: dict, conv: Conversion | None):
    """``[geometry]`` -> ``(case class, parameters)``, lengths in d and speeds in model units.

    Numbers of a case field are lengths, except ``wall_speed`` (a speed) and ``weight`` (``w_g``,
    dimensionless; or ``weight_ratio`` = ``w_g`` times the size, or from ``units.gravity``). The size
    parameter and the wall speed must be > 0, a weight > 0 unless the case's default is 0; text fields take the
    values of :class:`~ngflow.io.datasets.MeasuredFields` ``choices``. A wall speed is required where the case
    could also be driven by a wall stress.
    """
    if "type" not in spec:
        raise InputError("geometry.type is required: one of " + ", ".join(geometry_types()))
    cls = geometry_class(spec["type"])
    kind = cls.name.replace("-", "_")
    fields = _geometry_keys(cls)
    has_weight = "weight" in fields and cls.size_parameter is not None
    check_keys(spec, ("type", *fields, *(("weight_ratio",) if has_weight else ())), f"geometry ({kind})")
    choices = dataset_facts(cls).choices
    all_fields = {f.name for f in dataclasses.fields(cls)}
    out: dict = {}
    for key, f in fields.items():
        if key == "weight":
            continue
        no_default = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if key not in spec:
            if no_default or (key == "wall_speed" and "wall_stress" in all_fields):
                raise InputError(f"geometry.{key} is required for {kind}")
            if isinstance(f.default, str):
                out[key] = f.default
            continue
        value, name = spec[key], f"geometry.{key}"
        if f.name in choices:
            out[key] = check_choice(name, value, choices[f.name])
        elif isinstance(value, str):
            if conv is None:
                raise InputError(f"{name} = {value!r} has a unit but the dataset has no [units] table")
            out[key] = conv.speed(value, name) if key == "wall_speed" else conv.length(value, name)
        elif key in ("wall_speed", cls.size_parameter):
            out[key] = check_real(name, value, low=0.0)
        else:
            out[key] = check_real(name, value)
    if "weight" in fields:
        out["weight"] = _weight(spec, fields["weight"], cls, out, conv)
    return cls, out


def _weight(spec, f, cls, geo, conv) -> float:
    """``w_g`` from ``geometry.weight``, ``geometry.weight_ratio`` / size, ``units.gravity``, or the default."""
    kind = cls.name.replace("-", "_")
    given = [k for k in ("weight", "weight_ratio") if k in spec]
    if len(given) > 1:
        raise InputError("give one of geometry.weight (w_g) or geometry.weight_ratio (w_g * length)")
    open_zero = f.default != 0.0     # a case that flows without gravity has weight 0 by default
    if given == ["weight"]:
        return check_real("geometry.weight", spec["weight"], low=0.0, low_open=open_zero)
    if given == ["weight_ratio"]:
        ratio = check_real("geometry.weight_ratio", spec["weight_ratio"], low=0.0, low_open=open_zero)
        return ratio / geo[cls.size_parameter]
    if conv is not None and conv.weight is not None:
        return conv.weight
    if f.default is not dataclasses.MISSING:
        return float(f.default)
    raise InputError(f"geometry.weight (or weight_ratio, or units.gravity) is required for the {kind}")


def _profile_dataset(spec, table, columns, name, file, fit_weight, dimension):
    check_keys(columns, _PROFILE_COLUMNS, "columns")
    dim = spec.get("dimension", dimension)
    conv = None
    if "units" in spec:
        if dim is None:
            raise InputError(f"dataset {name}: dimensional data ([units]) needs the dimension (2 or 3): set "
                             "'dimension' in the dataset or fit with a material")
        dim = check_int("dimension", dim, low=2, high=3)
        conv = Conversion.from_spec(subtable(spec, "units"), dim)
    cls, geo = _geometry(subtable(spec, "geometry"), conv)
    kind = cls.name.replace("-", "_")

    pos_spec = subtable(spec, "position")
    check_keys(pos_spec, ("unit", "origin"), "position")
    vel_spec = subtable(spec, "velocity")
    check_keys(vel_spec, ("unit", "boundary_velocity", "relative_error", "residual", "boundary_velocity_error",
                          "fixed_wall_velocity", "fixed_wall_velocity_error"), "velocity")
    stress_spec = subtable(spec, "stress")
    check_keys(stress_spec, ("source", "exclude_walls"), "stress")
    excl = subtable(spec, "exclude")
    check_keys(excl, ("walls", "driven_wall", "fixed_wall", "min_velocity", "min_deficit", "range"), "exclude")
    walls = subtable(spec, "walls")
    check_keys(walls, ("driven", "fixed"), "walls")
    if cls.mirrored and "driven" in walls:
        # the chute's walls are both fixed: a `driven` condition would be dropped without a word
        raise InputError(f"walls.driven does not apply to {kind}: it has no driving wall (gravity drives it); "
                         "its walls take walls.fixed")
    if "min_deficit" in excl and not cls.mirrored:
        raise InputError(f"exclude.min_deficit (rows of the plug, 1 - v / v_max below it) is for flows with a "
                         f"centre line, as the chute; {kind} has none: use exclude.min_velocity")
    bc = tuple(_wall_condition(walls, key) for key in ("driven", "fixed"))

    raw_x = _column(table, columns.get("position", "x"), "position", file, True)
    raw_v = _column(table, columns.get("velocity", "v"), "velocity", file, True)
    x = _position(raw_x, pos_spec, cls, geo, conv)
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

    slip = {}
    for key, words in (("boundary_velocity", ("wall", "fit", "measured")), ("fixed_wall_velocity", ("fit", "measured")),
                       ("boundary_velocity_error", ()), ("fixed_wall_velocity_error", ())):
        value = vel_spec.get(key, {"boundary_velocity": "wall", "fixed_wall_velocity": 0.0}.get(key))
        if isinstance(value, str) and value not in words:
            if conv is None:
                allowed = ", ".join(repr(w) for w in words)
                raise InputError(f"velocity.{key} must be {allowed + ' or ' if allowed else ''}a number (in the "
                                 f"velocity unit), got {value!r}")
            value = conv.speed(value, f"velocity.{key}")
        slip[key] = value
    residual = vel_spec.get("residual")
    if residual is not None:
        check_choice("velocity.residual", residual, ("log", "linear", "deficit"))

    weight = _column(table, columns.get("weight"), "weight", file, False)
    mu = _column(table, columns.get("mu"), "mu", file, False, missing=True)
    mu = _unsigned_mu(mu, columns.get("mu"), file)
    pressure = _column(table, columns.get("pressure"), "pressure", file, False, missing=True)
    if pressure is not None and np.any(pressure <= 0):
        raise InputError(f"{file}: the pressure column must be > 0 (in P_wall units)")
    phi = _column(table, columns.get("packing_fraction"), "packing_fraction", file, False)
    source = stress_spec.get("source", "measured" if dataset_facts(cls).measured else "ideal")

    params = dict(geo)
    draft = ProfileDataset(name=name, geometry=kind, parameters=params, x=x, velocity=v, velocity_unit=vunit,
                           mu=mu, pressure=pressure, stress_source=source)
    to_driven, to_fixed = draft.wall_distance()

    # exclusion rules, in order; the first that applies is the reason reported
    reasons = _table_exclusions(table, columns, file, x.size)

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
        if cls.mirrored and np.any((v < vmin) & (v > 0)):
            warnings.warn(f"{file}: exclude.min_velocity on a {kind} drops the slow rows next to its walls, not "
                          "the creeping plug at its centre; to leave out plug rows whose deficit is at the noise "
                          "level use exclude.min_deficit (1 - v / v_max)", UserWarning, stacklevel=2)
        drop(v < vmin, "below exclude.min_velocity")
    if "min_deficit" in excl:
        dmin = check_real("exclude.min_deficit", excl["min_deficit"], low=0.0, high=1.0, low_open=False)
        vmax = float(np.max(v))
        drop(1.0 - v / vmax < dmin, "deficit 1 - v/v_max below exclude.min_deficit")
    if "range" in excl:
        lo, hi = _range(excl["range"], "exclude.range")
        drop((x < lo) | (x > hi), "outside exclude.range")
    included = np.array([r == "" for r in reasons])

    stress_mask = None
    if source == "measured":
        gap = check_real("stress.exclude_walls", stress_spec.get("exclude_walls", 0.0), low=0.0, low_open=False)
        stress_mask = (to_driven >= gap) & (to_fixed >= gap)
        for measured in (mu, pressure):   # an empty cell: no stress measured in that bin
            if measured is not None:
                stress_mask &= np.isfinite(measured)
    if geo.get("fixed_end", "b") == "a":   # walls are (driven, fixed); bc is (at a, at b)
        bc = bc[::-1]
    if sigma is not None and np.any(~np.isfinite(sigma[included]) | (sigma[included] <= 0)):
        raise InputError(f"{file}: velocity uncertainties must be finite and > 0 on every included row")
    if sigma is not None:
        sigma = np.where(np.isfinite(sigma) & (sigma > 0), sigma, 1.0)
    return ProfileDataset(name=name, geometry=kind, parameters=params, x=x, velocity=v, velocity_unit=vunit,
                          sigma=sigma, point_weight=weight, included=included, exclusion=tuple(reasons),
                          stress_source=source, mu=mu, pressure=pressure,
                          packing_fraction=phi, stress_mask=stress_mask, fit_weight=fit_weight,
                          conversion=conv, source=file, bc=bc, residual=residual, **slip)


def _unsigned_mu(mu, column, file):
    """``mu = |tau| / P``: a signed friction column (``tau_xy / sigma_xx`` changes sign across a chute's
    centre line) is taken in magnitude, with a warning naming the column."""
    if mu is None:
        return None
    negative = np.isfinite(mu) & (mu < 0)
    if np.any(negative):
        warnings.warn(f"{file}: column {column!r} (mu) has {int(np.count_nonzero(negative))} negative values: the "
                      "model's mu is |tau| / P, so their magnitude is used (a signed tau_xy / sigma_xx changes "
                      "sign across a centre line)", UserWarning, stacklevel=3)
        return np.abs(mu)
    return mu


def _wall_condition(walls: dict, key: str):
    """``walls.<key>`` checked now (a bad value would otherwise make every model solve fail in a fit)."""
    value = walls.get(key, "local")
    try:
        FluidityBC.parse(value)
    except InputError as exc:
        raise InputError(f"walls.{key} must be \"local\", \"zero_flux\" or a fluidity value >= 0: {exc}") from None
    return value


def _position(raw, spec, cls, geo, conv):
    """Data positions -> the model coordinate of the case, in d (its ``size_symbol`` as a unit, its
    ``origins`` mapped by its ``model_position``)."""
    kind = cls.name.replace("-", "_")
    unit = spec.get("unit", "d")
    origin = spec.get("origin", "model")
    symbols = list(dict.fromkeys(c.size_symbol for c in GEOMETRIES.values() if c.size_symbol))
    if not isinstance(unit, str) or unit not in ("d", *symbols, *UNITS["length"]):
        raise InputError(f"position.unit must be 'd', {', '.join(repr(u) for u in symbols)} or one of "
                         f"{', '.join(UNITS['length'])}; got {unit!r}")
    check_choice(f"position.origin (for {kind})", origin, cls.origins)
    if unit == "d":
        x = raw.astype(float)
    elif unit in symbols:
        if cls.size_symbol != unit:
            raise InputError(f"position.unit = {unit!r} does not apply to {kind}; use "
                             f"{cls.size_symbol or 'd'!r}, 'd' or a length unit")
        x = raw * geo[cls.size_parameter]
    else:
        if conv is None:
            raise InputError(f"position.unit = {unit!r} is dimensional: the dataset needs a [units] table")
        x = raw * UNITS["length"][unit] / conv.grain_diameter
        conv._log(f"positions: {unit} / d ({conv.grain_diameter:.6g} m)")
    return cls.model_position(x, origin, geo)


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


# ---------------------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------------------
def write_dataset(data, path, provenance: dict | None = None, *, description: dict | None = None,
                  digits: int = 17) -> tuple[str, str]:
    """Write a dataset as a CSV table and its TOML sidecar, which :func:`read_dataset` reads back.

    Parameters
    ----------
    data : ProfileDataset or MuIDataset or dict of str -> array
        A dataset (written in model units, so a dimensional one's ``[units]`` are not needed again: its
        conversion steps go to the provenance as ``converted``), or columns to write as they are, described by
        ``description``.
    path : str or path-like
        The sidecar ``<stem>.toml`` or the table ``<stem>.csv``; both are written, side by side.
    provenance : dict, optional
        Where the data came from: the sidecar's ``[provenance]`` table (merged over the dataset's own), also
        written as ``#`` lines at the head of the CSV. Values: strings, numbers, booleans, lists, tables.
    description : dict, optional
        For columns only: the sidecar's keys (``geometry``, ``columns``, ``velocity``, ...; not ``file``).
    digits : int
        Significant digits of the numbers (17: read back bit for bit).

    Returns
    -------
    (str, str)
        The paths of the CSV and of the TOML written.

    Raises
    ------
    InputError
        For data that is neither a dataset nor named columns, or a provenance TOML cannot hold.
    """
    path = os.fspath(path)
    stem = path[:-5] if path.endswith(".toml") else path[:-4] if path.endswith(".csv") else path
    csv_path, toml_path = stem + ".csv", stem + ".toml"
    if isinstance(data, (ProfileDataset, MuIDataset)):
        if description is not None:
            raise InputError("description is for columns only: a dataset describes itself")
        columns, spec = _describe(data)
        prov = dict(data.provenance)
        if getattr(data, "conversion", None) is not None:
            prov.setdefault("converted", list(data.conversion.steps))
    elif isinstance(data, dict) and data:
        if description is None:
            raise InputError("write_dataset: columns need a description (the sidecar's keys: geometry, columns, ...)")
        columns, spec, prov = data, dict(description), {}
        if "file" in spec or "path" in spec:
            raise InputError("description must not give file or path: write_dataset names the table itself")
    else:
        raise InputError(f"data must be a ProfileDataset, a MuIDataset or a dict of columns, got "
                         f"{type(data).__name__}")
    prov.update(provenance or {})
    spec = {"file": os.path.basename(csv_path), **spec}
    if prov:
        spec["provenance"] = prov
    toml_text = dump_toml(spec)      # before anything is written: a provenance TOML cannot hold fails here
    header = [f"# {spec.get('name', os.path.basename(stem))}: described by {os.path.basename(toml_path)}"]
    header += [f"# {k}: {v}" for k, v in prov.items() if not isinstance(v, (dict, list))]
    write_csv(csv_path, columns, header, digits=digits)
    from .atomic import write_atomic

    write_atomic(toml_path, toml_text)
    return csv_path, toml_path


def _describe(ds) -> tuple[dict, dict]:
    """Columns and sidecar keys that read back as ``ds`` (rows left out are flagged in ``included``)."""
    spec: dict = {"name": ds.name, "kind": ds.kind}
    if ds.fit_weight != 1.0:
        spec["fit_weight"] = ds.fit_weight
    names: dict = {}
    if isinstance(ds, MuIDataset):
        cols = {"I": ds.inertial_number, "mu": ds.mu}
        names = {"inertial_number": "I", "mu": "mu"}
        if not np.all(ds.sigma == 1.0):
            cols["mu_error"], names["mu_error"] = ds.sigma, "mu_error"
    else:
        cls = ds.case_class
        cols = {"x": ds.x, "v": ds.velocity}
        names = {"position": "x", "velocity": "v"}
        if not np.all(ds.sigma == 1.0):
            cols["sigma_log"], names["velocity_relative_error"] = ds.sigma, "sigma_log"
        mu, pressure = ds.mu, ds.pressure
        if ds.stress_mask is not None:   # bins left out of the measured field: empty cells
            mu = None if mu is None else np.where(ds.stress_mask, mu, np.nan)
            pressure = None if pressure is None else np.where(ds.stress_mask, pressure, np.nan)
        for role, values in (("mu", mu), ("pressure", pressure), ("packing_fraction", ds.packing_fraction)):
            if values is not None:
                cols[role], names[role] = values, role
        spec["geometry"] = {"type": ds.geometry, **ds.parameters}
        velocity = {"unit": ds.velocity_unit}
        if ds.boundary_velocity != "wall":
            velocity["boundary_velocity"] = ds.boundary_velocity
        if ds.fixed_wall_velocity != 0.0:
            velocity["fixed_wall_velocity"] = ds.fixed_wall_velocity
        for key in ("boundary_velocity_error", "fixed_wall_velocity_error", "residual"):
            if getattr(ds, key) is not None:
                velocity[key] = getattr(ds, key)
        spec["velocity"] = velocity
        if ds.stress_source != ("measured" if dataset_facts(cls).measured else "ideal"):
            spec["stress"] = {"source": ds.stress_source}
        bc = tuple(ds.bc)
        if ds.parameters.get("fixed_end", "b") == "a":
            bc = bc[::-1]
        if cls.mirrored:
            if bc[1] != "local":
                spec["walls"] = {"fixed": bc[1]}
        elif bc != ("local", "local"):
            spec["walls"] = {"driven": bc[0], "fixed": bc[1]}
    if not np.all(ds.point_weight == 1.0):
        cols["weight"], names["weight"] = ds.point_weight, "weight"
    if not np.all(ds.included):
        cols["included"], names["included"] = ds.included.astype(float), "included"
    spec["columns"] = names
    return cols, spec
