"""Bootstrap intervals and multi-start fits, run on the engines of the sweeps.

:func:`bootstrap_fit` refits :func:`ngflow.fit` to ``n`` resamplings of the data: each replicate draws, for
every dataset, as many rows as it has included rows, uniformly with replacement (the nonparametric
bootstrap of the rows, Efron & Tibshirani 1993, ch. 6), and the spread of the refitted parameters gives
percentile intervals that do not lean on the linearised standard errors (which mislead where ``A`` and
``alpha`` trade off). A row drawn ``k`` times enters the fit with ``k`` times its weight (the least-squares
cost of ``k`` copies); a row not drawn is excluded. A dataset's measured stress field, when it has one, is
an input of the model and is not resampled.

:func:`multistart_fit` runs the same fit from many starting points (the given values, then a scrambled
Halton sequence in the box of ``ln`` bounds) in parallel and keeps the lowest cost.

Both use only the public :func:`ngflow.fit`. Replicate ``i`` draws from its own generator,
``numpy.random.default_rng(SeedSequence(seed).spawn(n)[i])``, so the samples are the same for any engine,
worker count or completion order.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..errors import InputError, check_int, check_real

__all__ = ["bootstrap_fit", "multistart_fit", "resample_dataset", "BootstrapResult", "MultistartResult"]

#: Why a row is out of a bootstrap replicate.
NOT_DRAWN = "not drawn in this bootstrap replicate"


def resample_dataset(dataset, rng):
    """One bootstrap replicate of ``dataset``: its included rows drawn with replacement (as many as there
    are), each drawn row weighted by its count, the rows not drawn excluded."""
    included = np.asarray(dataset.included, dtype=bool)
    rows = np.flatnonzero(included)
    if rows.size == 0:
        raise InputError(f"dataset {dataset.name}: no included rows to resample")
    counts = np.bincount(rng.integers(0, rows.size, rows.size), minlength=rows.size)
    weight = np.array(dataset.point_weight, dtype=float, copy=True)
    weight[rows[counts > 0]] *= counts[counts > 0]
    keep = included.copy()
    keep[rows[counts == 0]] = False
    exclusion = list(dataset.exclusion) if len(dataset.exclusion) == included.size else [""] * included.size
    for i in rows[counts == 0]:
        exclusion[i] = NOT_DRAWN
    return dataclasses.replace(dataset, point_weight=weight, included=keep, exclusion=tuple(exclusion))


@dataclass(frozen=True)
class _FitTask:
    datasets: tuple
    parameters: tuple
    material: object
    initial: dict | None
    bounds: dict | None
    options: object
    seed: tuple | None = None      # (entropy, spawn_key) of a replicate's SeedSequence; None: the data as given
    full: bool = False             # return the CalibrationResult itself (multi-start)


def _fit_task(task: _FitTask):
    """Fit one replicate (or one start); the function the engines run."""
    import time

    from ..analysis.calibration import fit

    t0 = time.perf_counter()
    datasets = task.datasets
    if task.seed is not None:
        entropy, key = task.seed
        rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=key))
        datasets = tuple(resample_dataset(d, rng) for d in datasets)
    try:
        res = fit(list(datasets), list(task.parameters), task.material, initial=task.initial, bounds=task.bounds,
                  options=task.options)
    except InputError as exc:   # e.g. a replicate the model cannot be evaluated on: recorded, never dropped
        return {"values": [math.nan] * len(task.parameters), "success": False, "cost": math.nan,
                "message": " ".join(str(exc).split()), "nfev": 0, "seconds": time.perf_counter() - t0,
                "result": None}
    values = [float(res.parameters[p].value) for p in task.parameters]
    return {"values": values, "success": bool(res.success), "cost": float(res.cost), "message": str(res.message),
            "nfev": int(res.nfev), "seconds": time.perf_counter() - t0, "result": res if task.full else None}


@dataclass
class BootstrapResult:
    """The outcome of :func:`bootstrap_fit`.

    Attributes
    ----------
    names : list of str
        The fitted parameters (columns of ``samples``).
    estimate : dict
        The fit to the data as given: ``name -> value``.
    samples : ndarray, shape (n, k)
        Refitted values per replicate (NaN rows where the refit failed).
    success : ndarray of bool, shape (n,)
    messages : list of str
        Each replicate's fit message (the reason where it failed).
    intervals : dict
        ``name -> (low, high)``: the ``(1 - level)/2`` and ``(1 + level)/2`` percentiles of the successful
        replicates (NaN when fewer than 2 succeeded).
    stderr : dict
        ``name -> standard deviation`` of the successful replicates.
    level : float
    seed : int
    failed : int
        Replicates whose refit failed: left out of the intervals, counted here.
    """

    names: list
    estimate: dict
    samples: np.ndarray
    success: np.ndarray
    messages: list
    intervals: dict
    stderr: dict
    level: float
    seed: int
    failed: int
    central: object = None

    def to_dict(self) -> dict:
        return {"names": self.names, "estimate": self.estimate, "level": self.level, "seed": self.seed,
                "replicates": int(self.success.size), "failed": self.failed,
                "intervals": {k: list(v) for k, v in self.intervals.items()}, "stderr": self.stderr,
                "samples": [[None if not np.isfinite(x) else float(x) for x in row] for row in self.samples]}

    def samples_csv(self) -> str:
        """The replicates as CSV: one row each, its success and the refitted values (empty where failed)."""
        lines = ["replicate,success," + ",".join(self.names)]
        for i, row in enumerate(self.samples):
            vals = ",".join("" if not np.isfinite(v) else f"{v:.17g}" for v in row)
            lines.append(f"{i},{int(self.success[i])},{vals}")
        return "\n".join(lines) + "\n"

    def summary(self) -> str:
        pct = f"{100 * self.level:g} %"
        lines = [f"bootstrap: {self.success.size} replicates ({self.failed} failed, left out), {pct} intervals"]
        for k in self.names:
            lo, hi = self.intervals[k]
            lines.append(f"  {k:6s} {self.estimate[k]:.6g}  [{lo:.6g}, {hi:.6g}]  bootstrap sd {self.stderr[k]:.3g}")
        return "\n".join(lines)


@dataclass
class MultistartResult:
    """The outcome of :func:`multistart_fit`: ``best`` (the :class:`CalibrationResult` of lowest cost among
    the successful fits, None if none succeeded) and every start's ``starts``, ``values``, ``cost``,
    ``success`` and ``messages`` (rows in start order)."""

    names: list
    best: object
    starts: np.ndarray
    values: np.ndarray
    cost: np.ndarray
    success: np.ndarray
    messages: list


def _prepare(datasets, parameters, options, option_kwargs):
    from ..analysis.calibration import FitOptions

    if not isinstance(datasets, (list, tuple)):
        datasets = [datasets]
    datasets = tuple(datasets)
    if not datasets:
        raise InputError("datasets must hold at least one dataset")
    if isinstance(parameters, str):
        parameters = (parameters,)
    parameters = tuple(parameters)
    if not parameters:
        raise InputError("parameters must name at least one material parameter to refit")
    # replicates are fitted quietly and without the local-law comparison unless asked for
    base = {"local_fit": False, "progress": False}
    if options is None:
        options = FitOptions(**{**base, **option_kwargs, "progress": False})
    else:
        options = dataclasses.replace(options, **{**option_kwargs, "progress": False})
    return datasets, parameters, options


def bootstrap_fit(datasets, parameters=("A", "alpha"), n: int = 200, *, material=None, seed: int = 0,
                  level: float = 0.95, initial: dict | None = None, bounds: dict | None = None, options=None,
                  start: dict | None = None, engine="serial", workers: int | None = None, scheduler=None,
                  progress: bool = False, **option_kwargs) -> BootstrapResult:
    """Percentile intervals of fitted parameters from ``n`` refits to resampled data.

    The data as given is fitted first (:func:`ngflow.fit`; skipped when ``start`` gives its optimum); every
    replicate (:func:`resample_dataset`) is refitted from that optimum. Samples and intervals do not depend
    on the engine.

    Parameters
    ----------
    datasets : ProfileDataset or MuIDataset, or a sequence of them
    parameters : sequence of str
        The material parameters fitted (as for :func:`ngflow.fit`).
    n : int
        Replicates (>= 2).
    material, initial, bounds, options, **option_kwargs
        As for :func:`ngflow.fit`; the local-law comparison is off and the progress bar of each fit hidden
        unless ``local_fit=True`` is given.
    start : dict, optional
        The optimum of a fit already made to the data as given (``name -> value``, e.g. from
        ``ngflow fit``'s result): the replicates start there and that fit is not repeated.
    seed : int
        Seed of the resampling (>= 0).
    level : float
        Coverage of the percentile intervals, in (0, 1).
    engine, workers, scheduler
        As for :func:`ngflow.solve_many`: one task per replicate (each a fit, well above 50 ms).
    progress : bool
        A tqdm bar over the replicates (on a terminal).

    Returns
    -------
    BootstrapResult

    References
    ----------
    Efron & Tibshirani, *An Introduction to the Bootstrap* (1993), ch. 6 and 13.
    """
    from .batch import _progress_bar
    from .engines import get_engine

    n = check_int("n", n, low=2)
    seed = check_int("seed", seed, low=0)
    level = check_real("level", level, low=0.0, high=1.0)
    datasets, parameters, options = _prepare(datasets, parameters, options, option_kwargs)
    central_task = _FitTask(datasets, parameters, material, initial, bounds, options, None, True)
    children = np.random.SeedSequence(seed).spawn(n)
    eng = get_engine(engine, workers, scheduler)
    if start is not None:
        missing = [p for p in parameters if p not in start]
        if missing:
            raise InputError(f"start must give a value for every fitted parameter; missing {missing}")
        start = {p: check_real(f"start[{p!r}]", start[p], low=0.0) for p in parameters}
    with eng:
        central = {"result": None}
        if start is None:
            (_, central), = list(eng.map_unordered(_fit_task, [central_task]))
            if not central["success"]:
                raise InputError(f"the fit to the data as given failed ({central['message']}); no bootstrap "
                                 f"from it")
            start = dict(zip(parameters, central["values"]))
        tasks = [_FitTask(datasets, parameters, material, start, bounds, options,
                          (c.entropy, tuple(c.spawn_key)), False) for c in children]
        out = [None] * n
        bar = _progress_bar(n, progress)
        try:
            for i, value in eng.map_unordered(_fit_task, tasks):
                out[i] = value
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
    samples = np.array([o["values"] for o in out], dtype=float).reshape(n, len(parameters))
    success = np.array([o["success"] for o in out], dtype=bool)
    samples[~success] = np.nan
    good = samples[success]
    q = [50.0 * (1.0 - level), 50.0 * (1.0 + level)]
    intervals, sd = {}, {}
    for k, name in enumerate(parameters):
        if good.shape[0] >= 2:
            lo, hi = np.percentile(good[:, k], q)
            intervals[name] = (float(lo), float(hi))
            sd[name] = float(np.std(good[:, k], ddof=1))
        else:
            intervals[name] = (math.nan, math.nan)
            sd[name] = math.nan
    return BootstrapResult(names=list(parameters), estimate=start, samples=samples, success=success,
                           messages=[o["message"] for o in out], intervals=intervals, stderr=sd, level=level,
                           seed=seed, failed=int(np.count_nonzero(~success)), central=central["result"])


def multistart_fit(datasets, parameters=("A", "alpha"), starts: int = 8, *, material=None, seed: int = 0,
                   bounds: dict | None = None, options=None, engine="serial", workers: int | None = None,
                   scheduler=None, **option_kwargs) -> MultistartResult:
    """Fit from ``starts`` starting points in parallel and keep the lowest cost.

    Start 0 is the material's own values; the others are points of a scrambled Halton sequence (seeded) in
    the box of ``ln`` bounds (:data:`ngflow.analysis.calibration.DEFAULT_BOUNDS` unless ``bounds``). Each fit
    is :func:`ngflow.fit` with one start; the result does not depend on the engine.
    """
    from scipy.stats import qmc

    from ..analysis.calibration import DEFAULT_BOUNDS
    from ..rheology import get_material
    from .engines import get_engine

    starts = check_int("starts", starts, low=1)
    seed = check_int("seed", seed, low=0)
    datasets, parameters, options = _prepare(datasets, parameters, options, option_kwargs)
    options = dataclasses.replace(options, starts=1)
    base = get_material(defaults.MATERIAL if material is None else material)
    box = {p: tuple((bounds or {}).get(p, DEFAULT_BOUNDS[p])) for p in parameters}
    points = [[float(getattr(base, p)) for p in parameters]]
    if starts > 1:
        try:
            halton = qmc.Halton(d=len(parameters), scramble=True, rng=seed)
        except TypeError:   # scipy < 1.15
            halton = qmc.Halton(d=len(parameters), scramble=True, seed=seed)
        u = halton.random(starts - 1)
        lo = np.log([box[p][0] for p in parameters])
        hi = np.log([box[p][1] for p in parameters])
        points += np.exp(lo + (hi - lo) * u).tolist()
    tasks = [_FitTask(datasets, parameters, base, dict(zip(parameters, pt)), bounds, options, None, True)
             for pt in points]
    out = [None] * len(tasks)
    with get_engine(engine, workers, scheduler) as eng:
        for i, value in eng.map_unordered(_fit_task, tasks):
            out[i] = value
    cost = np.array([o["cost"] for o in out], dtype=float)
    success = np.array([o["success"] for o in out], dtype=bool)
    best = None
    if np.any(success):
        best = out[int(np.flatnonzero(success)[np.argmin(cost[success])])]["result"]
    return MultistartResult(names=list(parameters), best=best, starts=np.array(points),
                            values=np.array([o["values"] for o in out], dtype=float), cost=cost, success=success,
                            messages=[o["message"] for o in out])
