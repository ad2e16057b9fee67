"""CLI subcommands: each module defines ``add_parser(subparsers)``; the parser's ``run(args)`` does the work.

:mod:`ngflow.cli` discovers every module in this package, so a new command is a new file.
"""
