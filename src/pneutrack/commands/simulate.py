"""``pneutrack simulate``: one closed-loop run written as a run directory.

A ``--out`` that holds a run is refused unless ``--force``; a forced run removes the files
the previous run and its report left (:func:`pneutrack.commands._common.take_over_out`)
only once the simulation has run, so a start that fails leaves them as they were.
"""

from __future__ import annotations

import argparse

from pneutrack.commands._common import (
    add_controller,
    add_design_overrides,
    add_out,
    add_plant,
    add_rig,
    controller_args,
    load_rig_args,
    load_scenario_args,
    non_negative_int,
    positive_float,
    refuse_previous_run,
    take_over_out,
)

NAME = "simulate"
HELP = (
    "simulate one scenario with one controller; writes DIR/log.csv, DIR/manifest.json, the "
    "run's figure and report.html, and prints its statistics"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE",
        help="a builtin (fig7a ... fig10b, ident-hold ... ident-ramps) or a TOML file",
    )
    add_controller(p)
    add_plant(p)
    add_rig(p)
    add_design_overrides(p)
    p.add_argument("--seed", type=non_negative_int, default=0, help="sensor-noise seed (default 0)")
    p.add_argument(
        "--duration", type=positive_float, metavar="S", help="override the scenario's duration [s]"
    )
    p.add_argument(
        "--no-report", action="store_true",
        help="write only the log and the manifest (no figure, report.html or statistics; "
        "'pneutrack report DIR' makes them later)",
    )  # fmt: skip
    add_out(p)


def run(args: argparse.Namespace) -> int:
    import sys

    from pneutrack.errors import SimulationDiverged
    from pneutrack.plant import make_plant
    from pneutrack.results import save_run
    from pneutrack.sim import simulate

    refuse_previous_run(args)
    rig = load_rig_args(args)
    scenario = load_scenario_args(args, rig)
    plant = make_plant(rig, args.plant)
    ctrl, doc = controller_args(args, rig)
    extra = {"scenario": scenario.name, "duration": scenario.duration, "ended": "completed"}
    try:
        result = simulate(plant, ctrl, scenario.references(rig), seed=args.seed)
    except SimulationDiverged as exc:
        if exc.partial is not None:
            take_over_out(args)
            save_run(
                args.out, exc.partial, rig=rig, seed=args.seed, command=args.argv,
                controller=doc, scenario_toml=scenario.to_toml(),
                extra={**extra, "ended": f"diverged: {exc}"},
            )  # fmt: skip
        raise
    take_over_out(args)
    save_run(
        args.out, result, rig=rig, seed=args.seed, command=args.argv,
        controller=doc, scenario_toml=scenario.to_toml(), extra=extra,
    )  # fmt: skip
    if args.no_report:
        print(f"{scenario.name} / {args.controller} / {args.plant}: {len(result)} samples -> "
              f"{args.out}", file=sys.stderr)  # fmt: skip
        return 0
    from pneutrack.report.run_report import rebuild_run, text_summary

    print(text_summary(rebuild_run(args.out)))
    print(f"\n{len(result)} samples -> {args.out} (report.html, figure.png)", file=sys.stderr)
    return 0
