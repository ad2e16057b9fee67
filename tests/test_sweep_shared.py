"""Full results of a process pool through shared memory (``ngflow.sweep._shared_memory``, issue 12).

The profiles a worker writes into a file of ``/dev/shm`` must come back as the same bytes as ``ngflow.solve``
gives one case at a time, each result with the caller's own case object and arrays of its own; a result
that does not fit, and a task whose file cannot be used (removed, or ``/dev/shm`` full), come back whole;
no file outlives ``solve_many``, whether it returns or raises.
"""

from __future__ import annotations

import errno
import glob
import os

import numpy as np
import pytest

import ngflow
from ngflow.sweep import _shared_memory as shm
from ngflow.sweep import solve_many
from ngflow.sweep.batch import ChunkTask, run_chunk
from ngflow.sweep.engines import ProcessEngine

pytestmark = pytest.mark.skipif(not shm.available(), reason="the shared-memory transport needs Linux's /dev/shm")

POINTS = 300


def _cases():
    rng = np.random.default_rng(8)
    cases = [ngflow.AnnularShear(radius=float(r), wall_speed=float(v))
             for r, v in zip(rng.uniform(10, 80, 5), 10 ** rng.uniform(-3, 0.5, 5))]
    # the chute has 2 N - 1 nodes; a given wall stress needs no drive iteration
    return cases + [ngflow.VerticalChute(width=40, weight=0.02), ngflow.AnnularShear(radius=40, wall_stress=0.5),
                    ngflow.PlanarShear(height=30, weight=0.03, wall_speed=0.5)]


CASES = _cases()


def _left() -> list:
    return glob.glob(os.path.join(shm.DIRECTORY, f"ngflow-results-{os.getpid()}-*"))


def _assert_same(got, ref):
    assert (got.success, got.status, got.message, got.niter, got.scalars) == \
        (ref.success, ref.status, ref.message, ref.niter, ref.scalars)
    assert got.residual == ref.residual or (np.isnan(got.residual) and np.isnan(ref.residual))
    for f in shm.FIELDS:
        a, b = getattr(got, f), getattr(ref, f)
        assert a.dtype == b.dtype and a.shape == b.shape, f
        assert np.array_equal(a, b, equal_nan=True), f                  # bit for bit, not within a tolerance


def test_a_chunk_written_and_taken_back_is_the_solve_bit_for_bit():
    """In this process: a worker's task writes each result's profiles into its file; one that does not fit
    what the first result sized (after the chute's 2 N - 1 nodes) comes whole; taking the chunk
    back gives the solve's numbers, the caller's cases and removes the file."""
    cases = tuple(CASES)
    with shm.Segments() as segments:
        path = segments.new()
        out = run_chunk(ChunkTask(cases, {"points": POINTS}, False, profile_file=path))
        chunk = out.value
        assert isinstance(chunk, shm.SharedChunk) and chunk.path == path
        # sized by the first result, 8 results of 300 nodes: the chute's 599 take the room of two, so the
        # last result no longer fits and comes whole
        nodes = [None if s is None else s[1] for s in chunk.slots]
        assert nodes == [POINTS] * 5 + [2 * POINTS - 1, POINTS, None]
        assert [s[0] for s in chunk.slots[:7]] == [8 * k * POINTS for k in range(6)] + [8 * (7 * POINTS - 1)]
        assert all(r.case is None for r in chunk.results)
        assert [r.x is None for r in chunk.results] == [True] * 7 + [False]
        assert os.path.getsize(path) == 8 * 8 * (8 * POINTS - 1)      # cut to what was written
        results = segments.take(chunk, cases)
        assert not os.path.exists(path) and not segments.paths
    for case, got in zip(cases, results):
        assert got.case is case
        _assert_same(got, ngflow.solve(case, points=POINTS))
    # arrays of this process, one block a result: writable, shared with no other result
    a, b = results[0], results[1]
    assert a.velocity.flags.writeable and a.velocity.base is a.x.base
    assert not np.shares_memory(a.velocity, b.velocity)
    a.velocity[:] = 0.0
    _assert_same(b, ngflow.solve(cases[1], points=POINTS))


