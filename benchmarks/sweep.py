"""Benchmark: batched solves on each engine against a plain serial loop measured in the same run (issue 12).

Cases: driven annular shear, N = 2000 nodes, radius R ~ U(10, 100) and wall speed V log-uniform in
[1e-3, 3] (seeded), so every case has its own yield point and mesh (no mesh-cache hits: the cost of a real
sweep, not of repeating one case).

1. Baseline: ``[ngflow.solve(case).scalars["mu_wall"] for case in cases]`` (the loop a user would write).
2. ``solve_many(..., engine="serial", as_dataset=True)``: the batch machinery's own cost per case, as the
   difference of wall times and as the time spent outside the solver (which drops the solves' noise); then
   ``solve_many`` with its default engine (``"auto"``, :func:`ngflow.sweep.engines.choose_engine`: a new
   process pool, start-up included, or this process) as a user calls it, for a dataset against the loop,
   and for the results against a loop keeping its results.
3. ``solve_many(..., engine="process", workers=2)``: wall time including the pool's start-up, and with a
   pool already warm. Goal (issue 12): 10,000 solves <= 3 s on 2 cores. Then full results (2,000 cases)
   from the warm pool, through shared memory (the default on Linux) and pickled through the pool's pipe
   (``ProcessEngine(2, shared_memory=False)``), against the loop keeping its results.
4. A larger sweep on a 2-worker ``dask.distributed.LocalCluster`` (worker processes): wall time with and
   without the cluster's start-up, and the scaling efficiency ``T_loop(n) / (workers * T_dask(n))`` with
   ``T_loop(n)`` the baseline's per-case time times ``n``.

The machine is measured too, because other jobs may share its cores: how many cores a CPU load in
``workers`` processes actually gets, the share of a core each engine's tasks got (their thread CPU time over
their wall time), and what 10,000 solves would take on idle cores at the loop's CPU time per solve.
5. Start-up of a fresh worker: the time from creating the pool (cluster) to its first result, and what the
   first task itself took inside the worker (imports + first solve), as multiples of one baseline solve.
6. The tasks' own durations (chunk sizes from the cost estimate; the floor aimed at is 50 ms).

Every engine's dataset is checked identical, bit for bit, to the serial one.

    python benchmarks/sweep.py                  # 10,000 cases; Dask 20,000 (a few minutes on 2 cores)
    python benchmarks/sweep.py --quick          # 2,000 cases; Dask 4,000
    python benchmarks/sweep.py --dask-cases 100000
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

import ngflow
import ngflow.solvers as solvers
from ngflow.sweep import solve_many
from ngflow.sweep.batch import ChunkTask, run_chunk
from ngflow.sweep.engines import ProcessEngine, choose_engine, chunk_size, estimated_solve_seconds

POINTS = 2000


class Recording:
    """An engine passing every task through to ``inner`` and keeping each task's output (durations, CPU)."""

    def __init__(self, inner):
        self.inner, self.outputs = inner, []

    @property
    def workers(self):
        return self.inner.workers

    @property
    def shared_memory(self):        # full results through /dev/shm, as the engine itself would send them
        return getattr(self.inner, "shared_memory", False)

    def __enter__(self):
        self.inner.__enter__()
        return self

    def __exit__(self, *exc):
        return self.inner.__exit__(*exc)

    def map_unordered(self, fn, tasks):
        for i, out in self.inner.map_unordered(fn, tasks):
            self.outputs.append(out)
            yield i, out


def cpu_share(outputs) -> str:
    wall = sum(o.seconds for o in outputs)
    cpu = sum(o.cpu_seconds for o in outputs)
    return f"the workers' tasks got {cpu / wall:.0%} of a core while they ran"


def spin(n: int) -> float:
    """A fixed pure-Python CPU load; returns its seconds."""
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - t0


