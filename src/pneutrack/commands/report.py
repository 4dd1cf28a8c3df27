"""``pneutrack report``: rebuild figures, summary and report.html from a reproduce tree."""

from __future__ import annotations

import argparse

from pneutrack.commands._common import non_negative_int

NAME = "report"
HELP = (
    "rebuild the figures, summary.md, metrics.json and report.html of a 'pneutrack reproduce' "
    "output directory from its logs and metrics, without re-running"
)


def _jobs(text: str) -> int:
    v = non_negative_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be >= 1")
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", metavar="DIR", help="output directory of 'pneutrack reproduce'")
    p.add_argument(
        "--jobs",
        type=_jobs,
        default=None,
        metavar="N",
        help="worker processes (default min(2, CPUs))",
    )
    p.add_argument(
        "--no-figures", dest="figures", action="store_false",
        help="keep the figures on disk, rebuild only metrics.json, summary.md and report.html",
    )  # fmt: skip
    p.add_argument(
        "--recompute", action="store_true",
        help="recompute every run's metrics.json from log.csv and scenario.toml",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    import sys
    import time

    from pneutrack.report.markdown import VERDICT_MARK, text_table
    from pneutrack.reproduce import default_jobs, rebuild

    t0 = time.perf_counter()
    jobs = args.jobs if args.jobs is not None else default_jobs()
    summary = rebuild(args.dir, jobs=jobs, figures=args.figures, recompute=args.recompute)
    print(text_table(summary))
    print()
    for c in summary["claims"]:
        print(f"{VERDICT_MARK.get(c['verdict'], c['verdict']):<16s} {c['claim']}")
    print(
        f"\nrebuilt {len(summary['runs'])} runs in {time.perf_counter() - t0:.1f} s -> "
        f"{args.dir}/report.html",
        file=sys.stderr,
    )
    return 0
