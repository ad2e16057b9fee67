"""Full results back from a local pool's workers through shared memory, not pickled through a pipe.

A steady result of 2000 nodes holds eight profiles, 128 kB. Pickled by the worker, piped and unpickled by
the caller, taking one back cost the caller 120-170 us of CPU on the 2-core reference machine (copies,
page faults, pipe reads), half a solve: a pool of two returned results no faster than a loop. Here the
worker writes each result's profiles into a file of ``/dev/shm`` (memory, never a disk) and sends back the
result without its arrays and without its case; the caller copies each result's block of profiles out of
the mapped file into memory of its own and gives the result the caller's own case object back (as a loop
does). The numbers are copied bytes: the same, bit for bit, as the pickled ones.

The files are reused. A worker keeps the files it made for a batch mapped, and writes a task's results into
one the caller has released: its first 8 bytes are a flag, set by the worker when the task's output is
sent, cleared by the caller once it has copied the profiles out (both with ``pwrite``, so the order holds
across processes). A worker makes a new file only when none of its files is free, so a batch allocates and
maps its memory once instead of at every task: that had cost the worker ~80 us a result.

Lifetimes. All files of a batch are named ``ngflow-results-<caller pid>-<batch>-<worker pid>-<k>``; the
caller removes them all when the batch ends (:meth:`Segments.close`, also on an error, Ctrl-C or a broken
pool). A worker unmaps (and removes) its files of an earlier batch at its first task of the next, and all
of them when it exits. Only a caller killed outright (SIGKILL) leaves files behind. A worker reserves a
file's space with ``posix_fallocate`` before writing into it, so a full ``/dev/shm`` is an error it sees
(and then sends its results pickled, whole), never a SIGBUS.

Linux only (:func:`available`); elsewhere, and for the Dask engine (whose workers may be other machines),
results travel pickled.
"""

from __future__ import annotations

import glob
import mmap
import os
import secrets
import sys
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..results.steady import PROFILE_FIELDS

__all__ = ["available", "Segments", "ProfileWriter", "SharedChunk", "DIRECTORY", "FIELDS"]

#: Where the files live: a tmpfs (memory) on Linux.
DIRECTORY = "/dev/shm"
#: The profiles a result sends through the file, in its block's row order (the result's own field order).
FIELDS = tuple(PROFILE_FIELDS)
_PREFIX = "ngflow-results-"


def available() -> bool:
    """Whether this machine offers the shared-memory transport (Linux with a writable ``/dev/shm``)."""
    return sys.platform.startswith("linux") and os.path.isdir(DIRECTORY) and os.access(DIRECTORY, os.W_OK)


@dataclass(slots=True)
class SharedChunk:
    """What a task of shared results returns: its file's path (None if every result came whole), the results
    without their cases (those whose profiles are in the file carry None in their place) and each one's slot
    in the file (``(offset, nodes)`` in floats, or None if it came whole)."""

    path: str | None
    results: list
    slots: list


class _File:
    """One file of a worker's arena: its path, descriptor, mapping (with a float64 view) and size in floats."""

    __slots__ = ("path", "fd", "map", "view", "size")

    def __init__(self, path: str, fd: int):
        self.path, self.fd = path, fd
        self.map = self.view = None
        self.size = 0

    def reserve(self, floats: int) -> None:
        """Make the file (and its mapping) at least ``floats`` long; OSError if ``/dev/shm`` has no room."""
        if floats <= self.size:
            return
        os.posix_fallocate(self.fd, 0, floats * 8)      # (the pages exist before anyone writes to them)
        self.unmap()
        self.map = mmap.mmap(self.fd, floats * 8, flags=mmap.MAP_SHARED | getattr(mmap, "MAP_POPULATE", 0))
        self.view = np.frombuffer(self.map, dtype=np.float64)
        self.size = floats

    def free(self) -> bool:
        """Whether the caller has released the file (its flag cleared)."""
        return os.pread(self.fd, 8, 0) == _FREE

    def unmap(self) -> None:
        self.view = None
        if self.map is not None:
            self.map.close()
            self.map = None

    def close(self) -> None:
        self.unmap()
        os.close(self.fd)
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass


_FREE, _HELD = bytes(8), (1).to_bytes(8, "little")


