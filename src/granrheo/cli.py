"""The ``granrheo`` command: route to a subcommand, turn user errors into one line.

The subcommands live in :mod:`granrheo.commands`, one module each (``add_parser`` + ``run``);
this file builds the parser from :data:`granrheo.commands.COMMANDS`, calls the chosen command
and prints a :class:`~granrheo.config.ConfigError` as ``granrheo COMMAND: error: ...`` with exit
code 2 (``--debug`` shows the traceback). Parsing loads no library module, so ``granrheo --help``
is fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__
from .commands import COMMANDS


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="granrheo",
        description="Dense granular flow: DEM plane shear -> rheology laws -> continuum flows.")
    parser.add_argument("--version", action="version", version=f"granrheo {__version__}")
    parser.add_argument("--debug", action="store_true", help="show full tracebacks for errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for modname in COMMANDS.values():
        importlib.import_module(modname).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from .config import ConfigError

    try:
        rc = args.func(args)
    except ConfigError as exc:
        if args.debug:
            raise
        print(f"granrheo {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"granrheo {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
