"""``pneutrack scenarios``: the builtin scenarios, one line each."""

from __future__ import annotations

import argparse

NAME = "scenarios"
HELP = "list the builtin scenarios, one per line: name, duration, what it does"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--names", action="store_true", help="print the names only (for a shell loop)")


def run(args: argparse.Namespace) -> int:
    from pneutrack.scenarios import BUILTIN, load_scenario

    width = max(map(len, BUILTIN))
    for name in BUILTIN:
        if args.names:
            print(name)
            continue
        sc = load_scenario(name)
        print(f"{name:<{width}}  {sc.duration:5.1f} s  {sc.description}")
    return 0
