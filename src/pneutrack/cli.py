"""The ``pneutrack`` command line.

Each subcommand lives in :mod:`pneutrack.commands` as a module with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``; command modules import heavy
dependencies only inside ``run``, so ``pneutrack --help`` stays fast.

Errors the package raises on purpose (:class:`~pneutrack.errors.PneutrackError`), bad
arguments and unreadable or unwritable files become one line on stderr and exit code 2;
Ctrl-C gives exit code 130.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

from pneutrack import __version__
from pneutrack.errors import PneutrackError

__all__ = ["main", "build_parser", "COMMANDS"]

COMMANDS = (
    "reproduce",
    "report",
    "simulate",
    "linearize",
    "design",
    "export",
    "run",
    "rig_server",
    "rig",
    "identify",
    "scenarios",
    "sweep",
    "tune",
)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full parser, one subparser per command module."""
    parser = _Parser(
        prog="pneutrack",
        description="Simultaneous position and force tracking with two pneumatic cylinders.",
    )
    parser.add_argument("--version", action="version", version=f"pneutrack {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for modname in COMMANDS:
        mod = importlib.import_module(f"pneutrack.commands.{modname}")
        epilog = getattr(mod, "EPILOG", None)  # e.g. run's exit codes, laid out as written
        p = sub.add_parser(
            mod.NAME,
            help=mod.HELP,
            description=mod.HELP,
            epilog=epilog,
            formatter_class=argparse.RawDescriptionHelpFormatter
            if epilog
            else argparse.HelpFormatter,
        )
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    from pneutrack._signals import install_early

    if argv is None:  # the process's own command line, not a call from Python code
        install_early()
    args_list = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser()
        args = parser.parse_args(args_list)
    except KeyboardInterrupt:
        print("pneutrack: interrupted", file=sys.stderr)
        return 130
    args.argv = ["pneutrack", *args_list]
    try:
        return int(args._run(args))
    except PneutrackError as exc:
        print(f"pneutrack {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"pneutrack {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pneutrack {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
