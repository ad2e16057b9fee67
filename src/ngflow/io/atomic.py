"""Outputs written whole or not at all: one file (temporary file, then rename) or a set of files in a folder."""

from __future__ import annotations

import errno
import os
import tempfile

from ..errors import InputError

__all__ = ["write_atomic", "write_files", "current_umask"]


def current_umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _stage(folder: str, name: str, content) -> str:
    """Write ``content`` (str or bytes) to a new temporary file in ``folder``; return its path."""
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=name)
    try:
        data = content.encode("utf-8") if isinstance(content, str) else bytes(content)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~current_umask())   # mkstemp makes 0600; outputs get the usual permissions
    except BaseException:
        os.unlink(tmp)
        raise
    return tmp


def write_atomic(path, text) -> None:
    """Write ``text`` (str or bytes) to ``path`` whole or not at all (temporary file, then rename)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(errno.ENOENT, "no such folder for the output file", path)
    os.replace(_stage(folder, os.path.basename(path), text), path)


def write_files(folder, files: dict) -> list:
    """Write ``name -> text or bytes`` into ``folder`` (created if missing), all whole or none.

    Every file is staged under a temporary name and renamed into place only after all of them are on disk,
    so an error leaves no partial file and no mix of new and old files. Returns the paths written.
    """
    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise InputError(f"out must be a folder; {folder!r} is a file")
    for name in files:
        if os.path.basename(name) != name or name in ("", ".", ".."):
            raise InputError(f"output names must be plain file names, got {name!r}")
    os.makedirs(folder, exist_ok=True)
    staged = []
    try:
        for name, content in files.items():
            staged.append((_stage(folder, name, content), os.path.join(folder, name)))
    except BaseException:
        for tmp, _ in staged:
            os.unlink(tmp)
        raise
    for tmp, path in staged:
        os.replace(tmp, path)
    return [path for _, path in staged]