def available_cores(workers: int, n: int = 4_000_000) -> float:
    """How many cores the machine gives us now: ``workers`` copies of a CPU load, one after the other,
    against the same in ``workers`` processes at once (other jobs on the machine lower it)."""
    import concurrent.futures
    import multiprocessing

    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as ex:
        list(ex.map(spin, [1000] * workers))       # started
        serial = sum(spin(n) for _ in range(workers))
        t0 = time.perf_counter()
        list(ex.map(spin, [n] * workers))
        parallel = time.perf_counter() - t0
    return serial / parallel


def _engine_text(engine) -> str:
    return f"a pool of {engine.workers} processes" if engine.name == "process" else f"the {engine.name} engine"


def make_cases(n: int, seed: int):
    rng = np.random.default_rng(seed)
    radius = rng.uniform(10.0, 100.0, n)
    speed = 10.0 ** rng.uniform(-3.0, np.log10(3.0), n)
    return [ngflow.AnnularShear(radius=float(r), wall_speed=float(v)) for r, v in zip(radius, speed)]


_CPU = {"seconds": 0.0, "cases": 0}


def baseline(cases) -> float:
    t0, c0 = time.perf_counter(), time.thread_time()
    mu = [ngflow.solve(c, points=POINTS).scalars["mu_wall"] for c in cases]
    elapsed = time.perf_counter() - t0
    _CPU["seconds"] += time.thread_time() - c0
    _CPU["cases"] += len(cases)
    assert all(m is not None for m in mu)
    return elapsed


def outside_solves(fn) -> float:
    """Seconds ``fn()`` spends outside ngflow's solver, which is wrapped by a timer meanwhile: the solves'
    own noise (other jobs slowing them) drops out; the wrapper's ~0.3 us a call is in every figure alike."""
    real, inside = solvers.solve, [0.0]

    def timed_solve(case, **options):
        t0 = time.perf_counter()
        try:
            return real(case, **options)
        finally:
            inside[0] += time.perf_counter() - t0

    solvers.solve = timed_solve      # what solve_many's tasks and the loop below both call
    try:
        t0 = time.perf_counter()
        fn()
        return time.perf_counter() - t0 - inside[0]
    finally:
        solvers.solve = real


def timed(fn):
    t0 = time.perf_counter()
    value = fn()
    return value, time.perf_counter() - t0


def first_result_in_fresh_workers(workers: int) -> dict:
    """Pool creation -> each worker's first result (one 1-case task per worker, distinct cases)."""
    cases = make_cases(workers, seed=99)
    tasks = [ChunkTask((c,), {"points": POINTS}) for c in cases]
    t0, wall0 = time.perf_counter(), time.time()
    firsts, inside = [], []
    with ProcessEngine(workers) as pool:
        futures = [pool._pool.submit(run_chunk, t) for t in tasks]
        for f in futures:
            out = f.result()
            firsts.append(time.perf_counter() - t0)
            inside.append(out.seconds)
        started = [f.result().started - wall0 for f in futures]
    return {"first_result_s": firsts, "task_started_after_s": started, "first_task_s": inside,
            "pids": len({f.result().pid for f in futures})}


