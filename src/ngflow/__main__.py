"""``python -m ngflow``: the command line (see :mod:`ngflow.cli`)."""

import sys


def _run() -> int:
    try:
        from .cli import main
    except KeyboardInterrupt:   # Ctrl-C while the command line itself is loading
        print("ngflow: interrupted", file=sys.stderr)
        return 130
    return main()


sys.exit(_run())
