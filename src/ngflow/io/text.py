"""Reading a text file the way every input of the package is read: UTF-8, a byte-order mark dropped, and a
missing file or bytes that are not UTF-8 named by the file and the line."""

from __future__ import annotations

import os

from ..errors import InputError

__all__ = ["read_text"]


def read_text(path, what: str) -> str:
    """The text of a UTF-8 file; a leading byte-order mark (as some spreadsheets write) is dropped.

    Parameters
    ----------
    path : str or path-like
    what : str
        What the file is, for the messages (``"data file"``, ``"fit configuration"``).

    Returns
    -------
    str

    Raises
    ------
    InputError
        When the file is missing, is a folder, or holds bytes that are not UTF-8 (naming the file and the
        line of the first bad byte).
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except FileNotFoundError:
        raise InputError(f"{what} not found: {path}") from None
    except IsADirectoryError:
        raise InputError(f"{what} {path} is a folder, not a file") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise InputError(f"{path}: line {line} is not valid UTF-8 text (byte {data[exc.start]:#04x}); save the "
                         "file as UTF-8") from None
