"""Batched solves, designs, resumable sweeps and bootstrap fits (issue 12).

Every number a batch returns is compared with :func:`ngflow.solve` run one case at a time; the engines are
compared with each other bit for bit (``np.array_equal``, NaN equal to NaN, and the NetCDF bytes); a resumed
sweep is shown to solve only the rows its sidecar lacks and to write the same file as an uninterrupted run.
The Dask engine is tested in ``test_sweep_dask.py``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import ngflow
from ngflow.cli import main
from ngflow.errors import InputError
from ngflow.sweep import Design, Parameter, load_sweep_config, run_sweep, solve_many
from ngflow.sweep.batch import STATUS_INVALID
from ngflow.sweep.engines import ProcessEngine, chunk_bounds, chunk_size
from ngflow.sweep.run import sidecar_path

xr = pytest.importorskip("xarray", reason="sweep datasets need xarray (the test extra installs it)")

POINTS = 300
FIELDS = ("x", "velocity", "mu", "pressure", "fluidity", "local_fluidity", "shear_rate", "inertial_number")


def _cases():
    rng = np.random.default_rng(12)
    cases = [ngflow.AnnularShear(radius=float(r), wall_speed=float(v))
             for r, v in zip(rng.uniform(10, 80, 9), 10 ** rng.uniform(-3, 0.5, 9))]
    cases += [ngflow.PlanarShear(height=30, weight=0.03, wall_speed=0.5),
              ngflow.VerticalChute(width=40, weight=0.02)]
    return cases


CASES = _cases()


def _same(a, b) -> bool:
    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


def _assert_identical(d1, d2):
    xr.testing.assert_identical(d1, d2)
    for name in list(d1.variables):
        if d1[name].dtype.kind == "f":
            assert _same(d1[name].values, d2[name].values), name      # bitwise, not within a tolerance


# ---------------------------------------------------------------------------------------------------------
# solve_many
# ---------------------------------------------------------------------------------------------------------
def test_solve_many_results_are_those_of_solve_one_by_one():
    results = solve_many(CASES, points=POINTS, chunk_size=4)
    assert len(results) == len(CASES)
    for case, got in zip(CASES, results):
        ref = ngflow.solve(case, points=POINTS)
        assert got.case == case
        assert (got.success, got.status, got.message, got.niter) == (ref.success, ref.status, ref.message, ref.niter)
        assert got.scalars == ref.scalars
        for f in FIELDS:
            assert _same(getattr(got, f), getattr(ref, f)), f


def test_dataset_holds_the_scalars_profiles_and_failures_of_each_solve():
    # maxiter = 1: a wall-speed drive cannot converge, a given wall stress or the chute's gravity need no
    # iteration: failures and successes in one batch
    cases = [ngflow.AnnularShear(radius=40, wall_speed=1.0), ngflow.AnnularShear(radius=40, wall_stress=0.5),
             ngflow.VerticalChute(width=40, weight=0.02), ngflow.AnnularShear(radius=30, wall_speed=1e-3)]
    ds = solve_many(cases, points=POINTS, as_dataset=True, profiles=17, maxiter=1)
    assert ds.sizes == {"case": 4, "s": 17}
    assert _same(ds["wall_speed"].values, [1.0, np.nan, np.nan, 1e-3])
    assert list(ds["geometry"].values) == ["annular", "annular", "chute", "annular"]
    grid = np.linspace(0.0, 1.0, 17)
    failed = []
    for i, case in enumerate(cases):
        ref = ngflow.solve(case, points=POINTS, maxiter=1)
        assert bool(ds["success"][i]) is ref.success
        assert int(ds["status"][i]) == ref.status and str(ds["message"].values[i]) == ref.message
        if ref.success:
            assert float(ds["mu_wall"][i]) == ref.scalars["mu_wall"]
            s = (ref.x - ref.x[0]) / (ref.x[-1] - ref.x[0])
            for f in ("velocity", "fluidity", "x"):
                assert _same(ds[f][i].values, np.interp(grid, s, getattr(ref, f))), f
        else:
            failed.append(i)
            # a failed solve's scalars are NaN in the dataset, never its last iterate
            assert ref.scalars["mu_wall"] is not None
            assert np.isnan(ds["mu_wall"][i]) and np.all(np.isnan(ds["velocity"][i]))
    assert failed == [0, 3] and ds.attrs["failed"] == 2
    cv = ds["center_velocity"].values      # the chute's only: NaN elsewhere
    assert np.isnan(cv[[0, 1, 3]]).all() and cv[2] == ngflow.solve(cases[2], points=POINTS).scalars["center_velocity"]


def test_process_pool_gives_the_serial_results_bit_for_bit():
    serial = solve_many(CASES, points=POINTS, as_dataset=True, profiles=9, chunk_size=3)
    with ProcessEngine(workers=2) as pool:
        pooled = solve_many(CASES, points=POINTS, as_dataset=True, profiles=9, engine=pool, chunk_size=2)
        results = solve_many(CASES[:4], points=POINTS, engine=pool, chunk_size=1)
    _assert_identical(serial, pooled)
    for case, got in zip(CASES[:4], results):
        assert _same(got.velocity, ngflow.solve(case, points=POINTS).velocity)


def test_auto_engine_is_serial_until_a_pool_pays_for_its_start_up(monkeypatch):
    """``engine="auto"``: a pool when ``cases * (c (1 - 1/p) - r) > POOL_START_SECONDS`` (c the estimated
    solve, p the solves at once, r the cost of taking back a full result), this process otherwise."""
    from ngflow.sweep import engines
    from ngflow.sweep.engines import (POOL_START_SECONDS, SerialEngine, choose_engine, estimated_return_seconds,
                                      estimated_solve_seconds)

    monkeypatch.setattr(engines, "default_workers", lambda: 2)      # the rule on 2 CPUs, wherever it runs

    def kind(n, points=2000, **kwargs):
        return type(choose_engine("auto", cases=n, points=points, **kwargs))

    saved = estimated_solve_seconds(2000) / 2       # per case, by the second worker
    threshold = POOL_START_SECONDS / saved
    assert kind(int(threshold) - 1) is kind(10) is SerialEngine
    assert kind(int(threshold) + 1) is kind(100_000) is ProcessEngine
    assert choose_engine("auto", cases=100_000, points=2000).workers == 2
    assert choose_engine("auto", workers=3, cases=100_000, points=2000).workers == 3
    # full results: through shared memory, a pool once the second worker's saving less the cost of taking
    # them back pays for the start-up; pickled they cost more to take back at 2000 nodes than it saves
    from ngflow.sweep import _shared_memory

    shared = saved - estimated_return_seconds(2000, shared=True)
    assert 0 < shared < saved
    monkeypatch.setattr(_shared_memory, "available", lambda: True)
    assert kind(int(POOL_START_SECONDS / shared) - 1, results=True) is SerialEngine
    assert kind(int(POOL_START_SECONDS / shared) + 1, results=True) is ProcessEngine
    assert kind(10**7, points=400, results=True) is kind(10**7, points=100, results=True) is ProcessEngine
    monkeypatch.setattr(_shared_memory, "available", lambda: False)
    assert estimated_return_seconds(2000, shared=False) > saved
    assert kind(10**7, results=True) is SerialEngine
    assert kind(10**7, points=400, results=True) is SerialEngine     # (a result costs more than half a solve)
    assert kind(10**7, points=100, results=True) is ProcessEngine
    assert kind(10**7, workers=1) is SerialEngine         # one worker, or one CPU: nothing to gain
    monkeypatch.setattr("multiprocessing.parent_process", lambda: object())   # inside a pool's worker
    assert kind(10**7, workers=4) is SerialEngine
    monkeypatch.undo()
    monkeypatch.setattr(engines, "default_workers", lambda: 1)
    assert kind(10**7, workers=4) is SerialEngine
    # an explicit engine is taken as asked, whatever the size
    assert type(choose_engine("process", cases=1, points=2000)) is ProcessEngine
    assert type(choose_engine("serial", cases=10**7, points=2000)) is SerialEngine
    pool = ProcessEngine(2)
    assert choose_engine(pool, cases=1, points=2000) is pool
    with pytest.raises(InputError, match="engine must be one of 'auto', 'serial', 'process', 'dask' or an engine"):
        choose_engine("threads", cases=1, points=2000)
    if __import__("importlib").util.find_spec("distributed") is not None:    # Dask when a scheduler is given
        assert choose_engine("auto", scheduler="tcp://127.0.0.1:1", cases=1, points=2000).name == "dask"


def test_solve_many_and_run_sweep_default_to_auto_with_the_same_output(monkeypatch, tmp_path):
    """The default engine is chosen by the rule above (recorded here, not timed); with the pool's start-up
    taken as nothing, the same small batch goes to a pool, and the output is the serial one bit for bit."""
    from ngflow.sweep import engines

    chosen = []
    choose = engines.choose_engine

    def recording(*args, **kwargs):
        engine = choose(*args, **kwargs)
        chosen.append((kwargs["cases"], kwargs.get("results", False), engine.name))
        return engine

    monkeypatch.setattr(engines, "choose_engine", recording)
    monkeypatch.setattr(engines, "default_workers", lambda: 2)
    serial_ds = solve_many(CASES, points=POINTS, as_dataset=True, profiles=9, engine="serial")
    serial_results = solve_many(CASES, points=POINTS, engine="serial")
    auto_ds = solve_many(CASES, points=POINTS, as_dataset=True, profiles=9)
    auto_results = solve_many(CASES, points=POINTS)
    monkeypatch.setattr(engines, "POOL_START_SECONDS", 0.0)
    monkeypatch.setattr(engines, "estimated_return_seconds", lambda points, shared: 0.0)   # results to a pool too
    pooled_ds = solve_many(CASES, points=POINTS, as_dataset=True, profiles=9)
    pooled_results = solve_many(CASES, points=POINTS)
    design = _design(12)
    run_sweep(design, tmp_path / "auto.nc", points=POINTS, engine="auto")
    monkeypatch.setattr(engines, "POOL_START_SECONDS", 1e9)
    run_sweep(design, tmp_path / "auto-serial.nc", points=POINTS, engine="auto")
    n = len(CASES)
    assert [c[2] for c in chosen] == ["serial", "serial", "serial", "serial", "process", "process", "process",
                                      "serial"]
    assert chosen[2][:2] == (n, False) and chosen[3][:2] == (n, True) and chosen[6][0] == 12
    for ds in (auto_ds, pooled_ds):
        _assert_identical(serial_ds, ds)
    for results in (auto_results, pooled_results):
        for ref, got in zip(serial_results, results):
            assert (got.case, got.status, got.niter, got.scalars) == (ref.case, ref.status, ref.niter, ref.scalars)
            for f in FIELDS:
                assert _same(getattr(got, f), getattr(ref, f)), f
    assert (tmp_path / "auto.nc").read_bytes() == (tmp_path / "auto-serial.nc").read_bytes()


def test_auto_pool_does_not_run_an_unguarded_script_again(tmp_path):
    """A script that calls solve_many at its top level, with no ``if __name__ == "__main__":`` guard: the pool
    ``engine="auto"`` starts must not import it in its workers (which would run it again in each one and
    break the pool), and the batch must still come out as the serial one, bit for bit."""
    script = tmp_path / "unguarded.py"
    script.write_text(
        "import os, numpy as np, ngflow\n"
        "from ngflow.sweep import engines\n"
        "print('top level', os.getpid(), flush=True)\n"
        "engines.POOL_START_SECONDS = 0.0\n"
        "engines.default_workers = lambda: 2\n"
        "choose, chosen = engines.choose_engine, []\n"
        "engines.choose_engine = lambda *a, **k: chosen.append(choose(*a, **k)) or chosen[-1]\n"
        "cases = [ngflow.AnnularShear(radius=r, wall_speed=v) for r in (20.0, 60.0) for v in (0.01, 1.0)]\n"
        "pooled = ngflow.solve_many(cases, points=100, as_dataset=True, chunk_size=1)\n"
        "serial = ngflow.solve_many(cases, points=100, as_dataset=True, engine='serial')\n"
        "same = bool(pooled.wall_shear_stress.values.tobytes() == serial.wall_shear_stress.values.tobytes())\n"
        "print('engine', chosen[0].name, chosen[0].hide_main, 'same', same, int(pooled.success.sum()), flush=True)\n")
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120,
                         cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.splitlines()
    assert sum(line.startswith("top level") for line in lines) == 1, run.stdout
    assert "engine process True same True 4" in lines, run.stdout


def test_auto_stays_here_for_cases_of_classes_defined_in_main(monkeypatch):
    """Workers that do not import ``__main__`` could not unpickle a case of a class defined there: auto then
    keeps the batch in this process; the hiding puts the main module's attributes back."""
    from ngflow.sweep import engines
    from ngflow.sweep._workers import main_module_hidden
    from ngflow.sweep.engines import SerialEngine

    monkeypatch.setattr(engines, "default_workers", lambda: 2)
    assert type(engines.choose_engine("auto", cases=10**6, points=2000, needs_main=True)) is SerialEngine
    assert engines.choose_engine("auto", cases=10**6, points=2000).hide_main is True
    assert ProcessEngine(2).hide_main is False                # an explicit pool imports it, as usual
    main = sys.modules["__main__"]
    before = {k: vars(main).get(k, "absent") for k in ("__file__", "__spec__")}
    with main_module_hidden():
        assert getattr(main, "__file__", None) is None and getattr(main, "__spec__", None) is None
    assert {k: vars(main).get(k, "absent") for k in ("__file__", "__spec__")} == before


def test_recorded_exceptions_and_bad_arguments():
    class Boom(ngflow.AnnularShear):   # a case whose solve raises: recorded, or raised (the default)
        def interval(self):
            raise ArithmeticError("boom")

    cases = [CASES[0], Boom(radius=20, wall_speed=1.0)]
    with pytest.raises(ArithmeticError, match="boom"):
        solve_many(cases, points=POINTS)
    ds = solve_many(cases, points=POINTS, as_dataset=True, on_error="record")
    assert list(ds["success"].values) == [True, False]
    assert int(ds["status"][1]) == -2 and "ArithmeticError: boom" in str(ds["message"].values[1])
    bad = solve_many(cases, points=POINTS, on_error="record")[1]
    assert not bad.success and bad.status == -2 and "boom" in bad.message
    for kwargs, match in [({"engine": "threads"}, "engine must be one of"),
                          ({"engine": "serial", "workers": 2}, "workers must be 1"),
                          ({"workers": 0}, "workers must be an integer >= 1"),
                          ({"profiles": 5}, "profiles applies with as_dataset"),
                          ({"chunk_size": 0}, r"chunk_size must be an integer >= 1"),
                          ({"on_error": "ignore"}, "on_error must be one of")]:
        with pytest.raises(InputError, match=match):
            solve_many(cases, points=POINTS, **kwargs)
    with pytest.raises(InputError, match=r"cases\[1\] must be a FlowCase"):
        solve_many([CASES[0], "annular"])


