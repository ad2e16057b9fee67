"""``python -m ngflow``: the command line (see :mod:`ngflow.cli`)."""

import sys

try:
    from .cli import run
except KeyboardInterrupt:   # Ctrl-C while the command line itself is loading
    sys.stderr.write("ngflow: interrupted\n")
    sys.exit(130)
run()
