"""Numeric CSV tables in and out: the one reader of data files and the one writer of every CSV the package
emits (``#`` comment lines first, then a header row, then numbers; an empty cell is a missing value)."""

from __future__ import annotations

import csv
import io
import math
import os

import numpy as np

from ..errors import InputError, check_int
from .text import read_text

__all__ = ["read_table", "write_csv"]


def read_table(path) -> dict[str, np.ndarray]:
    """Read a numeric CSV: leading ``#`` lines are comments, then a header row, then numbers.

    Returns a dict of column name -> float array. Empty cells are NaN. Raises :class:`InputError` naming the
    file, line and column for anything else.
    """
    path = os.fspath(path)
    text = read_text(path, "data file")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{path}: no header row (only comments or empty)")
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header) or any(not h for h in header):
        raise InputError(f"{path}: the header row must name every column once, got {rows[0]!r}")
    if len(rows) < 2:
        raise InputError(f"{path}: no data rows")
    cols: dict[str, list[float]] = {h: [] for h in header}
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputError(f"{path}: data row {i - 1} has {len(row)} fields, the header has {len(header)}")
        for h, cell in zip(header, row):
            cell = cell.strip()
            if cell == "":
                cols[h].append(math.nan)
                continue
            try:
                cols[h].append(float(cell))
            except ValueError:
                raise InputError(f"{path}: data row {i - 1}, column {h!r}: not a number: {cell!r}") from None
    return {h: np.asarray(v, dtype=float) for h, v in cols.items()}



def write_csv(path, columns: dict, header_lines=(), *, digits: int = 17) -> str:
    """CSV text of ``columns`` (and, if ``path`` is not None, the same text written to ``path`` atomically).

    Parameters
    ----------
    path : str or path-like or None
        Where to write (whole or not at all, :func:`~ngflow.io.atomic.write_atomic`); None only returns the text.
    columns : dict of str -> array-like
        Column name -> values, in order. Columns of different lengths are padded with empty cells; a NaN or
        infinite value is written as an empty cell (read back as NaN by :func:`read_table`).
    header_lines : sequence of str
        Comment lines written first (a ``"# "`` is put before each that does not start with ``#``).
    digits : int
        Significant digits of each number (17, the default, reads back bit for bit).

    Returns
    -------
    str
        The CSV text.
    """
    digits = check_int("digits", digits, low=1, high=17)
    names = [str(k) for k in columns]
    for name in names:
        if not name or any(c in name for c in ',"\n\r') or name.strip() != name or name.startswith("#"):
            raise InputError(f"CSV column names must be non-empty, without commas, quotes, line breaks or "
                             f"surrounding spaces, and not start with '#'; got {name!r}")
    arrays = [np.atleast_1d(np.asarray(v, dtype=float)) for v in columns.values()]
    for name, a in zip(names, arrays):
        if a.ndim != 1:
            raise InputError(f"CSV column {name!r} must be one-dimensional, got shape {a.shape}")
    n = max((a.size for a in arrays), default=0)
    fmt = f"{{:.{digits}g}}".format
    lines = [ln if ln.startswith("#") else f"# {ln}" for ln in header_lines]
    lines.append(",".join(names))
    for i in range(n):
        lines.append(",".join(fmt(a[i]) if i < a.size and math.isfinite(a[i]) else "" for a in arrays))
    text = "\n".join(lines) + "\n"
    if path is not None:
        from .atomic import write_atomic

        write_atomic(os.fspath(path), text)
    return text