def test_progress_bar_only_on_a_terminal(monkeypatch):
    import io

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    for stream, shown in ((Terminal(), True), (io.StringIO(), False)):
        monkeypatch.setattr(sys, "stderr", stream)
        solve_many(CASES[:3], points=POINTS, chunk_size=1, progress=True)
        assert ("3/3" in stream.getvalue()) is shown, stream.getvalue()


def test_chunks_are_at_least_50_ms_by_the_estimate_and_balance_the_workers():
    # 5 ms per case: >= 10 cases (50 ms) per task, <= 50 (250 ms), 4 tasks per worker in between
    assert chunk_size(10_000, 2, 5e-3) == 50
    assert chunk_size(200, 2, 5e-3) == 25
    assert chunk_size(30, 2, 5e-3) == 10
    assert chunk_size(3, 2, 5e-3) == 3
    assert chunk_bounds([0, 1, 2, 5, 6, 9], 2) == [(0, 2), (2, 3), (5, 7), (9, 10)]


# ---------------------------------------------------------------------------------------------------------
# designs
# ---------------------------------------------------------------------------------------------------------
def test_grid_design_is_the_product_with_the_last_parameter_fastest():
    d = Design("annular", (Parameter("radius", values=(20, 40)),
                           Parameter("wall_speed", low=1e-3, high=1.0, num=4, scale="log")))
    t = d.table()
    assert len(d) == 8
    assert list(t["radius"]) == [20.0] * 4 + [40.0] * 4
    assert np.allclose(t["wall_speed"][:4], [1e-3, 1e-2, 1e-1, 1.0], rtol=1e-12)


