"""TOML in and out: reading with errors that name the file, checking a parsed table's keys and types, and
writing the small tables the package emits (dataset sidecars).

Python >= 3.11 reads TOML with :mod:`tomllib`; 3.10 with the ``tomli`` backport. Nothing here needs a TOML
writer package: :func:`dump_toml` writes the subset used (strings, numbers, booleans, arrays of them, nested
tables).
"""

from __future__ import annotations

import math
import numbers

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ..errors import InputError
from .text import read_text

__all__ = ["tomllib", "load_toml", "dump_toml", "check_keys", "table", "material_from_table"]


def load_toml(path, what: str) -> dict:
    """Read a TOML file (UTF-8, a byte-order mark allowed).

    Parameters
    ----------
    path : str or path-like
    what : str
        What the file is, for the messages (``"fit configuration"``, ``"dataset description"``).

    Returns
    -------
    dict

    Raises
    ------
    InputError
        Naming ``what`` and the file when it is missing, not UTF-8 or not valid TOML.
    """
    text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None


def table(spec: dict, key: str, where: str | None = None) -> dict:
    """``spec[key]`` as a new dict (``{}`` when absent).

    Raises
    ------
    InputError
        When the value is not a table (``geometry = 5``, ``columns = ["r", "v"]``), naming ``where`` (default
        ``key``) and what was given.
    """
    value = spec.get(key, {})
    if not isinstance(value, dict):
        name = where or key
        raise InputError(f"{name} must be a table ([{name}] with its keys), got {type(value).__name__} "
                         f"{value!r}")
    return dict(value)


def check_keys(spec: dict, allowed, where: str) -> None:
    """Raise :class:`InputError` unless ``spec`` is a table whose keys are all among ``allowed``."""
    if not isinstance(spec, dict):
        raise InputError(f"{where} must be a table, got {type(spec).__name__}")
    unknown = sorted(set(spec) - set(allowed))
    if unknown:
        raise InputError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(allowed)}")


def material_from_table(spec, where: str = "material"):
    """A :class:`~ngflow.rheology.Material` from a configuration value: a preset name, or a table of material
    fields, optionally starting from ``preset`` (``{preset = "kk2012-disks", A = 0.4}``).

    Raises
    ------
    InputError
        Naming ``where`` for a value that is neither, an unknown key, a table without a preset that lacks one of
        mu_s, b, A, alpha, or a field out of its range.
    """
    import dataclasses

    from ..rheology import Material, get_material

    if isinstance(spec, str):
        return get_material(spec)
    if not isinstance(spec, dict):
        raise InputError(f"{where} must be a preset name or a table, got {spec!r}")
    check_keys(spec, ("preset", *(f.name for f in dataclasses.fields(Material))), where)
    fields = {k: v for k, v in spec.items() if k != "preset"}
    if "preset" not in spec:
        missing = [k for k in ("mu_s", "b", "A", "alpha") if k not in fields]
        if missing:
            raise InputError(f"{where}: give a preset or all of mu_s, b, A, alpha (missing {missing})")
    try:
        if "preset" in spec:
            return dataclasses.replace(get_material(spec["preset"]), **fields)
        return Material(**fields)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def dump_toml(data: dict) -> str:
    """TOML text for ``data``: plain keys first, then each nested table (``[a]``, ``[a.b]``) in order.

    Values may be strings, booleans, integers, finite floats, lists of those, and dicts (tables).

    Raises
    ------
    InputError
        For a value TOML cannot hold (None, NaN, an object), naming its key.
    """
    lines: list[str] = []
    _dump_table(data, (), lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _dump_table(data: dict, prefix: tuple, lines: list) -> None:
    plain = {k: v for k, v in data.items() if not isinstance(v, dict)}
    nested = {k: v for k, v in data.items() if isinstance(v, dict)}
    if prefix and (plain or not nested):
        lines += ["", "[" + ".".join(_key(p) for p in prefix) + "]"]
    for key, value in plain.items():
        lines.append(f"{_key(key)} = {_value(value, '.'.join(map(str, prefix + (key,))))}")
    for key, value in nested.items():
        _dump_table(value, prefix + (key,), lines)


def _key(key) -> str:
    key = str(key)
    bare = key and all(c.isascii() and (c.isalnum() or c in "_-") for c in key)
    return key if bare else _string(key)


def _string(text: str) -> str:
    out = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\t", "\\t")
    return '"' + "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in out) + '"'


def _value(value, name: str) -> str:
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        x = float(value)
        if not math.isfinite(x):
            raise InputError(f"{name} = {value!r} cannot be written to TOML (not finite)")
        return repr(x)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v, f"{name}[{i}]") for i, v in enumerate(value)) + "]"
    raise InputError(f"{name} = {value!r} cannot be written to TOML (give strings, numbers, booleans, lists or "
                     "tables)")
