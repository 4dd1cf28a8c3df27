"""``pneutrack export --format c``: the controller as C99 code, test vectors and a replay program.

Writes into ``--out``: ``pneutrack_controller.h``, ``pneutrack_controller.c`` (the
controller, :mod:`pneutrack.ccode`), ``main.c`` (replays a CSV of y, r and compares u),
``vectors.csv`` (per sample the measurements, references and the Python controller's
commands on a scenario of the virtual rig) and ``controller.json`` (the controller file
the code was made from). Each file is written atomically; other files in ``--out`` are
left alone.
"""

from __future__ import annotations

import argparse

from pneutrack.commands._common import (
    add_controller,
    add_design_overrides,
    add_rig,
    non_empty_path,
    non_negative_int,
    positive_float,
)

NAME = "export"
HELP = (
    "write the controller as C99 code (pneutrack_controller.h/.c), main.c that replays a "
    "CSV, vectors.csv of a scenario and the controller file"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", choices=("c",), required=True, help="what to write: c (C99 source)")
    add_controller(p)
    p.add_argument(
        "--controller-file",
        metavar="FILE",
        default=None,
        help="export the controller of a controller file (docs/controller-file.md) instead of "
        "--controller and its options",
    )
    add_rig(p)
    add_design_overrides(p)
    p.add_argument(
        "--float",
        dest="single",
        action="store_true",
        help="single-precision arithmetic and state (the interface stays double); the error "
        "against Python is bounded in docs/controller-file.md",
    )
    p.add_argument(
        "--scenario",
        default="fig8a",
        metavar="NAME|FILE",
        help="the scenario of vectors.csv, simulated on the virtual rig (default fig8a)",
    )
    p.add_argument(
        "--duration", type=positive_float, metavar="S", help="cut the scenario to S seconds"
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="sensor-noise seed (default 0)")
    p.add_argument(
        "--out", required=True, type=non_empty_path, metavar="DIR", help="directory to write"
    )


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    import numpy as np

    from pneutrack.ccode import C_FILES, VECTOR_COLUMNS, c_sources
    from pneutrack.commands._common import controller_args, load_rig_args, load_scenario_args
    from pneutrack.controller_file import parse_controller_file
    from pneutrack.plant import make_plant
    from pneutrack.results import atomic_write_text, log_csv_text, write_json
    from pneutrack.sim import simulate

    rig = load_rig_args(args)
    ctrl, doc = controller_args(args, rig)
    sources = c_sources(parse_controller_file(doc, "controller"), single=args.single)
    scenario = load_scenario_args(args, rig)
    res = simulate(make_plant(rig, "rig"), ctrl, scenario.references(rig), seed=args.seed)
    cols = [res[c] for c in VECTOR_COLUMNS]
    out = Path(args.out)
    for name in C_FILES:
        atomic_write_text(out / name, sources[name])
    atomic_write_text(out / "vectors.csv", log_csv_text(np.column_stack(cols), VECTOR_COLUMNS))
    write_json(out / "controller.json", doc)
    precision = "float" if args.single else "double"
    print(
        f"{ctrl.name} ({precision}) -> {out}: {', '.join(C_FILES)}, vectors.csv "
        f"({len(res)} samples of {scenario.name}), controller.json",
        file=sys.stderr,
    )
    return 0