def test_random_and_lhs_designs_are_seeded_and_lhs_fills_every_stratum():
    params = (Parameter("radius", low=10, high=100), Parameter("material.A", low=0.1, high=1.0, scale="log"))
    r1 = Design("annular", params, "random", samples=50, seed=3, fixed={"wall_speed": 1.0}).table()
    r2 = Design("annular", params, "random", samples=50, seed=3, fixed={"wall_speed": 1.0}).table()
    r3 = Design("annular", params, "random", samples=50, seed=4, fixed={"wall_speed": 1.0}).table()
    assert _same(r1["radius"], r2["radius"]) and not _same(r1["radius"], r3["radius"])
    lhs = Design("annular", params, "lhs", samples=40, seed=1, fixed={"wall_speed": 1.0})
    t = lhs.table()
    strata_r = np.floor((t["radius"] - 10) / 90 * 40).astype(int)
    strata_a = np.floor(np.log(t["material.A"] / 0.1) / np.log(10) * 40).astype(int)
    assert sorted(strata_r) == list(range(40)) and sorted(strata_a) == list(range(40))
    cases, invalid = lhs.cases(t)
    base = ngflow.get_material("kk2012-disks")
    assert cases[5].material == dataclasses.replace(base, A=float(t["material.A"][5]))
    assert cases[5].radius == t["radius"][5] and not any(invalid)


