"""Full results of a process pool through shared memory (``ngflow.sweep._shared_memory``, issue 12).

The profiles a worker writes into a file of ``/dev/shm`` must come back as the same bytes as ``ngflow.solve``
gives one case at a time, each result with the caller's own case object and arrays of its own; a worker
reuses a file only once the caller has released it; results with nothing to share, and those of a task
whose file cannot be had or grown (``/dev/shm`` full), come back whole; no file outlives ``solve_many``,
whether it returns or raises.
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
from ngflow.sweep.batch import STATUS_INVALID, ChunkTask, run_chunk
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


def _flag(path) -> int:
    with open(path, "rb") as fh:
        return int.from_bytes(fh.read(8), "little")


def _assert_same(got, ref):
    assert (got.success, got.status, got.message, got.niter, got.scalars) == \
        (ref.success, ref.status, ref.message, ref.niter, ref.scalars)
    assert got.residual == ref.residual or (np.isnan(got.residual) and np.isnan(ref.residual))
    for f in shm.FIELDS:
        a, b = getattr(got, f), getattr(ref, f)
        assert a.dtype == b.dtype and a.shape == b.shape, f
        assert np.array_equal(a, b, equal_nan=True), f                  # bit for bit, not within a tolerance


def _task(cases, prefix, **kwargs):
    return ChunkTask(tuple(cases), {"points": POINTS}, False, profile_prefix=prefix, **kwargs)


def test_a_chunk_written_and_taken_back_is_the_solve_bit_for_bit():
    """In this process, as a worker: a task writes each result's profiles into one file, sized by the first
    result (the task's m results of 300 nodes) and grown when the chute's 2 N - 1 nodes leave too little
    room; an invalid case (no profiles) comes whole; taking the chunk back gives the solve's numbers and the caller's
    cases, and leaves the file released (its flag cleared) for the worker's next task."""
    cases = (*CASES, None)
    with shm.Segments() as segments:
        out = run_chunk(_task(cases, segments.prefix, invalid=("",) * len(CASES) + ("refused",)))
        chunk = out.value
        assert isinstance(chunk, shm.SharedChunk) and chunk.path.startswith(segments.prefix + "-")
        assert segments.files() == [chunk.path]
        nodes = [None if s is None else s[1] for s in chunk.slots]
        assert nodes == [POINTS] * 5 + [2 * POINTS - 1, POINTS, POINTS, None]
        width = 8 * np.array(nodes[:-1])
        assert [s[0] for s in chunk.slots[:-1]] == list(1 + np.concatenate([[0], np.cumsum(width)[:-1]]))
        # sized for 9 results of 300 nodes: the chute's 599 fit in the room the invalid case leaves
        assert os.path.getsize(chunk.path) == (1 + 9 * 8 * POINTS) * 8
        assert all(r.case is None for r in chunk.results)
        assert [r.x is None for r in chunk.results] == [True] * len(CASES) + [False]
        assert _flag(chunk.path) == 1          # held for the caller
        results = segments.take(chunk, cases)
        assert _flag(chunk.path) == 0          # released
    assert not os.path.exists(chunk.path) and _left() == []
    for case, got in zip(CASES, results):
        assert got.case is case
        _assert_same(got, ngflow.solve(case, points=POINTS))
    assert not results[-1].success and results[-1].status == STATUS_INVALID and results[-1].case is None
    # arrays of this process, one block a result: writable, shared with no other result
    a, b = results[0], results[1]
    assert a.velocity.flags.writeable and a.velocity.base is a.x.base
    assert not np.shares_memory(a.velocity, b.velocity)
    a.velocity[:] = 0.0
    _assert_same(b, ngflow.solve(CASES[1], points=POINTS))
    # nine results of which one has 599 nodes: the file grows (to twice its first size) for the last one
    mixed = (*CASES[:5], CASES[5], *CASES[:3])
    with shm.Segments() as segments:
        chunk = run_chunk(_task(mixed, segments.prefix)).value
        assert None not in chunk.slots and os.path.getsize(chunk.path) == 2 * (1 + 9 * 8 * POINTS) * 8
        for got, case in zip(segments.take(chunk, mixed), mixed):
            _assert_same(got, ngflow.solve(case, points=POINTS))


def test_a_worker_reuses_a_file_once_the_caller_has_released_it():
    cases = CASES[:3]
    refs = [ngflow.solve(c, points=POINTS) for c in cases]
    with shm.Segments() as segments:
        first = run_chunk(_task(cases, segments.prefix)).value
        second = run_chunk(_task(cases, segments.prefix)).value       # the first not taken back: a new file
        assert second.path != first.path and sorted(segments.files()) == sorted([first.path, second.path])
        for chunk in (first, second):
            for got, ref in zip(segments.take(chunk, cases), refs):
                _assert_same(got, ref)
        again = run_chunk(_task(cases, segments.prefix)).value        # both released: the first is reused
        assert again.path == first.path and len(segments.files()) == 2
        for got, ref in zip(segments.take(again, cases), refs):
            _assert_same(got, ref)

        class Boom(ngflow.AnnularShear):
            def interval(self):
                raise ArithmeticError("boom")

        with pytest.raises(ArithmeticError, match="boom"):             # a task that raises ...
            run_chunk(_task((cases[0], Boom(radius=20, wall_speed=1.0)), segments.prefix))
        after = run_chunk(_task(cases, segments.prefix)).value         # ... leaves its file free
        assert after.path == first.path and len(segments.files()) == 2
    assert _left() == []            # every file of the batch removed on leaving, taken back or not


def test_a_worker_lets_go_of_an_earlier_batch_once_its_caller_removed_or_released_its_files():
    cases = CASES[:2]
    with shm.Segments() as one:
        done = run_chunk(_task(cases, one.prefix)).value
    with shm.Segments() as two:                 # beside ``three``: its file still held for its caller
        pending = run_chunk(_task(cases, two.prefix)).value
        with shm.Segments() as three:
            run_chunk(_task(cases, three.prefix))
            # ``one``'s file was removed by its caller: unmapped here; ``two``'s is held: kept
            assert set(shm._Arena.batches) == {two.prefix, three.prefix}
            for got, case in zip(two.take(pending, cases), cases):
                _assert_same(got, ngflow.solve(case, points=POINTS))
        with shm.Segments() as four:
            run_chunk(_task(cases, four.prefix))
            assert set(shm._Arena.batches) == {four.prefix}      # released, or removed: both let go
    assert not os.path.exists(done.path) and _left() == []


def test_a_full_dev_shm_sends_the_results_whole(monkeypatch):
    cases = CASES[:3]
    refs = [ngflow.solve(c, points=POINTS) for c in cases]

    def full(fd, offset, length):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "posix_fallocate", full)
    with shm.Segments() as segments:
        out = run_chunk(_task(cases, segments.prefix)).value
        assert out.path is None and out.slots == [None] * 3 and segments.files() == []
        for got, case, ref in zip(segments.take(out, cases), cases, refs):
            assert got.case is case
            _assert_same(got, ref)
    # a file that cannot grow: the results that no longer fit come whole
    monkeypatch.undo()
    with shm.Segments() as segments:
        grow = shm._File.reserve

        def no_growth(self, floats):
            if self.size:
                raise OSError(errno.ENOSPC, "No space left on device")
            grow(self, floats)

        monkeypatch.setattr(shm._File, "reserve", no_growth)
        mixed = (*CASES[:5], CASES[5], *CASES[:3])      # room for 9 x 300 nodes; the chute's 599 need more
        out = run_chunk(_task(mixed, segments.prefix)).value
        assert [s is None for s in out.slots] == [False] * 8 + [True]
        for got, case in zip(segments.take(out, mixed), mixed):
            _assert_same(got, ngflow.solve(case, points=POINTS))
    assert _left() == []


