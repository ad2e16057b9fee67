"""The ``ngflow`` command line.

Exit status: 0 done; 1 a solve or fit that did not converge; 2 bad input (one line on stderr, never a
traceback); 130 interrupted ("ngflow: interrupted" on stderr, nothing half-written).

Kept light: this module and the command modules import only :mod:`argparse` and the small modules their
parsers need; each command imports its solvers, plots and calibration when it runs.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys

from . import commands
from .errors import NgflowError

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2
        self.exit(2, f"ngflow: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ngflow", description="Nonlocal granular fluidity (Kamrin & Koval 2012) from the shell.")
    from . import __version__

    parser.add_argument("--version", action="version", version=f"ngflow {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.add_parser(sub)
    return parser


def _on_sigint(signum, frame):
    # recorded as well as raised: a KeyboardInterrupt that lands in a finaliser or a callback is printed
    # ("Exception ignored ...") and dropped by Python; the record still stops the outputs and sets status 130
    commands.set_interrupt_seen(True)
    raise KeyboardInterrupt


def _interrupted() -> int:
    try:
        print("ngflow: interrupted", file=sys.stderr)
    except (OSError, ValueError):
        pass
    return 130


def main(argv=None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``); return the exit status.

    ``--help``, ``--version`` and argument errors exit through :class:`SystemExit` (status 0 or 2).
    """
    commands.set_interrupt_seen(False)
    previous = None
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:   # not when SIGINT is ignored (nohup, &)
        try:
            previous = signal.signal(signal.SIGINT, _on_sigint)
        except ValueError:      # not the main thread: keep Python's handler
            previous = None
    try:
        code = _main(argv)
        if commands.interrupt_seen():   # an interrupt someone swallowed: still an interrupt
            return _interrupted()
        return code
    except KeyboardInterrupt:
        return _interrupted()
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _main(argv) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): not an error of ours; silence the flush at exit
        sys.stdout = None
        return 0
    except (NgflowError, ValueError) as exc:
        print(f"ngflow: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f": {exc.filename}" if exc.filename else ""
        print(f"ngflow: error: {_one_line(exc.strerror or exc)}{where}", file=sys.stderr)
        return 2
    except MemoryError:
        print("ngflow: error: out of memory (a smaller --points?)", file=sys.stderr)
        return 2


def _one_line(message) -> str:
    return " ".join(str(message).split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