_A = 'geometry = "annular"\n'
_R = "[parameters.radius]\n"


@pytest.mark.parametrize("text, match", [
    ('design = "grid"\n' + _R + "values = [1]", "geometry is missing"),
    ('geometry = "annulus"\n' + _R + "values = [1]", "geometry must be one of 'annular'"),
    (_A + _R + "low = 10\nhigh = 5\nnum = 3", r"parameters.radius.high must be > low"),
    (_A + _R + 'low = "10"\nhigh = 50\nnum = 3', r"parameters.radius.low must be a real"),
    (_A + _R + 'low = -1\nhigh = 50\nnum = 3\nscale = "log"', r"parameters.radius.low must be > 0 for scale = 'log'"),
    (_A + _R + "low = 1\nhigh = 50\nnum = 2.5", r"parameters.radius.num must be an integer"),
    (_A + _R + "low = 1\nhigh = 50", r"parameters.radius: a grid design needs values"),
    (_A + 'design = "lhs"\nsamples = 4\n' + _R + "values = [1, 2]", r"radius: values applies to grid designs"),
    (_A + 'design = "lhs"\n' + _R + "low = 1\nhigh = 2", r"samples must be an integer in \[1, "),
    (_A + 'design = "sobol"\n' + _R + "low = 1\nhigh = 2", "design must be one of 'grid'"),
    (_A + _R + "values = [1]\nstep = 2", r"unknown key 'step' in parameters.radius"),
    (_A + "[parameters.height]\nvalues = [1]", r"'height' is not a parameter of annular"),
    (_A + "[parameters.material.Z]\nvalues = [1]", r"'material.Z' names a material field"),
    (_A + "[fixed]\nradius = 5\n" + _R + "values = [1]", "'radius' is both fixed and varied"),
    (_A + "[fixed]\nwal_speed = 5\n" + _R + "values = [1]", "fixed.wal_speed is not a parameter"),
    (_A + '[fixed]\nmaterial = "sand"\n' + _R + "values = [1]", "material must be a Material or"),
    (_A + '[fixed]\nmaterial = {preset = "kk2012-disks", A = -1}\n' + _R + "values = [1]",
     r"fixed.material: A must be > 0"),
    (_A + "points = 3\n" + _R + "values = [1]", r"points must be an integer in \[5, 200000\]"),
    (_A + "[parameters]", r"\[parameters\] is empty"),
    (_A + "seeds = 1\n" + _R + "values = [1]", "unknown key 'seeds' in the sweep configuration"),
    ('geometry = "annular\n', "not valid TOML"),
])
def test_config_errors_name_the_file_and_the_field(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        load_sweep_config(path)
    assert str(info.value).startswith(f"{path}: ")


def test_config_reads_a_full_design(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('geometry = "planar"\ndesign = "random"\nsamples = 5\nseed = 2\npoints = 400\nprofiles = 11\n'
                    '[fixed]\nweight = 0.02\nmaterial = { preset = "kk2012-disks", b = 1.2 }\n'
                    '[parameters.height]\nlow = 10\nhigh = 40\n[parameters.wall_speed]\nlow = 0.01\nhigh = 1\n'
                    'scale = "log"\n[parameters.material.alpha]\nlow = 0.4\nhigh = 0.8\n')
    cfg = load_sweep_config(path)
    assert (cfg.points, cfg.profiles, len(cfg.design)) == (400, 11, 5)
    assert cfg.design.names == ["height", "wall_speed", "material.alpha"]
    cases, _ = cfg.design.cases()
    assert all(c.material.b == 1.2 and c.weight == 0.02 for c in cases)


# ---------------------------------------------------------------------------------------------------------
# run_sweep: NetCDF whole, failures recorded, resume
# ---------------------------------------------------------------------------------------------------------
def _design(n=24):
    return Design("annular", (Parameter("radius", low=10, high=60),
                              Parameter("wall_speed", low=1e-4, high=2.0, scale="log")),
                  "lhs", samples=n, seed=7)


class _Counting:
    """A serial engine that counts the cases it solves and can be stopped (as by Ctrl-C) after ``stop`` tasks."""

    name = "counting"
    workers = 1

    def __init__(self, stop=None):
        self.stop, self.tasks, self.cases = stop, 0, 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def map_unordered(self, fn, tasks):
        for i, task in enumerate(tasks):
            if self.stop is not None and self.tasks == self.stop:
                raise KeyboardInterrupt
            self.tasks += 1
            self.cases += len(task.cases)
            yield i, fn(task)


def test_sweep_writes_one_netcdf_with_the_numbers_of_solve(tmp_path):
    out = tmp_path / "r.nc"
    design = _design(12)
    res = run_sweep(design, out, points=POINTS, chunk_size=5)
    assert (res.cases, res.solved, res.resumed, res.failed) == (12, 12, 0, 0)
    assert out.is_file() and not os.path.exists(sidecar_path(out))
    with xr.open_dataset(out, engine="scipy") as ds:
        ds = ds.load()
    table = design.table()
    assert _same(ds["radius"].values, table["radius"])
    for i, case in enumerate(design.cases()[0]):
        assert float(ds["mu_wall"][i]) == ngflow.solve(case, points=POINTS).scalars["mu_wall"]
    assert json.loads(ds.attrs["design"])["design"] == "lhs"
    with pytest.raises(InputError, match="exists; choose another name or pass --force"):
        run_sweep(design, out, points=POINTS)


def test_invalid_design_points_are_recorded_not_dropped(tmp_path):
    # a negative radius is refused by AnnularShear: that row is recorded as invalid, the others solved
    d = Design("annular", (Parameter("radius", values=(-5.0, 20.0, 40.0)),), fixed={"wall_speed": 1.0})
    res = run_sweep(d, tmp_path / "c.nc", points=POINTS)
    ds = res.dataset
    assert res.failed == res.invalid == 1
    assert list(ds["success"].values) == [False, True, True]
    assert int(ds["status"][0]) == STATUS_INVALID and "invalid case: radius must be" in str(ds["message"].values[0])
    assert np.isnan(ds["mu_wall"][0]) and float(ds["mu_wall"][1]) > 0
    d0 = Design("annular", (Parameter("radius", values=(-1.0, -2.0)),), fixed={"wall_speed": 1.0})
    with pytest.raises(InputError, match="every design point is refused by annular; the first: radius must"):
        run_sweep(d0, tmp_path / "none.nc", points=POINTS)


def test_an_interrupted_sweep_resumes_and_writes_the_same_file(tmp_path):
    design, out, full = _design(24), tmp_path / "r.nc", tmp_path / "full.nc"
    run_sweep(design, full, points=POINTS, profiles=5, chunk_size=5)
    stopped = _Counting(stop=2)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(design, out, points=POINTS, profiles=5, chunk_size=5, engine=stopped)
    side = sidecar_path(out)
    assert not out.exists()
    assert sorted(n for n in os.listdir(side) if n.endswith(".npz")) == ["rows-0-5.npz", "rows-5-10.npz"]
    again = _Counting()
    res = run_sweep(design, out, points=POINTS, profiles=5, chunk_size=7, engine=again)  # another chunk size
    assert (res.resumed, res.solved, again.cases) == (10, 14, 14)     # the 10 kept rows were not solved again
    assert out.read_bytes() == full.read_bytes()
    assert not os.path.exists(side)


def test_a_sidecar_of_another_sweep_is_refused_unless_restart(tmp_path):
    out = tmp_path / "r.nc"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(_design(12), out, points=POINTS, chunk_size=4, engine=_Counting(stop=1))
    with pytest.raises(InputError, match="holds the finished chunks of a different sweep"):
        run_sweep(_design(12), out, points=POINTS + 1, chunk_size=4)
    fresh = _Counting()
    res = run_sweep(_design(12), out, points=POINTS + 1, engine=fresh, restart=True)
    assert res.resumed == 0 and fresh.cases == 12
    os.mkdir(sidecar_path(out))          # left by a run interrupted before its first chunk: reused, not refused
    assert run_sweep(_design(12), out, points=POINTS, force=True).resumed == 0


# ---------------------------------------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------------------------------------
CONFIG = """geometry = "annular"
design = "grid"
points = 300
[parameters.radius]
values = [20, 40, 80]
[parameters.wall_speed]
low = 0.001
high = 1.0
num = 3
scale = "log"
"""


def test_cli_sweep_and_plot(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(CONFIG)
    assert main(["sweep", "s.toml", "--engine", "serial", "--no-progress"]) == 0
    assert "wrote s.nc: 9 cases of radius wall_speed (9 succeeded, 0 failed)" in capsys.readouterr().out
    assert main(["sweep", "s.toml", "--engine", "serial"]) == 2
    assert "s.nc exists" in capsys.readouterr().err
    assert main(["sweep", "plot", "s.nc", "--x", "radius", "--y", "wall_speed", "--var", "mu_wall", "--log-y"]) == 0
    assert (tmp_path / "s-mu_wall.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for argv, match in [(["sweep", "plot", "s.nc", "--x", "radius", "--y", "wall_speed", "--var", "mu"],
                         "--var mu: not a scalar of the result; choose from"),
                        (["sweep", "plot", "s.nc", "--x", "height", "--y", "wall_speed", "--var", "mu_wall"],
                         "--x height: not a parameter"),
                        (["sweep", "plot", "s.nc", "--x", "radius"], "needs --y"),
                        (["sweep", "plot", "missing.nc", "--x", "a", "--y", "b", "--var", "c"], "no such file"),
                        (["sweep", "s.toml", "--x", "radius"], "--x is for ngflow sweep plot"),
                        (["sweep", "plot", "s.nc", "--workers", "2"], "--workers is for running a sweep"),
                        (["sweep", "s.toml", "--out", "t.nc", "--engine", "serial", "--workers", "2"],
                         "--workers applies to the process and dask"),
                        (["sweep", "nope.toml"], "sweep configuration not found: nope.toml")]:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("ngflow: error: ") and match in err and err.count("\n") == 1, (argv, err)


def test_cli_sweep_exits_1_when_a_case_fails(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "c.toml").write_text('geometry = "annular"\npoints = 300\n[fixed]\nwall_speed = 1.0\n'
                                     '[parameters.radius]\nvalues = [-5, 20]\n')
    assert main(["sweep", "c.toml", "--no-progress"]) == 1
    out = capsys.readouterr().out
    assert "(1 succeeded, 1 failed)" in out and "FAILED status -1: 1 cases, e.g. invalid case: radius must be" in out
    assert (tmp_path / "c.nc").is_file()


def test_ctrl_c_exits_130_keeps_the_chunks_and_the_rerun_skips_them(tmp_path):
    """A real SIGINT to a running ``ngflow sweep`` (serial, 1-case chunks), then the same command again."""
    cfg = tmp_path / "s.toml"
    cfg.write_text('geometry = "annular"\ndesign = "random"\nsamples = 600\nseed = 1\npoints = 200\n'
                   '[parameters.radius]\nlow = 10\nhigh = 100\n[parameters.wall_speed]\nlow = 0.001\nhigh = 2\n'
                   'scale = "log"\n')
    cmd = [sys.executable, "-m", "ngflow", "sweep", str(cfg), "--engine", "serial", "--chunk-size", "1",
           "--no-progress", "--out", str(tmp_path / "s.nc")]
    side = sidecar_path(tmp_path / "s.nc")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not (os.path.isdir(side) and len(os.listdir(side)) >= 4):
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "ngflow: interrupted" in err and "finished chunks kept in" in err
    assert not (tmp_path / "s.nc").exists()
    names = os.listdir(side)
    kept = len([n for n in names if n.startswith("rows-") and n.endswith(".npz")])
    assert 3 <= kept < 600
    # nothing half-written: no temporary chunk left behind by the interrupt (one was, before the staging held
    # interrupts between a temporary file's creation and its cleanup's knowing of it)
    assert not [n for n in names if n.startswith(".tmp-")], names
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"{kept} cases taken from the finished chunks of an earlier run, {600 - kept} solved now" in done.stdout


def test_the_command_and_the_core_import_no_heavy_modules():
    code = ("import sys, ngflow.commands.sweep; heavy = [m for m in ('numpy', 'xarray', 'dask') if m in sys.modules]; "
            "import ngflow, ngflow.sweep.batch, ngflow.sweep.run, ngflow.sweep.bootstrap; "
            "ngflow.solve_many([ngflow.AnnularShear(radius=20, wall_speed=1.0)], points=50); "
            "print(heavy, 'dask' in sys.modules or 'distributed' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["[]", "False"]


# ---------------------------------------------------------------------------------------------------------
# bootstrap and multi-start
# ---------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def profile():
    from ngflow.analysis.calibration import predict_profile
    from ngflow.io.datasets import ProfileDataset

    truth = dataclasses.replace(ngflow.get_material("kk2012-disks"), A=0.4, alpha=0.5)
    x = np.linspace(50.5, 95.0, 25)
    ds = ProfileDataset(name="annular", geometry="annular", parameters={"radius": 50.0, "wall_speed": 2.5}, x=x,
                        velocity=np.ones_like(x), velocity_unit="wall")
    v, res, _ = predict_profile(ds, truth, points=200)
    v = v * (1.0 + 0.02 * np.random.default_rng(1).standard_normal(v.size))
    return dataclasses.replace(ds, velocity=v, sigma=None, point_weight=None, included=None, exclusion=())


def test_resampled_rows_carry_their_counts_as_weights(profile):
    from ngflow.sweep.bootstrap import NOT_DRAWN, resample_dataset

    rep = resample_dataset(profile, np.random.default_rng(0))
    w = rep.point_weight
    assert np.sum(w[rep.included]) == profile.x.size         # 25 draws
    assert np.all(w == np.round(w)) and np.all(w[rep.included] >= 1)
    assert all((e == NOT_DRAWN) == (not k) for e, k in zip(rep.exclusion, rep.included))
    assert 0 < np.count_nonzero(~rep.included) < profile.x.size


def test_bootstrap_is_the_same_on_every_engine_and_covers_the_truth(profile):
    from ngflow.sweep import bootstrap_fit, multistart_fit

    serial = bootstrap_fit(profile, ["A", "alpha"], 12, seed=5, points=200)
    with ProcessEngine(workers=2) as pool:
        pooled = bootstrap_fit(profile, ["A", "alpha"], 12, seed=5, points=200, engine=pool)
        multi = multistart_fit(profile, ["A", "alpha"], 3, points=200, engine=pool)
    assert _same(serial.samples, pooled.samples) and serial.intervals == pooled.intervals
    assert serial.failed == 0 and serial.samples.shape == (12, 2)
    assert len({tuple(r) for r in serial.samples}) == 12        # distinct replicates
    for name, truth in (("A", 0.4), ("alpha", 0.5)):
        lo, hi = serial.intervals[name]
        assert lo < serial.estimate[name] < hi
        assert abs(serial.estimate[name] - truth) < 3 * serial.stderr[name] + 0.02
    again = bootstrap_fit(profile, ["A", "alpha"], 12, seed=6, points=200)
    assert not _same(serial.samples, again.samples)
    given = bootstrap_fit(profile, ["A", "alpha"], 12, seed=5, points=200, start=serial.estimate)
    assert _same(given.samples, serial.samples) and given.central is None     # the central fit not repeated
    rows = serial.samples_csv().splitlines()
    assert rows[0] == "replicate,success,A,alpha" and len(rows) == 13
    assert float(rows[1].split(",")[2]) == serial.samples[0, 0]
    assert multi.success.all() and multi.best is not None
    assert abs(multi.best.parameters["A"].value - serial.estimate["A"]) < 1e-3