def test_a_full_dev_shm_or_a_removed_file_sends_the_results_whole(monkeypatch):
    cases = tuple(CASES[:3])
    refs = [ngflow.solve(c, points=POINTS) for c in cases]
    with shm.Segments() as segments:
        gone = segments.new()
        os.unlink(gone)                                           # an abandoned task: the caller removed it
        out = run_chunk(ChunkTask(cases, {"points": POINTS}, False, profile_file=gone)).value
        assert out.slots == [None] * 3 and not os.path.exists(gone)
        for got, case, ref in zip(segments.take(out, cases), cases, refs):
            assert got.case is case
            _assert_same(got, ref)

        def full(fd, offset, length):
            raise OSError(errno.ENOSPC, "No space left on device")

        monkeypatch.setattr(os, "posix_fallocate", full)
        path = segments.new()
        out = run_chunk(ChunkTask(cases, {"points": POINTS}, False, profile_file=path)).value
        assert out.slots == [None] * 3 and os.path.getsize(path) == 0
        for got, ref in zip(segments.take(out, cases), refs):
            _assert_same(got, ref)
        assert not os.path.exists(path)
    assert _left() == []


def test_a_task_that_raises_leaves_no_file():
    class Boom(ngflow.AnnularShear):
        def interval(self):
            raise ArithmeticError("boom")

    with shm.Segments() as segments:
        path = segments.new()
        with pytest.raises(ArithmeticError, match="boom"):
            run_chunk(ChunkTask((CASES[0], Boom(radius=20, wall_speed=1.0)), {"points": POINTS}, False,
                                profile_file=path))
        assert os.path.exists(path)             # the caller's to remove ...
    assert not os.path.exists(path)             # ... and removed on leaving


def test_a_pool_returns_the_results_of_solve_through_shared_memory(monkeypatch):
    """End to end on a 2-process pool: the same numbers and the caller's cases, with shared memory and
    without (pickled); failed solves too (maxiter = 1); no file left, also when every task raises."""
    refs = [ngflow.solve(c, points=POINTS) for c in CASES]
    failing = [ngflow.solve(c, points=POINTS, maxiter=1) for c in CASES[:4]]
    created = []
    new = shm.Segments.new
    monkeypatch.setattr(shm.Segments, "new", lambda self: created.append(new(self)) or created[-1])
    with ProcessEngine(2) as pool, ProcessEngine(2, shared_memory=False) as pickled:
        for engine in (pool, pickled):
            results = solve_many(CASES, points=POINTS, engine=engine, chunk_size=3)
            for case, got, ref in zip(CASES, results, refs):
                assert got.case == case and (got.case is case) is engine.shared_memory
                _assert_same(got, ref)
        assert len(created) == 3                           # one file a task, with shared memory only
        for got, ref in zip(solve_many(CASES[:4], points=POINTS, engine=pool, maxiter=1, chunk_size=2), failing):
            _assert_same(got, ref)
        assert not failing[0].success
        with pytest.raises(ngflow.InputError, match="maxiter must be an integer >= 1"):
            solve_many(CASES, points=POINTS, engine=pool, maxiter=0, chunk_size=2)
    assert len(created) == 3 + 2 + 4
    assert _left() == [] and not any(os.path.exists(p) for p in created)


def test_without_dev_shm_results_are_pickled(monkeypatch):
    monkeypatch.setattr(shm, "DIRECTORY", "/nonexistent-ngflow-shm")
    assert not shm.available()
    with ProcessEngine(2) as pool:
        results = solve_many(CASES[:3], points=POINTS, engine=pool, chunk_size=2)
    for case, got in zip(CASES[:3], results):
        assert got.case == case and got.case is not case       # unpickled copies: the pipe carried them
        _assert_same(got, ngflow.solve(case, points=POINTS))
