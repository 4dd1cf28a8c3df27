"""``pneutrack identify``: fit a rig's parameters to measured logs and write its rig file."""

from __future__ import annotations

import argparse

from pneutrack._types import FIT_MODELS
from pneutrack.commands._common import add_rig, non_empty_path, positive_float

NAME = "identify"
HELP = (
    "fit valve gains, leakage and friction to measured logs (run directories or CSV) and "
    "write the identified rig file; --plan prints the experiments to run"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "logs", nargs="*", metavar="LOG",
        help="run directories (log.csv) or CSV files of the experiments, one per experiment",
    )  # fmt: skip
    p.add_argument(
        "--plan", action="store_true",
        help="print the experiments to run, one per line as 'SCENARIO CONTROLLER', in order",
    )  # fmt: skip
    add_rig(p)
    p.add_argument(
        "--out", type=non_empty_path, metavar="DIR",
        help="directory to write rig.toml, fit.json, report.html and the figures into (new "
        "or empty; --force replaces an earlier identification there)",
    )  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace rig.toml/fit.json in --out")
    p.add_argument(
        "--columns", metavar="SPEC", default=None,
        help="column names and units of CSV files, e.g. "
        "'t=time:ms,u_a=ua:V,u_b=ub:V,x_meas=pos:mm,F_meas=force:kN' (docs/measured-data.md)",
    )  # fmt: skip
    p.add_argument(
        "--pressures", action="store_true",
        help="use the logged chamber pressures (P_a1, P_a2, P_b1, P_b2) where present",
    )  # fmt: skip
    p.add_argument(
        "--model", choices=FIT_MODELS, default="rig",
        help="the plant the fit simulates: 'rig', the rig file's orifice valves (default); "
        "'paper', the linear valve flows of Eqs. (7)-(10) (docs/identify.md)",
    )  # fmt: skip
    p.add_argument(
        "--segment", type=positive_float, default=0.5, metavar="S",
        help="length of the segments each restarted from the measurements [s] (default 0.5)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from pneutrack.errors import ParameterError

    if args.plan:
        from pneutrack.experiments import IDENT_PLAN

        for scenario, controller in IDENT_PLAN:
            print(f"{scenario} {controller}")
        return 0
    if not args.logs:
        raise ParameterError("identify: give the logs of the experiments (or --plan)")
    if args.out is None:
        raise ParameterError("identify: --out DIR is required to write the identified rig")
    out = Path(args.out)
    own = ("rig.toml", "fit.json", "report.html", "correlation.png")

    def ours(name: str) -> bool:
        return name in own or (name.startswith("fit-") and name.endswith(".png"))

    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {str(out)!r} is a file: give a directory")
    if out.is_dir():
        others = sorted(p.name for p in out.iterdir() if not ours(p.name))
        if others:
            raise ParameterError(
                f"--out {str(out)!r} holds other files ({', '.join(others[:3])}): give a new "
                "or empty directory"
            )
        if any((out / f).exists() for f in own) and not args.force:
            raise ParameterError(
                f"--out {str(out)!r} holds an earlier identification: give --force to "
                "replace it, or another directory"
            )

    from pneutrack.commands._common import load_rig_args
    from pneutrack.identify.fit import FitData, fit
    from pneutrack.identify.output import WHICH_EXPERIMENT, fit_json, rig_toml_text, table
    from pneutrack.measured import parse_columns, read_measured
    from pneutrack.results import atomic_write_text, write_json

    rig = load_rig_args(args)
    columns = parse_columns(args.columns) if args.columns else None
    data = []
    for path in args.logs:
        log = read_measured(path, columns, with_pressures=args.pressures)
        if abs(log.Ts - rig.timing.Ts) > 1e-3 * rig.timing.Ts:
            raise ParameterError(
                f"{path}: sampled at {log.Ts:g} s, the rig file's [timing] Ts is "
                f"{rig.timing.Ts:g} s: give the rig file the log was taken with"
            )
        data.append(FitData.from_measured(Path(path).name, log, rig.timing.Ts))
    result = fit(rig, data, model=args.model, segment=args.segment)
    sources = [str(p) for p in args.logs]
    from pneutrack.report.identification import identify_html, write_figures

    out.mkdir(parents=True, exist_ok=True)
    for old in out.iterdir():  # an earlier identification's figures (--force)
        if ours(old.name) and old.suffix == ".png":
            old.unlink()
    figures = write_figures(out, result)
    write_json(out / "fit.json", fit_json(result, sources))
    atomic_write_text(out / "report.html",
                      identify_html(result, sources, WHICH_EXPERIMENT, figures))  # fmt: skip
    atomic_write_text(out / "rig.toml", rig_toml_text(rig, result, sources))  # the last
    print(table(result))
    print(
        f"identified in {result.seconds:.1f} s ({result.nfev} evaluations) -> "
        f"{out / 'rig.toml'}, {out / 'fit.json'}, {out / 'report.html'}",
        file=sys.stderr,
    )
    return 0
