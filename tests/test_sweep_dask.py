"""The Dask engine gives the serial results bit for bit (issue 12).

One :class:`dask.distributed.LocalCluster` of 2 workers with ``processes=False`` (threads of this process,
one per worker): it starts in well under a second, where worker processes take a few seconds, and the task
path (pickled by the client, run by a worker, gathered back) is the same. ``benchmarks/sweep.py`` runs the
engine on a cluster of worker processes.
"""

from __future__ import annotations

import numpy as np
import pytest

distributed = pytest.importorskip("distributed", reason="the dask engine needs the dask extra: "
                                                        "pip install 'ngflow[dask]' (the test extra has it)")
xr = pytest.importorskip("xarray", reason="sweep datasets need xarray")

import ngflow  # noqa: E402
from ngflow.errors import InputError  # noqa: E402
from ngflow.sweep import Design, Parameter, run_sweep, solve_many  # noqa: E402
from ngflow.sweep.dask_engine import DaskEngine  # noqa: E402

POINTS = 300


@pytest.fixture(scope="module")
def cluster():
    engine = DaskEngine(workers=2, processes=False)
    with engine:
        assert len(engine.client.scheduler_info()["workers"]) == 2
        yield engine


def _cases():
    rng = np.random.default_rng(3)
    return [ngflow.AnnularShear(radius=float(r), wall_speed=float(v))
            for r, v in zip(rng.uniform(10, 80, 20), 10 ** rng.uniform(-3, 0.5, 20))]


def test_dask_dataset_is_the_serial_one_bit_for_bit(cluster):
    cases = _cases()
    serial = solve_many(cases, points=POINTS, as_dataset=True, profiles=7)
    on_dask = solve_many(cases, points=POINTS, as_dataset=True, profiles=7, engine=cluster, chunk_size=3)
    xr.testing.assert_identical(serial, on_dask)
    for name in ("mu_wall", "wall_shear_stress", "velocity", "fluidity", "residual"):
        assert np.array_equal(serial[name].values, on_dask[name].values, equal_nan=True), name
    # results themselves (not records) travel too
    results = solve_many(cases[:3], points=POINTS, engine=cluster, chunk_size=1)
    for case, got in zip(cases[:3], results):
        assert np.array_equal(got.velocity, ngflow.solve(case, points=POINTS).velocity)


def test_dask_sweep_writes_the_serial_file(cluster, tmp_path):
    design = Design("annular", (Parameter("radius", low=10, high=60),
                                Parameter("material.A", low=0.2, high=0.6)),
                    "lhs", samples=16, seed=2, fixed={"wall_speed": 0.5})
    run_sweep(design, tmp_path / "serial.nc", points=POINTS, engine="serial")
    res = run_sweep(design, tmp_path / "dask.nc", points=POINTS, engine=cluster, chunk_size=4)
    assert res.failed == 0 and len(res.task_seconds) == 4
    assert (tmp_path / "dask.nc").read_bytes() == (tmp_path / "serial.nc").read_bytes()


def test_dask_engine_arguments():
    with pytest.raises(InputError, match="workers applies to a local Dask cluster"):
        DaskEngine(scheduler="tcp://127.0.0.1:1", workers=2)
    with pytest.raises(InputError, match="scheduler tcp://127.0.0.1:9: cannot connect"):
        with DaskEngine(scheduler="tcp://127.0.0.1:9", timeout=0.5):
            pass


def test_dask_worker_processes_give_the_serial_results():
    """The same on a LocalCluster of 2 worker *processes* (~2.5 s to start here): results cross a process
    boundary through Dask's own serialisation."""
    cases = _cases()[:12]
    serial = solve_many(cases, points=POINTS, as_dataset=True)
    with DaskEngine(workers=2, processes=True) as engine:
        on_dask = solve_many(cases, points=POINTS, as_dataset=True, engine=engine, chunk_size=3)
        pids = set(engine.client.run(lambda: __import__("os").getpid()).values())
        trims = set(engine.client.run(lambda: __import__("os").environ.get("MALLOC_TRIM_THRESHOLD_")).values())
    assert len(pids) == 2 and __import__("os").getpid() not in pids
    # the workers keep 16 MiB of free heap, not the nanny's 64 KiB (which slowed every solve 1.7x)
    from ngflow.sweep.dask_engine import WORKER_TRIM_THRESHOLD

    assert trims == {str(WORKER_TRIM_THRESHOLD)}
    xr.testing.assert_identical(serial, on_dask)
    assert np.array_equal(serial["mu_wall"].values, on_dask["mu_wall"].values)
