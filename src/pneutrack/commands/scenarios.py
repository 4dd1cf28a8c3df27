"""``pneutrack scenarios``: the builtin scenarios, one line each."""

from __future__ import annotations

import argparse

NAME = "scenarios"
HELP = "list the builtin scenarios, one per line: name, duration, what it does"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--names", action="store_true", help="print the names only (for a shell loop)")


def run(args: argparse.Namespace) -> int:
    from pneutrack.scenarios import ALIASES, BUILTIN, load_scenario

    width = max(map(len, BUILTIN))
    for name in BUILTIN:
        if args.names:
            print(name)
            continue
        sc = load_scenario(name)
        print(f"{name:<{width}}  {sc.duration:5.1f} s  {sc.description}")
    if not args.names:  # the names alone list each experiment once
        for alias, name in ALIASES.items():
            print(f"{alias:<{width}}      = {name}: the same steps, one experiment, run once")
    return 0
