"""``pneutrack reproduce``: the paper's Figs. 7-10 on the virtual rig, with a report."""

from __future__ import annotations

import argparse

from pneutrack.commands._common import (
    add_design_overrides,
    add_plant,
    add_rig,
    load_rig_args,
    non_empty_path,
    non_negative_int,
    positive_float,
    positive_int,
)

NAME = "reproduce"
HELP = (
    "run every scenario (Figs. 7-10) with the p, noninteracting and proposed controllers, and "
    "beside them the proposed controller with anti-windup, shaping and friction compensation "
    "(beyond the paper); "
    "writes logs, metrics, figures, summary.md and a self-contained report.html"
)


def _names(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError("give at least one name")
    return names


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out", metavar="DIR", default="pneutrack-out", type=non_empty_path,
        help="output directory (default ./pneutrack-out): a new path, an empty directory, or "
        "a previous reproduction, which is replaced only once the new one has succeeded (it "
        "is built beside --out and swapped in); any other directory is refused and there is "
        "no --force, so no file of yours is ever deleted",
    )  # fmt: skip
    add_rig(p)
    add_plant(p)
    add_design_overrides(p)
    p.add_argument(
        "--seed", type=non_negative_int, default=0, help="sensor-noise seed, every run (default 0)"
    )
    p.add_argument(
        "--jobs", type=positive_int, default=None, metavar="N",
        help="worker processes (default min(2, CPUs))",
    )  # fmt: skip
    p.add_argument(
        "--scenarios", type=_names, default=None, metavar="A,B,...",
        help="comma-separated builtin names or TOML files (default fig7a ... fig10b)",
    )  # fmt: skip
    p.add_argument(
        "--controllers", type=_names, default=None, metavar="A,B,...",
        help="comma-separated rows: the paper's p, noninteracting, proposed, and "
        "proposed-beyond, the proposed controller with --anti-windup --shape-refs "
        "--friction-comp (beyond "
        "the paper; its own row in every table and figure, in no verdict); default all four",
    )  # fmt: skip
    p.add_argument(
        "--no-beyond", action="store_true",
        help="leave out the row beyond the paper (proposed-beyond): the paper's controllers "
        "only, as before that row existed",
    )  # fmt: skip
    p.add_argument(
        "--duration", type=positive_float, default=None, metavar="S",
        help="override every scenario's duration [s] (quick looks; steady windows are clipped)",
    )  # fmt: skip
    p.add_argument(
        "--svg", action="store_true",
        help="also write every figure as SVG (PNG only by default; the report embeds PNG)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    import sys
    import time

    from pneutrack.report.markdown import text_summary
    from pneutrack.report.summary import ROWS, is_beyond
    from pneutrack.reproduce import RunOutcome, default_jobs, plan, prepare, reproduce
    from pneutrack.reproduce.output import check_out

    rig = load_rig_args(args)
    ctrls = args.controllers
    if args.no_beyond:
        ctrls = [c for c in (ROWS if ctrls is None else ctrls) if not is_beyond(c)]
    jobs = args.jobs if args.jobs is not None else default_jobs()
    t0 = time.perf_counter()

    def progress(done: int, total: int, o: RunOutcome) -> None:
        m = o.record.metrics
        w = m.whole
        status = "" if m.ok else f"  [{m.status}]"
        rms_x = "n/a" if w.e_x.rms is None else f"{1e3 * w.e_x.rms:7.3f}"
        rms_f = "n/a" if w.e_f.rms is None else f"{w.e_f.rms:7.2f}"
        print(
            f"[{done:{len(str(total))}d}/{total}] {o.spec.key:<34s} {o.seconds:5.2f} s  "
            f"RMS e_x {rms_x} mm  e_f {rms_f} N{status}",
            file=sys.stderr,
            flush=True,
        )

    # Refuse unknown scenarios or controllers, a design that cannot be run and an --out that
    # may not be replaced before announcing (or writing) anything.
    specs = plan(
        rig,
        scenarios=args.scenarios,
        controllers=ctrls,
        plant=args.plant,
        seed=args.seed,
        duration=args.duration,
    )  # fmt: skip
    prepare(rig, specs)
    check_out(args.out)
    n = len(specs)
    print(
        f"pneutrack reproduce: {n} runs, plant {args.plant!r}, {jobs} worker(s) -> {args.out}",
        file=sys.stderr,
    )
    summary = reproduce(
        args.out, rig, plant=args.plant, seed=args.seed, jobs=jobs, scenarios=args.scenarios,
        controllers=ctrls, duration=args.duration, command=args.argv, progress=progress,
        svg=args.svg,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    print(text_summary(summary))
    print(
        f"\n{len(summary.runs)} runs in {wall:.1f} s -> {args.out}/report.html, "
        f"{args.out}/summary.md, {args.out}/metrics.json",
        file=sys.stderr,
    )
    return 0