def test_a_pool_returns_the_results_of_solve_through_shared_memory():
    """End to end on a 2-process pool: the same numbers and the caller's cases, with shared memory and
    without (pickled); failed solves too (maxiter = 1); no file left, also when the tasks raise."""
    refs = [ngflow.solve(c, points=POINTS) for c in CASES]
    failing = [ngflow.solve(c, points=POINTS, maxiter=1) for c in CASES[:4]]
    with ProcessEngine(2) as pool, ProcessEngine(2, shared_memory=False) as pickled:
        for engine in (pool, pickled, pool):
            results = solve_many(CASES, points=POINTS, engine=engine, chunk_size=3)
            for case, got, ref in zip(CASES, results, refs):
                assert got.case == case and (got.case is case) is engine.shared_memory
                _assert_same(got, ref)
            assert _left() == []
        for got, ref in zip(solve_many(CASES[:4], points=POINTS, engine=pool, maxiter=1, chunk_size=2), failing):
            _assert_same(got, ref)
        assert not failing[0].success
        with pytest.raises(ngflow.InputError, match="maxiter must be an integer >= 1"):
            solve_many(CASES, points=POINTS, engine=pool, maxiter=0, chunk_size=2)
        assert _left() == []
        for got, ref in zip(solve_many(CASES, points=POINTS, engine=pool, chunk_size=2), refs):     # after it
            _assert_same(got, ref)
    assert _left() == []


def test_without_dev_shm_results_are_pickled(monkeypatch):
    monkeypatch.setattr(shm, "DIRECTORY", "/nonexistent-ngflow-shm")
    assert not shm.available()
    with ProcessEngine(2) as pool:
        results = solve_many(CASES[:3], points=POINTS, engine=pool, chunk_size=2)
    for case, got in zip(CASES[:3], results):
        assert got.case == case and got.case is not case       # unpickled copies: the pipe carried them
        _assert_same(got, ngflow.solve(case, points=POINTS))