class _Arena:
    """The files this process (a pool's worker) has made, by batch prefix."""

    batches: ClassVar[dict] = {}
    made = 0
    closing = None      # the finalizer that closes them all when the process exits

    @classmethod
    def file(cls, prefix: str, floats: int) -> _File:
        """A free file of batch ``prefix`` of at least ``floats`` floats, else a new one; OSError when there is
        no room."""
        files = cls.batches.get(prefix)
        if files is None:
            cls.tidy()
            files = cls.batches[prefix] = []
            if cls.closing is None:
                import multiprocessing.util

                cls.closing = multiprocessing.util.Finalize(None, cls.close, exitpriority=0)
        for f in files:
            if f.free():
                f.reserve(floats)
                return f
        while True:
            cls.made += 1
            path = f"{prefix}-{os.getpid()}-{cls.made}"
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
            except FileExistsError:     # pragma: no cover - a file of a pid reused within one batch
                continue
            break
        f = _File(path, fd)
        try:
            f.reserve(floats)
        except OSError:
            f.close()
            raise
        files.append(f)
        return f

    @classmethod
    def tidy(cls) -> None:
        """Close the files of earlier batches that their caller has removed (its batch is over) or released
        (a batch running beside this one then makes new ones): only files still held for a caller stay."""
        for prefix, files in list(cls.batches.items()):
            held = []
            for f in files:
                if os.fstat(f.fd).st_nlink and not f.free():
                    held.append(f)
                else:
                    f.close()
            if held:
                cls.batches[prefix] = held
            else:
                del cls.batches[prefix]

    @classmethod
    def close(cls) -> None:
        for files in cls.batches.values():
            for f in files:
                try:
                    f.close()
                except OSError:     # pragma: no cover - a descriptor already closed
                    pass
        cls.batches = {}


class ProfileWriter:
    """The worker's side of one task: write results' profiles one after the other into a free file of the
    batch ``prefix`` (this process's arena of files), from float 1 on (float 0 is the flag).

    A file is taken at the first result that fits, sized for ``m`` results of its node count (a chunk's
    cases are usually of one geometry and N), and grown when a later result needs more. A result that is
    not a plain steady result of float64 profiles is kept whole; so is every result of a task whose file
    cannot be had or grown (``/dev/shm`` full)."""

    def __init__(self, prefix: str, m: int):
        self.prefix, self.m = prefix, m
        self.file = None
        self.used = 1
        self.failed = False

    def add(self, result):
        """Write ``result``'s profiles and clear them from it; return its slot, or None (kept whole)."""
        from ..results import SteadyResult

        if self.failed or type(result) is not SteadyResult:
            return None
        arrays = [getattr(result, f) for f in FIELDS]
        nodes = arrays[0].shape[0] if isinstance(arrays[0], np.ndarray) and arrays[0].ndim == 1 else 0
        if nodes == 0 or not all(isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == (nodes,)
                                 for a in arrays):
            return None
        width = len(FIELDS) * nodes
        try:
            if self.file is None:
                self.file = _Arena.file(self.prefix, 1 + self.m * width)
            elif self.used + width > self.file.size:
                self.file.reserve(max(self.used + width, 2 * self.file.size))
        except OSError:
            self.failed = True
            return None
        block = self.file.view[self.used:self.used + width].reshape(len(FIELDS), nodes)
        for row, a in zip(block, arrays):
            row[:] = a
        for f in FIELDS:
            setattr(result, f, None)
        slot = (self.used, nodes)
        self.used += width
        return slot

    def finish(self) -> str | None:
        """Mark the file as holding this task's output (the caller releases it once it has copied it); its
        path (None if every result is kept whole). Not called for a task that raised: its file stays free."""
        if self.file is None:
            return None
        os.pwrite(self.file.fd, _HELD, 0)
        return self.file.path


class Segments:
    """The caller's side: the batch's file prefix for the tasks (:attr:`prefix`), taking each task's results
    back, and removing every file of the batch on leaving the block (``with Segments() as seg:``), whatever
    happened."""

    def __init__(self):
        self.prefix = os.path.join(DIRECTORY, f"{_PREFIX}{os.getpid()}-{secrets.token_hex(6)}")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def take(self, chunk: SharedChunk, cases) -> list:
        """The full results of ``chunk``, whose ``k``-th result is of ``cases[k]``: profiles copied out of its
        file into arrays of this process (rows of one block a result), the caller's cases put back; the file
        is released for its worker's next task."""
        results = chunk.results
        if chunk.path is not None:
            if not chunk.path.startswith(self.prefix + "-"):
                raise ValueError(f"a task's results are in {chunk.path!r}, not a file of this batch")
            fd = os.open(chunk.path, os.O_RDWR)
            try:
                end = max(offset + len(FIELDS) * nodes for offset, nodes in filter(None, chunk.slots))
                mapped = mmap.mmap(fd, end * 8, access=mmap.ACCESS_READ)
                try:
                    view = np.frombuffer(mapped, dtype=np.float64)
                    for r, slot in zip(results, chunk.slots):
                        if slot is not None:
                            offset, nodes = slot
                            block = view[offset:offset + len(FIELDS) * nodes].reshape(len(FIELDS), nodes).copy()
                            for f, row in zip(FIELDS, block):
                                setattr(r, f, row)
                    del view
                finally:
                    mapped.close()
                os.pwrite(fd, _FREE, 0)         # copied: the worker may write its next task there
            finally:
                os.close(fd)
        for r, case in zip(results, cases):
            r.case = case
        return results

    def files(self) -> list[str]:
        """The batch's files that exist now."""
        return glob.glob(glob.escape(self.prefix) + "-*")

    def close(self) -> None:
        """Remove every file of the batch (workers keep theirs mapped until their next batch or exit)."""
        for path in self.files():
            try:
                os.unlink(path)
            except FileNotFoundError:
                pass
