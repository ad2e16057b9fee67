"""Full results back from a local pool's workers through shared memory, not pickled through a pipe.

A steady result of 2000 nodes holds eight profiles, 128 kB. Pickled by the worker, piped and unpickled by
the caller, taking one back cost the caller 120-170 us of CPU on the 2-core reference machine (copies,
page faults, pipe reads), half a solve: a pool of two returned results no faster than a loop. Here the
worker writes each result's profiles into a file of ``/dev/shm`` (memory, never a disk) and sends back the
result without its arrays and without its case; the caller copies each result's block of profiles out of
the mapped file into memory of its own, gives the result the caller's own case object back (as a loop
does) and removes the file. The numbers are copied bytes: the same, bit for bit, as the pickled ones.

Lifetimes. The caller creates every task's file (empty, mode 0600) before the task is sent and removes it
when it takes the task's output back, or on leaving :class:`Segments`, whatever happened (an error, Ctrl-C,
a broken pool); only a caller killed outright (SIGKILL) leaves files behind, named
``ngflow-results-<pid>-*``. A worker reserves the file's size with ``posix_fallocate`` before writing, so
a full ``/dev/shm`` is an error it sees (and then sends its results pickled, whole), never a SIGBUS.

Linux only (:func:`available`); elsewhere, and for the Dask engine (whose workers may be other machines),
results travel pickled.
"""

from __future__ import annotations

import mmap
import os
import secrets
import sys
from dataclasses import dataclass

import numpy as np

__all__ = ["available", "Segments", "ProfileWriter", "SharedChunk", "DIRECTORY", "FIELDS"]

#: Where the files live: a tmpfs (memory) on Linux.
DIRECTORY = "/dev/shm"
#: The profiles a result sends through the file, in its block's row order.
FIELDS = ("x", "velocity", "mu", "pressure", "fluidity", "local_fluidity", "shear_rate", "inertial_number")
_PREFIX = "ngflow-results-"


def available() -> bool:
    """Whether this machine offers the shared-memory transport (Linux with a writable ``/dev/shm``)."""
    return sys.platform.startswith("linux") and os.path.isdir(DIRECTORY) and os.access(DIRECTORY, os.W_OK)


@dataclass(slots=True)
class SharedChunk:
    """What a task of shared results returns: its file's path, the results without their cases (those whose
    profiles are in the file carry None in their place) and each one's slot in the file (``(offset, nodes)``
    in floats, or None if it came whole)."""

    path: str
    results: list
    slots: list


class ProfileWriter:
    """The worker's side: write results' profiles one after the other into the file at ``path``.

    The file is sized once, from the first result that fits (``m`` results of its node count; a chunk's
    cases are usually of one geometry and N). A result that is not a plain steady result of float64
    profiles, or does not fit what is left, is kept whole; so is every result when the file cannot be opened
    (the caller removed it: the task was abandoned) or its space reserved (``/dev/shm`` full)."""

    def __init__(self, path: str, m: int):
        self.path, self.m = path, m
        self.fd = None
        self.map = self.view = None
        self.used = self.capacity = 0
        self.failed = False

    def _open(self, nodes: int) -> bool:
        size = self.m * len(FIELDS) * nodes
        try:
            self.fd = os.open(self.path, os.O_RDWR)
            os.posix_fallocate(self.fd, 0, size * 8)
            self.map = mmap.mmap(self.fd, size * 8, flags=mmap.MAP_SHARED | getattr(mmap, "MAP_POPULATE", 0))
        except (OSError, ValueError):
            self.failed = True
            self._close()
            return False
        self.view = np.frombuffer(self.map, dtype=np.float64)
        self.capacity = size
        return True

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
        if self.view is None and not self._open(nodes):
            return None
        width = len(FIELDS) * nodes
        if self.used + width > self.capacity:
            return None
        block = self.view[self.used:self.used + width].reshape(len(FIELDS), nodes)
        for row, a in zip(block, arrays):
            row[:] = a
        for f in FIELDS:
            setattr(result, f, None)
        slot = (self.used, nodes)
        self.used += width
        return slot

    def finish(self) -> None:
        """Unmap the file and cut it to what was written (the pages beyond go back to the system)."""
        self.view = None
        if self.map is not None:
            self.map.close()
            self.map = None
        if self.fd is not None and not self.failed:
            try:
                os.ftruncate(self.fd, self.used * 8)
            except OSError:     # pragma: no cover - shrinking a tmpfs file does not fail
                pass
        self._close()

    def _close(self) -> None:
        if self.map is not None:
            self.view = None
            self.map.close()
            self.map = None
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


class Segments:
    """The caller's side: the files of one batch, created before their tasks are sent and removed when their
    outputs are taken back, or on leaving the block (``with Segments() as seg:``), whatever happened."""

    def __init__(self):
        self.paths: set[str] = set()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def new(self) -> str:
        """A new empty file (mode 0600) for one task; its path."""
        while True:
            path = os.path.join(DIRECTORY, f"{_PREFIX}{os.getpid()}-{secrets.token_hex(8)}")
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
            except FileExistsError:     # pragma: no cover - 64 random bits
                continue
            os.close(fd)
            self.paths.add(path)
            return path

    def take(self, chunk: SharedChunk, cases) -> list:
        """The full results of ``chunk``, whose ``k``-th result is of ``cases[k]``: profiles copied out of its
        file into arrays of this process (rows of one block a result), the caller's cases put back; the file
        is removed."""
        results = chunk.results
        try:
            if any(s is not None for s in chunk.slots):
                fd = os.open(chunk.path, os.O_RDONLY)
                try:
                    mapped = mmap.mmap(fd, 0, access=mmap.ACCESS_READ)
                finally:
                    os.close(fd)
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
        finally:
            self._remove(chunk.path)
        for r, case in zip(results, cases):
            r.case = case
        return results

    def close(self) -> None:
        """Remove every file not yet taken back."""
        for path in list(self.paths):
            self._remove(path)

    def _remove(self, path: str) -> None:
        self.paths.discard(path)
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass
