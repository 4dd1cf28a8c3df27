"""``pneutrack report``: rebuild figures, metrics and report.html without re-running.

``DIR`` is either one run directory, as written by ``pneutrack simulate --out DIR`` or
``pneutrack run --out DIR`` (it holds ``log.csv`` and ``manifest.json``;
:func:`pneutrack.report.run_report.rebuild_run`), or the tree written by
``pneutrack reproduce`` (``DIR/<scenario>/<controller>/``; :func:`pneutrack.reproduce.rebuild`).
Anything else is a :class:`~pneutrack.errors.ParameterError` naming the directory.

A run directory whose manifest still says ``running`` (``pneutrack run`` killed, crashed,
or still going) is reported with one line saying which, from its process record
(:func:`pneutrack._process.unfinished_run`), and never as a completed run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pneutrack.commands._common import positive_int

NAME = "report"
HELP = (
    "rebuild metrics.json, the figures and report.html of a run directory ('pneutrack "
    "simulate/run --out DIR') or of a 'pneutrack reproduce' output directory (with summary.md), "
    "from the logs on disk, without re-running"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "dir", metavar="DIR",
        help="a run directory of 'pneutrack simulate' or 'pneutrack run', or the output "
        "directory of 'pneutrack reproduce'",
    )  # fmt: skip
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=None,
        metavar="N",
        help="worker processes for a reproduce tree (default min(2, CPUs))",
    )
    p.add_argument(
        "--no-figures", dest="figures", action="store_false",
        help="keep the figures on disk, rebuild only metrics.json, summary.md and report.html",
    )  # fmt: skip
    p.add_argument(
        "--svg", action="store_true",
        help="also write the figures as SVG (PNG only by default; the report embeds PNG)",
    )  # fmt: skip
    p.add_argument(
        "--recompute", action="store_true",
        help="recompute every run's metrics.json from log.csv and scenario.toml "
        "(always done for a single run directory)",
    )  # fmt: skip


def _not_a_report_dir(d: Path) -> str:
    """One line saying why ``d`` is neither kind of directory."""
    if not d.exists():
        return f"{str(d)!r} does not exist: give a run directory or a 'pneutrack reproduce' output"
    if not d.is_dir():
        return f"{str(d)!r} is not a directory: give a run directory or a reproduce output"
    has = [f for f in ("log.csv", "manifest.json") if (d / f).is_file()]
    hint = f" (it has only {has[0]}: a run interrupted while being written?)" if has else ""
    return (
        f"{str(d)!r} is not a run directory (log.csv and manifest.json){hint} and holds no "
        "run directory of a 'pneutrack reproduce' output (*/*/manifest.json)"
    )


def _run_single(args: argparse.Namespace, d: Path) -> int:
    import sys

    from pneutrack.report.run_report import rebuild_run, text_summary

    summary = rebuild_run(d, figures=args.figures, svg=args.svg)
    print(text_summary(summary))
    print(f"\nrebuilt one run -> {d / 'report.html'}", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    import sys
    import time

    from pneutrack.errors import ParameterError
    from pneutrack.report.markdown import text_summary
    from pneutrack.report.run_report import is_run_dir
    from pneutrack.reproduce import default_jobs, rebuild

    d = Path(args.dir)
    if is_run_dir(d):
        return _run_single(args, d)
    if not (d.is_dir() and any(d.glob("*/*/manifest.json"))):
        raise ParameterError(_not_a_report_dir(d))
    t0 = time.perf_counter()
    jobs = args.jobs if args.jobs is not None else default_jobs()
    summary = rebuild(
        args.dir, jobs=jobs, figures=args.figures, recompute=args.recompute, svg=args.svg
    )
    print(text_summary(summary))
    print(
        f"\nrebuilt {len(summary.runs)} runs in {time.perf_counter() - t0:.1f} s -> "
        f"{args.dir}/report.html",
        file=sys.stderr,
    )
    return 0
