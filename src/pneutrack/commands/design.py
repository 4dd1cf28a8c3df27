"""``pneutrack design``: the derived quantities and transfer functions; JSON export."""

from __future__ import annotations

import argparse

from pneutrack.commands._common import add_controller, add_design_overrides, add_rig, load_rig_args

NAME = "design"
HELP = "print the controller design (Eqs. 17-31) and optionally export it as JSON"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_rig(p)
    add_controller(p, default="proposed")
    add_design_overrides(p)
    p.add_argument("--export", metavar="FILE", help="write the design as JSON to FILE")


def run(args: argparse.Namespace) -> int:
    import sys

    from pneutrack.design import describe_design, export_design
    from pneutrack.results import write_json

    rig = load_rig_args(args)
    print(describe_design(rig, args.controller))
    if args.export:
        data = export_design(rig, args.controller, method=args.method, anti_windup=args.anti_windup)
        write_json(args.export, data)
        print(f"exported {args.controller} to {args.export}", file=sys.stderr)
    return 0
