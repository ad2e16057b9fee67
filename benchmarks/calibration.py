"""Benchmark: a joint four-parameter fit of four datasets, and leave-one-dataset-out over four model forms.

Data: two annuli (R = 50 d, 25 d), a chute (W = 40 d) and a planar layer with gravity (H = 30 d), made by the
kk2012 form (A = 0.4, alpha = 0.5) with 2 % noise and its uncertainty, 300-node solves. Timed:

* the joint fit of (mu_s, b, A, alpha) to all four (goal < 2 s);
* ``cross_validate`` over kk2012, hk2013, split and dynamic (goal < 30 s): per form one full fit and four fits
  with a dataset held out, and the prediction of each held-out dataset.

Each is printed with its ratio to a baseline measured in the same run: the fit against ``nfev`` evaluations
of the four datasets by plain ``ngflow.solve`` calls at changing parameters (each case's own default mesh, no
fixed fit mesh) — the cost of the solves alone, so the ratio is the machinery's overhead — and the cross-validation
against the sum of its fits' ``nfev`` times the same per-evaluation cost.

    python benchmarks/calibration.py
"""

from __future__ import annotations

import dataclasses
import statistics
import time
import warnings

import numpy as np

import ngflow
from ngflow.analysis.calibration import cross_validate, fit, predict_profile
from ngflow.io.datasets import ProfileDataset

BASE = ngflow.get_material("kk2012-disks")
TRUE = dataclasses.replace(BASE, A=0.4, alpha=0.5)
POINTS = 300
SPECS = [("annular", {"radius": 50.0, "wall_speed": 2.5}, np.linspace(50.5, 95, 40), "wall"),
         ("chute", {"width": 40.0, "weight": 0.0175}, np.linspace(-19, 19, 40), "model"),
         ("annular", {"radius": 25.0, "wall_speed": 1.0}, np.linspace(25.5, 45, 30), "wall"),
         ("planar", {"height": 30.0, "weight": 0.02, "wall_speed": 1.0}, np.linspace(0.5, 29, 30), "wall")]


def datasets():
    out = []
    for k, (g, params, x, unit) in enumerate(SPECS):
        ds = ProfileDataset(name=f"{g}-{k}", geometry=g, parameters=params, x=x, velocity=np.ones_like(x),
                            velocity_unit=unit)
        v = predict_profile(ds, TRUE, points=POINTS)[0]
        v = v * (1 + 0.02 * np.random.default_rng(k).standard_normal(v.size))
        out.append(dataclasses.replace(ds, velocity=v, sigma=np.full(v.size, 0.02)))
    return out


def plain_evaluation(data, repeats=20) -> float:
    """Seconds of one evaluation of the four datasets by plain ngflow.solve calls (median)."""
    times = []
    for i in range(repeats):
        # new parameters at every evaluation, as in a fit (a repeated solve would reuse its warm state)
        mat = dataclasses.replace(BASE, A=0.3 + 0.01 * i, alpha=0.7 - 0.01 * i)
        t0 = time.perf_counter()
        for ds in data:
            res = ngflow.solve(ds.case(mat), points=POINTS)
            assert res.success
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    data = datasets()
    per_eval = plain_evaluation(data)
    t0 = time.perf_counter()
    res = fit(data, ["mu_s", "b", "A", "alpha"], BASE, points=POINTS, progress=False, local_fit=False)
    t_fit = time.perf_counter() - t0
    print(f"plain solves of the four datasets: {per_eval * 1e3:.2f} ms per evaluation")
    print(f"joint 4-parameter fit of 4 datasets: {t_fit:.2f} s ({res.nfev} evaluations; goal < 2 s); "
          f"ratio to {res.nfev} plain evaluations {t_fit / (res.nfev * per_eval):.2f}")
    print("  " + ", ".join(f"{k} = {p.value:.4f} +- {p.stderr:.4f}" for k, p in res.parameters.items()))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        cv = cross_validate(data, ["A", "alpha"], BASE, points=POINTS, progress=False)
        t_cv = time.perf_counter() - t0
    nfev = sum(r.nfev for r in cv.results.values())
    print(f"leave-one-dataset-out, 4 forms x 4 datasets: {t_cv:.2f} s (goal < 30 s); full fits {nfev} "
          f"evaluations; ratio to 20 joint fits' worth of plain evaluations "
          f"{t_cv / (20 * res.nfev * per_eval):.2f}")
    print(cv.summary())
    return t_fit, t_cv


if __name__ == "__main__":
    main()