def dask_run(cases, workers: int, serial_ds) -> dict:
    from ngflow.sweep.dask_engine import DaskEngine

    t0 = time.perf_counter()
    engine = Recording(DaskEngine(workers=workers, processes=True))
    with engine:
        up = time.perf_counter() - t0
        warm = ChunkTask((make_cases(1, seed=7)[0],), {"points": POINTS})
        t1 = time.perf_counter()
        first = engine.inner.client.submit(run_chunk, warm, pure=False).result()
        first_latency = time.perf_counter() - t1
        ds, elapsed = timed(lambda: solve_many(cases, points=POINTS, engine=engine, as_dataset=True))
    total = time.perf_counter() - t0
    # the first rows are the serial run's cases: the same numbers, bit for bit (equals ignores the attributes)
    identical = bool(ds.isel(case=slice(0, serial_ds.sizes["case"])).equals(serial_ds))
    return {"cluster_start_s": up, "first_task_latency_s": first_latency, "first_task_in_worker_s": first.seconds,
            "sweep_s": elapsed, "total_s": total, "identical_to_serial": identical,
            "cpu_share": cpu_share(engine.outputs), "tasks": len(engine.outputs),
            "task_s_median": statistics.median(o.seconds for o in engine.outputs)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2,000 cases (Dask 4,000)")
    ap.add_argument("--cases", type=int, help="cases of the serial / pool runs (default 10,000)")
    ap.add_argument("--dask-cases", type=int, help="cases of the Dask run (default 20,000; 0 skips it)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    n = args.cases or (2000 if args.quick else 10_000)
    n_dask = args.dask_cases if args.dask_cases is not None else (2 * n)
    w = args.workers
    cases = make_cases(max(n, n_dask), seed=12)
    base_cases = cases[:n]
    print(f"ngflow {ngflow.__version__}; {os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.2f}; "
          f"{n} driven annular cases, {POINTS} nodes, distinct yield points")
    ngflow.solve(make_cases(1, seed=5)[0], points=POINTS)      # this process's own start-up, not timed
    solve_many(make_cases(2, seed=5), points=POINTS, engine="serial", as_dataset=True)   # imports xarray (0.35 s)
    figures = {"cases": n, "workers": w, "points": POINTS}

    t_loop = baseline(base_cases)
    per = t_loop / n
    figures["loop_s"] = t_loop
    print(f"1. plain serial loop              {t_loop:8.2f} s   {per * 1e3:.3f} ms/case   (baseline = 1)")
    serial, t_serial = timed(lambda: solve_many(base_cases, points=POINTS, engine="serial", as_dataset=True))
    figures["serial_s"] = t_serial
    print(f"2. solve_many serial              {t_serial:8.2f} s   {t_serial / n * 1e3:.3f} ms/case   "
          f"x{t_loop / t_serial:.2f} of the loop")
    # the batch's own cost per case, without the noise of other jobs: the loop and the batch alternated on
    # blocks of 100 cases, the faster of 3 repeats of each kept
    m = min(n, 1000)
    d_loop = d_many = 0.0
    for k in range(0, m, 100):
        block = base_cases[k:k + 100]
        d_loop += min(baseline(block) for _ in range(3))
        d_many += min(timed(lambda: solve_many(block, points=POINTS, engine="serial", as_dataset=True))[1]
                      for _ in range(3))
    figures["batch_overhead_us"] = (d_many - d_loop) / m * 1e6
    print(f"   the batch's own cost: {(d_many - d_loop) / m * 1e6:+.0f} us/case ({d_many / d_loop:.3f} x the loop; "
          f"best of 3, alternated, {m} cases in batches of 100)")
    # the same without the solves' noise: the time each spends outside the solver, in one batch
    m = min(n, 2000)
    o_loop = o_many = float("inf")
    for _ in range(3):
        o_loop = min(o_loop, outside_solves(lambda: [solvers.solve(c, points=POINTS).scalars["mu_wall"]
                                                     for c in base_cases[:m]]))
        o_many = min(o_many, outside_solves(lambda: solve_many(base_cases[:m], points=POINTS, engine="serial",
                                                               as_dataset=True)))
    figures.update(outside_solves_loop_us=o_loop / m * 1e6, outside_solves_batch_us=o_many / m * 1e6)
    print(f"   outside the solves (solver timed from inside): the batch {o_many / m * 1e6:.1f} us/case, the loop "
          f"{o_loop / m * 1e6:.1f}: the batch's own cost {(o_many - o_loop) / m * 1e6:+.1f} us/case "
          f"(best of 3, alternated, {m} cases in one batch)")
    default = choose_engine(cases=n, points=POINTS)
    auto, t_auto = timed(lambda: solve_many(base_cases, points=POINTS, as_dataset=True))
    assert auto.equals(serial), "the default engine's dataset differs from the serial run"
    figures.update(default_engine=default.name, default_workers=default.workers, default_s=t_auto)
    print(f"   solve_many, default engine     {t_auto:8.2f} s   {t_auto / n * 1e3:.3f} ms/case   "
          f"x{t_loop / t_auto:.2f} of the loop (auto chose {_engine_text(default)}"
          f"{', start-up included' if default.name == 'process' else ''}; dataset identical to the serial one)")
    # the results themselves, against a loop that keeps them too (the loop above keeps one number a case):
    # 6,000 results of 2000 nodes hold 770 MB, whose first use costs whichever runs first; the better of two
    # runs of each, alternated. (6,000: above the 4,445 from which auto takes a pool for results on 2 CPUs.)
    k = min(n, 2000)        # (the warm pool's full results below)
    k_auto = min(n, 6000)
    chosen = choose_engine(cases=k_auto, points=POINTS, results=True)
    t_results = t_keep = float("inf")
    for _ in range(2):
        t_keep = min(t_keep, timed(lambda: [ngflow.solve(c, points=POINTS) for c in base_cases[:k_auto]])[1])
        t_results = min(t_results, timed(lambda: solve_many(base_cases[:k_auto], points=POINTS))[1])
    figures.update(default_results_engine=chosen.name, default_results_s=t_results, loop_keeping_s=t_keep,
                   results_cases=k_auto)
    print(f"   the same for results, {k_auto} cases {t_results:6.2f} s   {t_results / k_auto * 1e3:.3f} ms/case   "
          f"x{t_keep / t_results:.2f} of a loop keeping its results ({t_keep / k_auto * 1e3:.3f} ms/case; auto chose "
          f"{_engine_text(chosen)}{', start-up included' if chosen.name == 'process' else ''})")

    cores = available_cores(w)
    figures["available_cores"] = cores
    print(f"   the machine gives {cores:.2f} of {w} cores right now (a CPU load run {w} at a time against one "
          f"after the other): the best a {w}-worker engine can do is x{cores:.2f}")
    t0 = time.perf_counter()
    with Recording(ProcessEngine(w)) as pool:
        pooled, t_pool_cold_inner = timed(lambda: solve_many(base_cases, points=POINTS, engine=pool,
                                                             as_dataset=True))
        t_pool_cold = time.perf_counter() - t0
        pool.outputs.clear()
        again, t_pool_warm = timed(lambda: solve_many(base_cases, points=POINTS, engine=pool, as_dataset=True))
        warm_share = cpu_share(pool.outputs)
        # full results from the warm pool, through shared memory and pickled through its pipe, against the
        # loop keeping its results; each the best of two runs, alternated, checked against the loop's
        with ProcessEngine(w, shared_memory=False) as pickled:
            solve_many(base_cases[:200], points=POINTS, engine=pickled)      # its workers started
            t_shared = t_pickled = t_kept = float("inf")
            for _ in range(2):
                kept, t = timed(lambda: [ngflow.solve(c, points=POINTS) for c in base_cases[:k]])
                t_kept = min(t_kept, t)
                del kept
                for engine, name in ((pool, "shared"), (pickled, "pickled")):
                    got, t = timed(lambda e=engine: solve_many(base_cases[:k], points=POINTS, engine=e))
                    assert all(np.array_equal(g.velocity, ngflow.solve(c, points=POINTS).velocity)
                               for g, c in zip(got[::97], base_cases[:k:97])), f"{name} results differ"
                    del got
                    if name == "shared":
                        t_shared = min(t_shared, t)
                    else:
                        t_pickled = min(t_pickled, t)
    assert pooled.equals(serial) and again.equals(serial), "the process pool differs from the serial run"
    figures.update(pool_cold_s=t_pool_cold, pool_warm_s=t_pool_warm)
    print(f"3. process pool, {w} workers, cold  {t_pool_cold:8.2f} s   {t_pool_cold / n * 1e3:.3f} ms/case   "
          f"x{t_loop / t_pool_cold:.2f} of the loop (pool start-up included)")
    print(f"   process pool, {w} workers, warm  {t_pool_warm:8.2f} s   {t_pool_warm / n * 1e3:.3f} ms/case   "
          f"x{t_loop / t_pool_warm:.2f} of the loop, efficiency {t_loop / (w * t_pool_warm):.0%}; {warm_share}")
    figures.update(pool_results_shared_s=t_shared, pool_results_pickled_s=t_pickled, pool_results_loop_s=t_kept)
    print(f"   full results, {k} cases, warm pool: through shared memory {t_shared / k * 1e3:.3f} ms/case "
          f"x{t_kept / t_shared:.2f}, pickled {t_pickled / k * 1e3:.3f} ms/case x{t_kept / t_pickled:.2f} of a loop "
          f"keeping its results ({t_kept / k * 1e3:.3f} ms/case)")
    cpu_per = _CPU["seconds"] / _CPU["cases"]
    ideal = 10_000 * cpu_per / w
    figures.update(cpu_per_solve_s=cpu_per, ideal_10k_s=ideal)
    print(f"   goal 10,000 solves <= 3 s on 2 cores: {t_pool_warm * 10_000 / n:.2f} s (warm pool, this machine now); "
          f"on {w} idle cores at the loop's CPU cost ({cpu_per * 1e3:.2f} ms CPU per solve) it would be "
          f"{ideal:.2f} s -> {'met' if ideal <= 3.0 else 'NOT met'}: the goal needs <= {3.0 * w / 10_000 * 1e3:.2f} "
          f"ms per solve")

    if n_dask:
        try:
            import distributed  # noqa: F401
        except ImportError:
            print("4. Dask: not installed (pip install 'ngflow[dask]'); skipped")
        else:
            d = dask_run(cases[:n_dask], w, serial)
            figures["dask"] = {**d, "cases": n_dask}
            eff = per * n_dask / (w * d["sweep_s"])
            print(f"4. Dask LocalCluster, {w} worker processes, {n_dask} cases: {d['sweep_s']:.2f} s "
                  f"({d['sweep_s'] / n_dask * 1e3:.3f} ms/case, x{per * n_dask / d['sweep_s']:.2f} of the loop, "
                  f"scaling efficiency {eff:.0%}); cluster start {d['cluster_start_s']:.2f} s, first task "
                  f"{d['first_task_latency_s']:.2f} s ({d['first_task_in_worker_s']:.3f} s inside the worker), "
                  f"total {d['total_s']:.2f} s; {d['tasks']} tasks of median {d['task_s_median'] * 1e3:.0f} ms, "
                  f"{d['cpu_share']}")
            assert d["identical_to_serial"], "the Dask run differs from the serial run"
            print(f"   its first {n} rows identical, bit for bit, to the serial run")
    fresh = first_result_in_fresh_workers(w)
    figures["fresh_worker"] = fresh
    print(f"5. fresh pool worker: first result {min(fresh['first_result_s']):.2f}-"
          f"{max(fresh['first_result_s']):.2f} s after creating the pool "
          f"(= {max(fresh['first_result_s']) / per:.0f} baseline solves); the task started "
          f"{max(fresh['task_started_after_s']):.2f} s in (spawn + imports), its first solve took "
          f"{max(fresh['first_task_s']):.3f} s inside the worker")

    size = chunk_size(n, w, estimated_solve_seconds(POINTS))
    task = ChunkTask(tuple(base_cases[:size]), {"points": POINTS})
    secs = [run_chunk(task).seconds for _ in range(3)]
    figures.update(chunk_size=size, task_s=statistics.median(secs))
    print(f"6. tasks of {size} cases (estimate {estimated_solve_seconds(POINTS) * 1e3:.1f} ms/case): "
          f"{statistics.median(secs) * 1e3:.0f} ms each measured (floor aimed at: 50 ms)")

    t_after = baseline(base_cases)
    figures["loop_after_s"] = t_after
    print(f"7. the plain loop again, at the end: {t_after:.2f} s ({t_after / t_loop:.2f} x the first; load average "
          f"{os.getloadavg()[0]:.2f}): the ratios above are against the first")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(figures, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
