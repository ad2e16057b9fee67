"""The ``ngflow`` command line.

Exit status: 0 done; 1 a solve or fit that did not converge; 2 bad input (one line on stderr, never a
traceback); 130 interrupted ("ngflow: interrupted" on stderr, nothing half-written).

Kept light: this module and the command modules import only :mod:`argparse` and the small modules their
parsers need; each command imports its solvers, plots and calibration when it runs.
"""

from __future__ import annotations

import sys

from . import commands

__all__ = ["main", "build_parser"]

# At module level only what loading needs (even signal imports enum, ~25 ms): an interrupt can only be
# reported from inside main(), and the console script imports this module before calling it.


def _parser_class():
    import argparse

    class _Parser(argparse.ArgumentParser):
        def error(self, message):  # one line, status 2
            self.exit(2, f"ngflow: error: {' '.join(str(message).split())}\n")

    return _Parser


def build_parser():
    """The ``ngflow`` parser: one subcommand per module of :mod:`ngflow.commands`."""
    import importlib

    from . import __version__

    parser_class = _parser_class()
    parser = parser_class(prog="ngflow", description="Nonlocal granular fluidity (Kamrin & Koval 2012) from the "
                                                     "shell.")
    parser.add_argument("--version", action="version", version=f"ngflow {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=parser_class)
    sub.required = True
    for name in _command_names():
        importlib.import_module(f"{commands.__name__}.{name}").add_parser(sub)
    return parser


def _command_names() -> list:
    """The modules of :mod:`ngflow.commands` not starting with ``_`` (a directory listing: pkgutil's
    iter_modules imports inspect, 10 ms of ``ngflow --help``)."""
    import os

    names = set()
    for folder in commands.__path__:
        try:
            entries = os.listdir(folder)
        except OSError:     # not a plain folder (e.g. a zip): ask the import system
            import pkgutil

            names.update(m.name for m in pkgutil.iter_modules([folder]))
            continue
        names.update(e[:-3] for e in entries if e.endswith(".py") and e[:-3].isidentifier())
    return sorted(n for n in names if not n.startswith("_"))


def _on_sigint(signum, frame):
    # recorded as well as raised: a KeyboardInterrupt that lands in a finaliser or a callback is printed
    # ("Exception ignored ...") and dropped by Python; the record still stops the outputs and sets status 130
    commands.set_interrupt_seen(True)
    raise KeyboardInterrupt


def _unraisable(previous):
    def hook(unraisable):
        # a KeyboardInterrupt Python has to drop (raised in a finaliser or a weakref callback) is recorded and
        # reported once as "ngflow: interrupted"; after an interrupt, the finalisers of objects it left half
        # built have nothing useful to say either
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            commands.set_interrupt_seen(True)
        if not commands.interrupt_seen():
            previous(unraisable)

    return hook


def _interrupted() -> int:
    try:
        print("ngflow: interrupted", file=sys.stderr)
    except (OSError, ValueError):
        pass
    return 130


def main(argv=None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``); return the exit status.

    ``--help``, ``--version`` and argument errors exit through :class:`SystemExit` (status 0 or 2). An
    interrupt (SIGINT) returns 130 after one line on stderr, even one that some code caught and dropped.
    Called as the program (``python -m ngflow`` through :func:`run`, or the ``ngflow`` console script,
    which calls ``main()`` with no arguments), an interrupted run exits at once with 130, and once the
    command is done the interpreter's shutdown ignores further interrupts.
    """
    return _entry(argv, program=argv is None and getattr(sys.modules.get("__main__"), "main", None) is main)


def run() -> None:
    """The program: :func:`main` on ``sys.argv``, then exit with its status."""
    sys.exit(_entry(None, program=True))


def _entry(argv, program: bool) -> int:
    code = _guarded(argv, program)
    if code == 130 and program:
        # an aborted run (its outputs already cleaned up): skip the interpreter's shutdown, where a module
        # whose import the interrupt broke can crash, and where ``python -m`` turns an interrupt handled
        # inside any string exec() (dataclasses, namedtuples) into a death by SIGINT
        import os

        _flush()
        os._exit(130)
    return code


def _guarded(argv, program: bool) -> int:
    signal = previous = None
    hook = sys.unraisablehook
    try:
        import signal

        commands.set_interrupt_seen(False)
        sys.unraisablehook = _unraisable(hook)
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:   # not if SIGINT is ignored (nohup, &)
            try:
                previous = signal.signal(signal.SIGINT, _on_sigint)
            except ValueError:      # not the main thread: keep Python's handler
                previous = None
        code = _main(argv)
        if commands.interrupt_seen():   # an interrupt someone swallowed: still an interrupt
            return _interrupted()
        return code
    except KeyboardInterrupt:
        return _interrupted()
    except Exception:
        # an interrupt turned into another error (e.g. an extension module's import reports it as
        # "ImportError: initialization failed"): still an interrupt
        if commands.interrupt_seen():
            return _interrupted()
        raise
    finally:
        if not program:
            sys.unraisablehook = hook
        if previous is not None:
            _flush()
            # the program's command is over, its outputs whole: the interpreter's shutdown is not interruptible
            # (an interrupt there is an ignored traceback with the status unchanged, or a death by SIGINT)
            signal.signal(signal.SIGINT, signal.SIG_IGN if program else previous)


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):
            pass


def _main(argv) -> int:
    from .errors import NgflowError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (NgflowError, ValueError, OSError, MemoryError) as exc:
        if commands.interrupt_seen():   # an error the interrupt caused (see _guarded): report only that
            raise KeyboardInterrupt from None
        if isinstance(exc, BrokenPipeError):
            # the reader went away (e.g. `| head`): not an error of ours; silence the flush at exit
            sys.stdout = None
            return 0
        if isinstance(exc, MemoryError):
            message = "out of memory (a smaller --points?)"
        elif isinstance(exc, OSError) and not isinstance(exc, NgflowError):
            message = _one_line(exc.strerror or exc) + (f": {exc.filename}" if exc.filename else "")
        else:
            message = _one_line(exc)
        print(f"ngflow: error: {message}", file=sys.stderr)
        return 2


def _one_line(message) -> str:
    return " ".join(str(message).split())


if __name__ == "__main__":  # pragma: no cover
    run()
