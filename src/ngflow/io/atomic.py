"""Outputs written whole or not at all: one file (temporary file, then rename) or a whole folder (temporary
folder beside it, then swapped in).

:func:`write_atomic` writes one file; :func:`write_folder` writes a set of files as one folder that appears
complete or not at all, replacing an earlier one whole; :func:`write_files` adds files to an existing folder
(each whole, but the set is renamed into place file by file, so prefer :func:`write_folder` for outputs that
belong together).
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import tempfile
import threading

from ..errors import InputError

__all__ = ["write_atomic", "write_files", "write_folder", "current_umask"]


def current_umask() -> int:
    """The process umask (read by setting and restoring it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _stage(folder: str, name: str, content, staged: list) -> str:
    """Write ``content`` (str or bytes) to a new temporary file in ``folder``; return its path.

    The path is appended to ``staged`` with interrupts held, so that it is on that list (and the caller's
    cleanup removes it) from the moment the file exists: an interrupt between the file's creation and the
    caller's ``try`` left it behind.
    """
    data = content.encode("utf-8") if isinstance(content, str) else bytes(content)
    with _signals_deferred():
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=name)
        staged.append(tmp)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.chmod(tmp, 0o666 & ~current_umask())   # mkstemp makes 0600; outputs get the usual permissions
    return tmp


def write_atomic(path, text) -> None:
    """Write ``text`` (str or bytes) to ``path`` whole or not at all (temporary file, then rename).

    On any failure (including an interrupt) the temporary file is removed and an existing ``path`` is left
    as it was; errors about the destination name ``path``, never the temporary file.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(errno.ENOENT, "no such folder for the output file", path)
    if os.path.isdir(path):
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file", path)
    staged: list = []
    try:
        tmp = _stage(folder, os.path.basename(path), text, staged)
        with _signals_deferred():
            os.replace(tmp, path)
            staged.clear()   # renamed: nothing left to remove
    except BaseException as exc:
        for tmp in staged:
            _unlink_quietly(tmp)
        if isinstance(exc, OSError) and exc.filename != path:   # about the temporary file: name the output
            raise OSError(exc.errno, exc.strerror, path) from None
        raise


def write_files(folder, files: dict) -> list:
    """Write ``name -> text or bytes`` into ``folder`` (created if missing), each file whole.

    Every file is staged under a temporary name and renamed into place only after all of them are on disk, so
    an error while writing leaves no partial file; the renames themselves are one per file. Other files in
    ``folder`` are kept. For a set of outputs that must appear together, use :func:`write_folder`. Returns
    the paths written.
    """
    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise InputError(f"out must be a folder; {folder!r} is a file")
    _check_names(files)
    os.makedirs(folder, exist_ok=True)
    staged, pending = [], []
    try:
        for name, content in files.items():
            staged.append((_stage(folder, name, content, pending), os.path.join(folder, name)))
        with _signals_deferred():
            for tmp, path in staged:
                os.replace(tmp, path)
            pending.clear()
    except BaseException:
        for tmp in pending:
            _unlink_quietly(tmp)
        raise
    return [path for _, path in staged]


def write_folder(folder, files: dict, *, replace: bool = False, parents: bool = False, before_swap=None) -> list:
    """Write ``name -> text or bytes`` as the folder ``folder``, whole or not at all.

    The files are written into a new temporary folder beside ``folder`` (same parent, so the same file
    system), which is then renamed to ``folder``. An existing ``folder`` is replaced whole: it is renamed
    aside, the new one renamed in, and the old one removed; if anything fails (including an interrupt) the
    old folder is put back and the temporary one removed. Interrupts arriving during the swap are held
    until it is done, so ``folder`` is always either the old one, intact, or the new one, complete.

    Parameters
    ----------
    folder : str or path
        The output folder.
    files : dict
        Plain file name -> ``str`` (written as UTF-8) or bytes.
    replace : bool
        Replace an existing non-empty ``folder``. Without it such a folder is left alone and
        :class:`FileExistsError` (``errno.ENOTEMPTY``, naming ``folder``) is raised; the check is made at the
        moment of the swap, so a folder filled meanwhile by another process is not replaced either. An
        empty ``folder`` is always replaced.
    parents : bool
        Create missing parent folders (otherwise :class:`FileNotFoundError`).
    before_swap : callable, optional
        Called with no arguments once every file is written, just before the swap; if it raises, nothing
        is swapped in (e.g. a check that the run was not interrupted).

    Returns
    -------
    list of str
        The paths written, in the order of ``files``.
    """
    folder = os.path.abspath(os.fspath(folder))
    _check_names(files)
    target = os.path.realpath(folder)          # a symlink to a folder: the folder it names is replaced
    if os.path.lexists(target) and not os.path.isdir(target):
        raise InputError(f"{folder} exists and is not a folder")
    parent = os.path.dirname(target)
    if not os.path.isdir(parent):
        if not parents:
            raise FileNotFoundError(errno.ENOENT, "no such folder for the output folder", folder)
        os.makedirs(parent, exist_ok=True)
    if os.path.isdir(target):
        if not replace and os.listdir(target):
            raise FileExistsError(errno.ENOTEMPTY, "folder exists and is not empty", folder)
        cwd = os.path.realpath(os.getcwd())
        if cwd == target or cwd.startswith(target.rstrip(os.sep) + os.sep):
            raise InputError(f"{folder} holds the current folder; it will not be replaced")
    tmp = tempfile.mkdtemp(prefix=".ngflow-new-", dir=parent)
    try:
        for name, content in files.items():
            data = content.encode("utf-8") if isinstance(content, str) else bytes(content)
            with open(os.path.join(tmp, name), "xb") as fh:   # 0666 & ~umask, like any new file
                fh.write(data)
        os.chmod(tmp, 0o777 & ~current_umask())                 # mkdtemp makes 0700
        if before_swap is not None:
            before_swap()
        with _signals_deferred():
            _swap(tmp, target, replace, folder)
    except BaseException:
        with _signals_deferred():
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    return [os.path.join(folder, name) for name in files]


def _swap(tmp: str, target: str, replace: bool, shown: str) -> None:
    """Rename folder ``tmp`` to ``target``; a non-empty ``target`` is moved aside first (only if ``replace``)
    and put back if the rename fails, removed once it succeeds."""
    try:
        os.rename(tmp, target)      # target absent, or (POSIX) an empty folder: one atomic step
        return
    except OSError as exc:
        if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
        if not replace and os.listdir(target):
            raise FileExistsError(errno.ENOTEMPTY, "folder exists and is not empty", shown) from None
    old = tempfile.mkdtemp(prefix=".ngflow-old-", dir=os.path.dirname(target))
    os.rmdir(old)                   # a fresh unused name
    try:
        os.rename(target, old)
        os.rename(tmp, target)
    except BaseException:
        if os.path.isdir(old) and not os.path.lexists(target):
            os.rename(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


def _check_names(files: dict) -> None:
    for name in files:
        if not isinstance(name, str) or os.path.basename(name) != name or name in ("", ".", ".."):
            raise InputError(f"output names must be plain file names, got {name!r}")


def _unlink_quietly(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


@contextlib.contextmanager
def _signals_deferred():
    """Hold SIGINT and SIGTERM (POSIX, main thread) for the duration: renames that must happen together
    are not split by an interrupt, which is raised as soon as the block ends."""
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    previous = mask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, previous)
