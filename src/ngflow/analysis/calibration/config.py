"""A fit configuration (TOML) read into the keyword arguments of :func:`~ngflow.analysis.calibration.fit`."""

from __future__ import annotations

import dataclasses
import os

from ... import defaults
from ...errors import InputError, check_choice
from ...io.spec import dataset_from_spec
from ...io.toml import check_keys, load_toml, material_from_table, table
from .options import NUISANCE_BOUNDS, PARAMETERS, FitOptions, check_bounds

__all__ = ["load_fit_config"]

_CONFIG_KEYS = ("material", "parameters", "initial", "bounds", "options", "dataset", "cross_validate", "forms")


def load_fit_config(path) -> dict:
    """Read a fit configuration (TOML) into the keyword arguments of :func:`~ngflow.analysis.calibration.fit`.

    Keys: ``material`` (a preset name, or a table with ``preset`` and any of mu_s, b, A, alpha, dimension,
    xi_form), ``parameters`` (list), ``[initial]``, ``[bounds]`` (``name = [low, high]``), ``[options]``
    (fields of :class:`~ngflow.analysis.calibration.FitOptions`; booleans are TOML booleans, counts
    integers) and one ``[[dataset]]`` table per dataset: ``path`` to a sidecar and/or the sidecar's own keys
    inline (see :mod:`ngflow.io.spec`).
    Relative paths are taken from the config's folder. ``cross_validate = "leave-one-dataset-out"`` and
    ``forms = [...]`` (model forms among those of :data:`~ngflow.analysis.calibration.crossval.FORMS`, default all)
    ask for a cross-validation (:func:`~ngflow.analysis.calibration.cross_validate`); they are returned as
    ``cross_validate = {"method", "forms"}``, a key present only then.

    Raises
    ------
    InputError
        For every unknown key or bad value, naming the file, the dataset (by its position) and the field.

    Returns
    -------
    dict
        ``datasets``, ``parameters``, ``material``, ``initial``, ``bounds``, ``options``.
    """
    path = os.fspath(path)
    cfg = load_toml(path, "fit configuration")
    try:
        check_keys(cfg, _CONFIG_KEYS, "fit configuration")
        material = material_from_table(cfg.get("material", defaults.MATERIAL))
        params = cfg.get("parameters", ["A", "alpha"])
        if not isinstance(params, list) or not all(isinstance(p, str) for p in params):
            raise InputError(f"parameters must be a list of names among {', '.join(PARAMETERS)}, got {params!r}")
        for p in params:
            check_choice("parameters entry", p, PARAMETERS)
        opt_spec = table(cfg, "options")
        check_keys(opt_spec, [f.name for f in dataclasses.fields(FitOptions)], "options")
        options = FitOptions(**{k: v for k, v in opt_spec.items()})
        initial = table(cfg, "initial")
        check_keys(initial, PARAMETERS, "initial")
        bounds = table(cfg, "bounds")
        check_keys(bounds, PARAMETERS + NUISANCE_BOUNDS, "bounds")
        check_bounds(bounds)
        cv = None
        if "cross_validate" in cfg or "forms" in cfg:
            from .crossval import CV_METHODS, FORMS

            method = cfg.get("cross_validate", CV_METHODS[0])
            check_choice("cross_validate", method, CV_METHODS)
            forms = cfg.get("forms", list(FORMS))
            if not isinstance(forms, list) or not forms or not all(isinstance(f, str) for f in forms):
                raise InputError(f"forms must be a list of model forms among {', '.join(FORMS)}, got {forms!r}")
            for f in forms:
                check_choice("forms entry", f, FORMS)
            cv = {"method": method, "forms": forms}
        entries = cfg.get("dataset")
        if not isinstance(entries, list) or not entries:
            raise InputError("the fit configuration needs at least one [[dataset]] table, got "
                             f"{'none' if entries is None else repr(entries)}")
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    base = os.path.dirname(os.path.abspath(path))
    datasets = []
    for k, entry in enumerate(entries, start=1):
        where = f"{path}: dataset {k}"
        if not isinstance(entry, dict):
            hint = f' (for a sidecar: [[dataset]] path = "{entry}")' if isinstance(entry, str) else ""
            raise InputError(f"{where} must be a table ([[dataset]] with its keys), got {entry!r}{hint}")
        if "path" in entry and isinstance(entry["path"], str):
            where += f" (path = {entry['path']!r} and the keys given here)"
        try:
            datasets.append(dataset_from_spec(dict(entry), base_dir=base, dimension=material.dimension))
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
    out = {"datasets": datasets, "parameters": params, "material": material, "initial": initial,
           "bounds": bounds, "options": options}
    if cv is not None:   # only then: fit(**cfg) stays valid for a configuration without it
        out["cross_validate"] = cv
    return out


