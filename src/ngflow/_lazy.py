"""Lazy public namespaces (PEP 562): a package's names load their modules on first use."""

from __future__ import annotations

import importlib


def lazy_namespace(package: str, exports: dict, submodules=()):
    """Return ``(__getattr__, __dir__)`` for ``package``, whose public names are the keys of ``exports``
    (name -> the module, relative to the package, that defines it) and whose ``submodules`` load on access."""
    def __getattr__(name: str):
        if name in submodules:
            return importlib.import_module(f".{name}", package)
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        vars(importlib.import_module(package))[name] = value   # later look-ups skip this function
        return value

    def __dir__():
        return sorted(set(vars(importlib.import_module(package))) | set(exports) | set(submodules))

    return __getattr__, __dir__
